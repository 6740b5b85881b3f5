//! Combination rules over general mass functions (allocating; the planned, allocation-free path for a
//! fixed frame is [`crate::FusionPlan`]).
//!
//! | rule | what it does | `weights` |
//! |---|---|---|
//! | [`Rule::Dempster`] | conjunctive combination, conflict renormalised away, applied n − 1 times | none |
//! | [`Rule::Yager`] | n-way conjunctive combination, the conflicting mass goes to Θ | none |
//! | [`Rule::Murphy`] | average the n mass functions, combine the average with itself n − 1 times (Dempster) | 1/n each |
//! | [`Rule::Deng`] | Deng et al. 2004: pairwise Jousselme distances, similarity 1 − d, support Σ_{j≠i} Sim_ij, credibility, weighted average, n − 1 self-combinations | credibility |
//! | [`Rule::Improved`] | the first paper's eq. 5–7: Jousselme distance of each evidence to the mean, support 1 − d, credibility, weighted average, n − 1 self-combinations | credibility |
//! | [`Rule::Pcr5`] | proportional conflict redistribution no. 5, exactly two sources | none |
//! | [`Rule::Voting`] | the second paper's dynamic confidence-weighted voting (see below): a weighted average of the evidences' committed parts, no Dempster step | `r_i · c_i`, normalised |
//!
//! **Conflict.** For every rule, [`Fusion::conflict`] is the *evidence conflict* of the inputs: the largest
//! pairwise Dempster conflict `K_ij = Σ_{A∩B=∅} m_i(A) m_j(B)` over all pairs of sources (0 for one
//! source). For two sources it is the classical K of Dempster's rule (0.79 for the first two evidences
//! of Deng's example; 0.9999 for Zadeh's). It does not depend on the rule, so it is the number the
//! [`AutoCombiner`] compares with its threshold. The conflict of each step of a sequential Dempster
//! combination is what [`dempster`] returns.
//!
//! **Reading of the paper's eq. 5–7.** The paper writes `c_i = (√2/2)·c(w_i, w̄)`, support `Sw_i = 1 − c_i`,
//! `Crd_i = Sup_i / Σ Sup`. With `c(·,·)` the D-weighted norm `sqrt((m1−m2)ᵀ D (m1−m2))` this is exactly
//! the Jousselme distance of each evidence to the mean evidence, and `Sup_i = 1 − d_i` (not a sum over
//! the other evidences, as in Deng). That reading reproduces the issue's numbers (weights .2332, .1112,
//! .2191, .2191, .2175 and A = .9841 at n = 5); summing similarities over the others (Deng-style) or
//! using 1 − d² does not. The fused average is then combined with itself n − 1 times by Dempster's rule.
//!
//! **Voting.** The second paper (Duan et al. 2025, abstract and §2) combines its models by "a dynamic
//! weighted voting mechanism based on confidence levels" and gives no formula; robodiag's
//! (`robodiag_models::voting`) is, for a model `i` with class probabilities `p_i` over `K` classes and
//! reliability `r_i`: confidence `c_i = (K · max_k p_i[k] − 1) / (K − 1)`, weight `w_i = r_i · c_i`,
//! `p = Σ w_i p_i / Σ w_i`. On mass functions the rule reads both from the evidence: `r_i = 1 − m_i(Θ)`
//! (the mass the source commits; a classifier's evidence Shafer-discounted by its reliability has exactly
//! that) and the committed part `m̃_i(A) = m_i(A) / r_i` for `A ≠ Θ` (the classifier's probabilities
//! again), whose pignistic maximum gives `c_i`. The fused mass is `Σ w_i m̃_i / Σ w_i` — over the evidences'
//! own focal sets, with no mass on Θ unless every evidence is vacuous. When every `w_i` is 0 the weights
//! fall back to `r_i`, then (all evidences vacuous) to equal weights, which gives the vacuous mass. So a
//! classifier's discounted evidence fused by `Voting` gives exactly the probabilities
//! `robodiag_models::voting::Voting` computes from the undiscounted ones, and the engine needs no other
//! path for it. [`vote_probabilities`] is the same rule on probability rows.
//!
//! **Degenerate weights.** When all supports are 0 (for example Deng with one source, or two sources
//! at distance 1), the credibility weights are uniform (1/n).
//!
//! ```
//! use robodiag_fusion::{combine, FocalSet, MassFunction, Rule};
//!
//! let a = FocalSet::singleton(0);
//! let b = FocalSet::singleton(1);
//! let c = FocalSet::singleton(2);
//! // Zadeh's example.
//! let m1 = MassFunction::new(3, [(a, 0.99), (b, 0.01)])?;
//! let m2 = MassFunction::new(3, [(c, 0.99), (b, 0.01)])?;
//! let d = combine(Rule::Dempster, &[m1.clone(), m2.clone()])?;
//! assert!((d.mass.mass(b) - 1.0).abs() < 1e-9);
//! assert!((d.conflict - 0.9999).abs() < 1e-9);
//! let i = combine(Rule::Improved, &[m1, m2])?;
//! assert!((i.mass.mass(a) - 0.4999).abs() < 1e-4);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::collections::BTreeMap;
use std::fmt;
use std::str::FromStr;

use crate::frame::FocalSet;
use crate::mass::{MassError, MassFunction, jousselme_distance};

/// When `1 − K` is at most this, Dempster's rule reports total conflict instead of dividing by ~0.
pub const TOTAL_CONFLICT_EPS: f64 = 1e-12;

