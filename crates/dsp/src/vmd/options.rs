//! The options of a VMD plan and the errors planning can report.

/// vmdpy's iteration cap: `Niter = 500` with `while n < Niter - 1`, so at most 499 sweeps.
pub const VMDPY_MAX_ITERATIONS: usize = 499;

/// The shortest signal a plan accepts.
pub const MIN_LEN: usize = 4;

/// Which algorithm a plan runs; see the [module docs](super) for every difference.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VmdVariant {
    /// Reproduces vmdpy 0.2 (the Python port of the authors' MATLAB code): denominator `1 + α(ω − ω_k)²`,
    /// absolute convergence measure, the state *before* the last sweep is returned.
    #[default]
    Reference,
    /// Dragomiretskiy & Zosso (2014) as written: denominator `1 + 2α(ω − ω_k)²`, relative convergence
    /// criterion, the final state is returned.
    Paper,
}

/// How the centre frequencies start (in cycles per sample, in `[0, 0.5]`).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum VmdInit {
    /// All `ω_k = 0` (vmdpy `init = 0`).
    Zero,
    /// `ω_k = 0.5 k / K` for `k = 0..K` (vmdpy `init = 1`, its usual call).
    #[default]
    Uniform,
    /// `ω_k = exp(ln(1/N) + (ln 0.5 − ln(1/N)) U_k)`, sorted, with `U_k` uniform in `[0, 1)` from a
    /// SplitMix64 generator seeded with `seed` (vmdpy `init = 2`, but reproducible; vmdpy draws from
    /// NumPy's global generator, so pass its `omega[0]` as [`VmdInit::Given`] to reproduce a vmdpy run).
    Random {
        /// The generator's seed.
        seed: u64,
    },
    /// These frequencies, one per mode, in cycles per sample.
    Given(Vec<f64>),
}

/// Everything a [`VmdPlan`](super::VmdPlan) needs besides the signal length.
///
/// Start from [`VmdOptions::reference`] or [`VmdOptions::paper`] and change fields with struct-update
/// syntax:
///
/// ```
/// use robodiag_dsp::vmd::{VmdInit, VmdOptions};
/// let opts = VmdOptions { tau: 0.1, init: VmdInit::Zero, ..VmdOptions::reference(8, 2000.0) };
/// assert_eq!(opts.max_iterations, 499);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct VmdOptions {
    /// Number of modes `K` (at least 1).
    pub k: usize,
    /// Bandwidth penalty `α` (finite, > 0). The paper's window uses 2000.
    pub alpha: f64,
    /// Dual-ascent step `τ` (finite, ≥ 0); 0 gives "noise slack" (no exact reconstruction enforced).
    pub tau: f64,
    /// Keep the first mode at DC (`ω_0 = 0` throughout).
    pub dc: bool,
    /// Initial centre frequencies.
    pub init: VmdInit,
    /// Convergence tolerance (finite, > 0): absolute in [`VmdVariant::Reference`], relative in
    /// [`VmdVariant::Paper`].
    pub tol: f64,
    /// Maximum number of ADMM sweeps (at least 1). A run that reaches it returns its result with
    /// `converged() == false`.
    pub max_iterations: usize,
    /// Reference (vmdpy) or paper algorithm.
    pub variant: VmdVariant,
    /// Keep the centre frequencies of every iteration (the output reserves `max_iterations + 1` rows).
    pub record_history: bool,
}

impl VmdOptions {
    /// vmdpy's usual call: `VMD(f, alpha, tau=0, K, DC=0, init=1, tol=1e-7)`, at most 499 sweeps.
    pub fn reference(k: usize, alpha: f64) -> Self {
        Self {
            k,
            alpha,
            tau: 0.0,
            dc: false,
            init: VmdInit::Uniform,
            tol: 1e-7,
            max_iterations: VMDPY_MAX_ITERATIONS,
            variant: VmdVariant::Reference,
            record_history: false,
        }
    }

    /// The paper's algorithm with the same defaults (τ = 0, no DC mode, uniform init), relative tolerance
    /// 1e-7, at most 500 sweeps.
    pub fn paper(k: usize, alpha: f64) -> Self {
        Self {
            variant: VmdVariant::Paper,
            max_iterations: 500,
            ..Self::reference(k, alpha)
        }
    }
}

