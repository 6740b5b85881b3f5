//! The planned, allocation-free combiner for a fixed frame and fixed focal sets.
//!
//! The engine's common case is evidence from classifiers: masses on the singletons and Θ over at most 16
//! classes, 3–10 evidences per verdict. A [`FusionPlan`] fixes the focal sets once (closed under
//! intersection, Θ always included), precomputes the intersection table and Jousselme's matrix, and
//! represents each mass function as a dense row of `plan.width()` masses in the order of
//! [`FusionPlan::sets`]. [`FusionPlan::process_combine`] takes a flat buffer of rows, a
//! [`FusionWorkspace`] made once by [`FusionPlan::workspace`] and an output row, and allocates nothing.
//! It gives the same results as [`crate::combine()`] (tested), including the conflict and the weights.
//!
//! [`EvidenceHistory`] keeps the last W rows of a sensor (temporal fusion) in a fixed buffer; the same
//! type serves as a batch of evidences across sensors and models (`clear`, then `push`). All rules here
//! are symmetric in their sources, so the storage order of the rows does not matter.
//!
//! ```
//! use robodiag_fusion::{Decision, DecisionOptions, FusionPlan, Rule};
//!
//! let plan = FusionPlan::singletons_and_theta(3)?;
//! let mut ws = plan.workspace(5);
//! let mut history = plan.history(5)?;
//! let mut row = vec![0.0; plan.width()];
//! for probs in [[0.7, 0.2, 0.1], [0.6, 0.3, 0.1], [0.1, 0.8, 0.1]] {
//!     plan.evidence_from_probabilities(&probs, 0.9, &mut row)?;
//!     history.push(&row)?;
//! }
//! let mut fused = vec![0.0; plan.width()];
//! let summary = plan.process_combine(Rule::Improved, history.evidences(), &mut ws, &mut fused)?;
//! assert_eq!(summary.rule, Rule::Improved);
//! assert_eq!(ws.weights().len(), 3);
//! let verdict = plan.decide(&fused, &DecisionOptions::default());
//! assert_eq!(verdict.class(), Some(0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::combine::{
    AutoCombiner, CombineError, Rule, TOTAL_CONFLICT_EPS, confidence_of_max, voting_mode,
};
use crate::decision::{ClassStats, Decision, DecisionOptions, decide_with};
use crate::frame::{FocalSet, MAX_HYPOTHESES};
use crate::mass::{
    DEFAULT_TOLERANCE, MassError, MassFunction, check_probabilities, check_reliability,
};

/// The most focal sets (after closure under intersection) a plan accepts.
pub const MAX_PLAN_SETS: usize = 256;

const NONE: u16 = u16::MAX;

/// Errors building a [`FusionPlan`] or converting to and from its dense rows.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// Frame size 0 or above 64.
    #[error("frame size must be 1..={max}, got {got}")]
    BadFrameSize {
        /// [`MAX_HYPOTHESES`].
        max: usize,
        /// The size given.
        got: usize,
    },
    /// A focal set is ∅ or outside the frame.
    #[error("focal set {set:?} is empty or not a subset of a frame of {frame_len} hypotheses")]
    BadSet {
        /// The set.
        set: FocalSet,
        /// The frame size.
        frame_len: usize,
    },
    /// The closure under intersection is too large for a dense plan.
    #[error("the focal sets' closure under intersection exceeds {max} sets")]
    TooManySets {
        /// [`MAX_PLAN_SETS`].
        max: usize,
    },
    /// A mass function has a focal set the plan does not have.
    #[error("focal set {set:?} is not one of the plan's sets")]
    NotInPlan {
        /// The set.
        set: FocalSet,
    },
    /// Frame sizes differ.
    #[error("mass function is over {got} hypotheses, the plan over {expected}")]
    FrameMismatch {
        /// The plan's.
        expected: usize,
        /// The mass function's.
        got: usize,
    },
    /// A history with zero capacity.
    #[error("an evidence history needs capacity of at least 1, got 0")]
    ZeroCapacity,
    /// A dense row of the wrong length.
    #[error("dense row has {got} values, expected {expected} (the plan's width)")]
    BadRowLength {
        /// `plan.width()`.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// A dense row that is not a valid mass function.
    #[error("dense row is not a valid mass function: {source}")]
    InvalidRow {
        /// What is wrong with it.
        source: MassError,
    },
}