/// Default of [`CombineLimits::max_evidences`]: 10,000 evidences per call.
pub const DEFAULT_MAX_EVIDENCES: usize = 10_000;
/// Default of [`CombineLimits::max_focal_elements`]: 1024 focal elements per evidence.
pub const DEFAULT_MAX_FOCAL_ELEMENTS: usize = 1024;
/// Default of [`CombineLimits::max_cost`]: 2^24 elementary operations per call (a fraction of a second).
pub const DEFAULT_MAX_COMBINE_COST: u64 = 1 << 24;

/// Bounds on one [`combine_with`] call, so that no input makes a combination run for long or hold much
/// memory: the evidence count and the focal elements per evidence are checked first; then each part of the
/// work is charged against `max_cost` **before** it is done, in the rule's own unit:
///
/// - the evidence conflict (every rule): `Σ_{i<j} f_i f_j` pair products, `f_i` the focal count of
///   evidence `i`;
/// - Dempster, Yager and each self-combination of Murphy, Deng and Improved: `|acc| × f` pair
///   intersections per step, where `acc` is the combination so far (it can grow with every step, up to
///   every subset of the frame: this is what makes the averaging rules on a large frame explode);
/// - PCR5: `2 f_1 f_2` (the conjunctive part and the redistribution);
/// - Deng: `(f_i + f_j)²` for each pair's Jousselme distance; Improved: `(f_i + f_mean)²` for each
///   evidence's distance to the mean.
///
/// So the work of a call is at most `max_cost` such operations, and a call that would exceed it ends with
/// [`CombineError::CostExceeded`] before the step that would cross it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CombineLimits {
    /// The most evidences ([`DEFAULT_MAX_EVIDENCES`]).
    pub max_evidences: usize,
    /// The most focal elements of one evidence ([`DEFAULT_MAX_FOCAL_ELEMENTS`]).
    pub max_focal_elements: usize,
    /// The most elementary operations ([`DEFAULT_MAX_COMBINE_COST`]).
    pub max_cost: u64,
}

impl Default for CombineLimits {
    fn default() -> Self {
        Self {
            max_evidences: DEFAULT_MAX_EVIDENCES,
            max_focal_elements: DEFAULT_MAX_FOCAL_ELEMENTS,
            max_cost: DEFAULT_MAX_COMBINE_COST,
        }
    }
}

impl CombineLimits {
    /// Checks the evidence count and each evidence's focal count against the limits.
    ///
    /// # Errors
    ///
    /// [`CombineError::EvidenceLimit`], [`CombineError::FocalLimit`].
    pub fn check_sizes(&self, evidences: &[MassFunction]) -> Result<(), CombineError> {
        if evidences.len() > self.max_evidences {
            return Err(CombineError::EvidenceLimit {
                max: self.max_evidences,
                got: evidences.len(),
            });
        }
        for (index, m) in evidences.iter().enumerate() {
            let got = m.focal_elements().len();
            if got > self.max_focal_elements {
                return Err(CombineError::FocalLimit {
                    index,
                    max: self.max_focal_elements,
                    got,
                });
            }
        }
        Ok(())
    }
}

/// What is left of a call's [`CombineLimits::max_cost`].
struct Budget {
    left: u64,
    limit: u64,
    rule: Rule,
}

impl Budget {
    fn new(limits: &CombineLimits, rule: Rule) -> Self {
        Self {
            left: limits.max_cost,
            limit: limits.max_cost,
            rule,
        }
    }

    /// Takes `ops` from the budget, or refuses before they are spent.
    fn charge(&mut self, ops: u128, step: &'static str) -> Result<(), CombineError> {
        match u64::try_from(ops) {
            Ok(ops) if ops <= self.left => {
                self.left -= ops;
                Ok(())
            }
            _ => Err(CombineError::CostExceeded {
                rule: self.rule,
                step,
                needed: u64::try_from(ops)
                    .unwrap_or(u64::MAX)
                    .saturating_add(self.limit - self.left),
                max: self.limit,
            }),
        }
    }
}

/// `Σ_{i<j} f_i f_j` from the focal counts, in O(n).
fn pair_products(evidences: &[MassFunction]) -> u128 {
    let (sum, squares) = evidences.iter().fold((0u128, 0u128), |(s, q), m| {
        let f = m.focal_elements().len() as u128;
        (s + f, q + f * f)
    });
    (sum * sum - squares) / 2
}

/// A combination rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rule {
    /// Dempster's rule, applied sequentially.
    Dempster,
    /// Yager's rule: conflict to Θ.
    Yager,
    /// Murphy's averaging (2000).
    Murphy,
    /// Deng et al. 2004, distance-weighted averaging.
    Deng,
    /// The first paper's improved rule (distance to the mean evidence).
    Improved,
    /// PCR5, two sources.
    Pcr5,
    /// The second paper's dynamic confidence-weighted voting (see the module docs).
    Voting,
}

impl Rule {
    /// All rules, in the order of the CLI's `--rule` list.
    pub const ALL: [Rule; 7] = [
        Rule::Dempster,
        Rule::Yager,
        Rule::Murphy,
        Rule::Deng,
        Rule::Improved,
        Rule::Pcr5,
        Rule::Voting,
    ];

