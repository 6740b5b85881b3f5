//! Variational mode decomposition (Dragomiretskiy & Zosso, *IEEE TSP* 62(3), 2014), planned once per
//! (length, options), allocation-free per window, in two variants: [`VmdVariant::Reference`] reproduces
//! vmdpy 0.2 (the Python port of the authors' MATLAB code) and [`VmdVariant::Paper`] follows the paper.
//!
//! * [`VmdPlan`] validates the length and [`VmdOptions`] once, plans the FFTs (rustfft), precomputes the
//!   frequency grid, the phase table and the initial centre frequencies, and says how much scratch it needs
//!   ([`VmdPlan::scratch_len`]).
//! * [`VmdPlan::process`] decomposes one window into a [`VmdOutput`] (modes `K × N`, rising centre
//!   frequency; centre frequencies in cycles per sample; iterations; converged flag) using a
//!   [`VmdScratch`]; it never allocates. [`VmdPlan::process_warm`] starts the centre frequencies from the
//!   previous window's result, which saves sweeps on stationary streams.
//! * [`VmdPlan::decompose`] is the allocating convenience call.
//!
//! ```
//! use robodiag_dsp::vmd::{VmdOptions, VmdPlan};
//! // Three tones at 2, 24 and 288 cycles per 1000 samples.
//! let n = 1000;
//! let x: Vec<f64> = (0..n)
//!     .map(|i| {
//!         let t = i as f64 / n as f64;
//!         let c = |f: f64| (2.0 * std::f64::consts::PI * f * t).cos();
//!         c(2.0) + 0.25 * c(24.0) + 0.0625 * c(288.0)
//!     })
//!     .collect();
//! let plan = VmdPlan::<f64>::new(n, VmdOptions::reference(3, 2000.0))?;
//! let mut scratch = plan.make_scratch();
//! let mut out = plan.make_output();
//! plan.process(&x, &mut out, &mut scratch)?;
//! assert!(out.converged());
//! let w = out.center_frequencies(); // cycles per sample, rising
//! assert!((w[2] * 1000.0 - 288.0).abs() < 0.288);
//! assert_eq!(out.mode(0).len(), n);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # The algorithm as implemented
//!
//! **Mirror extension.** The window `x` of `N` samples is extended to `T = 2N` samples: its first
//! `h = ⌊N/2⌋` samples reversed in front, its last `N − h` samples reversed behind. For even `N` this is
//! vmdpy's extension exactly. vmdpy drops the last sample of an odd-length window; this implementation keeps
//! every sample, putting one more mirrored sample behind than in front, and every mode has `N` samples.
//! Modes are cropped back to samples `h .. h + N` of the extension (vmdpy's `T/4 .. 3T/4` for even `N`).
//!
//! **Half spectrum.** vmdpy works on the full fftshifted `T`-bin spectrum with its negative half zeroed;
//! that half stays exactly zero through every update (its mode numerators are `0 − 0 − 0`, and with `τ > 0`
//! the dual ascent there adds `τ(0 − 0)`), so this implementation keeps only the `N` analytic bins `m = 0 .. N − 1` (frequencies `m/T` cycles per sample, computed as vmdpy does:
//! `((T/2 + m + 1)/T − 0.5) − 1/T`).
//!
//! **Real arithmetic.** The extension is symmetric about sample `h − ½`, so its spectrum is
//! `f̂[m] = e^{−iπm(2h−1)/T} c[m]` with `c[m]` real. Every update below is, per bin, a combination with
//! real coefficients of `f̂`, the modes and the dual variable, so all iterates keep that phase: the
//! iteration runs on the real `c[m]` and the phase is restored for the reconstruction. This halves the work
//! and changes results only at rounding level (vmdpy's complex iterates carry the same phase up to
//! rounding).
//!
//! **Update (Gauss–Seidel ADMM sweep, for `k = 0 .. K−1`).** With `s` the running sum of the other modes
//! (vmdpy's accumulator `sum_uk`, same operation order),
//! `û_k ← (f̂ − s − λ̂/2) / (1 + a(ω − ω_k)²)` (the reciprocal of the real denominator is multiplied in, as
//! NumPy's complex-by-real division does), `ω_k ← Σ_m ω_m|û_k[m]|² / Σ_m |û_k[m]|²` (unless the DC mode pins
//! `ω_0 = 0`), and after the sweep the dual ascent `λ̂ ← λ̂ + τ(Σ_k û_k − f̂)`. Within a sweep the bins are
//! independent (mode `k` reads the old `ω_k`), so the sweep runs over stripes of bins, all modes per stripe,
//! in one fused pass per mode that also takes the sums for `ω_k` and the convergence measure (see the
//! `kernel` module: shared divisions, runtime CPU dispatch; about 1 ns per bin and mode with AVX-512).
//!
//! # Differences between vmdpy (Reference) and the paper (Paper)
//!
//! | | [`VmdVariant::Reference`] (vmdpy 0.2) | [`VmdVariant::Paper`] (Dragomiretskiy & Zosso 2014) |
//! |---|---|---|
//! | denominator | `1 + α(ω − ω_k)²` (no factor 2) | `1 + 2α(ω − ω_k)²`; Reference at `α` is Paper at `α/2` |
//! | dual variable | numerator `−λ̂/2`, ascent `λ̂ += τ(Σû − f̂)` | numerator `+λ̂/2`, ascent `λ̂ += τ(f̂ − Σû)`: the same iterates with `λ̂` negated; both run as vmdpy writes it |
//! | convergence | absolute: `ε + (1/T)Σ_k‖û_kⁿ⁺¹ − û_kⁿ‖² ≤ tol` on the unnormalised FFT (`ε` = 2.2e-16), so it scales with the amplitude squared | relative: `Σ_k ‖û_kⁿ⁺¹ − û_kⁿ‖² / ‖û_kⁿ‖² < tol` (a zero mode that changes counts as infinite, so the first sweep from zero never converges) |
//! | iteration cap | `Niter = 500` with `while n < Niter − 1`: at most 499 sweeps ([`VMDPY_MAX_ITERATIONS`]) | [`VmdOptions::max_iterations`] sweeps (500 by default) |
//! | returned state | the state **before** the last sweep (`u_hat_plus[n−1]`, `omega[:n]`): after `iterations − 1` sweeps; the history has `iterations` rows, like vmdpy's `omega` | the final state; the history has `iterations + 1` rows |
//! | reconstruction | Hermitian completion as vmdpy: its Nyquist bin is the conjugate of the highest analytic bin, adding `(−1)^t Re û[N−1]/T` to every mode | exact Hermitian completion of the one-sided spectrum (no Nyquist term) |
//!
//! Both variants, unlike vmdpy: odd lengths keep every sample (above); modes come out sorted by centre
//! frequency (vmdpy returns them in the algorithm's order, which with uniform init is nearly always the
//! same); a mode that becomes exactly zero keeps its centre frequency (vmdpy divides 0 by 0);
//! [`VmdInit::Random`] uses its own seeded generator (vmdpy draws from NumPy's global one); NumPy's BLAS dot
//! product and pairwise sums are replaced by lane-wise partial sums, so results agree with vmdpy to rounding
//! (measured: modes within 2e-14, centre frequencies within 1e-13 on the golden set), not bit for bit.
//!
//! `iterations()` always counts the sweeps performed, which for Reference equals the number of rows of
//! vmdpy's `omega`. A run that reaches the cap returns its result with `converged() == false`.

