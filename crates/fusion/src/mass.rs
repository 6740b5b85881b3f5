//! Mass functions (basic belief assignments) and what is computed from them.
//!
//! A [`MassFunction`] over a frame of `n` hypotheses assigns mass to focal sets (any non-empty subsets,
//! Θ included); the masses are finite, non-negative and sum to 1. From it come belief, plausibility and
//! the pignistic probability, Shafer discounting, and the Jousselme distance between two mass functions.
//!
//! ```
//! use robodiag_fusion::{FocalSet, MassFunction};
//!
//! // A classifier says [0.7, 0.2, 0.1] and is right 90 % of the time.
//! let m = MassFunction::from_probabilities(&[0.7, 0.2, 0.1], 0.9)?;
//! assert!((m.mass(FocalSet::singleton(0)) - 0.63).abs() < 1e-12);
//! assert!((m.mass(FocalSet::theta(3)) - 0.1).abs() < 1e-12);
//! assert!((m.plausibility(FocalSet::singleton(0)) - 0.73).abs() < 1e-12);
//! # Ok::<(), robodiag_fusion::MassError>(())
//! ```

use crate::frame::{FocalSet, MAX_HYPOTHESES};

/// How far the masses (or probabilities) may sum from 1 and still be accepted (then rescaled to 1).
pub const DEFAULT_TOLERANCE: f64 = 1e-6;

/// A number as an error message prints it: plainly at ordinary sizes, else in scientific notation with 6
/// significant digits (`1e308` is `1.000000e308`, not 309 digits).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Compact(pub(crate) f64);

impl std::fmt::Display for Compact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (x, a) = (self.0, self.0.abs());
        if x.is_finite() && (a == 0.0 || (1e-4..1e15).contains(&a)) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:.6e}")
        }
    }
}

/// Errors validating a mass function, a probability vector or a discount.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MassError {
    /// The frame size is 0 or above 64.
    #[error("frame size must be 1..={max}, got {got}")]
    BadFrameSize {
        /// [`MAX_HYPOTHESES`].
        max: usize,
        /// The size given.
        got: usize,
    },
    /// Mass on the empty set.
    #[error("mass {} on the empty set; a mass function puts nothing on ∅", Compact(*mass))]
    MassOnEmpty {
        /// The mass given to ∅.
        mass: f64,
    },
    /// A focal set names a hypothesis outside the frame.
    #[error("focal set {set:?} is not a subset of a frame of {frame_len} hypotheses")]
    OutsideFrame {
        /// The set.
        set: FocalSet,
        /// The frame size.
        frame_len: usize,
    },
    /// A focal set is given twice.
    #[error("focal set {set:?} is given twice")]
    Duplicate {
        /// The set.
        set: FocalSet,
    },
    /// A mass is negative.
    #[error("mass {} on focal set {set:?} is negative", Compact(*mass))]
    Negative {
        /// The set.
        set: FocalSet,
        /// The mass.
        mass: f64,
    },
    /// A mass is NaN or infinite.
    #[error("mass on focal set {set:?} is not finite ({mass})")]
    NotFinite {
        /// The set.
        set: FocalSet,
        /// The mass.
        mass: f64,
    },
    /// The masses do not sum to 1.
    #[error("masses sum to {}, expected 1 (within {tolerance})", Compact(*sum))]
    BadSum {
        /// The sum.
        sum: f64,
        /// The accepted tolerance.
        tolerance: f64,
    },
    /// A class probability is negative or not finite.
    #[error(
        "class probability {index} is {}; probabilities must be finite and non-negative",
        Compact(*value)
    )]
    BadProbability {
        /// Which class.
        index: usize,
        /// The value.
        value: f64,
    },
    /// The probabilities do not sum to 1.
    #[error("class probabilities sum to {}, expected 1 (within {tolerance})", Compact(*sum))]
    BadProbabilitySum {
        /// The sum.
        sum: f64,
        /// The accepted tolerance.
        tolerance: f64,
    },
    /// A discount reliability outside [0, 1] (or NaN).
    #[error("reliability must be in [0, 1], got {}", Compact(*reliability))]
    BadReliability {
        /// The value.
        reliability: f64,
    },
}