    /// The rule's name as the CLI and bundles spell it (`"dempster"`, …, `"pcr5"`).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Rule::Dempster => "dempster",
            Rule::Yager => "yager",
            Rule::Murphy => "murphy",
            Rule::Deng => "deng",
            Rule::Improved => "improved",
            Rule::Pcr5 => "pcr5",
            Rule::Voting => "voting",
        }
    }

    /// Whether the rule reports credibility weights (Murphy's are uniform; Voting's are the normalised
    /// `r_i · c_i`).
    #[must_use]
    pub const fn has_weights(self) -> bool {
        matches!(
            self,
            Rule::Murphy | Rule::Deng | Rule::Improved | Rule::Voting
        )
    }
}

impl fmt::Display for Rule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A rule name that is not one of [`Rule::ALL`] (or, for [`RuleChoice`], `auto`).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown fusion rule {got:?}; expected one of {expected}")]
pub struct ParseRuleError {
    /// The name given.
    pub got: String,
    /// The names accepted.
    pub expected: &'static str,
}

impl FromStr for Rule {
    type Err = ParseRuleError;

    fn from_str(s: &str) -> Result<Rule, ParseRuleError> {
        Rule::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| ParseRuleError {
                got: s.to_owned(),
                expected: Rule::NAMES,
            })
    }
}

impl Rule {
    /// The accepted names, comma-separated, for error messages.
    pub const NAMES: &'static str = "dempster, yager, murphy, deng, improved, pcr5, voting";

    /// The rule's one-byte code in a wire verdict (`robodiag/verdicts`): dempster 0, improved 1, murphy 2,
    /// deng 3, yager 4, pcr5 5, voting 6. The codes are part of the wire format and never change; a new rule gets
    /// the next free code.
    #[must_use]
    pub const fn code(self) -> u8 {
        match self {
            Rule::Dempster => 0,
            Rule::Improved => 1,
            Rule::Murphy => 2,
            Rule::Deng => 3,
            Rule::Yager => 4,
            Rule::Pcr5 => 5,
            Rule::Voting => 6,
        }
    }

    /// The rule with wire code `code` ([`Rule::code`]), if there is one.
    #[must_use]
    pub fn from_code(code: u8) -> Option<Rule> {
        Rule::ALL.into_iter().find(|r| r.code() == code)
    }
}

/// The rule a bundle or a config asks for: one [`Rule`] always, or `auto` — Dempster's rule while the
/// conflict stays below a threshold, a robust rule above it ([`AutoCombiner`]).
///
/// Spelled as the rule's name, or `auto`:
///
/// ```
/// use robodiag_fusion::{Rule, RuleChoice};
/// assert_eq!("pcr5".parse::<RuleChoice>(), Ok(RuleChoice::Fixed(Rule::Pcr5)));
/// assert_eq!("auto".parse::<RuleChoice>(), Ok(RuleChoice::Auto));
/// assert_eq!(RuleChoice::Auto.to_string(), "auto");
/// assert!("average".parse::<RuleChoice>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RuleChoice {
    /// Always this rule.
    Fixed(Rule),
    /// Dempster's rule below the conflict threshold, the robust rule above it.
    Auto,
}

impl RuleChoice {
    /// The accepted names, comma-separated, for error messages.
    pub const NAMES: &'static str = "dempster, yager, murphy, deng, improved, pcr5, voting, auto";

    /// The choice's name (`"auto"` or the rule's).
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            RuleChoice::Fixed(r) => r.name(),
            RuleChoice::Auto => "auto",
        }
    }
}

impl fmt::Display for RuleChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RuleChoice {
    type Err = ParseRuleError;

    fn from_str(s: &str) -> Result<RuleChoice, ParseRuleError> {
        if s == "auto" {
            return Ok(RuleChoice::Auto);
        }
        s.parse::<Rule>()
            .map(RuleChoice::Fixed)
            .map_err(|e| ParseRuleError {
                got: e.got,
                expected: RuleChoice::NAMES,
            })
    }
}

/// Serde (feature `serde`): rules and choices are their names, as bundles and configs spell them.
#[cfg(feature = "serde")]
mod serde_names {
    use super::{Rule, RuleChoice};
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    impl Serialize for Rule {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_str(self.name())
        }
    }

    impl<'de> Deserialize<'de> for Rule {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let name = <std::borrow::Cow<'de, str>>::deserialize(d)?;
            name.parse().map_err(D::Error::custom)
        }
    }

    impl Serialize for RuleChoice {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            s.serialize_str(self.name())
        }
    }

    impl<'de> Deserialize<'de> for RuleChoice {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let name = <std::borrow::Cow<'de, str>>::deserialize(d)?;
            name.parse().map_err(D::Error::custom)
        }
    }
}

