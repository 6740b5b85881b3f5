//! Integer-factor decimation with an anti-aliasing FIR filter, for sensors whose rate is a multiple of the
//! pipeline's (a 48 kHz accelerometer on a 12 kHz model).
//!
//! [`DecimatorPlan::new`] designs the filter that `scipy.signal.decimate(x, q, ftype='fir')` uses: a
//! Hamming-windowed sinc of `20 q + 1` taps with cutoff at the output Nyquist frequency, normalised to unit
//! gain at DC. [`Decimator`] applies it causally and streams: feeding a signal in any chunking gives the same
//! output as `scipy.signal.lfilter(b, 1, x)[::q]` on the whole signal (the zero-phase variant of `decimate`
//! needs the future, which a stream does not have; the causal filter delays by `10 q` input samples).
//!
//! For any other pair of rates (51.2 kHz → 12 kHz, 12 000.048 Hz → 12 kHz) see [`ResamplerPlan`] and
//! [`Resampler`] (module [`crate::polyphase`]).
//!
//! ```
//! use robodiag_dsp::resample::{Decimator, DecimatorPlan};
//! let plan = DecimatorPlan::new(4).unwrap();
//! let mut d = Decimator::new(&plan);
//! let x: Vec<f64> = (0..1000).map(|i| (i as f64 * 0.01).sin()).collect();
//! let mut y = vec![0.0; Decimator::max_output_len(&plan, x.len())];
//! let n = d.process(&x, &mut y);
//! assert_eq!(n, 250);
//! ```

pub use crate::polyphase::{
    RateRole, Resampler, ResamplerError, ResamplerKind, ResamplerMethod, ResamplerOptions,
    ResamplerPlan,
};

use multiversion::multiversion;
use multiversion::target::target_cfg_f;

/// Why a decimator cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecimatorError {
    /// The factor is below 2 or absurdly large.
    #[error("decimation factor must be in 2..=64, got {factor}")]
    Factor {
        /// The factor given.
        factor: usize,
    },
    /// A low-pass cutoff outside (0, 1) × Nyquist.
    #[error(
        "low-pass cutoff must be strictly between 0 and 1 times the Nyquist frequency, got {cutoff}"
    )]
    Cutoff {
        /// The cutoff given.
        cutoff: f64,
    },
    /// Filter taps given by the caller are empty or not finite, or a low-pass tap count is not odd in
    /// 3..=4097.
    #[error(
        "filter taps must be non-empty and finite, and a low-pass needs an odd count in 3..=4097 ({len} taps given)"
    )]
    Taps {
        /// Number of taps given.
        len: usize,
    },
}

/// A planned decimation filter: the factor and the FIR taps.
#[derive(Debug, Clone, PartialEq)]
pub struct DecimatorPlan {
    factor: usize,
    taps: Vec<f64>,
}

impl DecimatorPlan {
    /// Designs scipy's decimation FIR for `factor`.
    ///
    /// # Errors
    ///
    /// [`DecimatorError::Factor`] unless `2 <= factor <= 64`.
    pub fn new(factor: usize) -> Result<Self, DecimatorError> {
        if !(2..=64).contains(&factor) {
            return Err(DecimatorError::Factor { factor });
        }
        Ok(Self {
            factor,
            taps: hamming_sinc(20 * factor + 1, 1.0 / factor as f64),
        })
    }

    /// A plan with caller-designed taps.
    ///
    /// # Errors
    ///
    /// [`DecimatorError`] for a bad factor or empty / non-finite taps.
    pub fn with_taps(factor: usize, taps: Vec<f64>) -> Result<Self, DecimatorError> {
        if !(2..=64).contains(&factor) {
            return Err(DecimatorError::Factor { factor });
        }
        if taps.is_empty() || taps.iter().any(|t| !t.is_finite()) {
            return Err(DecimatorError::Taps { len: taps.len() });
        }
        Ok(Self { factor, taps })
    }

    /// A plain low-pass FIR (no decimation: factor 1) of `numtaps` taps (odd, ≥ 3), Hamming-windowed
    /// sinc with its cutoff at `cutoff` × Nyquist (0 < cutoff < 1), unit gain at DC — what
    /// `scipy.signal.firwin(numtaps, cutoff, window='hamming')` designs.
    ///
    /// # Errors
    ///
    /// [`DecimatorError::Cutoff`] or [`DecimatorError::Taps`] for a bad cutoff or tap count.
    pub fn lowpass(cutoff: f64, numtaps: usize) -> Result<Self, DecimatorError> {
        if !(cutoff.is_finite() && cutoff > 0.0 && cutoff < 1.0) {
            return Err(DecimatorError::Cutoff { cutoff });
        }
        if numtaps < 3 || numtaps.is_multiple_of(2) || numtaps > 4097 {
            return Err(DecimatorError::Taps { len: numtaps });
        }
        Ok(Self {
            factor: 1,
            taps: hamming_sinc(numtaps, cutoff),
        })
    }