mod kernel;
mod options;

use std::sync::Arc;

use rustfft::num_complex::Complex;
use rustfft::{Fft, FftNum, FftPlanner};

use crate::Real;
pub use options::{MIN_LEN, VMDPY_MAX_ITERATIONS, VmdInit, VmdOptions, VmdPlanError, VmdVariant};

use kernel::{ModeSums, SweepBufs, SweepCoef};

/// The sample types a [`VmdPlan`] runs on: `f32` and `f64`.
pub trait VmdFloat: Real + FftNum {
    /// The largest finite value, as `f64`.
    const MAX_F64: f64;
    /// `self · a + b` with one rounding (the hot loop uses it only where the CPU has the instruction).
    fn mul_add(self, a: Self, b: Self) -> Self;
}
impl VmdFloat for f32 {
    const MAX_F64: f64 = f32::MAX as f64;
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        f32::mul_add(self, a, b)
    }
}
impl VmdFloat for f64 {
    const MAX_F64: f64 = f64::MAX;
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        f64::mul_add(self, a, b)
    }
}

/// `v` as `T` (rounded for `f32`).
#[inline(always)]
pub(crate) fn cast<T: VmdFloat>(v: f64) -> T {
    <T as Real>::from_f64(v)
}

/// What can go wrong decomposing one window.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VmdProcessError {
    /// The window does not have the plan's length.
    #[error("input has {got} samples, the VMD plan was made for {expected}")]
    InputLength {
        /// The plan's length.
        expected: usize,
        /// The input's length.
        got: usize,
    },
    /// A sample is NaN or infinite.
    #[error("input sample {index} is {value}; VMD needs finite samples (no NaN or infinity)")]
    NonFinite {
        /// Its position.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The scratch was made by another plan.
    #[error(
        "VMD scratch holds {got} values, this plan needs {expected} (make it with VmdPlan::make_scratch)"
    )]
    Scratch {
        /// What this plan needs.
        expected: usize,
        /// What the scratch holds.
        got: usize,
    },
    /// The output was made by another plan.
    #[error(
        "VMD output holds {got_modes} modes × {got_len} samples ({got_history} history rows), this plan makes \
         {expected_modes} × {expected_len} ({expected_history} history rows) (make it with VmdPlan::make_output)"
    )]
    Output {
        /// `K` of this plan.
        expected_modes: usize,
        /// `N` of this plan.
        expected_len: usize,
        /// History rows this plan records.
        expected_history: usize,
        /// `K` of the output.
        got_modes: usize,
        /// `N` of the output.
        got_len: usize,
        /// History rows of the output.
        got_history: usize,
    },
}