/// Errors combining evidence.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CombineError {
    /// Nothing to combine.
    #[error("no evidence to combine; expected at least one mass function")]
    NoEvidence,
    /// Evidences over frames of different sizes.
    #[error(
        "evidence {index} is over a frame of {got} hypotheses, expected {expected} (as evidence 0)"
    )]
    FrameMismatch {
        /// Which evidence.
        index: usize,
        /// The first evidence's frame size.
        expected: usize,
        /// This one's.
        got: usize,
    },
    /// Dempster's rule met total conflict (K = 1): the evidences share no hypothesis.
    #[error(
        "total conflict (K = 1) combining evidence {index} with the evidence before it: Dempster's rule is undefined"
    )]
    TotalConflict {
        /// The evidence whose combination hit K = 1 (for the averaging rules, the step number).
        index: usize,
    },
    /// PCR5 got other than two sources.
    #[error("pcr5 combines exactly 2 sources, got {got}")]
    Pcr5Sources {
        /// The number of sources.
        got: usize,
    },
    /// A conflict threshold outside [0, 1].
    #[error("conflict threshold must be in [0, 1], got {}", crate::mass::Compact(*threshold))]
    BadThreshold {
        /// The value.
        threshold: f64,
    },
    /// More evidences than [`CombineLimits::max_evidences`].
    #[error(
        "{got} evidences; at most {max} are combined in one call (CombineLimits::max_evidences)"
    )]
    EvidenceLimit {
        /// The limit.
        max: usize,
        /// Count given.
        got: usize,
    },
    /// An evidence with more focal elements than [`CombineLimits::max_focal_elements`].
    #[error(
        "evidence {index} has {got} focal elements; at most {max} are accepted (CombineLimits::max_focal_elements)"
    )]
    FocalLimit {
        /// Which evidence.
        index: usize,
        /// The limit.
        max: usize,
        /// Its focal count.
        got: usize,
    },
    /// The combination would take more than [`CombineLimits::max_cost`] operations; refused before the
    /// step that would cross it.
    #[error(
        "combining with {rule} needs more than {max} operations (at least {needed} by the {step}); \
         refused before doing it (CombineLimits::max_cost)"
    )]
    CostExceeded {
        /// The rule.
        rule: Rule,
        /// The part of the work that would cross the limit.
        step: &'static str,
        /// The operations counted up to and with that step.
        needed: u64,
        /// The limit.
        max: u64,
    },
    /// More evidences than the workspace was sized for.
    #[error("{got} evidences, but the workspace holds at most {max}")]
    TooManyEvidences {
        /// Capacity.
        max: usize,
        /// Count given.
        got: usize,
    },
    /// A flat evidence buffer whose length is not a multiple of the plan's width.
    #[error("evidence buffer of {got} values is not a whole number of rows of {width}")]
    BadEvidenceLength {
        /// The plan's dense width.
        width: usize,
        /// The buffer length.
        got: usize,
    },
    /// An output buffer of the wrong length.
    #[error("output buffer has {got} values, expected {expected}")]
    BadOutputLength {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A dense evidence row that is not a valid mass function.
    #[error("evidence {index} is not a valid mass function: {source}")]
    InvalidEvidence {
        /// Which evidence.
        index: usize,
        /// What is wrong with it.
        source: MassError,
    },
}

/// The result of a combination.
#[derive(Debug, Clone, PartialEq)]
pub struct Fusion {
    /// The fused mass function.
    pub mass: MassFunction,
    /// The evidence conflict: the largest pairwise Dempster K among the sources (see the module docs).
    pub conflict: f64,
    /// Credibility weights, one per source, for Murphy (uniform), Deng and Improved; `None` otherwise.
    pub weights: Option<Vec<f64>>,
    /// The rule that produced `mass` (for [`AutoCombiner`], the one it picked).
    pub rule: Rule,
}

type Acc = BTreeMap<FocalSet, f64>;

fn conjunctive_acc(m1: &[(FocalSet, f64)], m2: &[(FocalSet, f64)]) -> (Acc, f64) {
    let mut acc = Acc::new();
    let mut k = 0.0;
    for &(a, x) in m1 {
        for &(b, y) in m2 {
            let c = a.intersection(b);
            if c.is_empty() {
                k += x * y;
            } else {
                *acc.entry(c).or_insert(0.0) += x * y;
            }
        }
    }
    (acc, k)
}

/// The Dempster conflict `K = Σ_{A∩B=∅} m1(A) m2(B)` of two mass functions.
#[must_use]
pub fn pairwise_conflict(m1: &MassFunction, m2: &MassFunction) -> f64 {
    let mut k = 0.0;
    for &(a, x) in m1.focal_elements() {
        for &(b, y) in m2.focal_elements() {
            if a.intersection(b).is_empty() {
                k += x * y;
            }
        }
    }
    k
}

/// The largest pairwise Dempster conflict among `evidences` (0 for fewer than two).
#[must_use]
pub fn evidence_conflict(evidences: &[MassFunction]) -> f64 {
    let mut k: f64 = 0.0;
    for (i, a) in evidences.iter().enumerate() {
        for b in &evidences[i + 1..] {
            k = k.max(pairwise_conflict(a, b));
        }
    }
    k
}

/// Dempster's rule for two mass functions: returns the combination and its conflict K (allocates).
///
/// # Errors
///
/// [`CombineError::FrameMismatch`], or [`CombineError::TotalConflict`] (index 1) when `1 − K` ≤
/// [`TOTAL_CONFLICT_EPS`].
pub fn dempster(m1: &MassFunction, m2: &MassFunction) -> Result<(MassFunction, f64), CombineError> {
    check_frames(&[m1, m2])?;
    dempster_step(m1, m2, 1)
}

fn dempster_step(
    m1: &MassFunction,
    m2: &MassFunction,
    index: usize,
) -> Result<(MassFunction, f64), CombineError> {
    let mut budget = Budget {
        left: u64::MAX,
        limit: u64::MAX,
        rule: Rule::Dempster,
    };
    dempster_step_within(m1, m2, index, &mut budget)
}

/// The product of two focal counts, the cost of one conjunctive step.
fn step_cost(a: usize, b: usize) -> u128 {
    a as u128 * b as u128
}