    /// The decimation factor.
    pub fn factor(&self) -> usize {
        self.factor
    }

    /// The FIR taps.
    pub fn taps(&self) -> &[f64] {
        &self.taps
    }

    /// Group delay of the filter in input samples.
    pub fn delay(&self) -> f64 {
        (self.taps.len() - 1) as f64 / 2.0
    }
}

/// `n` taps of a Hamming-windowed sinc with cutoff `cutoff` × Nyquist, scaled to unit DC gain.
///
/// The taps are exactly symmetric (the second half mirrors the first, which the design is up to the rounding
/// of the cosine), so the filter can add each mirrored pair of inputs before one multiply.
fn hamming_sinc(n: usize, cutoff: f64) -> Vec<f64> {
    let mid = (n - 1) as f64 / 2.0;
    let mut taps: Vec<f64> = (0..n)
        .map(|i| {
            let m = i as f64 - mid;
            let window =
                0.54 - 0.46 * (2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64).cos();
            cutoff * sinc(cutoff * m) * window
        })
        .collect();
    for i in 0..n / 2 {
        taps[n - 1 - i] = taps[i];
    }
    let sum: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t /= sum);
    taps
}

pub(crate) fn sinc(x: f64) -> f64 {
    if x == 0.0 {
        1.0
    } else {
        let px = std::f64::consts::PI * x;
        px.sin() / px
    }
}

/// Inputs a [`Decimator`] filters per pass; longer inputs are taken in passes of this size.
const PASS: usize = 512;

/// The streaming state of one decimated channel. Allocates at construction only.
///
/// It filters in passes over a linear buffer `[the last taps − 1 inputs | up to 512 new inputs]`, so each
/// output is one contiguous dot product; at factor 1 (a plain low-pass) a block of 16 or 32 consecutive
/// outputs is computed together, every tap loaded once for the block, which the compiler turns into vector
/// multiplies and adds (AVX or AVX-512 when the CPU has it: runtime dispatch). Every output sums its taps in
/// the same order whatever the chunking or the CPU, so results are bitwise reproducible.
#[derive(Debug, Clone)]
pub struct Decimator {
    factor: usize,
    /// Taps reversed, so the dot product runs forward over the buffer, oldest input first.
    taps: Vec<f64>,
    /// The taps read the same both ways (every designed filter): the low-pass folds mirrored inputs.
    symmetric: bool,
    /// `taps.len() − 1` inputs of history, then room for one pass.
    buf: Vec<f64>,
    /// Inputs to skip before the next output (0: the next input produces an output).
    phase: usize,
}

impl Decimator {
    /// A decimator in its initial state (zero history, the first input produces an output).
    pub fn new(plan: &DecimatorPlan) -> Self {
        let n = plan.taps.len();
        let mut taps = plan.taps.clone();
        taps.reverse();
        Self {
            factor: plan.factor,
            symmetric: taps.iter().eq(taps.iter().rev()),
            taps,
            buf: vec![0.0; n - 1 + PASS],
            phase: 0,
        }
    }

    /// The most outputs `input_len` inputs can produce.
    pub fn max_output_len(plan: &DecimatorPlan, input_len: usize) -> usize {
        input_len.div_ceil(plan.factor)
    }

    /// Inputs the next [`Decimator::process`] call skips before its first output: output `j` of that call
    /// belongs to input `phase() + j · factor`.
    pub fn phase(&self) -> usize {
        self.phase
    }

    /// Filters one sample; returns the output when this input completes one (every `factor`-th input).
    #[inline]
    pub fn process_one(&mut self, x: f64) -> Option<f64> {
        let mut y = [0.0];
        (self.process(&[x], &mut y) == 1).then_some(y[0])
    }