/// A sample rate that is not finite and positive.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("sample rate must be finite and greater than 0 Hz, got {fs}")]
pub struct VmdSampleRateError {
    /// The value given.
    pub fs: f64,
}

/// A planned VMD for windows of one length and one set of options. Cheap to share across threads.
pub struct VmdPlan<T: VmdFloat> {
    n: usize,
    /// Samples mirrored in front.
    front: usize,
    /// Mirrored length `T = 2N`.
    t: usize,
    k: usize,
    opts: VmdOptions,
    coef: SweepCoef<T>,
    /// Bin frequencies in cycles per sample (vmdpy's formula), `N` analytic bins.
    freqs: Vec<T>,
    /// `e^{−iπm(2h−1)/T}`, the phase of bin `m`.
    rot: Vec<Complex<T>>,
    init: Vec<f64>,
    fwd: Arc<dyn Fft<T>>,
    inv: Arc<dyn Fft<T>>,
    fft_scratch: usize,
}

impl<T: VmdFloat> std::fmt::Debug for VmdPlan<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VmdPlan")
            .field("len", &self.n)
            .field("mirrored_len", &self.t)
            .field("options", &self.opts)
            .finish_non_exhaustive()
    }
}

/// Working memory of a [`VmdPlan`], reused across windows. Make it with [`VmdPlan::make_scratch`].
#[derive(Debug, Clone)]
pub struct VmdScratch<T> {
    /// `f̂`, `λ̂`, `s`, then two mode states of `K × N` each.
    spec: Vec<T>,
    /// FFT buffer (`T`) then the FFT's own scratch.
    fft: Vec<Complex<T>>,
    /// Two centre-frequency states and a temporary, `K` each.
    omega: Vec<f64>,
    /// The sort permutation.
    order: Vec<usize>,
    sums: Vec<ModeSums>,
}