/// A mass function over a frame of `frame_len` hypotheses: focal sets with positive masses summing to 1.
///
/// Focal elements are kept sorted by their bits; zero masses are dropped.
#[derive(Debug, Clone, PartialEq)]
pub struct MassFunction {
    frame_len: usize,
    focal: Vec<(FocalSet, f64)>,
}

pub(crate) fn check_frame_len(frame_len: usize) -> Result<(), MassError> {
    if frame_len == 0 || frame_len > MAX_HYPOTHESES {
        Err(MassError::BadFrameSize {
            max: MAX_HYPOTHESES,
            got: frame_len,
        })
    } else {
        Ok(())
    }
}

impl MassFunction {
    /// Validates focal sets and masses (tolerance [`DEFAULT_TOLERANCE`]) into a mass function, rescaling
    /// the masses to sum to exactly 1 (allocates).
    ///
    /// # Errors
    ///
    /// See [`MassFunction::with_tolerance`].
    pub fn new<I>(frame_len: usize, entries: I) -> Result<MassFunction, MassError>
    where
        I: IntoIterator<Item = (FocalSet, f64)>,
    {
        MassFunction::with_tolerance(frame_len, entries, DEFAULT_TOLERANCE)
    }

    /// As [`MassFunction::new`] with a chosen tolerance on the sum.
    ///
    /// # Errors
    ///
    /// [`MassError::BadFrameSize`], [`MassError::OutsideFrame`], [`MassError::MassOnEmpty`] (a zero mass
    /// on ∅ is accepted and dropped), [`MassError::Duplicate`], [`MassError::Negative`],
    /// [`MassError::NotFinite`], [`MassError::BadSum`].
    pub fn with_tolerance<I>(
        frame_len: usize,
        entries: I,
        tolerance: f64,
    ) -> Result<MassFunction, MassError>
    where
        I: IntoIterator<Item = (FocalSet, f64)>,
    {
        check_frame_len(frame_len)?;
        let theta = FocalSet::theta(frame_len);
        let mut focal: Vec<(FocalSet, f64)> = Vec::new();
        for (set, mass) in entries {
            if !mass.is_finite() {
                return Err(MassError::NotFinite { set, mass });
            }
            if mass < 0.0 {
                return Err(MassError::Negative { set, mass });
            }
            if !set.is_subset_of(theta) {
                return Err(MassError::OutsideFrame { set, frame_len });
            }
            if set.is_empty() {
                if mass > 0.0 {
                    return Err(MassError::MassOnEmpty { mass });
                }
                continue;
            }
            focal.push((set, mass));
        }
        // Duplicates by sorting (O(f log f), so a long list cannot make this quadratic).
        focal.sort_by_key(|&(s, _)| s);
        if let Some(w) = focal.windows(2).find(|w| w[0].0 == w[1].0) {
            return Err(MassError::Duplicate { set: w[0].0 });
        }
        let sum: f64 = focal.iter().map(|&(_, m)| m).sum();
        if (sum - 1.0).abs() > tolerance || sum <= 0.0 {
            return Err(MassError::BadSum { sum, tolerance });
        }
        focal.retain(|&(_, m)| m > 0.0);
        for entry in &mut focal {
            entry.1 /= sum;
        }
        focal.sort_by_key(|&(s, _)| s);
        Ok(MassFunction { frame_len, focal })
    }

