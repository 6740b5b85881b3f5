//! Wavelet (packet) threshold denoising, as in the first paper's §3.1: decompose, choose a basis (optionally
//! the best basis by an entropy cost), threshold the detail coefficients, reconstruct.
//!
//! - Thresholding: [`Thresholding::Soft`] `sign(c)·max(|c| − λ, 0)` or [`Thresholding::Hard`] `c·[|c| > λ]`.
//! - Rules: [`ThresholdRule::Universal`] (VisuShrink, `λ = σ √(2 ln n)`), [`ThresholdRule::Sure`] (Stein's
//!   unbiased risk estimate minimised over the node's own coefficients, MATLAB's `rigrsure`),
//!   [`ThresholdRule::Minimax`] (`λ = σ (0.3936 + 0.1829 log2 n)` for `n > 32`, else 0, MATLAB's `minimaxi`);
//!   `n` is the signal length for universal and minimax and the node length for SURE.
//! - Noise: σ = median(|finest detail|) / 0.6745 from the level-1 detail node `d`, or per node
//!   ([`NoiseEstimate::PerNode`], the level-dependent option).
//! - Which nodes: every leaf of the basis except the all-approximation one (`a…a`), which is kept.
//!
//! ```
//! use robodiag_dsp::denoise::{DenoiseOptions, DenoisePlan};
//! use robodiag_dsp::metrics::snr_db;
//!
//! let n = 1024;
//! let clean: Vec<f64> = (0..n).map(|i| (i as f64 * 0.05).sin()).collect();
//! let noisy: Vec<f64> = clean.iter().enumerate()
//!     .map(|(i, c)| c + 0.3 * ((i * 7919 % 1013) as f64 / 1013.0 - 0.5)).collect();
//! let mut plan = DenoisePlan::<f64>::new(n, &DenoiseOptions::default())?;
//! let mut out = vec![0.0; n];
//! let mut scratch = vec![0.0; plan.scratch_len()];
//! plan.process_denoise(&noisy, &mut out, &mut scratch)?;
//! assert!(snr_db(&clean, &out)? > snr_db(&clean, &noisy)?);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::basis::{Basis, Cost};
use crate::real::Real;
use crate::wavelet::{Wavelet, WaveletError};
use crate::wpt::{Mode, WptError, WptPlan, WptPlanError};

/// Soft or hard thresholding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Thresholding {
    /// `sign(c) · max(|c| − λ, 0)`.
    #[default]
    Soft,
    /// `c` if `|c| > λ`, else 0.
    Hard,
}

/// How the threshold λ is chosen (times σ).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ThresholdRule {
    /// VisuShrink: `√(2 ln n)`.
    #[default]
    Universal,
    /// SureShrink without the hybrid test: the SURE-minimising threshold per node.
    Sure,
    /// Minimax: `0.3936 + 0.1829 log2 n` (0 for `n ≤ 32`).
    Minimax,
}

/// Where σ comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoiseEstimate {
    /// One σ for all nodes: median |level-1 detail| / 0.6745.
    #[default]
    FinestDetail,
    /// Level-dependent: each node's own median |c| / 0.6745.
    PerNode,
}

/// Which basis is thresholded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum DenoiseBasis {
    /// The ordinary DWT (`d, ad, …, a…aa`).
    Dwt,
    /// All level-L packet nodes.
    #[default]
    FullLevel,
    /// The best basis for a cost (the paper's step 2).
    Best(Cost),
}

/// Options for [`DenoisePlan`].
#[derive(Debug, Clone, PartialEq)]
pub struct DenoiseOptions {
    /// Wavelet name (default `db4`).
    pub wavelet: String,
    /// Decomposition level (default 3).
    pub level: usize,
    /// Extension mode (default symmetric).
    pub mode: Mode,
    /// Basis (default the full level-L packet).
    pub basis: DenoiseBasis,
    /// Threshold rule (default universal).
    pub rule: ThresholdRule,
    /// Soft or hard (default soft).
    pub thresholding: Thresholding,
    /// σ estimate (default from the finest detail).
    pub noise: NoiseEstimate,
}

impl Default for DenoiseOptions {
    fn default() -> Self {
        Self {
            wavelet: "db4".into(),
            level: 3,
            mode: Mode::Symmetric,
            basis: DenoiseBasis::FullLevel,
            rule: ThresholdRule::Universal,
            thresholding: Thresholding::Soft,
            noise: NoiseEstimate::FinestDetail,
        }
    }
}