fn dempster_step_within(
    m1: &MassFunction,
    m2: &MassFunction,
    index: usize,
    budget: &mut Budget,
) -> Result<(MassFunction, f64), CombineError> {
    budget.charge(
        step_cost(m1.focal_elements().len(), m2.focal_elements().len()),
        "combination steps",
    )?;
    let (acc, k) = conjunctive_acc(m1.focal_elements(), m2.focal_elements());
    let norm: f64 = acc.values().sum();
    if norm <= TOTAL_CONFLICT_EPS {
        return Err(CombineError::TotalConflict { index });
    }
    let focal = acc.into_iter().map(|(s, m)| (s, m / norm)).collect();
    Ok((MassFunction::from_parts(m1.frame_len(), focal), k))
}

fn check_frames(evidences: &[&MassFunction]) -> Result<(), CombineError> {
    let Some(first) = evidences.first() else {
        return Err(CombineError::NoEvidence);
    };
    let expected = first.frame_len();
    for (index, m) in evidences.iter().enumerate() {
        if m.frame_len() != expected {
            return Err(CombineError::FrameMismatch {
                index,
                expected,
                got: m.frame_len(),
            });
        }
    }
    Ok(())
}

fn weighted_average(evidences: &[MassFunction], weights: &[f64]) -> MassFunction {
    let mut acc = Acc::new();
    for (m, &w) in evidences.iter().zip(weights) {
        for &(s, x) in m.focal_elements() {
            *acc.entry(s).or_insert(0.0) += w * x;
        }
    }
    MassFunction::from_parts(evidences[0].frame_len(), acc.into_iter().collect())
}

fn normalise_supports(mut support: Vec<f64>) -> Vec<f64> {
    let total: f64 = support.iter().sum();
    let n = support.len() as f64;
    if total > 0.0 {
        for s in &mut support {
            *s /= total;
        }
    } else {
        support.fill(1.0 / n);
    }
    support
}

/// Deng et al. 2004 credibility weights: `Sup_i = Σ_{j≠i} (1 − d_J(m_i, m_j))`, `Crd_i = Sup_i / Σ Sup`
/// (allocates; uniform when all supports are 0). Frames are not checked here.
#[must_use]
pub fn deng_weights(evidences: &[MassFunction]) -> Vec<f64> {
    let n = evidences.len();
    let mut support = vec![0.0; n];
    for i in 0..n {
        for j in i + 1..n {
            let sim = 1.0 - jousselme_distance(&evidences[i], &evidences[j]);
            support[i] += sim;
            support[j] += sim;
        }
    }
    normalise_supports(support)
}

/// The improved rule's credibility weights (the first paper's eq. 5–7): `d_i = d_J(m_i, m̄)` with `m̄` the
/// mean evidence, `Sup_i = 1 − d_i`, `Crd_i = Sup_i / Σ Sup` (allocates). Frames are not checked here.
#[must_use]
pub fn improved_weights(evidences: &[MassFunction]) -> Vec<f64> {
    improved_weights_to(evidences, &mean_evidence(evidences))
}

/// The mean of `evidences` (equal weights).
fn mean_evidence(evidences: &[MassFunction]) -> MassFunction {
    let n = evidences.len();
    weighted_average(evidences, &vec![1.0 / n as f64; n])
}

/// [`improved_weights`] given the mean evidence.
fn improved_weights_to(evidences: &[MassFunction], mean: &MassFunction) -> Vec<f64> {
    let support = evidences
        .iter()
        .map(|m| 1.0 - jousselme_distance(m, mean))
        .collect();
    normalise_supports(support)
}

fn self_combine(
    m: &MassFunction,
    times: usize,
    budget: &mut Budget,
) -> Result<MassFunction, CombineError> {
    let mut acc = m.clone();
    for step in 0..times {
        acc = dempster_step_within(&acc, m, step + 1, budget)?.0;
    }
    Ok(acc)
}

fn yager(evidences: &[MassFunction], budget: &mut Budget) -> Result<MassFunction, CombineError> {
    let mut focal: Vec<(FocalSet, f64)> = evidences[0].focal_elements().to_vec();
    let mut empty = 0.0;
    for m in &evidences[1..] {
        budget.charge(
            step_cost(focal.len(), m.focal_elements().len()),
            "combination steps",
        )?;
        // Unnormalised conjunctive combination, carrying the mass of ∅ along.
        // ∅ ∩ anything = ∅: the mass already on ∅ stays there (times m's total mass, 1); `k` is the new
        // conflict of the non-empty part.
        let (acc, k) = conjunctive_acc(&focal, m.focal_elements());
        empty += k;
        focal = acc.into_iter().collect();
    }
    let theta = evidences[0].theta();
    match focal.iter_mut().find(|(s, _)| *s == theta) {
        Some(entry) => entry.1 += empty,
        None => focal.push((theta, empty)),
    }
    Ok(MassFunction::from_parts(evidences[0].frame_len(), focal))
}

fn pcr5(m1: &MassFunction, m2: &MassFunction) -> MassFunction {
    let (mut acc, _) = conjunctive_acc(m1.focal_elements(), m2.focal_elements());
    for &(x, a) in m1.focal_elements() {
        for &(y, b) in m2.focal_elements() {
            if x.intersection(y).is_empty() {
                // The partial conflict a·b goes back to X and Y in proportion to a and b.
                let s = a + b;
                if s > 0.0 {
                    *acc.entry(x).or_insert(0.0) += a * a * b / s;
                    *acc.entry(y).or_insert(0.0) += b * b * a / s;
                }
            }
        }
    }
    MassFunction::from_parts(m1.frame_len(), acc.into_iter().collect())
}