    /// Builds from already-normalised, validated parts (internal: rules produce these).
    pub(crate) fn from_parts(frame_len: usize, mut focal: Vec<(FocalSet, f64)>) -> MassFunction {
        focal.retain(|&(_, m)| m > 0.0);
        let sum: f64 = focal.iter().map(|&(_, m)| m).sum();
        debug_assert!(sum > 0.0 && sum.is_finite());
        if sum > 0.0 && (sum - 1.0).abs() > 0.0 {
            for entry in &mut focal {
                entry.1 /= sum;
            }
        }
        focal.sort_by_key(|&(s, _)| s);
        MassFunction { frame_len, focal }
    }

    /// The vacuous mass function (all mass on Θ): total ignorance, the neutral element of Dempster's rule.
    ///
    /// # Errors
    ///
    /// [`MassError::BadFrameSize`].
    pub fn vacuous(frame_len: usize) -> Result<MassFunction, MassError> {
        check_frame_len(frame_len)?;
        Ok(MassFunction {
            frame_len,
            focal: vec![(FocalSet::theta(frame_len), 1.0)],
        })
    }

    /// Evidence from a classifier: class probabilities become masses on the singletons, Shafer-discounted
    /// by `reliability` — `m({i}) = reliability · p_i`, `m(Θ) = 1 − reliability` (allocates). The frame
    /// has one hypothesis per probability. Probabilities summing to 1 within [`DEFAULT_TOLERANCE`] are
    /// rescaled to sum exactly to 1.
    ///
    /// # Errors
    ///
    /// [`MassError::BadFrameSize`] (no probabilities, or more than 64), [`MassError::BadProbability`],
    /// [`MassError::BadProbabilitySum`], [`MassError::BadReliability`].
    pub fn from_probabilities(
        probabilities: &[f64],
        reliability: f64,
    ) -> Result<MassFunction, MassError> {
        let n = probabilities.len();
        check_frame_len(n)?;
        let sum = check_probabilities(probabilities)?;
        check_reliability(reliability)?;
        let mut focal: Vec<(FocalSet, f64)> = probabilities
            .iter()
            .enumerate()
            .map(|(i, &p)| (FocalSet::singleton(i), reliability * p / sum))
            .collect();
        if n > 1 {
            focal.push((FocalSet::theta(n), 1.0 - reliability));
        } else {
            focal[0].1 = 1.0;
        }
        Ok(MassFunction::from_parts(n, focal))
    }

    /// Shafer discounting by `reliability` α: every mass is multiplied by α and `1 − α` goes to Θ
    /// (allocates). α = 1 leaves the mass function unchanged; α = 0 makes it vacuous.
    ///
    /// # Errors
    ///
    /// [`MassError::BadReliability`].
    pub fn discount(&self, reliability: f64) -> Result<MassFunction, MassError> {
        check_reliability(reliability)?;
        let theta = FocalSet::theta(self.frame_len);
        let mut focal: Vec<(FocalSet, f64)> = self
            .focal
            .iter()
            .map(|&(s, m)| {
                (
                    s,
                    if s == theta {
                        m * reliability + 1.0 - reliability
                    } else {
                        m * reliability
                    },
                )
            })
            .collect();
        if !focal.iter().any(|&(s, _)| s == theta) {
            focal.push((theta, 1.0 - reliability));
        }
        Ok(MassFunction::from_parts(self.frame_len, focal))
    }

