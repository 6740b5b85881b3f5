//! The shaft speed refined from the window's own spectrum: the nominal (configured) speed moved to where
//! the shaft harmonics `1×, 2×, …` stand over the spectrum's local floor, within a stated range.
//!
//! A configured speed is a nameplate or set-point figure; an induction motor runs a few per cent below its
//! synchronous speed, by an amount that changes with load. The defect lines are searched within
//! [`crate::detect::DetectionOptions::tolerance`] (±2 %) of where the speed puts them, so a speed that is 3 %
//! off misses every one of them. Every rotating machine shows its shaft rate and a few of its harmonics in
//! the raw spectrum (residual unbalance, misalignment); [`refine_shaft_rate`] finds them:
//!
//! - each harmonic `h` (up to `harmonics`, where it lies in the spectrum) votes with its peak within
//!   `h · fr · (1 ± range)` of the Hann-windowed spectrum (computed from the raw one by its three-term
//!   convolution, so that a strong line's leakage does not spread over its neighbours), its frequency
//!   refined by parabolic interpolation of the dB levels and divided by `h`, weighted by its prominence
//!   (its level over the median level within `h · fr · 3 range`, at least 8 bins, of `h · fr`; capped at
//!   40 dB), if that prominence is at least `min_prominence_db`;
//! - the rate is the prominence-weighted median of the votes, so one stray line (a gear, the mains,
//!   another shaft) in one harmonic's range cannot move it, and is taken only when at least two votes
//!   agree with it within [`AGREEMENT`] (or half a bin at their harmonic, their resolution) — else the nominal rate stands (a window without a visible comb
//!   says nothing about the speed).
//!
//! The search reads the raw spectrum (before the pre-whitening, which flattens exactly these lines) and
//! allocates nothing.

use rustfft::num_complex::Complex;
use serde::{Deserialize, Serialize};

/// Options of the refinement (module docs). `range = 0` (the stage's default) turns it off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpeedSearch {
    /// Half-width of the searched range, relative to the nominal rate (`[0, 0.2]`; 0: off).
    pub range: f64,
    /// Shaft harmonics that vote (`1 ..= 16`).
    pub harmonics: usize,
    /// Prominence (dB) a harmonic's peak needs to vote.
    pub min_prominence_db: f64,
}

impl Default for SpeedSearch {
    /// Off (`range` 0), 5 harmonics, 10 dB.
    fn default() -> Self {
        Self {
            range: 0.0,
            harmonics: 5,
            min_prominence_db: 10.0,
        }
    }
}

impl SpeedSearch {
    /// The engine's setting for a configured (nominal) speed: ±4 %, 5 harmonics, 10 dB.
    pub fn nominal() -> Self {
        Self {
            range: 0.04,
            ..Self::default()
        }
    }
}