impl<T: VmdFloat> VmdScratch<T> {
    /// Overwrites every buffer with garbage (NaN, huge values, a wrong permutation). The next
    /// [`VmdPlan::process`] must give the same result as with fresh scratch; tests use this.
    pub fn fill_garbage(&mut self) {
        for (i, v) in self.spec.iter_mut().enumerate() {
            *v = cast::<T>(if i % 3 == 0 { f64::NAN } else { 1e30 });
        }
        self.fft
            .fill(Complex::new(cast::<T>(f64::NAN), cast::<T>(-7.0)));
        self.omega.fill(f64::NAN);
        self.order.fill(usize::MAX);
        self.sums.fill(ModeSums {
            p: f64::NAN,
            fp: f64::NAN,
            d: f64::NAN,
            o: f64::NAN,
        });
    }

    fn len(&self) -> usize {
        self.spec.len() + 2 * self.fft.len() + self.omega.len() + self.order.len()
    }
}

/// The result of one window: `K` modes of `N` samples in rising centre frequency, their centre
/// frequencies, the iteration count and the converged flag. Make it with [`VmdPlan::make_output`]; it is
/// overwritten by each [`VmdPlan::process`] call.
#[derive(Debug, Clone)]
pub struct VmdOutput<T> {
    n: usize,
    k: usize,
    modes: Vec<T>,
    omega: Vec<f64>,
    iterations: usize,
    converged: bool,
    final_update: f64,
    history: Vec<f64>,
    history_rows: usize,
    has_result: bool,
    warm_started: bool,
}

impl<T: VmdFloat> VmdOutput<T> {
    /// All modes, row-major `K × N` (row `k` is mode `k`, rising centre frequency).
    pub fn modes(&self) -> &[T] {
        &self.modes
    }

    /// Mode `k` (`N` samples).
    ///
    /// # Panics
    ///
    /// If `k >= K`.
    pub fn mode(&self, k: usize) -> &[T] {
        &self.modes[k * self.n..(k + 1) * self.n]
    }

    /// Number of modes `K`.
    pub fn num_modes(&self) -> usize {
        self.k
    }

    /// Samples per mode `N`.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false (a plan needs at least [`MIN_LEN`] samples).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Centre frequencies in cycles per sample, rising (one per mode, in the order of [`Self::modes`]).
    pub fn center_frequencies(&self) -> &[f64] {
        &self.omega
    }

    /// Centre frequencies in Hz for sample rate `fs`.
    ///
    /// # Errors
    ///
    /// [`VmdSampleRateError`] when `fs` is not finite and positive.
    pub fn center_frequencies_hz(
        &self,
        fs: f64,
    ) -> Result<impl ExactSizeIterator<Item = f64> + '_, VmdSampleRateError> {
        if !(fs.is_finite() && fs > 0.0) {
            return Err(VmdSampleRateError { fs });
        }
        Ok(self.omega.iter().map(move |w| w * fs))
    }

    /// ADMM sweeps performed (for Reference, the number of rows of vmdpy's `omega`).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// Whether the convergence test passed before the iteration cap.
    pub fn converged(&self) -> bool {
        self.converged
    }

    /// The convergence measure after the last sweep (absolute for Reference, relative for Paper).
    pub fn final_update(&self) -> f64 {
        self.final_update
    }

    /// Whether the last call started from the previous result's centre frequencies.
    pub fn warm_started(&self) -> bool {
        self.warm_started
    }

    /// Whether a call has filled this output.
    pub fn has_result(&self) -> bool {
        self.has_result
    }

    /// The centre frequencies of every iteration, row-major `rows × K` (row 0 the initial values; column `k`
    /// belongs to mode `k` of [`Self::modes`]), when the plan records them; else empty.
    pub fn history(&self) -> &[f64] {
        &self.history[..self.history_rows * self.k]
    }

    /// Number of history rows (see [`Self::history`]).
    pub fn history_rows(&self) -> usize {
        self.history_rows
    }
}