/// What can be wrong with a plan's length or options.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VmdPlanError {
    /// The signal is shorter than [`MIN_LEN`].
    #[error("VMD needs a signal of at least {min} samples, got {len}")]
    TooShort {
        /// The length asked for.
        len: usize,
        /// The minimum.
        min: usize,
    },
    /// `K = 0`.
    #[error("VMD needs at least one mode (K >= 1), got K = 0")]
    NoModes,
    /// `alpha` is not finite and positive.
    #[error("alpha (the bandwidth penalty) must be finite and greater than 0, got {alpha}")]
    Alpha {
        /// The value given.
        alpha: f64,
    },
    /// `tau` is not finite and non-negative.
    #[error("tau (the dual-ascent step) must be finite and at least 0, got {tau}")]
    Tau {
        /// The value given.
        tau: f64,
    },
    /// `tol` is not finite and positive.
    #[error("tol (the convergence tolerance) must be finite and greater than 0, got {tol}")]
    Tol {
        /// The value given.
        tol: f64,
    },
    /// `max_iterations = 0`.
    #[error("max_iterations must be at least 1, got 0")]
    NoIterations,
    /// [`VmdInit::Given`] has the wrong number of frequencies.
    #[error(
        "given initial centre frequencies: expected {expected} values (one per mode), got {got}"
    )]
    InitCount {
        /// `K`.
        expected: usize,
        /// Number given.
        got: usize,
    },
    /// A [`VmdInit::Given`] frequency is outside `[0, 0.5]` or not finite.
    #[error(
        "given initial centre frequency #{index} is {value}; expected a finite value in [0, 0.5] cycles per sample"
    )]
    InitValue {
        /// Its position.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `len × K` (or the history) does not fit in memory on this platform.
    #[error(
        "a {len}-sample signal with K = {k} modes needs more memory than this platform can address"
    )]
    TooLarge {
        /// The length asked for.
        len: usize,
        /// `K`.
        k: usize,
    },
}

impl VmdOptions {
    /// Checks every field.
    pub(super) fn validate(&self) -> Result<(), VmdPlanError> {
        if self.k == 0 {
            return Err(VmdPlanError::NoModes);
        }
        if !(self.alpha.is_finite() && self.alpha > 0.0) {
            return Err(VmdPlanError::Alpha { alpha: self.alpha });
        }
        if !(self.tau.is_finite() && self.tau >= 0.0) {
            return Err(VmdPlanError::Tau { tau: self.tau });
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(VmdPlanError::Tol { tol: self.tol });
        }
        if self.max_iterations == 0 {
            return Err(VmdPlanError::NoIterations);
        }
        if let VmdInit::Given(w) = &self.init {
            if w.len() != self.k {
                return Err(VmdPlanError::InitCount {
                    expected: self.k,
                    got: w.len(),
                });
            }
            if let Some((index, &value)) = w
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && (0.0..=0.5).contains(*v)))
            {
                return Err(VmdPlanError::InitValue { index, value });
            }
        }
        Ok(())
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): a tiny, fixed, well-mixed generator, so a seed gives the same
/// initial frequencies on every platform and every version.
pub(super) struct SplitMix64(pub(super) u64);

impl SplitMix64 {
    pub(super) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub(super) fn next_f64(&mut self) -> f64 {
        #[allow(clippy::cast_precision_loss)]
        let v = (self.next_u64() >> 11) as f64;
        v * (1.0 / 9_007_199_254_740_992.0)
    }
}

/// The initial centre frequencies for `len` samples (vmdpy's rules; the DC pin is applied too).
pub(super) fn initial_omegas(opts: &VmdOptions, len: usize, out: &mut [f64]) {
    debug_assert_eq!(out.len(), opts.k);
    #[allow(clippy::cast_precision_loss)]
    let kf = opts.k as f64;
    match &opts.init {
        VmdInit::Zero => out.fill(0.0),
        VmdInit::Uniform => {
            for (i, w) in out.iter_mut().enumerate() {
                #[allow(clippy::cast_precision_loss)]
                let fi = i as f64;
                // vmdpy: (0.5/K)*(i)
                *w = (0.5 / kf) * fi;
            }
        }
        VmdInit::Random { seed } => {
            #[allow(clippy::cast_precision_loss)]
            let fs = 1.0 / len as f64;
            let mut rng = SplitMix64(*seed);
            for w in out.iter_mut() {
                *w = (fs.ln() + (0.5f64.ln() - fs.ln()) * rng.next_f64()).exp();
            }
            out.sort_unstable_by(f64::total_cmp);
        }
        VmdInit::Given(g) => out.copy_from_slice(g),
    }
    if opts.dc {
        out[0] = 0.0;
    }
}