    /// Back to the initial state.
    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|h| *h = 0.0);
        self.phase = 0;
    }

    /// Feeds `input` and writes the outputs it completes to the front of `out`; returns how many.
    /// Does not allocate.
    ///
    /// # Panics
    ///
    /// If `out` is shorter than [`Decimator::max_output_len`] for `input.len()`.
    pub fn process(&mut self, input: &[f64], out: &mut [f64]) -> usize {
        let h = self.taps.len() - 1;
        let q = self.factor;
        let mut written = 0;
        for chunk in input.chunks(PASS) {
            let len = chunk.len();
            self.buf[h..h + len].copy_from_slice(chunk);
            if self.phase < len {
                // Outputs at chunk positions phase, phase + q, …; output at position i reads buf[i..i + h + 1].
                let count = (len - self.phase).div_ceil(q);
                let dst = &mut out[written..written + count];
                if q == 1 && self.symmetric {
                    fir_symmetric(&self.buf[..h + len], &self.taps, dst);
                } else if q == 1 {
                    fir_contiguous(&self.buf[..h + len], &self.taps, dst);
                } else {
                    for (j, y) in dst.iter_mut().enumerate() {
                        let i = self.phase + j * q;
                        *y = dot(&self.buf[i..i + h + 1], &self.taps);
                    }
                }
                written += count;
                self.phase = self.phase + count * q - len;
            } else {
                self.phase -= len;
            }
            self.buf.copy_within(len..len + h, 0);
        }
        written
    }
}

/// `out[i] = Σ_t taps[t] · x[i + t]` for every `i` with a full window (`x.len() = out.len() + taps.len() − 1`),
/// taps summed in order `t = 0, 1, …` for every output, each product rounded before its addition (no FMA).
///
/// Outputs are computed in register blocks: one tap is broadcast and multiplied into a block of consecutive
/// outputs, each with its own accumulator. The block is as wide as eight vector registers (sixteen outputs on
/// the SSE2 baseline, thirty-two with AVX or AVX-512), so the additions of one tap form eight or more
/// independent chains and the loop runs at the multiply/add throughput instead of the latency of one chain.
/// The block width changes which outputs share a loop, never the operations of one output, so the results
/// are the same bits on every CPU and for every chunking (`fir_matches_the_in_order_sum_bitwise`).
#[multiversion(targets("x86_64+avx512f+avx2", "x86_64+avx2", "x86_64+avx"))]
fn fir_contiguous(x: &[f64], taps: &[f64], out: &mut [f64]) {
    // Doubles per vector register: 2 (SSE2), 4 (AVX), 8 (AVX-512, which implies AVX). Thirty-two outputs are
    // eight AVX registers or four AVX-512 ones (two multiply/add ports already full); SSE2 has sixteen
    // registers in all, so its block is eight of them.
    const BLOCK: usize = if target_cfg_f!(target_feature = "avx") {
        32
    } else {
        16
    };
    fir_blocks::<BLOCK>(x, taps, out);
}

/// [`fir_contiguous`] with `L` outputs per register block, then blocks of 8, then one output at a time.
#[inline(always)]
fn fir_blocks<const L: usize>(x: &[f64], taps: &[f64], out: &mut [f64]) {
    let n = taps.len();
    debug_assert_eq!(x.len(), out.len() + n - 1);
    let wide = out.len() / L * L;
    let (head, rest) = out.split_at_mut(wide);
    fir_block_run::<L>(x, taps, head);
    let narrow = rest.len() / 8 * 8;
    let (mid, tail) = rest.split_at_mut(narrow);
    fir_block_run::<8>(&x[wide..], taps, mid);
    let first = wide + narrow;
    for (j, y) in tail.iter_mut().enumerate() {
        let i = first + j;
        let mut acc = 0.0;
        for (&c, &v) in taps.iter().zip(&x[i..i + n]) {
            acc += c * v;
        }
        *y = acc;
    }
}

/// Whole blocks of `L` outputs (`out.len()` a multiple of `L`; `x` starts at the first output's window).
#[inline(always)]
fn fir_block_run<const L: usize>(x: &[f64], taps: &[f64], out: &mut [f64]) {
    let n = taps.len();
    for (b, ob) in out.chunks_exact_mut(L).enumerate() {
        let xs = &x[b * L..b * L + L + n - 1];
        let mut acc = [0.0f64; L];
        for (t, &c) in taps.iter().enumerate() {
            let w: &[f64; L] = xs[t..t + L].try_into().expect("L values");
            for j in 0..L {
                acc[j] += c * w[j];
            }
        }
        ob.copy_from_slice(&acc);
    }
}