/// Errors from [`DenoisePlan::new`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DenoisePlanError {
    /// Unknown wavelet.
    #[error(transparent)]
    Wavelet(#[from] WaveletError),
    /// Level or length not valid for the transform.
    #[error(transparent)]
    Wpt(#[from] WptPlanError),
}

/// A planned denoiser for `n`-sample signals.
#[derive(Debug, Clone)]
pub struct DenoisePlan<T: Real> {
    wpt: WptPlan<T>,
    basis: Basis,
    options: DenoiseOptions,
    last_sigma: f64,
}

/// `median(|c|) / 0.6745`, using `work` (≥ `c.len()`) as scratch.
pub fn mad_sigma<T: Real>(c: &[T], work: &mut [T]) -> f64 {
    let m = c.len();
    if m == 0 {
        return 0.0;
    }
    let w = &mut work[..m];
    for (d, s) in w.iter_mut().zip(c) {
        *d = s.abs();
    }
    let cmp = |a: &T, b: &T| a.partial_cmp(b).unwrap_or(core::cmp::Ordering::Equal);
    let (_, &mut hi, _) = w.select_nth_unstable_by(m / 2, cmp);
    let med = if m % 2 == 1 {
        hi.to_f64()
    } else {
        let lo = w[..m / 2]
            .iter()
            .copied()
            .fold(T::ZERO, |a, b| if b > a { b } else { a });
        0.5 * (lo.to_f64() + hi.to_f64())
    };
    med / 0.6745
}

/// The SURE-minimising threshold for coefficients `c` with noise σ (returned in the units of `c`); `work` ≥
/// `c.len()`.
pub fn sure_threshold<T: Real>(c: &[T], sigma: f64, work: &mut [T]) -> f64 {
    let m = c.len();
    if m == 0 || sigma <= 0.0 {
        return 0.0;
    }
    let w = &mut work[..m];
    for (d, s) in w.iter_mut().zip(c) {
        let v = s.to_f64() / sigma;
        *d = T::from_f64(v * v);
    }
    w.sort_unstable_by(|a, b| a.partial_cmp(b).unwrap_or(core::cmp::Ordering::Equal));
    let mut cum = 0.0;
    let mut best = (f64::INFINITY, 0.0);
    for (k, v) in w.iter().enumerate() {
        let v = v.to_f64();
        cum += v;
        let risk = (m as f64 - 2.0 * (k + 1) as f64 + cum + (m - k - 1) as f64 * v) / m as f64;
        if risk < best.0 {
            best = (risk, v.sqrt());
        }
    }
    best.1 * sigma
}

impl<T: Real> DenoisePlan<T> {
    /// Plans denoising of `n`-sample signals.
    ///
    /// # Errors
    ///
    /// [`DenoisePlanError::Wavelet`] for an unknown wavelet, [`DenoisePlanError::Wpt`] for a bad level or a signal
    /// too short for it.
    pub fn new(n: usize, options: &DenoiseOptions) -> Result<Self, DenoisePlanError> {
        let w = Wavelet::from_name(&options.wavelet)?;
        let wpt = WptPlan::new(&w, n, options.level, options.mode)?;
        let mut basis = Basis::new(&wpt);
        match options.basis {
            DenoiseBasis::Dwt => basis.set_dwt(),
            DenoiseBasis::FullLevel | DenoiseBasis::Best(_) => basis.set_full_level(),
        }
        Ok(Self {
            wpt,
            basis,
            options: options.clone(),
            last_sigma: 0.0,
        })
    }

    /// The underlying packet transform.
    pub fn wpt(&self) -> &WptPlan<T> {
        &self.wpt
    }

    /// The basis used by the last call (fixed unless the options ask for the best basis).
    pub fn basis(&self) -> &Basis {
        &self.basis
    }

    /// σ estimated by the last call (the global one; for [`NoiseEstimate::PerNode`] the finest-detail σ).
    pub fn last_sigma(&self) -> f64 {
        self.last_sigma
    }

    /// Scratch length for [`process_denoise`](Self::process_denoise).
    pub fn scratch_len(&self) -> usize {
        self.wpt.tree_len() + self.wpt.scratch_len() + self.wpt.signal_len()
    }

    /// Denoises `x` into `out` (both signal length). Does not allocate.
    ///
    /// # Errors
    ///
    /// [`WptError`] for wrong lengths or NaN/infinite samples.
    pub fn process_denoise(
        &mut self,
        x: &[T],
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        if scratch.len() < self.scratch_len() {
            return Err(WptError::Scratch {
                expected: self.scratch_len(),
                actual: scratch.len(),
            });
        }
        let (tree, rest) = scratch.split_at_mut(self.wpt.tree_len());
        let (wscratch, work) = rest.split_at_mut(self.wpt.scratch_len());
        self.wpt.process_decompose_tree(x, tree, wscratch)?;
        if let DenoiseBasis::Best(cost) = self.options.basis {
            self.basis.process_select(&self.wpt, tree, cost)?;
        }
        let n = self.wpt.signal_len();
        let d1 = self.wpt.tree_node_offset(1, 1);
        let sigma = mad_sigma(&tree[d1..d1 + self.wpt.level_len(1)], work);
        self.last_sigma = sigma;
        let lambda_of = |sigma: f64, m: usize| -> f64 {
            match self.options.rule {
                ThresholdRule::Universal => sigma * (2.0 * (n as f64).ln()).sqrt(),
                ThresholdRule::Minimax => {
                    if m > 32 {
                        sigma * (0.3936 + 0.1829 * (m as f64).log2())
                    } else {
                        0.0
                    }
                }
                ThresholdRule::Sure => 0.0, // per node below
            }
        };
        for l in 1..=self.wpt.level() {
            let len = self.wpt.level_len(l);
            for i in 1..(1usize << l) {
                if !self.basis.is_leaf(l, i) {
                    continue;
                }
                let off = self.wpt.tree_node_offset(l, i);
                let c = &mut tree[off..off + len];
                let s = match self.options.noise {
                    NoiseEstimate::FinestDetail => sigma,
                    NoiseEstimate::PerNode => mad_sigma(c, work),
                };
                let lambda = match self.options.rule {
                    ThresholdRule::Sure => sure_threshold(c, s, work),
                    _ => lambda_of(s, n),
                };
                apply_threshold(c, T::from_f64(lambda), self.options.thresholding);
            }
        }
        self.basis
            .process_reconstruct(&self.wpt, tree, out, wscratch)
    }
}

/// Thresholds `c` in place with λ.
pub fn apply_threshold<T: Real>(c: &mut [T], lambda: T, kind: Thresholding) {
    match kind {
        Thresholding::Soft => {
            for v in c {
                let a = v.abs();
                *v = if a > lambda {
                    if *v > T::ZERO { a - lambda } else { lambda - a }
                } else {
                    T::ZERO
                };
            }
        }
        Thresholding::Hard => {
            for v in c {
                if v.abs() <= lambda {
                    *v = T::ZERO;
                }
            }
        }
    }
}