/// Errors building a dense evidence row from class probabilities.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvidenceError {
    /// The probabilities or the reliability are invalid.
    #[error(transparent)]
    Mass(#[from] MassError),
    /// The number of probabilities is not the plan's frame size.
    #[error("{got} class probabilities, expected {expected} (the plan's frame)")]
    BadLength {
        /// The plan's frame size.
        expected: usize,
        /// The count given.
        got: usize,
    },
    /// The output row is not `plan.width()` long.
    #[error("output row has {got} values, expected {expected}")]
    BadOutputLength {
        /// `plan.width()`.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// The plan has no singleton for a class.
    #[error("the plan has no singleton focal set for class {class}")]
    MissingSingleton {
        /// The class.
        class: usize,
    },
}

/// Errors pushing a row into an [`EvidenceHistory`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("evidence row has {got} values, expected {expected}")]
pub struct HistoryError {
    /// The history's row width.
    pub expected: usize,
    /// The row given.
    pub got: usize,
}

/// What [`FusionPlan::process_combine`] reports besides the fused row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedFusion {
    /// The rule used (for [`FusionPlan::process_auto`], the one picked).
    pub rule: Rule,
    /// The evidence conflict: the largest pairwise Dempster K among the sources.
    pub conflict: f64,
    /// How many evidences were fused.
    pub evidences: usize,
}

/// A fixed frame and fixed focal sets with their precomputed tables; see the module docs.
#[derive(Debug, Clone)]
pub struct FusionPlan {
    frame_len: usize,
    sets: Vec<FocalSet>,
    /// `inter[i * w + j]`: the index of `sets[i] ∩ sets[j]`, or `NONE` for ∅.
    inter: Vec<u16>,
    /// The same table by rows, sparse: row `i`'s pairs `(j, index of sets[i] ∩ sets[j])` with a
    /// non-empty intersection are `meets[meet_at[i]..meet_at[i + 1]]`, by increasing `j`.
    meets: Vec<(u16, u16)>,
    meet_at: Vec<u32>,
    /// Row `i`'s `j` with `sets[i] ∩ sets[j] = ∅`: `misses[miss_at[i]..miss_at[i + 1]]`, increasing.
    misses: Vec<u16>,
    miss_at: Vec<u32>,
    /// Jousselme's matrix `|A ∩ B| / |A ∪ B|`, row-major.
    jac: Vec<f64>,
    /// `1 / |A|`.
    inv_card: Vec<f64>,
    theta: usize,
    singleton: Vec<u16>,
}

/// The scratch and weights of one [`FusionPlan`] for up to `max_evidences` evidences, made once by
/// [`FusionPlan::workspace`] (allocates) and reused by every hot call.
#[derive(Debug, Clone)]
pub struct FusionWorkspace {
    width: usize,
    max_evidences: usize,
    scratch: Vec<f64>,
    weights: Vec<f64>,
    n_weights: usize,
    /// `max_evidences × width`: each row's sums over the sets that miss each set (the conflict).
    miss_sums: Vec<f64>,
}

impl FusionWorkspace {
    /// The credibility weights of the last combination (uniform for Murphy), one per evidence; empty
    /// for rules without weights.
    #[must_use]
    pub fn weights(&self) -> &[f64] {
        &self.weights[..self.n_weights]
    }

    /// The most evidences this workspace takes.
    #[must_use]
    pub fn max_evidences(&self) -> usize {
        self.max_evidences
    }

    #[cfg(test)]
    pub(crate) fn fill_scratch(&mut self, value: f64) {
        self.scratch.fill(value);
        self.weights.fill(value);
        self.miss_sums.fill(value);
    }
}

