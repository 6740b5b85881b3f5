//! Decision rules: from a fused mass function to a class, or an honest "undecided".
//!
//! The class with the highest score — `Bel({c}) = m({c})` or the pignistic probability `BetP(c)`, by
//! [`DecisionCriterion`] — is chosen only if its score is at least `min_belief`, the mass on Θ is at most
//! `max_uncertainty`, and its margin over the runner-up is positive and at least `min_margin`; otherwise
//! the verdict is [`Decision::Undecided`] with the first test that failed. An exact tie is undecided.
//!
//! ```
//! use robodiag_fusion::{decide, Decision, DecisionOptions, MassFunction};
//!
//! let m = MassFunction::from_probabilities(&[0.8, 0.15, 0.05], 0.9)?;
//! let opts = DecisionOptions { min_belief: 0.5, max_uncertainty: 0.2, min_margin: 0.1, ..Default::default() };
//! assert!(matches!(decide(&m, &opts), Decision::Class { class: 0, .. }));
//! let strict = DecisionOptions { max_uncertainty: 0.05, ..opts };
//! assert!(matches!(decide(&m, &strict), Decision::Undecided { .. }));
//! # Ok::<(), robodiag_fusion::MassError>(())
//! ```

use crate::frame::FocalSet;
use crate::mass::MassFunction;

/// Which score ranks the classes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DecisionCriterion {
    /// `Bel({c}) = m({c})`.
    #[default]
    Belief,
    /// The pignistic probability `BetP(c)`.
    Pignistic,
}

/// Thresholds of the decision rule. The default decides whenever there is a unique best class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecisionOptions {
    /// The score that ranks classes.
    pub criterion: DecisionCriterion,
    /// The least score the chosen class needs.
    pub min_belief: f64,
    /// The most mass Θ may hold.
    pub max_uncertainty: f64,
    /// The least lead of the chosen class's score over the runner-up's (a tie is always undecided).
    pub min_margin: f64,
}

impl Default for DecisionOptions {
    fn default() -> Self {
        DecisionOptions {
            criterion: DecisionCriterion::Belief,
            min_belief: 0.0,
            max_uncertainty: 1.0,
            min_margin: 0.0,
        }
    }
}

/// A threshold outside [0, 1] (or NaN).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("decision threshold {name} must be in [0, 1], got {}", crate::mass::Compact(*value))]
pub struct DecisionOptionsError {
    /// Which field.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
}

impl DecisionOptions {
    /// Checks every threshold is in [0, 1].
    ///
    /// # Errors
    ///
    /// [`DecisionOptionsError`] naming the first bad field.
    pub fn validate(&self) -> Result<(), DecisionOptionsError> {
        for (name, value) in [
            ("min_belief", self.min_belief),
            ("max_uncertainty", self.max_uncertainty),
            ("min_margin", self.min_margin),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(DecisionOptionsError { name, value });
            }
        }
        Ok(())
    }
}

/// Why no class was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UndecidedReason {
    /// The best score is below `min_belief`.
    LowBelief,
    /// Θ holds more than `max_uncertainty`.
    HighUncertainty,
    /// The lead over the runner-up is zero or below `min_margin`.
    LowMargin,
}

/// The verdict of the decision rule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// A class was chosen.
    Class {
        /// Its index in the frame.
        class: usize,
        /// Its score (belief or pignistic probability).
        score: f64,
        /// `Bel({class})`.
        belief: f64,
        /// `Pl({class})`.
        plausibility: f64,
        /// Score minus the runner-up's score.
        margin: f64,
        /// `m(Θ)`.
        uncertainty: f64,
    },
    /// No class passed the thresholds.
    Undecided {
        /// The first test that failed.
        reason: UndecidedReason,
        /// The best-scoring class anyway.
        best: usize,
        /// Its score.
        score: f64,
        /// `m(Θ)`.
        uncertainty: f64,
    },
}

impl Decision {
    /// The chosen class, if any.
    #[must_use]
    pub fn class(&self) -> Option<usize> {
        match *self {
            Decision::Class { class, .. } => Some(class),
            Decision::Undecided { .. } => None,
        }
    }
}

/// The per-class statistics a decision needs.
#[derive(Clone, Copy)]
pub(crate) struct ClassStats {
    pub belief: f64,
    pub plausibility: f64,
    pub pignistic: f64,
}

/// The decision rule over classes `0..n` given per-class statistics; no allocation.
pub(crate) fn decide_with(
    n: usize,
    stats: impl Fn(usize) -> ClassStats,
    uncertainty: f64,
    opts: &DecisionOptions,
) -> Decision {
    let score_of = |s: &ClassStats| match opts.criterion {
        DecisionCriterion::Belief => s.belief,
        DecisionCriterion::Pignistic => s.pignistic,
    };
    let mut best = 0;
    let mut best_stats = stats(0);
    let mut best_score = score_of(&best_stats);
    let mut runner_up = f64::NEG_INFINITY;
    for i in 1..n {
        let s = stats(i);
        let score = score_of(&s);
        if score > best_score {
            runner_up = best_score;
            best = i;
            best_stats = s;
            best_score = score;
        } else if score > runner_up {
            runner_up = score;
        }
    }
    let margin = if n > 1 {
        best_score - runner_up
    } else {
        best_score
    };
    let reason = if best_score < opts.min_belief {
        Some(UndecidedReason::LowBelief)
    } else if uncertainty > opts.max_uncertainty {
        Some(UndecidedReason::HighUncertainty)
    } else if margin <= 0.0 || margin < opts.min_margin {
        Some(UndecidedReason::LowMargin)
    } else {
        None
    };
    match reason {
        Some(reason) => Decision::Undecided {
            reason,
            best,
            score: best_score,
            uncertainty,
        },
        None => Decision::Class {
            class: best,
            score: best_score,
            belief: best_stats.belief,
            plausibility: best_stats.plausibility,
            margin,
            uncertainty,
        },
    }
}

/// Applies the decision rule to a mass function (no allocation).
#[must_use]
pub fn decide(m: &MassFunction, opts: &DecisionOptions) -> Decision {
    let theta = m.theta();
    let uncertainty = if m.frame_len() > 1 {
        m.mass(theta)
    } else {
        0.0
    };
    decide_with(
        m.frame_len(),
        |i| {
            let c = FocalSet::singleton(i);
            ClassStats {
                belief: m.mass(c),
                plausibility: m.plausibility(c),
                pignistic: m.pignistic(i),
            }
        },
        uncertainty,
        opts,
    )
}