impl<T: VmdFloat> VmdPlan<T> {
    /// Plans VMD for windows of `len` samples.
    ///
    /// # Errors
    ///
    /// [`VmdPlanError`] when `len < MIN_LEN`, `K = 0`, `alpha` or `tol` not finite and positive, `tau`
    /// negative or not finite, `max_iterations = 0`, or given initial frequencies of the wrong count or
    /// outside `[0, 0.5]`.
    pub fn new(len: usize, options: VmdOptions) -> Result<Self, VmdPlanError> {
        if len < MIN_LEN {
            return Err(VmdPlanError::TooShort { len, min: MIN_LEN });
        }
        options.validate()?;
        let k = options.k;
        let too_large = VmdPlanError::TooLarge { len, k };
        let t = len.checked_mul(2).ok_or(too_large.clone())?;
        // Two states of K × N plus three N-vectors must be addressable in bytes.
        k.checked_mul(len)
            .and_then(|v| v.checked_mul(2))
            .and_then(|v| v.checked_add(3 * len))
            .filter(|v| {
                v.checked_mul(std::mem::size_of::<T>())
                    .is_some_and(|b| b <= isize::MAX as usize)
            })
            .ok_or(too_large.clone())?;
        if options.record_history {
            options
                .max_iterations
                .checked_add(1)
                .and_then(|r| r.checked_mul(k))
                .filter(|v| v.checked_mul(8).is_some_and(|b| b <= isize::MAX as usize))
                .ok_or(too_large)?;
        }
        let front = len / 2;
        let tf = t as f64;
        // vmdpy: t = arange(1, T+1)/T; freqs = t - 0.5 - 1/T; the analytic half is freqs[T/2:].
        let freqs = (0..len)
            .map(|m| {
                let j = (t / 2 + m + 1) as f64;
                cast::<T>((j / tf - 0.5) - 1.0 / tf)
            })
            .collect();
        // Phase of bin m: e^{-iπ m c / T} with c = 2h - 1, reduced exactly modulo 2T.
        let c = (2 * front) as u128 - 1;
        let two_t = 2 * t as u128;
        let rot = (0..len)
            .map(|m| {
                let r = (m as u128 * c) % two_t;
                let ang = -std::f64::consts::PI * (r as f64) / tf;
                Complex::new(cast::<T>(ang.cos()), cast::<T>(ang.sin()))
            })
            .collect();
        let mut init = vec![0.0; k];
        options::initial_omegas(&options, len, &mut init);
        let mut planner = FftPlanner::<T>::new();
        let fwd = planner.plan_fft_forward(t);
        let inv = planner.plan_fft_inverse(t);
        let fft_scratch = fwd
            .get_inplace_scratch_len()
            .max(inv.get_inplace_scratch_len());
        let alpha = match options.variant {
            VmdVariant::Reference => options.alpha,
            VmdVariant::Paper => 2.0 * options.alpha,
        };
        let coef = SweepCoef {
            alpha: cast::<T>(alpha),
            tau: cast::<T>(options.tau),
            dc: options.dc,
            // Shared divisions need the product of four denominators (each < 1 + α/4) to fit.
            pair: (1.0 + alpha / 4.0).powi(4) < T::MAX_F64 / 16.0,
        };
        Ok(Self {
            n: len,
            front,
            t,
            k,
            opts: options,
            coef,
            freqs,
            rot,
            init,
            fwd,
            inv,
            fft_scratch,
        })
    }

    /// Window length `N`.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false (a plan needs at least [`MIN_LEN`] samples).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Number of modes `K`.
    pub fn num_modes(&self) -> usize {
        self.k
    }

    /// Length of the mirrored signal, `T = 2N`.
    pub fn mirrored_len(&self) -> usize {
        self.t
    }

    /// The validated options.
    pub fn options(&self) -> &VmdOptions {
        &self.opts
    }

    /// The initial centre frequencies of a cold start (cycles per sample).
    pub fn initial_center_frequencies(&self) -> &[f64] {
        &self.init
    }

    /// Scratch size in scalar values (a complex value counts as two, an `f64` or index as one):
    /// `(2K + 3)N` reals, `2N` complex plus the FFT's scratch, `3K` frequencies and `K` indices.
    pub fn scratch_len(&self) -> usize {
        (2 * self.k + 3) * self.n + 2 * (self.t + self.fft_scratch) + 4 * self.k
    }