/// The confidence `c = (K · max_k p[k] − 1) / (K − 1)` of a probability row over `K = p.len()` classes,
/// clamped to [0, 1] (1 for a single class).
#[must_use]
pub fn voting_confidence(p: &[f64]) -> f64 {
    let max = p.iter().copied().fold(0.0, f64::max);
    confidence_of_max(max, p.len())
}

pub(crate) fn confidence_of_max(max: f64, k: usize) -> f64 {
    if k < 2 {
        return 1.0;
    }
    let k = k as f64;
    ((k * max - 1.0) / (k - 1.0)).clamp(0.0, 1.0)
}

/// Which weights the voting rule falls back to: `r_i c_i` (0), `r_i` (1), equal (2), from the totals.
pub(crate) fn voting_mode(total_rc: f64, total_r: f64) -> u8 {
    if total_rc > 0.0 {
        0
    } else if total_r > 0.0 {
        1
    } else {
        2
    }
}

/// Confidence-weighted voting on probability rows: `per_model` is `n × K` (one row of class probabilities
/// per model), `reliabilities` the `n` models' reliabilities in [0, 1], `out` the `K` fused
/// probabilities `Σ w_i p_i / Σ w_i` with `w_i = r_i · c_i` (then `r_i`, then equal weights when all are
/// 0; see the module docs). Allocates nothing; rows are not checked to sum to 1.
///
/// ```
/// use robodiag_fusion::vote_probabilities;
/// let mut fused = [0.0; 2];
/// vote_probabilities(&[0.0, 1.0, 0.7, 0.3], &[0.9, 0.5], &mut fused)?;
/// // c = [1, 0.4], w = [0.9, 0.2]
/// assert!((fused[1] - (0.9 * 1.0 + 0.2 * 0.3) / 1.1).abs() < 1e-12);
/// # Ok::<(), robodiag_fusion::CombineError>(())
/// ```
///
/// # Errors
///
/// [`CombineError::NoEvidence`] without models or classes, [`CombineError::BadEvidenceLength`] when
/// `per_model` is not `reliabilities.len() × out.len()`, [`CombineError::InvalidEvidence`] for a
/// reliability outside [0, 1] (or NaN) or a negative or non-finite probability.
pub fn vote_probabilities(
    per_model: &[f64],
    reliabilities: &[f64],
    out: &mut [f64],
) -> Result<(), CombineError> {
    let k = out.len();
    let n = reliabilities.len();
    if n == 0 || k == 0 {
        return Err(CombineError::NoEvidence);
    }
    if per_model.len() != n * k {
        return Err(CombineError::BadEvidenceLength {
            width: k,
            got: per_model.len(),
        });
    }
    for (index, (row, &r)) in per_model.chunks_exact(k).zip(reliabilities).enumerate() {
        if let Err(source) = crate::mass::check_reliability(r) {
            return Err(CombineError::InvalidEvidence { index, source });
        }
        if let Some((class, &value)) = row
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite() || **v < 0.0)
        {
            return Err(CombineError::InvalidEvidence {
                index,
                source: MassError::BadProbability {
                    index: class,
                    value,
                },
            });
        }
    }
    let (mut total_rc, mut total_r) = (0.0, 0.0);
    for (row, &r) in per_model.chunks_exact(k).zip(reliabilities) {
        total_rc += r * voting_confidence(row);
        total_r += r;
    }
    let mode = voting_mode(total_rc, total_r);
    out.fill(0.0);
    let mut total = 0.0;
    for (row, &r) in per_model.chunks_exact(k).zip(reliabilities) {
        let w = match mode {
            0 => r * voting_confidence(row),
            1 => r,
            _ => 1.0,
        };
        total += w;
        for (o, &p) in out.iter_mut().zip(row) {
            *o += w * p;
        }
    }
    for o in out.iter_mut() {
        *o /= total;
    }
    Ok(())
}

/// The voting rule on mass functions (see the module docs): the fused mass and the normalised weights.
fn vote(evidences: &[MassFunction]) -> (MassFunction, Vec<f64>) {
    let k = evidences[0].frame_len();
    let theta = evidences[0].theta();
    let committed: Vec<f64> = evidences.iter().map(|m| 1.0 - m.mass(theta)).collect();
    // Confidence from the pignistic maximum of the committed part: BetP of m̃ is BetP of m without Θ's
    // share, divided by r.
    let conf: Vec<f64> = evidences
        .iter()
        .zip(&committed)
        .map(|(m, &r)| {
            if r <= 0.0 {
                return 0.0;
            }
            let theta_share = m.mass(theta) / k as f64;
            let max = (0..k)
                .map(|i| (m.pignistic(i) - theta_share) / r)
                .fold(0.0, f64::max);
            confidence_of_max(max, k)
        })
        .collect();
    let total_rc: f64 = committed.iter().zip(&conf).map(|(r, c)| r * c).sum();
    let total_r: f64 = committed.iter().sum();
    let mode = voting_mode(total_rc, total_r);
    let raw: Vec<f64> = committed
        .iter()
        .zip(&conf)
        .map(|(&r, &c)| match mode {
            0 => r * c,
            1 => r,
            _ => 1.0,
        })
        .collect();
    let weights = normalise_supports(raw);
    let mut acc = Acc::new();
    for ((m, &w), &r) in evidences.iter().zip(&weights).zip(&committed) {
        if w == 0.0 {
            continue;
        }
        for &(s, x) in m.focal_elements() {
            if r > 0.0 {
                if s != theta {
                    *acc.entry(s).or_insert(0.0) += w * x / r;
                }
            } else {
                *acc.entry(s).or_insert(0.0) += w * x;
            }
        }
    }
    (
        MassFunction::from_parts(k, acc.into_iter().collect()),
        weights,
    )
}

