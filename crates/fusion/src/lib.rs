//! Dempster–Shafer evidence fusion for robodiag: mass functions over a frame of up to 64 hypotheses,
//! combination rules with conflict handling, discounting and decision rules.
//!
//! # Overview
//!
//! - [`Frame`] names the hypotheses (classes); [`FocalSet`] is a subset as a `u64` bit set.
//! - [`MassFunction`] is a validated basic belief assignment with [`MassFunction::belief`],
//!   [`MassFunction::plausibility`], [`MassFunction::pignistic`], Shafer [`MassFunction::discount`] and
//!   [`MassFunction::from_probabilities`] (classifier output → evidence); [`jousselme_distance`].
//! - [`combine()`] with a [`Rule`] — Dempster, Yager, Murphy, Deng et al. 2004, the first paper's improved
//!   rule, PCR5, the second paper's confidence-weighted voting — returns a [`Fusion`] (fused mass, conflict, credibility weights, rule).
//!   [`vote_probabilities`] is the voting rule on classifier probability rows.
//!   [`AutoCombiner`] picks Dempster below a conflict threshold and the improved rule above it.
//!   The [`combine`](mod@combine) module documents each rule and its conflict.
//! - [`decide`] turns a fused mass function into a [`Decision`]: a class, or `Undecided` when the belief,
//!   the uncertainty (mass on Θ) or the margin over the runner-up falls short of [`DecisionOptions`].
//! - [`FusionPlan`] is the allocation-free path for a fixed frame (the engine's case: singletons + Θ):
//!   dense rows, a [`FusionWorkspace`] made once, [`FusionPlan::process_combine`] /
//!   [`FusionPlan::process_auto`], and an [`EvidenceHistory`] of the last W windows.
//!
//! # Example
//!
//! ```
//! use robodiag_fusion::{combine, decide, DecisionOptions, Frame, MassFunction, Rule};
//!
//! let frame = Frame::new(["A", "B", "C"])?;
//! let parse = |pairs: &[(&str, f64)]| -> Result<MassFunction, Box<dyn std::error::Error>> {
//!     let mut entries = Vec::new();
//!     for &(name, m) in pairs {
//!         entries.push((frame.parse_set(name)?, m));
//!     }
//!     Ok(MassFunction::new(frame.len(), entries)?)
//! };
//! let evidences = [
//!     parse(&[("A", 0.5), ("B", 0.2), ("C", 0.3)])?,
//!     parse(&[("B", 0.9), ("C", 0.1)])?,
//!     parse(&[("A", 0.55), ("B", 0.1), ("A,C", 0.35)])?,
//! ];
//! let fused = combine(Rule::Improved, &evidences)?;
//! assert!((fused.mass.mass(frame.parse_set("A")?) - 0.6659).abs() < 1e-4);
//! let verdict = decide(&fused.mass, &DecisionOptions { min_belief: 0.5, ..Default::default() });
//! assert_eq!(verdict.class(), Some(0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod combine;
pub mod decision;
pub mod frame;
pub mod mass;
pub mod plan;

pub use combine::{
    AutoCombiner, CombineError, CombineLimits, DEFAULT_MAX_COMBINE_COST, DEFAULT_MAX_EVIDENCES,
    DEFAULT_MAX_FOCAL_ELEMENTS, Fusion, ParseRuleError, Rule, RuleChoice, TOTAL_CONFLICT_EPS,
    combine, combine_with, dempster, deng_weights, evidence_conflict, improved_weights,
    pairwise_conflict, vote_probabilities, voting_confidence,
};
pub use decision::{
    Decision, DecisionCriterion, DecisionOptions, DecisionOptionsError, UndecidedReason, decide,
};
pub use frame::{FocalSet, Frame, FrameError, MAX_HYPOTHESES};
pub use mass::{DEFAULT_TOLERANCE, MassError, MassFunction, jousselme_distance};
pub use plan::{
    EvidenceError, EvidenceHistory, FusionPlan, FusionWorkspace, HistoryError, MAX_PLAN_SETS,
    PlanError, PlannedFusion,
};