    /// Scratch size in bytes.
    pub fn scratch_bytes(&self) -> usize {
        let s = std::mem::size_of::<T>();
        (2 * self.k + 3) * self.n * s
            + (self.t + self.fft_scratch) * 2 * s
            + 3 * self.k * 8
            + self.k * std::mem::size_of::<usize>()
            + self.k * std::mem::size_of::<ModeSums>()
    }

    /// Allocates scratch for this plan.
    pub fn make_scratch(&self) -> VmdScratch<T> {
        VmdScratch {
            spec: vec![T::ZERO; (2 * self.k + 3) * self.n],
            fft: vec![Complex::new(T::ZERO, T::ZERO); self.t + self.fft_scratch],
            omega: vec![0.0; 3 * self.k],
            order: vec![0; self.k],
            sums: vec![ModeSums::default(); self.k],
        }
    }

    fn history_capacity(&self) -> usize {
        if self.opts.record_history {
            self.opts.max_iterations + 1
        } else {
            0
        }
    }

    /// Allocates an output for this plan (with room for the history when the options record it).
    pub fn make_output(&self) -> VmdOutput<T> {
        VmdOutput {
            n: self.n,
            k: self.k,
            modes: vec![T::ZERO; self.k * self.n],
            omega: vec![0.0; self.k],
            iterations: 0,
            converged: false,
            final_update: f64::NAN,
            history: vec![0.0; self.history_capacity() * self.k],
            history_rows: 0,
            has_result: false,
            warm_started: false,
        }
    }

    /// Decomposes one window, starting from the options' initial centre frequencies. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`VmdProcessError`] when `input` does not have the plan's length or holds NaN or infinity, or when
    /// `out` or `scratch` were made by another plan. Non-convergence is not an error: see
    /// [`VmdOutput::converged`].
    pub fn process(
        &self,
        input: &[T],
        out: &mut VmdOutput<T>,
        scratch: &mut VmdScratch<T>,
    ) -> Result<(), VmdProcessError> {
        self.run(input, out, scratch, false)
    }

    /// Like [`Self::process`], but starts the centre frequencies from the result already in `out` (the
    /// previous window's), when it holds one; otherwise a cold start. The DC pin still applies.
    ///
    /// # Errors
    ///
    /// As [`Self::process`].
    pub fn process_warm(
        &self,
        input: &[T],
        out: &mut VmdOutput<T>,
        scratch: &mut VmdScratch<T>,
    ) -> Result<(), VmdProcessError> {
        self.run(input, out, scratch, true)
    }

    /// Decomposes one window into a new output. Allocates the scratch and the output; use
    /// [`Self::process`] in loops.
    ///
    /// # Errors
    ///
    /// As [`Self::process`].
    pub fn decompose(&self, input: &[T]) -> Result<VmdOutput<T>, VmdProcessError> {
        let mut out = self.make_output();
        let mut scratch = self.make_scratch();
        self.process(input, &mut out, &mut scratch)?;
        Ok(out)
    }

    fn check(
        &self,
        input: &[T],
        out: &VmdOutput<T>,
        scratch: &VmdScratch<T>,
    ) -> Result<(), VmdProcessError> {
        if input.len() != self.n {
            return Err(VmdProcessError::InputLength {
                expected: self.n,
                got: input.len(),
            });
        }
        if let Some(index) = crate::real::first_non_finite(input) {
            return Err(VmdProcessError::NonFinite {
                index,
                value: input[index].to_f64(),
            });
        }
        let fresh_len = (2 * self.k + 3) * self.n + 2 * (self.t + self.fft_scratch) + 4 * self.k;
        if scratch.spec.len() != (2 * self.k + 3) * self.n
            || scratch.fft.len() != self.t + self.fft_scratch
            || scratch.omega.len() != 3 * self.k
            || scratch.order.len() != self.k
            || scratch.sums.len() != self.k
        {
            return Err(VmdProcessError::Scratch {
                expected: fresh_len,
                got: scratch.len(),
            });
        }
        let hist = self.history_capacity();
        if out.k != self.k
            || out.n != self.n
            || out.modes.len() != self.k * self.n
            || out.omega.len() != self.k
            || out.history.len() != hist * self.k
        {
            return Err(VmdProcessError::Output {
                expected_modes: self.k,
                expected_len: self.n,
                expected_history: hist,
                got_modes: out.k,
                got_len: out.n,
                got_history: out.history.len() / out.k.max(1),
            });
        }
        Ok(())
    }