impl FusionPlan {
    /// A plan over `frame_len` hypotheses with the given focal sets, closed under intersection, with Θ
    /// added (allocates).
    ///
    /// # Errors
    ///
    /// [`PlanError::BadFrameSize`], [`PlanError::BadSet`] (∅ or outside the frame),
    /// [`PlanError::TooManySets`].
    pub fn new(frame_len: usize, focal_sets: &[FocalSet]) -> Result<FusionPlan, PlanError> {
        if frame_len == 0 || frame_len > MAX_HYPOTHESES {
            return Err(PlanError::BadFrameSize {
                max: MAX_HYPOTHESES,
                got: frame_len,
            });
        }
        let theta = FocalSet::theta(frame_len);
        let mut sets = vec![theta];
        for &s in focal_sets {
            if s.is_empty() || !s.is_subset_of(theta) {
                return Err(PlanError::BadSet { set: s, frame_len });
            }
            if !sets.contains(&s) {
                sets.push(s);
            }
        }
        // Close under intersection.
        let mut i = 0;
        while i < sets.len() {
            for j in 0..i {
                let c = sets[i].intersection(sets[j]);
                if !c.is_empty() && !sets.contains(&c) {
                    sets.push(c);
                    if sets.len() > MAX_PLAN_SETS {
                        return Err(PlanError::TooManySets { max: MAX_PLAN_SETS });
                    }
                }
            }
            i += 1;
        }
        sets.sort_by_key(|s| (s.len(), s.bits()));
        let w = sets.len();
        let mut inter = vec![NONE; w * w];
        let mut jac = vec![0.0; w * w];
        for (i, &a) in sets.iter().enumerate() {
            for (j, &b) in sets.iter().enumerate() {
                let c = a.intersection(b);
                if !c.is_empty() {
                    let k = sets.iter().position(|&s| s == c).unwrap_or(usize::MAX);
                    debug_assert!(k < w);
                    inter[i * w + j] = u16::try_from(k).unwrap_or(NONE);
                }
                jac[i * w + j] = a.jaccard(b);
            }
        }
        let (mut meets, mut meet_at, mut misses, mut miss_at) =
            (Vec::new(), vec![0u32], Vec::new(), vec![0u32]);
        for row in inter.chunks_exact(w) {
            for (j, &idx) in row.iter().enumerate() {
                // w ≤ MAX_PLAN_SETS, so every index fits in u16 and every count in u32.
                let j = u16::try_from(j).unwrap_or(NONE);
                if idx == NONE {
                    misses.push(j);
                } else {
                    meets.push((j, idx));
                }
            }
            meet_at.push(u32::try_from(meets.len()).unwrap_or(u32::MAX));
            miss_at.push(u32::try_from(misses.len()).unwrap_or(u32::MAX));
        }
        let inv_card = sets.iter().map(|s| 1.0 / f64::from(s.len())).collect();
        let theta_idx = sets.iter().position(|&s| s == theta).unwrap_or(0);
        let singleton = (0..frame_len)
            .map(|c| {
                sets.iter()
                    .position(|&s| s == FocalSet::singleton(c))
                    .and_then(|k| u16::try_from(k).ok())
                    .unwrap_or(NONE)
            })
            .collect();
        Ok(FusionPlan {
            frame_len,
            sets,
            inter,
            meets,
            meet_at,
            misses,
            miss_at,
            jac,
            inv_card,
            theta: theta_idx,
            singleton,
        })
    }

    /// The engine's common plan: the `n_classes` singletons and Θ (allocates). Row layout: classes
    /// `0..n` at indices `0..n`, Θ last (for `n_classes` > 1).
    ///
    /// # Errors
    ///
    /// [`PlanError::BadFrameSize`].
    pub fn singletons_and_theta(n_classes: usize) -> Result<FusionPlan, PlanError> {
        if n_classes == 0 || n_classes > MAX_HYPOTHESES {
            return Err(PlanError::BadFrameSize {
                max: MAX_HYPOTHESES,
                got: n_classes,
            });
        }
        let singles: Vec<FocalSet> = (0..n_classes).map(FocalSet::singleton).collect();
        FusionPlan::new(n_classes, &singles)
    }