    /// The number of hypotheses of the frame.
    #[must_use]
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }

    /// Θ of the frame.
    #[must_use]
    pub fn theta(&self) -> FocalSet {
        FocalSet::theta(self.frame_len)
    }

    /// The focal elements with their masses, sorted by bits; all masses are positive.
    #[must_use]
    pub fn focal_elements(&self) -> &[(FocalSet, f64)] {
        &self.focal
    }

    /// `m(A)` (0 for a set that is not focal).
    #[must_use]
    pub fn mass(&self, set: FocalSet) -> f64 {
        match self.focal.binary_search_by_key(&set, |&(s, _)| s) {
            Ok(i) => self.focal[i].1,
            Err(_) => 0.0,
        }
    }

    /// `Bel(A) = Σ_{B ⊆ A, B ≠ ∅} m(B)`.
    #[must_use]
    pub fn belief(&self, set: FocalSet) -> f64 {
        self.focal
            .iter()
            .filter(|&&(s, _)| s.is_subset_of(set))
            .map(|&(_, m)| m)
            .sum()
    }

    /// `Pl(A) = Σ_{B ∩ A ≠ ∅} m(B)`.
    #[must_use]
    pub fn plausibility(&self, set: FocalSet) -> f64 {
        self.focal
            .iter()
            .filter(|&&(s, _)| !s.intersection(set).is_empty())
            .map(|&(_, m)| m)
            .sum()
    }

    /// The pignistic probability of hypothesis `i`: `BetP(i) = Σ_{A ∋ i} m(A) / |A|`.
    #[must_use]
    pub fn pignistic(&self, i: usize) -> f64 {
        self.focal
            .iter()
            .filter(|&&(s, _)| s.contains(i))
            .map(|&(s, m)| m / f64::from(s.len()))
            .sum()
    }

    /// The pignistic distribution over all hypotheses (allocates).
    #[must_use]
    pub fn pignistic_distribution(&self) -> Vec<f64> {
        let mut out = vec![0.0; self.frame_len];
        for &(s, m) in &self.focal {
            let share = m / f64::from(s.len());
            for i in s.iter() {
                out[i] += share;
            }
        }
        out
    }
}

pub(crate) fn check_reliability(reliability: f64) -> Result<(), MassError> {
    if (0.0..=1.0).contains(&reliability) {
        Ok(())
    } else {
        Err(MassError::BadReliability { reliability })
    }
}

/// Checks class probabilities and returns their sum.
pub(crate) fn check_probabilities(probabilities: &[f64]) -> Result<f64, MassError> {
    let mut sum = 0.0;
    for (index, &value) in probabilities.iter().enumerate() {
        if !value.is_finite() || value < 0.0 {
            return Err(MassError::BadProbability { index, value });
        }
        sum += value;
    }
    if (sum - 1.0).abs() > DEFAULT_TOLERANCE || sum <= 0.0 {
        return Err(MassError::BadProbabilitySum {
            sum,
            tolerance: DEFAULT_TOLERANCE,
        });
    }
    Ok(sum)
}

/// The Jousselme distance `d(m1, m2) = sqrt(½ (m1 − m2)ᵀ D (m1 − m2))` with `D(A, B) = |A ∩ B| / |A ∪ B|`
/// (Jousselme, Grenier & Bossé 2001). In [0, 1]; 0 for equal mass functions. Both must be over the same
/// frame size (debug-asserted; the sets are compared as bits). Allocates a small vector of the union of
/// focal sets.
#[must_use]
pub fn jousselme_distance(m1: &MassFunction, m2: &MassFunction) -> f64 {
    debug_assert_eq!(m1.frame_len, m2.frame_len);
    // The difference vector over the union of focal sets (both lists are sorted).
    let mut diff: Vec<(FocalSet, f64)> = Vec::with_capacity(m1.focal.len() + m2.focal.len());
    let (mut i, mut j) = (0, 0);
    while i < m1.focal.len() || j < m2.focal.len() {
        match (m1.focal.get(i), m2.focal.get(j)) {
            (Some(&(a, x)), Some(&(b, y))) if a == b => {
                diff.push((a, x - y));
                i += 1;
                j += 1;
            }
            (Some(&(a, x)), Some(&(b, _))) if a < b => {
                diff.push((a, x));
                i += 1;
            }
            (Some(&(a, x)), None) => {
                diff.push((a, x));
                i += 1;
            }
            (_, Some(&(b, y))) => {
                diff.push((b, -y));
                j += 1;
            }
            (None, None) => break,
        }
    }
    let mut q = 0.0;
    for &(a, x) in &diff {
        for &(b, y) in &diff {
            q += x * y * a.jaccard(b);
        }
    }
    (0.5 * q).max(0.0).sqrt().min(1.0)
}