/// Combines `evidences` with `rule` (allocates) within the default [`CombineLimits`]. See the module
/// docs for each rule and the conflict.
///
/// # Errors
///
/// [`CombineError::NoEvidence`], [`CombineError::FrameMismatch`], [`CombineError::Pcr5Sources`],
/// [`CombineError::TotalConflict`] (Dempster only in practice: the averaging rules combine a mass function
/// with itself, which cannot be in total conflict), and the limits' errors (see [`combine_with`]).
pub fn combine(rule: Rule, evidences: &[MassFunction]) -> Result<Fusion, CombineError> {
    combine_with(rule, evidences, &CombineLimits::default())
}

/// [`combine`] within `limits`: the sizes are checked first and every part of the work is charged
/// against [`CombineLimits::max_cost`] before it is done, so a call ends promptly whatever its input.
///
/// ```
/// use robodiag_fusion::{combine_with, CombineError, CombineLimits, FocalSet, MassFunction, Rule};
/// let m = MassFunction::new(3, [(FocalSet::singleton(0), 0.6), (FocalSet::theta(3), 0.4)])?;
/// let tight = CombineLimits { max_evidences: 2, ..CombineLimits::default() };
/// let err = combine_with(Rule::Dempster, &[m.clone(), m.clone(), m], &tight).unwrap_err();
/// assert_eq!(err, CombineError::EvidenceLimit { max: 2, got: 3 });
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// # Errors
///
/// As [`combine`]; [`CombineError::EvidenceLimit`], [`CombineError::FocalLimit`] and
/// [`CombineError::CostExceeded`] for the limits.
pub fn combine_with(
    rule: Rule,
    evidences: &[MassFunction],
    limits: &CombineLimits,
) -> Result<Fusion, CombineError> {
    limits.check_sizes(evidences)?;
    let refs: Vec<&MassFunction> = evidences.iter().collect();
    check_frames(&refs)?;
    let n = evidences.len();
    let mut budget = Budget::new(limits, rule);
    budget.charge(pair_products(evidences), "evidence conflict")?;
    let conflict = evidence_conflict(evidences);
    let (mass, weights) = match rule {
        Rule::Dempster => {
            let mut acc = evidences[0].clone();
            for (index, m) in evidences.iter().enumerate().skip(1) {
                acc = dempster_step_within(&acc, m, index, &mut budget)?.0;
            }
            (acc, None)
        }
        Rule::Yager => (yager(evidences, &mut budget)?, None),
        Rule::Pcr5 => {
            if n != 2 {
                return Err(CombineError::Pcr5Sources { got: n });
            }
            budget.charge(
                2 * step_cost(
                    evidences[0].focal_elements().len(),
                    evidences[1].focal_elements().len(),
                ),
                "PCR5 redistribution",
            )?;
            (pcr5(&evidences[0], &evidences[1]), None)
        }
        Rule::Murphy | Rule::Deng | Rule::Improved => {
            let weights = match rule {
                Rule::Murphy => vec![1.0 / n as f64; n],
                Rule::Deng => {
                    let mut cost: u128 = 0;
                    for (i, a) in evidences.iter().enumerate() {
                        for b in &evidences[i + 1..] {
                            let u = (a.focal_elements().len() + b.focal_elements().len()) as u128;
                            cost = cost.saturating_add(u * u);
                        }
                    }
                    budget.charge(cost, "Jousselme distances")?;
                    deng_weights(evidences)
                }
                _ => {
                    // The mean costs one pass over every focal element; its own focal count then
                    // bounds each distance.
                    let total: u128 = evidences
                        .iter()
                        .map(|m| m.focal_elements().len() as u128)
                        .sum();
                    budget.charge(total, "mean evidence")?;
                    let mean = mean_evidence(evidences);
                    let f_mean = mean.focal_elements().len() as u128;
                    let cost = evidences
                        .iter()
                        .map(|m| {
                            let u = m.focal_elements().len() as u128 + f_mean;
                            u * u
                        })
                        .fold(0u128, u128::saturating_add);
                    budget.charge(cost, "Jousselme distances")?;
                    improved_weights_to(evidences, &mean)
                }
            };
            let avg = weighted_average(evidences, &weights);
            (self_combine(&avg, n - 1, &mut budget)?, Some(weights))
        }
        Rule::Voting => {
            let (mass, weights) = vote(evidences);
            (mass, Some(weights))
        }
    };
    Ok(Fusion {
        mass,
        conflict,
        weights,
        rule,
    })
}

/// Picks the rule by conflict: Dempster's when the evidence conflict is below `threshold`, the improved
/// rule otherwise (and also when Dempster's rule meets total conflict in a sequential step, which can
/// happen with low pairwise conflict, e.g. {A,B}, {B,C}, {A,C}). [`Fusion::rule`] says which was used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoCombiner {
    threshold: f64,
}