    /// The frame size.
    #[must_use]
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }

    /// The dense row width (number of focal sets).
    #[must_use]
    pub fn width(&self) -> usize {
        self.sets.len()
    }

    /// The focal sets in row order (by size, then bits).
    #[must_use]
    pub fn sets(&self) -> &[FocalSet] {
        &self.sets
    }

    /// The row index of Θ.
    #[must_use]
    pub fn theta_index(&self) -> usize {
        self.theta
    }

    /// The number of `f64` scratch values a workspace for `max_evidences` holds (besides its weights).
    #[must_use]
    pub fn scratch_len(&self, max_evidences: usize) -> usize {
        3 * self.width() + max_evidences
    }

    /// A workspace for up to `max_evidences` evidences (allocates, once).
    #[must_use]
    pub fn workspace(&self, max_evidences: usize) -> FusionWorkspace {
        let max_evidences = max_evidences.max(1);
        FusionWorkspace {
            width: self.width(),
            max_evidences,
            scratch: vec![0.0; self.scratch_len(max_evidences)],
            weights: vec![0.0; max_evidences],
            n_weights: 0,
            miss_sums: vec![0.0; max_evidences * self.width()],
        }
    }

    /// An empty history of the last `capacity` evidence rows (allocates, once).
    ///
    /// # Errors
    ///
    /// [`PlanError::ZeroCapacity`].
    pub fn history(&self, capacity: usize) -> Result<EvidenceHistory, PlanError> {
        EvidenceHistory::new(self.width(), capacity)
    }

    /// Writes a mass function as a dense row.
    ///
    /// # Errors
    ///
    /// [`PlanError::FrameMismatch`], [`PlanError::BadRowLength`] (`out` not `width()` long),
    /// [`PlanError::NotInPlan`].
    pub fn to_dense(&self, m: &MassFunction, out: &mut [f64]) -> Result<(), PlanError> {
        if m.frame_len() != self.frame_len {
            return Err(PlanError::FrameMismatch {
                expected: self.frame_len,
                got: m.frame_len(),
            });
        }
        if out.len() != self.width() {
            return Err(PlanError::BadRowLength {
                expected: self.width(),
                got: out.len(),
            });
        }
        out.fill(0.0);
        for &(s, x) in m.focal_elements() {
            let Some(k) = self.sets.iter().position(|&p| p == s) else {
                return Err(PlanError::NotInPlan { set: s });
            };
            out[k] = x;
        }
        Ok(())
    }

    /// Reads a dense row back as a mass function (allocates).
    ///
    /// # Errors
    ///
    /// [`PlanError::BadRowLength`], [`PlanError::InvalidRow`].
    pub fn to_mass(&self, row: &[f64]) -> Result<MassFunction, PlanError> {
        if row.len() != self.width() {
            return Err(PlanError::BadRowLength {
                expected: self.width(),
                got: row.len(),
            });
        }
        MassFunction::new(
            self.frame_len,
            self.sets.iter().copied().zip(row.iter().copied()),
        )
        .map_err(|source| PlanError::InvalidRow { source })
    }

    /// Evidence from a classifier as a dense row: `m({i}) = reliability · p_i`, `m(Θ) = 1 − reliability`
    /// (no allocation). Probabilities summing to 1 within [`DEFAULT_TOLERANCE`] are rescaled.
    ///
    /// # Errors
    ///
    /// [`EvidenceError::BadLength`], [`EvidenceError::BadOutputLength`],
    /// [`EvidenceError::MissingSingleton`], [`EvidenceError::Mass`] for bad probabilities or reliability.
    pub fn evidence_from_probabilities(
        &self,
        probabilities: &[f64],
        reliability: f64,
        out: &mut [f64],
    ) -> Result<(), EvidenceError> {
        if probabilities.len() != self.frame_len {
            return Err(EvidenceError::BadLength {
                expected: self.frame_len,
                got: probabilities.len(),
            });
        }
        if out.len() != self.width() {
            return Err(EvidenceError::BadOutputLength {
                expected: self.width(),
                got: out.len(),
            });
        }
        if let Some(class) = self.singleton.iter().position(|&k| k == NONE) {
            return Err(EvidenceError::MissingSingleton { class });
        }
        let sum = check_probabilities(probabilities)?;
        check_reliability(reliability)?;
        out.fill(0.0);
        let scale = reliability / sum;
        for (&k, &p) in self.singleton.iter().zip(probabilities) {
            out[usize::from(k)] = p * scale;
        }
        if self.frame_len > 1 {
            out[self.theta] += 1.0 - reliability;
        } else {
            out[self.theta] = 1.0;
        }
        Ok(())
    }

    /// Shafer discounting of a dense row in place (no allocation).
    ///
    /// # Errors
    ///
    /// [`MassError::BadReliability`].
    pub fn discount_in_place(&self, row: &mut [f64], reliability: f64) -> Result<(), MassError> {
        check_reliability(reliability)?;
        for x in row.iter_mut() {
            *x *= reliability;
        }
        if let Some(t) = row.get_mut(self.theta) {
            *t += 1.0 - reliability;
        }
        Ok(())
    }

    /// The decision rule on a dense row (no allocation). A row shorter than `width()` reads as 0 past
    /// its end.
    #[must_use]
    pub fn decide(&self, row: &[f64], opts: &DecisionOptions) -> Decision {
        let at = |k: usize| row.get(k).copied().unwrap_or(0.0);
        let uncertainty = if self.frame_len > 1 {
            at(self.theta)
        } else {
            0.0
        };
        decide_with(
            self.frame_len,
            |c| {
                let single = self.singleton[c];
                let belief = if single == NONE {
                    0.0
                } else {
                    at(usize::from(single))
                };
                let mut plausibility = 0.0;
                let mut pignistic = 0.0;
                for (k, s) in self.sets.iter().enumerate() {
                    if s.contains(c) {
                        let x = at(k);
                        plausibility += x;
                        pignistic += x * self.inv_card[k];
                    }
                }
                ClassStats {
                    belief,
                    plausibility,
                    pignistic,
                }
            },
            uncertainty,
            opts,
        )
    }

    fn check_inputs(
        &self,
        evidences: &[f64],
        ws: &FusionWorkspace,
        out: &[f64],
    ) -> Result<usize, CombineError> {
        let w = self.width();
        if ws.width != w {
            return Err(CombineError::BadOutputLength {
                expected: w,
                got: ws.width,
            });
        }
        if out.len() != w {
            return Err(CombineError::BadOutputLength {
                expected: w,
                got: out.len(),
            });
        }
        if !evidences.len().is_multiple_of(w) {
            return Err(CombineError::BadEvidenceLength {
                width: w,
                got: evidences.len(),
            });
        }
        let n = evidences.len() / w;
        if n == 0 {
            return Err(CombineError::NoEvidence);
        }
        if n > ws.max_evidences {
            return Err(CombineError::TooManyEvidences {
                max: ws.max_evidences,
                got: n,
            });
        }
        for (index, row) in evidences.chunks_exact(w).enumerate() {
            let mut sum = 0.0;
            for (k, &x) in row.iter().enumerate() {
                let set = self.sets[k];
                if !x.is_finite() {
                    return Err(CombineError::InvalidEvidence {
                        index,
                        source: MassError::NotFinite { set, mass: x },
                    });
                }
                if x < 0.0 {
                    return Err(CombineError::InvalidEvidence {
                        index,
                        source: MassError::Negative { set, mass: x },
                    });
                }
                sum += x;
            }
            if (sum - 1.0).abs() > DEFAULT_TOLERANCE {
                return Err(CombineError::InvalidEvidence {
                    index,
                    source: MassError::BadSum {
                        sum,
                        tolerance: DEFAULT_TOLERANCE,
                    },
                });
            }
        }
        Ok(n)
    }

    /// Unnormalised conjunctive combination `out = a ∩ b`; returns the conflict K.
    #[inline]
    fn conjunctive(&self, a: &[f64], b: &[f64], out: &mut [f64]) -> f64 {
        self.conjunctive_kept(a, b, out);
        let mut k = 0.0;
        for (i, &x) in a.iter().enumerate() {
            if x == 0.0 {
                continue;
            }
            for &j in self.misses(i) {
                k += x * b[usize::from(j)];
            }
        }
        k
    }

    /// The pairs with a non-empty intersection `i`, in the dense loop's order.
    #[inline]
    fn meets(&self, i: usize) -> &[(u16, u16)] {
        &self.meets[self.meet_at[i] as usize..self.meet_at[i + 1] as usize]
    }

    /// The `j` whose set misses set `i`, increasing.
    #[inline]
    fn misses(&self, i: usize) -> &[u16] {
        &self.misses[self.miss_at[i] as usize..self.miss_at[i + 1] as usize]
    }

    /// The unnormalised conjunctive combination of `a` and `b` into `out` without the mass of ∅: each
    /// set's products summed in the order of the dense table's rows (so the same sums, to the bit), over
    /// the pairs that meet only.
    #[inline]
    fn conjunctive_kept(&self, a: &[f64], b: &[f64], out: &mut [f64]) {
        debug_assert!(a.len() == self.width() && b.len() == self.width());
        debug_assert!(out.len() == self.width());
        out.fill(0.0);
        for (i, &x) in a.iter().enumerate() {
            if x == 0.0 {
                continue;
            }
            for &(j, idx) in self.meets(i) {
                out[usize::from(idx)] += x * b[usize::from(j)];
            }
        }
    }

    /// Dempster step `acc ← normalise(acc ∩ b)` using `tmp`.
    #[inline]
    fn dempster_into(
        &self,
        acc: &mut [f64],
        b: &[f64],
        tmp: &mut [f64],
        index: usize,
    ) -> Result<(), CombineError> {
        self.conjunctive_kept(acc, b, tmp);
        let norm: f64 = tmp.iter().sum();
        if norm <= TOTAL_CONFLICT_EPS {
            return Err(CombineError::TotalConflict { index });
        }
        let inv = 1.0 / norm;
        for (a, &t) in acc.iter_mut().zip(tmp.iter()) {
            *a = t * inv;
        }
        Ok(())
    }

    /// Jousselme distance using `diff` as scratch.
    #[inline]
    fn jousselme(&self, a: &[f64], b: &[f64], diff: &mut [f64]) -> f64 {
        let w = self.width();
        for ((d, &x), &y) in diff.iter_mut().zip(a).zip(b) {
            *d = x - y;
        }
        let mut q = 0.0;
        for (i, &di) in diff.iter().enumerate() {
            if di == 0.0 {
                continue;
            }
            let row = &self.jac[i * w..(i + 1) * w];
            let mut s = 0.0;
            for (&j, &dj) in row.iter().zip(diff.iter()) {
                s += j * dj;
            }
            q += di * s;
        }
        (0.5 * q).max(0.0).sqrt().min(1.0)
    }

    /// `max_c Σ_{A ∋ c, A ≠ Θ} m(A) / |A|`: the largest pignistic probability of the row's committed part
    /// (not yet divided by `1 − m(Θ)`).
    fn committed_pignistic_max(&self, row: &[f64]) -> f64 {
        let mut max: f64 = 0.0;
        for c in 0..self.frame_len {
            let mut p = 0.0;
            for (j, (&x, set)) in row.iter().zip(&self.sets).enumerate() {
                if j != self.theta && x != 0.0 && set.contains(c) {
                    p += x * self.inv_card[j];
                }
            }
            max = max.max(p);
        }
        max
    }

    /// The largest conflict between two of the `n` rows: the mass their conjunctive combination gives
    /// ∅, `K(a, b) = Σ_s a(s) Σ_{t ∩ s = ∅} b(t)`. The inner sums of each row `b` are taken once into
    /// `miss_sums` (`n × width()`), in the order of the dense table's rows, so every pair's `K` is the
    /// same to the bit as summing it pair by pair.
    fn evidence_conflict(&self, evidences: &[f64], miss_sums: &mut [f64]) -> f64 {
        let w = self.width();
        let n = evidences.len() / w;
        for (b, sums) in evidences
            .chunks_exact(w)
            .zip(miss_sums.chunks_exact_mut(w))
            .skip(1)
        {
            for (s, o) in sums.iter_mut().enumerate() {
                let mut t = 0.0;
                for &j in self.misses(s) {
                    t += b[usize::from(j)];
                }
                *o = t;
            }
        }
        let mut k: f64 = 0.0;
        for i in 0..n {
            let a = &evidences[i * w..(i + 1) * w];
            for j in i + 1..n {
                let sums = &miss_sums[j * w..(j + 1) * w];
                let mut kij = 0.0;
                for (&x, &m) in a.iter().zip(sums) {
                    if x != 0.0 {
                        kij += x * m;
                    }
                }
                k = k.max(kij);
            }
        }
        k
    }

    /// Combines the `n` rows of `evidences` (flat, `n × width()`) with `rule` into `out` (`width()` long),
    /// using `ws` for scratch and the weights (no allocation). Rows are validated (finite, non-negative,
    /// summing to 1 within [`DEFAULT_TOLERANCE`]); the output row sums to 1.
    ///
    /// # Errors
    ///
    /// [`CombineError::NoEvidence`], [`CombineError::BadEvidenceLength`],
    /// [`CombineError::BadOutputLength`] (also for a workspace of another plan),
    /// [`CombineError::TooManyEvidences`], [`CombineError::InvalidEvidence`],
    /// [`CombineError::Pcr5Sources`], [`CombineError::TotalConflict`].
    pub fn process_combine(
        &self,
        rule: Rule,
        evidences: &[f64],
        ws: &mut FusionWorkspace,
        out: &mut [f64],
    ) -> Result<PlannedFusion, CombineError> {
        let n = self.check_inputs(evidences, ws, out)?;
        let conflict = self.evidence_conflict(evidences, &mut ws.miss_sums);
        self.combine_checked(rule, evidences, n, ws, out)?;
        Ok(PlannedFusion {
            rule,
            conflict,
            evidences: n,
        })
    }

    /// The conflict-picking combiner on dense rows: Dempster below the threshold, the improved rule at or
    /// above it (and when Dempster meets total conflict). No allocation.
    ///
    /// # Errors
    ///
    /// As [`FusionPlan::process_combine`], except [`CombineError::TotalConflict`] and
    /// [`CombineError::Pcr5Sources`].
    pub fn process_auto(
        &self,
        combiner: &AutoCombiner,
        evidences: &[f64],
        ws: &mut FusionWorkspace,
        out: &mut [f64],
    ) -> Result<PlannedFusion, CombineError> {
        let n = self.check_inputs(evidences, ws, out)?;
        let conflict = self.evidence_conflict(evidences, &mut ws.miss_sums);
        let mut rule = combiner.pick(conflict);
        if let Err(err) = self.combine_checked(rule, evidences, n, ws, out) {
            if rule == Rule::Dempster && matches!(err, CombineError::TotalConflict { .. }) {
                rule = Rule::Improved;
                self.combine_checked(rule, evidences, n, ws, out)?;
            } else {
                return Err(err);
            }
        }
        Ok(PlannedFusion {
            rule,
            conflict,
            evidences: n,
        })
    }

    fn combine_checked(
        &self,
        rule: Rule,
        evidences: &[f64],
        n: usize,
        ws: &mut FusionWorkspace,
        out: &mut [f64],
    ) -> Result<(), CombineError> {
        let w = self.width();
        let row = |i: usize| &evidences[i * w..(i + 1) * w];
        let (avg, rest) = ws.scratch.split_at_mut(w);
        let (tmp, rest) = rest.split_at_mut(w);
        let (diff, rest) = rest.split_at_mut(w);
        let support = &mut rest[..n];
        ws.n_weights = 0;
        match rule {
            Rule::Dempster => {
                out.copy_from_slice(row(0));
                for t in 1..n {
                    self.dempster_into(out, row(t), tmp, t)?;
                }
            }
            Rule::Yager => {
                out.copy_from_slice(row(0));
                let mut empty = 0.0;
                for t in 1..n {
                    empty += self.conjunctive(out, row(t), tmp);
                    out.copy_from_slice(tmp);
                }
                out[self.theta] += empty;
            }
            Rule::Pcr5 => {
                if n != 2 {
                    return Err(CombineError::Pcr5Sources { got: n });
                }
                let (a, b) = (row(0), row(1));
                self.conjunctive_kept(a, b, out);
                for (i, &x) in a.iter().enumerate() {
                    if x == 0.0 {
                        continue;
                    }
                    for (j, &y) in b.iter().enumerate() {
                        if self.inter[i * w + j] == NONE {
                            let s = x + y;
                            if s > 0.0 {
                                out[i] += x * x * y / s;
                                out[j] += y * y * x / s;
                            }
                        }
                    }
                }
            }
            Rule::Murphy | Rule::Deng | Rule::Improved => {
                let weights = &mut ws.weights[..n];
                match rule {
                    Rule::Murphy => weights.fill(1.0 / n as f64),
                    Rule::Deng => {
                        support.fill(0.0);
                        for i in 0..n {
                            for j in i + 1..n {
                                let sim = 1.0 - self.jousselme(row(i), row(j), diff);
                                support[i] += sim;
                                support[j] += sim;
                            }
                        }
                        normalise_into(support, weights);
                    }
                    _ => {
                        avg.fill(0.0);
                        let inv_n = 1.0 / n as f64;
                        for i in 0..n {
                            for (a, &x) in avg.iter_mut().zip(row(i)) {
                                *a += x * inv_n;
                            }
                        }
                        for (i, s) in support.iter_mut().enumerate() {
                            *s = 1.0 - self.jousselme(row(i), avg, diff);
                        }
                        normalise_into(support, weights);
                    }
                }
                ws.n_weights = n;
                avg.fill(0.0);
                for (i, &wt) in weights.iter().enumerate() {
                    for (a, &x) in avg.iter_mut().zip(row(i)) {
                        *a += x * wt;
                    }
                }
                out.copy_from_slice(avg);
                for t in 1..n {
                    self.dempster_into(out, avg, tmp, t)?;
                }
            }
            Rule::Voting => {
                // support[i] = r_i = 1 − m_i(Θ); weights first hold r_i · c_i (see combine's docs).
                let weights = &mut ws.weights[..n];
                let (mut total_rc, mut total_r) = (0.0, 0.0);
                for i in 0..n {
                    let r = (1.0 - row(i)[self.theta]).max(0.0);
                    support[i] = r;
                    let c = if r > 0.0 {
                        confidence_of_max(self.committed_pignistic_max(row(i)) / r, self.frame_len)
                    } else {
                        0.0
                    };
                    weights[i] = r * c;
                    total_rc += r * c;
                    total_r += r;
                }
                match voting_mode(total_rc, total_r) {
                    0 => {}
                    1 => weights.copy_from_slice(support),
                    _ => weights.fill(1.0),
                }
                let total: f64 = weights.iter().sum();
                for wt in weights.iter_mut() {
                    *wt /= total;
                }
                ws.n_weights = n;
                out.fill(0.0);
                for (i, &wt) in weights.iter().enumerate() {
                    if wt == 0.0 {
                        continue;
                    }
                    let r = support[i];
                    for (j, (o, &x)) in out.iter_mut().zip(row(i)).enumerate() {
                        if r > 0.0 {
                            if j != self.theta {
                                *o += wt * x / r;
                            }
                        } else {
                            *o += wt * x;
                        }
                    }
                }
            }
        }
        let sum: f64 = out.iter().sum();
        if sum > 0.0 {
            let inv = 1.0 / sum;
            for x in out.iter_mut() {
                *x *= inv;
            }
        }
        Ok(())
    }
}