    fn run(
        &self,
        input: &[T],
        out: &mut VmdOutput<T>,
        scratch: &mut VmdScratch<T>,
        warm: bool,
    ) -> Result<(), VmdProcessError> {
        self.check(input, out, scratch)?;
        let (n, k, t) = (self.n, self.k, self.t);
        let reference = self.opts.variant == VmdVariant::Reference;

        // Scratch views.
        let (f, rest) = scratch.spec.split_at_mut(n);
        let (lam, rest) = rest.split_at_mut(n);
        let (s, rest) = rest.split_at_mut(n);
        let (state_a, state_b) = rest.split_at_mut(k * n);
        let (buf, fft_scratch) = scratch.fft.split_at_mut(t);
        let (w_a, rest) = scratch.omega.split_at_mut(k);
        let (w_b, w_tmp) = rest.split_at_mut(k);

        // Mirror extension into the FFT buffer, forward FFT, rotate to the real spectrum.
        let front = self.front;
        let back = n - front;
        for (i, slot) in buf[..front].iter_mut().enumerate() {
            *slot = Complex::new(input[front - 1 - i], T::ZERO);
        }
        for (slot, &x) in buf[front..front + n].iter_mut().zip(input) {
            *slot = Complex::new(x, T::ZERO);
        }
        for (i, slot) in buf[front + n..].iter_mut().enumerate() {
            *slot = Complex::new(input[n - 1 - i], T::ZERO);
        }
        debug_assert_eq!(front + n + back, t);
        self.fwd.process_with_scratch(buf, fft_scratch);
        for ((c, z), r) in f.iter_mut().zip(&buf[..n]).zip(&self.rot) {
            // Re(F · conj(rot)).
            *c = z.re * r.re + z.im * r.im;
        }

        // Initial state: zero modes, zero dual, zero accumulator, zero mode norms.
        lam.fill(T::ZERO);
        s.fill(T::ZERO);
        state_a.fill(T::ZERO);
        scratch.sums.fill(ModeSums::default());
        let warm_now = warm && out.has_result;
        if warm_now {
            w_a.copy_from_slice(&out.omega);
            if self.opts.dc {
                w_a[0] = 0.0;
            }
        } else {
            w_a.copy_from_slice(&self.init);
        }
        let record = self.opts.record_history;
        if record {
            out.history[..k].copy_from_slice(w_a);
        }

        // Iterate. `a_is_old` says which state holds the iterate before the next sweep.
        let tf = t as f64;
        let mut a_is_old = true;
        let mut iterations = 0;
        let mut converged = false;
        let mut update = f64::INFINITY;
        while iterations < self.opts.max_iterations {
            let (old, new, w_old, w_new): (&[T], &mut [T], &[f64], &mut [f64]) = if a_is_old {
                (state_a, state_b, w_a, w_b)
            } else {
                (state_b, state_a, w_b, w_a)
            };
            kernel::sweep(
                &self.coef,
                SweepBufs {
                    f,
                    fr: &self.freqs,
                    lam,
                    s,
                    old,
                    new,
                    w_old,
                    w_new,
                },
                &mut scratch.sums,
            );
            iterations += 1;
            a_is_old = !a_is_old;
            if record {
                let src = if a_is_old { &*w_a } else { &*w_b };
                out.history[iterations * k..(iterations + 1) * k].copy_from_slice(src);
            }
            if reference {
                // vmdpy: uDiff = eps; uDiff += (1/T)·⟨Δ, Δ⟩ per mode; stop when uDiff <= tol.
                let mut u_diff = f64::EPSILON;
                for m in scratch.sums.iter() {
                    u_diff += (1.0 / tf) * m.d;
                }
                update = u_diff;
                if u_diff <= self.opts.tol {
                    converged = true;
                    break;
                }
            } else {
                let mut rel = 0.0;
                for m in scratch.sums.iter() {
                    rel += if m.o > 0.0 {
                        m.d / m.o
                    } else if m.d > 0.0 {
                        f64::INFINITY
                    } else {
                        0.0
                    };
                }
                update = rel;
                if rel < self.opts.tol {
                    converged = true;
                    break;
                }
            }
        }

        // The state to return: Reference returns the one before the last sweep (vmdpy).
        let newest_is_a = a_is_old;
        let use_a = if reference { !newest_is_a } else { newest_is_a };
        let (state, w): (&[T], &[f64]) = if use_a {
            (state_a, w_a)
        } else {
            (state_b, w_b)
        };
        let history_rows = if record {
            if reference {
                iterations
            } else {
                iterations + 1
            }
        } else {
            0
        };

        // Sort modes by centre frequency (ties by index).
        let order = &mut scratch.order;
        for (i, o) in order.iter_mut().enumerate() {
            *o = i;
        }
        order.sort_unstable_by(|&i, &j| w[i].total_cmp(&w[j]).then(i.cmp(&j)));
        for (dst, &src) in out.omega.iter_mut().zip(order.iter()) {
            *dst = w[src];
        }
        if record {
            for row in out.history[..history_rows * k].chunks_exact_mut(k) {
                w_tmp.copy_from_slice(row);
                for (dst, &src) in row.iter_mut().zip(order.iter()) {
                    *dst = w_tmp[src];
                }
            }
        }

        self.reconstruct(state, order, &mut out.modes, buf, fft_scratch, reference);
        out.iterations = iterations;
        out.converged = converged;
        out.final_update = update;
        out.history_rows = history_rows;
        out.has_result = true;
        out.warm_started = warm_now;
        Ok(())
    }