/// [`fir_contiguous`] for symmetric taps (`taps[t] = taps[n − 1 − t]`): each output is
/// `Σ_{t < n/2} taps[t] · (x[i + t] + x[i + n − 1 − t])`, plus `taps[n/2] · x[i + n/2]` for odd `n`, summed in
/// order `t = 0, 1, …` (no FMA) — one multiply per pair of taps. The same register blocks as
/// [`fir_contiguous`]; the same bits on every CPU and for every chunking (`symmetric_fir_is_the_folded_sum_bitwise`).
#[multiversion(targets("x86_64+avx512f+avx2", "x86_64+avx2", "x86_64+avx"))]
fn fir_symmetric(x: &[f64], taps: &[f64], out: &mut [f64]) {
    const BLOCK: usize = if target_cfg_f!(target_feature = "avx") {
        32
    } else {
        16
    };
    let n = taps.len();
    debug_assert_eq!(x.len(), out.len() + n - 1);
    let wide = out.len() / BLOCK * BLOCK;
    let (head, rest) = out.split_at_mut(wide);
    fir_symmetric_run::<BLOCK>(x, taps, head);
    let narrow = rest.len() / 8 * 8;
    let (mid, tail) = rest.split_at_mut(narrow);
    fir_symmetric_run::<8>(&x[wide..], taps, mid);
    let first = wide + narrow;
    for (j, y) in tail.iter_mut().enumerate() {
        *y = folded_sum(&x[first + j..first + j + n], taps);
    }
}

/// One output of [`fir_symmetric`] (`w` is its `taps.len()` inputs).
#[inline(always)]
fn folded_sum(w: &[f64], taps: &[f64]) -> f64 {
    let n = taps.len();
    let mut acc = 0.0;
    for t in 0..n / 2 {
        acc += taps[t] * (w[t] + w[n - 1 - t]);
    }
    if n % 2 == 1 {
        acc += taps[n / 2] * w[n / 2];
    }
    acc
}

/// Whole blocks of `L` outputs of [`fir_symmetric`].
#[inline(always)]
fn fir_symmetric_run<const L: usize>(x: &[f64], taps: &[f64], out: &mut [f64]) {
    let n = taps.len();
    for (b, ob) in out.chunks_exact_mut(L).enumerate() {
        let xs = &x[b * L..b * L + L + n - 1];
        let mut acc = [0.0f64; L];
        for t in 0..n / 2 {
            let c = taps[t];
            let lo: &[f64; L] = xs[t..t + L].try_into().expect("L values");
            let hi: &[f64; L] = xs[n - 1 - t..n - 1 - t + L].try_into().expect("L values");
            for j in 0..L {
                acc[j] += c * (lo[j] + hi[j]);
            }
        }
        if n % 2 == 1 {
            let c = taps[n / 2];
            let w: &[f64; L] = xs[n / 2..n / 2 + L].try_into().expect("L values");
            for j in 0..L {
                acc[j] += c * w[j];
            }
        }
        ob.copy_from_slice(&acc);
    }
}