fn normalise_into(support: &[f64], weights: &mut [f64]) {
    let total: f64 = support.iter().sum();
    if total > 0.0 {
        for (w, &s) in weights.iter_mut().zip(support) {
            *w = s / total;
        }
    } else {
        weights.fill(1.0 / support.len() as f64);
    }
}

/// The last `capacity` evidence rows of one source (a fixed-capacity ring; the oldest is overwritten).
/// Also usable as a fixed-capacity batch (`clear`, then `push`).
#[derive(Debug, Clone)]
pub struct EvidenceHistory {
    width: usize,
    capacity: usize,
    data: Vec<f64>,
    len: usize,
    next: usize,
}

impl EvidenceHistory {
    /// An empty history of rows of `width` values (allocates, once).
    ///
    /// # Errors
    ///
    /// [`PlanError::ZeroCapacity`].
    pub fn new(width: usize, capacity: usize) -> Result<EvidenceHistory, PlanError> {
        if capacity == 0 {
            return Err(PlanError::ZeroCapacity);
        }
        Ok(EvidenceHistory {
            width,
            capacity,
            data: vec![0.0; width * capacity],
            len: 0,
            next: 0,
        })
    }

    /// Appends a row, overwriting the oldest when full (no allocation). The row is validated when
    /// combined, not here.
    ///
    /// # Errors
    ///
    /// [`HistoryError`] when `row` is not `width` long.
    pub fn push(&mut self, row: &[f64]) -> Result<(), HistoryError> {
        if row.len() != self.width {
            return Err(HistoryError {
                expected: self.width,
                got: row.len(),
            });
        }
        let start = self.next * self.width;
        self.data[start..start + self.width].copy_from_slice(row);
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        Ok(())
    }