/// The refined shaft rate (Hz) and a score (the votes' summed prominence over the harmonics searched, dB),
/// from the one-sided spectrum `spec` (`n / 2 + 1` bins of `df` Hz) around the nominal rate `fr` (module
/// docs). `None` when the search is off, fewer than two harmonics vote, or fewer than two agree. `work`
/// holds at least as many reals as `spec` (the median's buffer).
pub fn refine_shaft_rate(
    spec: &[Complex<f64>],
    df: f64,
    fr: f64,
    opts: &SpeedSearch,
    work: &mut [f64],
) -> Option<(f64, f64)> {
    if !(opts.range > 0.0 && fr > 0.0 && df > 0.0 && fr.is_finite() && df.is_finite()) {
        return None;
    }
    let last = spec.len().checked_sub(1)?;
    let lo_rate = fr * (1.0 - opts.range);
    let hi_rate = fr * (1.0 + opts.range);
    // Harmonics whose whole search range lies in the spectrum.
    let h_max = (1..=opts.harmonics.min(16))
        .take_while(|&h| h as f64 * hi_rate / df + 1.0 < last as f64)
        .last()?;
    // Levels of the Hann-windowed spectrum (`X_w[k] = X[k]/2 − (X[k−1] + X[k+1])/4`): the raw window's
    // leakage would spread each strong line over many bins.
    let level = |k: usize| {
        let below = spec[k.saturating_sub(1)];
        let above = spec[(k + 1).min(last)];
        let w = spec[k] * 0.5 - (below + above) * 0.25;
        20.0 * robodiag_dsp::real::magnitude(w).max(1e-300).log10()
    };
    // Each harmonic's vote: its peak in `h · fr · (1 ± range)`, interpolated, and its prominence over
    // the median level around it.
    let mut votes = [(0.0f64, 0.0f64, 0.0f64); 16];
    let mut n_votes = 0;
    for h in 1..=h_max {
        let hf = h as f64;
        let a = ((hf * lo_rate / df).floor().max(1.0)) as usize;
        let b = ((hf * hi_rate / df).ceil() as usize).min(last - 1);
        let Some(k) = (a..=b).max_by(|&i, &j| level(i).total_cmp(&level(j))) else {
            continue;
        };
        let centre = hf * fr / df;
        let half = (hf * fr * 3.0 * opts.range / df).max(8.0);
        let fa = ((centre - half).floor().max(1.0)) as usize;
        let fb = ((centre + half).ceil() as usize).min(last);
        let w = &mut work[..fb + 1 - fa];
        for (slot, i) in w.iter_mut().zip(fa..=fb) {
            *slot = level(i);
        }
        let mid = w.len() / 2;
        let (_, median, _) = w.select_nth_unstable_by(mid, f64::total_cmp);
        let prominence = level(k) - *median;
        if prominence < opts.min_prominence_db {
            continue;
        }
        // Parabolic interpolation of the peak on the dB levels of the bins around it.
        let (l, c, r) = (level(k - 1), level(k), level(k + 1));
        let denom = l - 2.0 * c + r;
        let delta = if denom < 0.0 {
            (0.5 * (l - r) / denom).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        votes[n_votes] = (
            (k as f64 + delta) * df / hf,
            prominence.min(40.0),
            0.5 * df / hf,
        );
        n_votes += 1;
    }
    let votes = &mut votes[..n_votes];
    if votes.len() < 2 {
        return None;
    }
    // The prominence-weighted median of the votes: one stray line (a gear, the mains, another shaft) in
    // one harmonic's range cannot move it.
    votes.sort_by(|x, y| x.0.total_cmp(&y.0));
    let total: f64 = votes.iter().map(|v| v.1).sum();
    let mut acc = 0.0;
    let estimate = votes
        .iter()
        .find(|v| {
            acc += v.1;
            acc >= total / 2.0
        })
        .map_or(fr, |v| v.0);
    // At least two harmonics agree with it.
    let agree = votes
        .iter()
        .filter(|v| (v.0 - estimate).abs() <= (AGREEMENT * estimate).max(v.2))
        .count();
    let score = total / h_max as f64;
    (agree >= 2).then_some((estimate, score))
}

/// A harmonic's vote agrees with the estimate within this fraction of it, or within half a bin at that
/// harmonic (`df / 2h`, the resolution of its vote), whichever is wider.
pub const AGREEMENT: f64 = 0.005;

#[cfg(test)]
mod tests {
    use super::*;
    use realfft::RealFftPlanner;

    fn spectrum(x: &[f64]) -> Vec<Complex<f64>> {
        let mut planner = RealFftPlanner::<f64>::new();
        let fft = planner.plan_fft_forward(x.len());
        let mut input = x.to_vec();
        let mut out = fft.make_output_vec();
        fft.process(&mut input, &mut out).unwrap();
        out
    }

    fn noise(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
            })
            .collect()
    }

    #[test]
    fn finds_a_comb_three_percent_off_the_nominal_rate() {
        let (fs, n) = (12_000.0, 8192);
        let (nominal, actual) = (30.0, 29.1); // 3 % slow
        let mut x = noise(n, 3);
        for (i, v) in x.iter_mut().enumerate() {
            let t = i as f64 / fs;
            for h in 1..=5 {
                *v += 0.05 / h as f64 * (std::f64::consts::TAU * h as f64 * actual * t).sin();
            }
        }
        let spec = spectrum(&x);
        let mut work = vec![0.0; spec.len()];
        let (f, score) = refine_shaft_rate(
            &spec,
            fs / n as f64,
            nominal,
            &SpeedSearch::nominal(),
            &mut work,
        )
        .expect("a comb");
        // Within 1 % (the defect lines are searched within ±2 % of where the rate puts them).
        assert!((f - actual).abs() < 0.01 * actual, "{f} {score}");
        assert!(score > 3.0, "{score}");
        // Off: nothing.
        let off = SpeedSearch::default();
        assert!(refine_shaft_rate(&spec, fs / n as f64, nominal, &off, &mut work).is_none());
    }

    #[test]
    fn noise_alone_keeps_the_nominal_rate() {
        let (fs, n) = (12_000.0, 8192);
        let mut work = vec![0.0; n / 2 + 1];
        for seed in 0..8 {
            let spec = spectrum(&noise(n, seed));
            let got = refine_shaft_rate(
                &spec,
                fs / n as f64,
                30.0,
                &SpeedSearch::nominal(),
                &mut work,
            );
            assert!(got.is_none(), "seed {seed}: {got:?}");
        }
    }

    #[test]
    fn bad_arguments_and_tiny_spectra_give_none() {
        let spec = vec![Complex::new(1.0, 0.0); 4];
        let mut work = vec![0.0; 4];
        let o = SpeedSearch::nominal();
        assert!(refine_shaft_rate(&spec, 1.0, 30.0, &o, &mut work).is_none());
        assert!(refine_shaft_rate(&spec, 1.0, f64::NAN, &o, &mut work).is_none());
        assert!(refine_shaft_rate(&[], 1.0, 1.0, &o, &mut work).is_none());
    }
}
