//! Best-basis selection on a wavelet packet tree by an additive cost (Coifman–Wickerhauser), the first paper's
//! §3.1 step 2, and reconstruction from any basis.
//!
//! A basis is a set of tree nodes (leaves) whose frequency bands tile `[0, fs/2)`; node `(l, i)` has heap id
//! `2^l - 1 + i`. Selection runs bottom-up: a parent replaces its two children when its cost is not larger
//! than theirs combined.
//!
//! ```
//! use robodiag_dsp::basis::{Basis, Cost};
//! use robodiag_dsp::wavelet::Wavelet;
//! use robodiag_dsp::wpt::{Mode, WptPlan};
//!
//! let x: Vec<f64> = (0..512).map(|i| (i as f64 * 0.3).sin()).collect();
//! let plan = WptPlan::<f64>::new(&Wavelet::from_name("db4")?, 512, 4, Mode::Periodization)?;
//! let mut tree = vec![0.0; plan.tree_len()];
//! let mut scratch = vec![0.0; plan.scratch_len()];
//! plan.process_decompose_tree(&x, &mut tree, &mut scratch)?;
//! let mut basis = Basis::new(&plan);
//! basis.process_select(&plan, &tree, Cost::Shannon)?;
//! assert!(basis.leaves().count() >= 1);
//! let mut y = vec![0.0; 512];
//! basis.process_reconstruct(&plan, &mut tree, &mut y, &mut scratch)?;
//! assert!(x.iter().zip(&y).all(|(a, b)| (a - b).abs() < 1e-10));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::real::Real;
use crate::wpt::{WptError, WptPlan};

/// An additive cost of a node's coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Cost {
    /// Shannon entropy `-Σ c² ln c²` (`0 ln 0 = 0`), as MATLAB's `wentropy(·, 'shannon')`.
    Shannon,
    /// Log energy `Σ ln c²` (zeros skipped).
    LogEnergy,
    /// Number of coefficients with `|c| > threshold`.
    Threshold(f64),
}

impl Cost {
    /// The cost of one node's coefficients.
    pub fn of<T: Real>(self, c: &[T]) -> f64 {
        match self {
            Cost::Shannon => c
                .iter()
                .map(|v| {
                    let s = v.to_f64() * v.to_f64();
                    if s > 0.0 { -s * s.ln() } else { 0.0 }
                })
                .sum(),
            Cost::LogEnergy => c
                .iter()
                .map(|v| {
                    let s = v.to_f64() * v.to_f64();
                    if s > 0.0 { s.ln() } else { 0.0 }
                })
                .sum(),
            Cost::Threshold(t) => c.iter().filter(|v| v.to_f64().abs() > t).count() as f64,
        }
    }
}

/// A basis of a packet tree (which nodes are leaves), sized for one [`WptPlan`]; selection reuses its buffers.
#[derive(Debug, Clone)]
pub struct Basis {
    level: usize,
    leaf: Vec<bool>,
    best: Vec<f64>,
    below: Vec<bool>,
}

impl Basis {
    /// A basis for `plan`'s tree, initially the full level-L packet basis. Allocates its buffers once.
    pub fn new<T: Real>(plan: &WptPlan<T>) -> Self {
        let ids = (2usize << plan.level()) - 1;
        let mut b = Self {
            level: plan.level(),
            leaf: vec![false; ids],
            best: vec![0.0; ids],
            below: vec![false; ids],
        };
        b.set_full_level();
        b
    }

    /// Makes the basis the level-L nodes (the plain packet decomposition).
    pub fn set_full_level(&mut self) {
        self.leaf.fill(false);
        let first = (1 << self.level) - 1;
        self.leaf[first..].fill(true);
        self.update_below();
    }

    /// Makes the basis the ordinary DWT: `d, ad, aad, …, a…ad, a…aa` (natural index 1 at every level, and the
    /// all-approximation node at level L).
    pub fn set_dwt(&mut self) {
        self.leaf.fill(false);
        for l in 1..=self.level {
            self.leaf[(1 << l) - 1 + 1] = true;
        }
        self.leaf[(1 << self.level) - 1] = true;
        self.update_below();
    }