    /// The rows held, flat (`len() × width`), in storage order — not time order once the ring has wrapped;
    /// every combination rule is symmetric in its sources, so this is what to pass to
    /// [`FusionPlan::process_combine`].
    #[must_use]
    pub fn evidences(&self) -> &[f64] {
        &self.data[..self.len * self.width]
    }

    /// The rows from oldest to newest.
    pub fn iter_oldest_first(&self) -> impl Iterator<Item = &[f64]> {
        let start = if self.len < self.capacity {
            0
        } else {
            self.next
        };
        (0..self.len).map(move |k| {
            let i = (start + k) % self.capacity;
            &self.data[i * self.width..(i + 1) * self.width]
        })
    }

    /// The number of rows held.
    #[must_use]
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether no row is held.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The capacity W.
    #[must_use]
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The row width.
    #[must_use]
    pub fn width(&self) -> usize {
        self.width
    }

    /// Forgets every row (no deallocation).
    pub fn clear(&mut self) {
        self.len = 0;
        self.next = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dirty_scratch_gives_the_same_output() {
        let plan = FusionPlan::singletons_and_theta(4).unwrap();
        let mut row = vec![0.0; plan.width()];
        let mut evs = Vec::new();
        for p in [
            [0.7, 0.1, 0.1, 0.1],
            [0.2, 0.6, 0.1, 0.1],
            [0.5, 0.2, 0.2, 0.1],
        ] {
            plan.evidence_from_probabilities(&p, 0.8, &mut row).unwrap();
            evs.extend_from_slice(&row);
        }
        for rule in [
            Rule::Dempster,
            Rule::Yager,
            Rule::Murphy,
            Rule::Deng,
            Rule::Improved,
        ] {
            let mut clean = plan.workspace(3);
            let mut out_clean = vec![0.0; plan.width()];
            plan.process_combine(rule, &evs, &mut clean, &mut out_clean)
                .unwrap();
            for garbage in [f64::NAN, 1e300, -7.0] {
                let mut dirty = plan.workspace(3);
                dirty.fill_scratch(garbage);
                let mut out = vec![garbage; plan.width()];
                plan.process_combine(rule, &evs, &mut dirty, &mut out)
                    .unwrap();
                assert_eq!(out, out_clean, "{rule} with garbage {garbage}");
                assert_eq!(dirty.weights(), clean.weights());
            }
        }
    }
}