impl AutoCombiner {
    /// A combiner switching at `threshold` (the paper's "high conflict" level; bundles carry it as
    /// `fusion.conflict_threshold`).
    ///
    /// # Errors
    ///
    /// [`CombineError::BadThreshold`] outside [0, 1] or NaN.
    pub fn new(threshold: f64) -> Result<AutoCombiner, CombineError> {
        if (0.0..=1.0).contains(&threshold) {
            Ok(AutoCombiner { threshold })
        } else {
            Err(CombineError::BadThreshold { threshold })
        }
    }

    /// The threshold.
    #[must_use]
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The rule this combiner uses for an evidence conflict `conflict`.
    #[must_use]
    pub fn pick(&self, conflict: f64) -> Rule {
        if conflict < self.threshold {
            Rule::Dempster
        } else {
            Rule::Improved
        }
    }

    /// Combines `evidences` with the rule picked by their conflict (allocates).
    ///
    /// # Errors
    ///
    /// [`CombineError::NoEvidence`], [`CombineError::FrameMismatch`].
    pub fn combine(&self, evidences: &[MassFunction]) -> Result<Fusion, CombineError> {
        self.combine_with(evidences, &CombineLimits::default())
    }

    /// [`AutoCombiner::combine`] within `limits` (see [`combine_with`]).
    ///
    /// # Errors
    ///
    /// [`CombineError::NoEvidence`], [`CombineError::FrameMismatch`], and the limits' errors.
    pub fn combine_with(
        &self,
        evidences: &[MassFunction],
        limits: &CombineLimits,
    ) -> Result<Fusion, CombineError> {
        limits.check_sizes(evidences)?;
        let refs: Vec<&MassFunction> = evidences.iter().collect();
        check_frames(&refs)?;
        Budget::new(limits, Rule::Dempster)
            .charge(pair_products(evidences), "evidence conflict")?;
        let rule = self.pick(evidence_conflict(evidences));
        match combine_with(rule, evidences, limits) {
            Err(CombineError::TotalConflict { .. }) if rule == Rule::Dempster => {
                combine_with(Rule::Improved, evidences, limits)
            }
            other => other,
        }
    }
}

#[cfg(test)]
mod voting_tests {
    use super::*;

    /// Classifier evidence discounted by its reliability, fused by the voting rule, gives the voting
    /// formula on the undiscounted probabilities.
    #[test]
    fn voting_on_discounted_evidence_is_the_probability_vote() {
        let probs = [
            [0.7, 0.2, 0.1],
            [0.1, 0.8, 0.1],
            [1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0],
        ];
        let rel = [0.9, 0.6, 0.8];
        let evs: Vec<MassFunction> = probs
            .iter()
            .zip(rel)
            .map(|(p, r)| MassFunction::from_probabilities(p, r).unwrap())
            .collect();
        let f = combine(Rule::Voting, &evs).unwrap();
        let flat: Vec<f64> = probs.iter().flatten().copied().collect();
        let mut want = [0.0; 3];
        vote_probabilities(&flat, &rel, &mut want).unwrap();
        // By hand: c = [(3·0.7 − 1)/2, (3·0.8 − 1)/2, 0] = [0.55, 0.7, 0]; w = [0.495, 0.42, 0].
        let w = [0.9 * 0.55, 0.6 * 0.7];
        let by_hand = (w[0] * 0.7 + w[1] * 0.1) / (w[0] + w[1]);
        assert!(
            (want[0] - by_hand).abs() < 1e-12,
            "{} vs {by_hand}",
            want[0]
        );
        for (c, &p) in want.iter().enumerate() {
            let got = f.mass.mass(FocalSet::singleton(c));
            assert!((got - p).abs() < 1e-12, "class {c}: {got} vs {p}");
        }
        assert_eq!(f.mass.mass(evs[0].theta()), 0.0);
        let weights = f.weights.unwrap();
        assert!((weights[0] - w[0] / (w[0] + w[1])).abs() < 1e-12);
        assert_eq!(weights[2], 0.0);
    }

    #[test]
    fn voting_falls_back_to_reliabilities_then_to_the_vacuous_mass() {
        let uniform = [0.5, 0.5];
        let evs = [
            MassFunction::from_probabilities(&uniform, 0.8).unwrap(),
            MassFunction::from_probabilities(&uniform, 0.2).unwrap(),
        ];
        let f = combine(Rule::Voting, &evs).unwrap();
        let w = f.weights.unwrap();
        assert!(
            (w[0] - 0.8).abs() < 1e-12 && (w[1] - 0.2).abs() < 1e-12,
            "{w:?}"
        );
        assert!((f.mass.mass(FocalSet::singleton(0)) - 0.5).abs() < 1e-12);
        let vacuous = MassFunction::from_probabilities(&[1.0, 0.0], 0.0).unwrap();
        let f = combine(Rule::Voting, &[vacuous.clone(), vacuous]).unwrap();
        assert_eq!(f.mass.mass(FocalSet::theta(2)), 1.0);
        let mut out = [0.0; 2];
        assert!(matches!(
            vote_probabilities(&[0.5, 0.5], &[1.5], &mut out),
            Err(CombineError::InvalidEvidence { index: 0, .. })
        ));
        assert!(matches!(
            vote_probabilities(&[0.5, 0.5, 0.5], &[1.0], &mut out),
            Err(CombineError::BadEvidenceLength { .. })
        ));
        assert_eq!("voting".parse::<Rule>(), Ok(Rule::Voting));
        assert_eq!(Rule::from_code(6), Some(Rule::Voting));
    }
}