    /// Whether node `index` of level `l` is a leaf.
    pub fn is_leaf(&self, l: usize, index: usize) -> bool {
        l <= self.level && index < (1 << l) && self.leaf[(1 << l) - 1 + index]
    }

    /// The leaves as `(level, natural index)`, in heap order (by level, then index).
    pub fn leaves(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.leaf
            .iter()
            .enumerate()
            .filter(|(_, l)| **l)
            .map(|(id, _)| {
                let l = (usize::BITS - 1 - (id + 1).leading_zeros()) as usize;
                (l, id + 1 - (1 << l))
            })
    }

    /// Selects the best basis of the decomposed `tree` (from [`WptPlan::process_decompose_tree`]) for `cost`.
    /// Does not allocate. Returns the number of leaves.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] when `tree` does not fit `plan`.
    pub fn process_select<T: Real>(
        &mut self,
        plan: &WptPlan<T>,
        tree: &[T],
        cost: Cost,
    ) -> Result<usize, WptError> {
        self.check(plan, tree)?;
        let lv = self.level;
        for l in (0..=lv).rev() {
            let len = plan.level_len(l);
            for i in 0..(1usize << l) {
                let id = (1 << l) - 1 + i;
                let off = plan.tree_node_offset(l, i);
                let c = cost.of(&tree[off..off + len]);
                if l == lv {
                    self.best[id] = c;
                    self.leaf[id] = true;
                } else {
                    let children = self.best[2 * id + 1] + self.best[2 * id + 2];
                    if c <= children {
                        self.best[id] = c;
                        self.leaf[id] = true;
                    } else {
                        self.best[id] = children;
                        self.leaf[id] = false;
                    }
                }
            }
        }
        // Keep only the topmost chosen nodes.
        self.update_below();
        for id in 0..self.leaf.len() {
            if self.below[id] {
                self.leaf[id] = false;
            }
        }
        Ok(self.leaf.iter().filter(|l| **l).count())
    }

    fn update_below(&mut self) {
        self.below.fill(false);
        for id in 0..self.leaf.len() {
            let parent_covers = id > 0 && {
                let p = (id - 1) / 2;
                self.below[p] || self.leaf[p]
            };
            self.below[id] = parent_covers;
        }
    }

    fn check<T: Real>(&self, plan: &WptPlan<T>, tree: &[T]) -> Result<(), WptError> {
        if plan.level() != self.level || tree.len() != plan.tree_len() {
            return Err(WptError::Length {
                buffer: "tree",
                expected: plan.tree_len(),
                actual: tree.len(),
            });
        }
        Ok(())
    }

    /// Reconstructs the signal from this basis' leaves of `tree` into `out` (signal length). Overwrites the tree's
    /// inner nodes. Does not allocate.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] / [`WptError::Scratch`] for wrong buffer lengths.
    pub fn process_reconstruct<T: Real>(
        &self,
        plan: &WptPlan<T>,
        tree: &mut [T],
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        self.check(plan, tree)?;
        if out.len() != plan.signal_len() {
            return Err(WptError::Length {
                buffer: "output",
                expected: plan.signal_len(),
                actual: out.len(),
            });
        }
        if scratch.len() < plan.scratch_len() {
            return Err(WptError::Scratch {
                expected: plan.scratch_len(),
                actual: scratch.len(),
            });
        }
        for l in (0..self.level).rev() {
            let np = plan.level_len(l);
            let nc = plan.level_len(l + 1);
            let split = plan.tree_node_offset(l + 1, 0);
            let (head, tail) = tree.split_at_mut(split);
            for i in 0..(1usize << l) {
                let id = (1 << l) - 1 + i;
                if self.leaf[id] || self.below[id] {
                    continue;
                }
                let a0 = 2 * i * nc;
                let po = plan.tree_node_offset(l, i);
                plan.merge_pair(
                    &tail[a0..a0 + nc],
                    &tail[a0 + nc..a0 + 2 * nc],
                    &mut head[po..po + np],
                    scratch,
                );
            }
        }
        out.copy_from_slice(&tree[..plan.signal_len()]);
        Ok(())
    }
}