/// `Σ a[i] b[i]` with four independent accumulators, so the compiler can keep them in vector lanes (a
/// single running sum must be added in order and does not vectorize).
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    let mut acc = [0.0f64; 4];
    let (a4, a_rest) = a.split_at(a.len() - a.len() % 4);
    let (b4, b_rest) = b.split_at(a4.len());
    for (x, y) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let tail: f64 = a_rest.iter().zip(b_rest).map(|(x, y)| x * y).sum();
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_bad_factors() {
        assert_eq!(
            DecimatorPlan::new(1),
            Err(DecimatorError::Factor { factor: 1 })
        );
        assert_eq!(
            DecimatorPlan::new(65),
            Err(DecimatorError::Factor { factor: 65 })
        );
        assert!(DecimatorPlan::with_taps(2, vec![]).is_err());
        assert!(DecimatorPlan::with_taps(2, vec![f64::NAN]).is_err());
        assert!(DecimatorPlan::lowpass(1.0, 81).is_err());
        assert!(DecimatorPlan::lowpass(0.5, 80).is_err());
        assert_eq!(DecimatorPlan::lowpass(0.5, 81).unwrap().factor(), 1);
    }

    #[test]
    fn any_chunking_gives_the_same_bits() {
        for plan in [
            DecimatorPlan::new(3).unwrap(),
            DecimatorPlan::lowpass(0.8, 101).unwrap(),
        ] {
            let x: Vec<f64> = (0..3000)
                .map(|i| ((i * 7919) % 997) as f64 / 500.0 - 1.0)
                .collect();
            let mut whole = Decimator::new(&plan);
            let mut want = vec![0.0; Decimator::max_output_len(&plan, x.len())];
            let n = whole.process(&x, &mut want);
            for chunk in [1, 2, 7, 511, 512, 513, 1500] {
                let mut d = Decimator::new(&plan);
                let mut got = Vec::new();
                for c in x.chunks(chunk) {
                    let phase = d.phase();
                    let mut y = vec![0.0; Decimator::max_output_len(&plan, c.len())];
                    let k = d.process(c, &mut y);
                    assert_eq!(k, c.len().saturating_sub(phase).div_ceil(plan.factor()));
                    got.extend_from_slice(&y[..k]);
                }
                assert_eq!(got.len(), n, "chunk {chunk}");
                for (a, b) in got.iter().zip(&want) {
                    assert_eq!(a.to_bits(), b.to_bits(), "chunk {chunk}");
                }
            }
        }
    }

    #[test]
    fn fir_matches_the_in_order_sum_bitwise() {
        // Every output, whatever its place in a register block (wide, narrow or the scalar tail), is the
        // in-order sum of rounded products: the same bits as the plain loop, on every CPU clone.
        for (taps_len, outs) in [(101, 512), (101, 333), (5, 7), (3, 40), (81, 97), (1, 65)] {
            let taps: Vec<f64> = (0..taps_len)
                .map(|i| ((i * 37 % 17) as f64 - 8.0) / 9.0)
                .collect();
            let x: Vec<f64> = (0..outs + taps_len - 1)
                .map(|i| ((i * 7919) % 997) as f64 / 500.0 - 1.0)
                .collect();
            let mut got = vec![f64::NAN; outs];
            fir_contiguous(&x, &taps, &mut got);
            for (i, g) in got.iter().enumerate() {
                let mut want = 0.0;
                for (t, &c) in taps.iter().enumerate() {
                    want += c * x[i + t];
                }
                assert_eq!(g.to_bits(), want.to_bits(), "{taps_len} taps, output {i}");
            }
        }
    }

    #[test]
    fn symmetric_fir_is_the_folded_sum_bitwise() {
        for (taps_len, outs) in [
            (101usize, 512usize),
            (101, 333),
            (5, 7),
            (4, 40),
            (81, 97),
            (1, 65),
            (2, 9),
        ] {
            let half: Vec<f64> = (0..taps_len.div_ceil(2))
                .map(|i| ((i * 37 % 17) as f64 - 8.0) / 9.0)
                .collect();
            let taps: Vec<f64> = (0..taps_len)
                .map(|i| half[i.min(taps_len - 1 - i)])
                .collect();
            let x: Vec<f64> = (0..outs + taps_len - 1)
                .map(|i| ((i * 7919) % 997) as f64 / 500.0 - 1.0)
                .collect();
            let mut got = vec![f64::NAN; outs];
            fir_symmetric(&x, &taps, &mut got);
            for (i, g) in got.iter().enumerate() {
                let want = folded_sum(&x[i..i + taps_len], &taps);
                assert_eq!(g.to_bits(), want.to_bits(), "{taps_len} taps, output {i}");
                // And within rounding of the plain sum.
                let plain: f64 = (0..taps_len).map(|t| taps[t] * x[i + t]).sum();
                assert!((g - plain).abs() < 1e-13, "{g} vs {plain}");
            }
        }
    }

    #[test]
    fn designed_filters_are_exactly_symmetric() {
        for plan in [
            DecimatorPlan::new(4).unwrap(),
            DecimatorPlan::lowpass(0.8, 101).unwrap(),
            DecimatorPlan::lowpass(0.3, 3).unwrap(),
        ] {
            let t = plan.taps();
            assert!(t.iter().eq(t.iter().rev()));
            assert!(Decimator::new(&plan).symmetric);
        }
        let skew = DecimatorPlan::with_taps(2, vec![0.5, 0.3, 0.2]).unwrap();
        assert!(!Decimator::new(&skew).symmetric);
    }

    #[test]
    fn unit_dc_gain_and_stopband() {
        let plan = DecimatorPlan::new(4).unwrap();
        assert!((plan.taps().iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // A tone above the output Nyquist (0.3 cycles/sample of the input, output Nyquist 0.125) is
        // attenuated by more than 40 dB after the transient.
        let x: Vec<f64> = (0..4000)
            .map(|i| (2.0 * std::f64::consts::PI * 0.3 * i as f64).sin())
            .collect();
        let mut d = Decimator::new(&plan);
        let mut y = vec![0.0; 1000];
        let k = d.process(&x, &mut y);
        let peak = y[100..k].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak < 0.01, "stop-band leak {peak}");
    }
}