    /// Inverse transforms the modes two at a time (one real mode in the real part, one in the imaginary
    /// part of a Hermitian-packed spectrum) and crops the mirror.
    fn reconstruct(
        &self,
        state: &[T],
        order: &[usize],
        modes: &mut [T],
        buf: &mut [Complex<T>],
        fft_scratch: &mut [Complex<T>],
        reference: bool,
    ) {
        let (n, t) = (self.n, self.t);
        let scale = cast::<T>(1.0 / t as f64);
        let zero = T::ZERO;
        for (p, pair) in order.chunks(2).enumerate() {
            let va = &state[pair[0] * n..(pair[0] + 1) * n];
            let vb = pair.get(1).map_or(&[][..], |&j| &state[j * n..(j + 1) * n]);
            let vb_at = |m: usize| vb.get(m).copied().unwrap_or(zero);
            // DC: the real part of P[0] (vmdpy conjugates it; only the real part survives).
            buf[0] = Complex::new(va[0], vb_at(0));
            for m in 1..n {
                let r = self.rot[m];
                let pa = r * va[m];
                let pb = r * vb_at(m);
                // H_a + i H_b at m and at T − m (H[T−m] = conj H[m]).
                buf[m] = Complex::new(pa.re - pb.im, pa.im + pb.re);
                buf[t - m] = Complex::new(pa.re + pb.im, pb.re - pa.im);
            }
            // Nyquist: vmdpy puts conj(P[N−1]) there, of which the real part survives.
            buf[n] = if reference {
                let r = self.rot[n - 1];
                Complex::new((r * va[n - 1]).re, (r * vb_at(n - 1)).re)
            } else {
                Complex::new(zero, zero)
            };
            self.inv.process_with_scratch(buf, fft_scratch);
            let seg = &buf[self.front..self.front + n];
            let row_a = &mut modes[2 * p * n..(2 * p + 1) * n];
            for (y, z) in row_a.iter_mut().zip(seg) {
                *y = z.re * scale;
            }
            if pair.len() == 2 {
                let row_b = &mut modes[(2 * p + 1) * n..(2 * p + 2) * n];
                for (y, z) in row_b.iter_mut().zip(seg) {
                    *y = z.im * scale;
                }
            }
        }
    }
}
