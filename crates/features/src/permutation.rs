//! Permutation entropy (Bandt & Pompe 2002), weighted permutation entropy (Fadlallah et al. 2013) and
//! multiscale permutation entropy (Aziz & Arif 2005, coarse-graining after Costa et al. 2002).
//!
//! # Convention
//!
//! - Embedding: the vectors `(x[i], x[i + τ], …, x[i + (m − 1)τ])`, `i = 0 .. n − (m − 1)τ`, order `m`,
//!   delay `τ`.
//! - Ordinal pattern: the stable argsort of the vector — equal values are ranked by position, so the earlier
//!   sample counts as the smaller one. This is what antropy 0.2.3 does (its small-array sort is stable) and it
//!   makes results deterministic (reference-values.md §6, §10).
//! - Entropy in **bits**: `H = −Σ p log₂ p` over the patterns that occur (`0 · log 0 = 0`).
//! - Normalized (the default): `H / log₂(m!)`, in `[0, 1]` — the same number in any log base.
//! - Weighted (optional): each vector counts with the weight of its population variance (Fadlallah 2013);
//!   a window whose weights all vanish (a constant signal) has entropy 0.
//! - Multiscale: at scale `s` the series is coarse-grained by non-overlapping means,
//!   `y_j = mean(x[j s .. (j + 1) s])`, `j < ⌊n / s⌋` (a trailing partial block is dropped), then PE of `y`.
//!   Scales run `1..=S`. (pyentrp's MPE returns unnormalized bits; this module normalizes by default.)
//!
//! ```
//! use robodiag_features::permutation::{PermutationEntropyOptions, PermutationEntropyPlan};
//! let x = [4.0, 7.0, 9.0, 10.0, 6.0, 11.0, 3.0];
//! // antropy's docstring: 0.9183 bits at m = 2, 0.5888 normalized at m = 3.
//! let bits = PermutationEntropyPlan::new(PermutationEntropyOptions { order: 2, normalize: false, ..Default::default() }).unwrap();
//! let mut scratch = vec![0.0; bits.scratch_len()];
//! assert!((bits.process(&x, &mut scratch).unwrap() - 0.9183).abs() < 1e-4);
//! let norm = PermutationEntropyPlan::new(PermutationEntropyOptions { order: 3, ..Default::default() }).unwrap();
//! let mut scratch = vec![0.0; norm.scratch_len()];
//! assert!((norm.process(&x, &mut scratch).unwrap() - 0.5888).abs() < 1e-4);
//! ```

use serde::{Deserialize, Serialize};

/// The largest supported embedding order (8! = 40 320 patterns).
pub const MAX_ORDER: usize = 8;

/// Invalid permutation-entropy options or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PermutationEntropyError {
    /// The order is outside `2..=MAX_ORDER`.
    #[error("permutation entropy: order must be in 2..={max}, got {order}")]
    Order {
        /// The order given.
        order: usize,
        /// The largest order supported.
        max: usize,
    },
    /// The delay is zero.
    #[error("permutation entropy: delay must be at least 1, got {delay}")]
    Delay {
        /// The delay given.
        delay: usize,
    },
    /// The number of scales is zero.
    #[error("multiscale permutation entropy: scales must be at least 1, got {scales}")]
    Scales {
        /// The scales given.
        scales: usize,
    },
    /// The (coarse-grained) series is too short for one embedded vector.
    #[error(
        "permutation entropy: the series at scale {scale} has {got} samples, but order {order} with delay {delay} needs at least {needed}"
    )]
    TooShort {
        /// Samples needed.
        needed: usize,
        /// Samples given (after coarse-graining).
        got: usize,
        /// The scale at which it happened (1 for plain PE).
        scale: usize,
        /// The order.
        order: usize,
        /// The delay.
        delay: usize,
    },
    /// The input length differs from the planned one.
    #[error("multiscale permutation entropy: planned for {expected} samples, got {got}")]
    Length {
        /// Planned length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// A sample is NaN or infinite.
    #[error("permutation entropy: sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first bad sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A scratch or output buffer has the wrong length.
    #[error("permutation entropy: {what} needs {expected} values, got {got}")]
    Buffer {
        /// Which buffer.
        what: &'static str,
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// Options of one permutation-entropy computation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PermutationEntropyOptions {
    /// Embedding order `m` (pattern length), 2..=8.
    pub order: usize,
    /// Embedding delay `τ` in samples, at least 1.
    pub delay: usize,
    /// Divide by `log₂(m!)` so the result is in `[0, 1]`.
    pub normalize: bool,
    /// Weight each pattern by the variance of its vector (weighted PE).
    pub weighted: bool,
}

impl Default for PermutationEntropyOptions {
    /// Order 3, delay 1, normalized, unweighted.
    fn default() -> Self {
        Self {
            order: 3,
            delay: 1,
            normalize: true,
            weighted: false,
        }
    }
}

/// A validated permutation-entropy computation with its factorial table.
#[derive(Debug, Clone)]
pub struct PermutationEntropyPlan {
    opts: PermutationEntropyOptions,
    n_patterns: usize,
    /// `(m − 1 − i)!` for the Lehmer code of position `i`.
    lehmer: [usize; MAX_ORDER],
    log2_norm: f64,
}

impl PermutationEntropyPlan {
    /// Validates the options and precomputes the factorial table.
    ///
    /// # Errors
    ///
    /// [`PermutationEntropyError::Order`] or [`PermutationEntropyError::Delay`].
    pub fn new(opts: PermutationEntropyOptions) -> Result<Self, PermutationEntropyError> {
        if !(2..=MAX_ORDER).contains(&opts.order) {
            return Err(PermutationEntropyError::Order {
                order: opts.order,
                max: MAX_ORDER,
            });
        }
        if opts.delay == 0 {
            return Err(PermutationEntropyError::Delay { delay: opts.delay });
        }
        let m = opts.order;
        let mut lehmer = [0usize; MAX_ORDER];
        for (i, l) in lehmer.iter_mut().enumerate().take(m) {
            *l = factorial(m - 1 - i);
        }
        let n_patterns = factorial(m);
        Ok(Self {
            opts,
            n_patterns,
            lehmer,
            log2_norm: (n_patterns as f64).log2(),
        })
    }

    /// The options.
    pub fn options(&self) -> PermutationEntropyOptions {
        self.opts
    }

    /// The number of ordinal patterns, `m!`.
    pub fn n_patterns(&self) -> usize {
        self.n_patterns
    }

    /// The shortest series with one embedded vector: `(m − 1)τ + 1`.
    pub fn min_len(&self) -> usize {
        (self.opts.order - 1) * self.opts.delay + 1
    }

    /// Scratch values [`Self::process`] needs: one count per pattern, `m!`.
    pub fn scratch_len(&self) -> usize {
        self.n_patterns
    }

    /// The index in `0..m!` of the ordinal pattern starting at `x[start]` (stable ranks, Lehmer code).
    #[inline]
    fn pattern(&self, x: &[f64], start: usize) -> usize {
        let (m, tau) = (self.opts.order, self.opts.delay);
        let mut code = 0usize;
        for i in 0..m {
            let xi = x[start + i * tau];
            // Number of later elements that rank before element i: smaller, ties go to the earlier one.
            let mut smaller = 0usize;
            for j in (i + 1)..m {
                if x[start + j * tau] < xi {
                    smaller += 1;
                }
            }
            code += smaller * self.lehmer[i];
        }
        debug_assert!(code < self.n_patterns);
        code
    }

    /// Population variance of the vector starting at `x[start]` (the weight of weighted PE).
    #[inline]
    fn weight(&self, x: &[f64], start: usize) -> f64 {
        let (m, tau) = (self.opts.order, self.opts.delay);
        let mut mean = 0.0;
        for i in 0..m {
            mean += x[start + i * tau];
        }
        mean /= m as f64;
        let mut var = 0.0;
        for i in 0..m {
            let d = x[start + i * tau] - mean;
            var += d * d;
        }
        var / m as f64
    }

    /// Permutation entropy of `x` (see the module docs for the convention). Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`PermutationEntropyError::Buffer`] when `scratch.len() != self.scratch_len()`,
    /// [`PermutationEntropyError::TooShort`] when `x` is shorter than [`Self::min_len`],
    /// [`PermutationEntropyError::NonFinite`] on a NaN or infinite sample.
    pub fn process(&self, x: &[f64], scratch: &mut [f64]) -> Result<f64, PermutationEntropyError> {
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PermutationEntropyError::NonFinite { index, value });
        }
        self.process_checked(x, scratch, 1)
    }

    /// As [`Self::process`] without the finiteness scan (the caller has checked).
    pub(crate) fn process_checked(
        &self,
        x: &[f64],
        scratch: &mut [f64],
        scale: usize,
    ) -> Result<f64, PermutationEntropyError> {
        if scratch.len() != self.n_patterns {
            return Err(PermutationEntropyError::Buffer {
                what: "scratch",
                expected: self.n_patterns,
                got: scratch.len(),
            });
        }
        if x.len() < self.min_len() {
            return Err(PermutationEntropyError::TooShort {
                needed: self.min_len(),
                got: x.len(),
                scale,
                order: self.opts.order,
                delay: self.opts.delay,
            });
        }
        scratch.fill(0.0);
        let n_vectors = x.len() + 1 - self.min_len();
        let mut total = 0.0;
        for start in 0..n_vectors {
            let w = if self.opts.weighted {
                self.weight(x, start)
            } else {
                1.0
            };
            scratch[self.pattern(x, start)] += w;
            total += w;
        }
        if total <= 0.0 {
            return Ok(0.0);
        }
        let mut h = 0.0;
        for &c in scratch.iter() {
            if c > 0.0 {
                let p = c / total;
                h -= p * p.log2();
            }
        }
        // Rounding can leave -0.0 or a hair below zero for a single pattern.
        let h = h.max(0.0);
        Ok(if self.opts.normalize {
            h / self.log2_norm
        } else {
            h
        })
    }
}

/// Coarse-grains `x` at `scale` into `out[..⌊n / scale⌋]` (non-overlapping means); returns the length.
///
/// # Panics
///
/// Never for `scale ≥ 1` and `out.len() ≥ x.len() / scale` (debug-asserted).
pub fn coarse_grain_into(x: &[f64], scale: usize, out: &mut [f64]) -> usize {
    debug_assert!(scale >= 1);
    let len = x.len() / scale;
    debug_assert!(out.len() >= len);
    let inv = 1.0 / scale as f64;
    for (o, block) in out.iter_mut().zip(x.chunks_exact(scale)) {
        *o = block.iter().sum::<f64>() * inv;
    }
    len
}

/// Options of multiscale permutation entropy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MultiscaleOptions {
    /// The permutation entropy computed at each scale.
    pub pe: PermutationEntropyOptions,
    /// Number of scales `S`; the output has one value per scale `1..=S`.
    pub scales: usize,
}

/// Multiscale permutation entropy for series of one fixed length.
#[derive(Debug, Clone)]
pub struct MultiscalePermutationEntropyPlan {
    pe: PermutationEntropyPlan,
    scales: usize,
    input_len: usize,
}

impl MultiscalePermutationEntropyPlan {
    /// Validates the options against the series length `input_len` (the coarsest scale must still hold one
    /// embedded vector).
    ///
    /// # Errors
    ///
    /// [`PermutationEntropyError::Order`], [`PermutationEntropyError::Delay`],
    /// [`PermutationEntropyError::Scales`], or [`PermutationEntropyError::TooShort`] when
    /// `⌊input_len / S⌋ < (m − 1)τ + 1`.
    pub fn new(opts: MultiscaleOptions, input_len: usize) -> Result<Self, PermutationEntropyError> {
        let pe = PermutationEntropyPlan::new(opts.pe)?;
        if opts.scales == 0 {
            return Err(PermutationEntropyError::Scales {
                scales: opts.scales,
            });
        }
        let coarsest = input_len / opts.scales;
        if coarsest < pe.min_len() {
            return Err(PermutationEntropyError::TooShort {
                needed: pe.min_len() * opts.scales,
                got: input_len,
                scale: opts.scales,
                order: opts.pe.order,
                delay: opts.pe.delay,
            });
        }
        Ok(Self {
            pe,
            scales: opts.scales,
            input_len,
        })
    }

    /// The number of outputs (scales).
    pub fn n_outputs(&self) -> usize {
        self.scales
    }

    /// The planned input length.
    pub fn input_len(&self) -> usize {
        self.input_len
    }

    /// Scratch values [`Self::process`] needs: the coarse-grained series (`n / 2`) plus the pattern counts.
    pub fn scratch_len(&self) -> usize {
        self.input_len / 2 + self.pe.scratch_len()
    }

    /// Writes the PE at scales `1..=S` into `out`. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`PermutationEntropyError::Length`] for a series of another length,
    /// [`PermutationEntropyError::Buffer`] for wrong `scratch` / `out` lengths,
    /// [`PermutationEntropyError::NonFinite`] on a NaN or infinite sample.
    pub fn process(
        &self,
        x: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), PermutationEntropyError> {
        if x.len() != self.input_len {
            return Err(PermutationEntropyError::Length {
                expected: self.input_len,
                got: x.len(),
            });
        }
        if scratch.len() != self.scratch_len() {
            return Err(PermutationEntropyError::Buffer {
                what: "scratch",
                expected: self.scratch_len(),
                got: scratch.len(),
            });
        }
        if out.len() != self.scales {
            return Err(PermutationEntropyError::Buffer {
                what: "output",
                expected: self.scales,
                got: out.len(),
            });
        }
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(PermutationEntropyError::NonFinite { index, value });
        }
        let (grained, counts) = scratch.split_at_mut(self.input_len / 2);
        for (s_idx, o) in out.iter_mut().enumerate() {
            let scale = s_idx + 1;
            *o = if scale == 1 {
                self.pe.process_checked(x, counts, 1)?
            } else {
                let len = coarse_grain_into(x, scale, grained);
                self.pe.process_checked(&grained[..len], counts, scale)?
            };
        }
        Ok(())
    }
}

fn factorial(n: usize) -> usize {
    (1..=n).product()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Slow reference: sort index vectors with a stable sort, count patterns in a map.
    fn reference_pe(x: &[f64], m: usize, tau: usize, weighted: bool, normalize: bool) -> f64 {
        use std::collections::BTreeMap;
        let mut counts: BTreeMap<Vec<usize>, f64> = BTreeMap::new();
        let n = x.len() - (m - 1) * tau;
        for i in 0..n {
            let v: Vec<f64> = (0..m).map(|k| x[i + k * tau]).collect();
            let mut idx: Vec<usize> = (0..m).collect();
            idx.sort_by(|&a, &b| v[a].partial_cmp(&v[b]).unwrap());
            let w = if weighted {
                let mean = v.iter().sum::<f64>() / m as f64;
                v.iter().map(|a| (a - mean) * (a - mean)).sum::<f64>() / m as f64
            } else {
                1.0
            };
            *counts.entry(idx).or_insert(0.0) += w;
        }
        let total: f64 = counts.values().sum();
        if total <= 0.0 {
            return 0.0;
        }
        let h: f64 = counts
            .values()
            .filter(|&&c| c > 0.0)
            .map(|&c| {
                let p = c / total;
                -p * p.log2()
            })
            .sum();
        if normalize {
            h / (factorial(m) as f64).log2()
        } else {
            h
        }
    }

    fn lcg(seed: u64, n: usize, levels: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 33) % levels) as f64
            })
            .collect()
    }

    #[test]
    fn published_small_cases() {
        let x = [4.0, 7.0, 9.0, 10.0, 6.0, 11.0, 3.0];
        let p2 = PermutationEntropyPlan::new(PermutationEntropyOptions {
            order: 2,
            normalize: false,
            ..Default::default()
        })
        .unwrap();
        let mut s = vec![0.0; p2.scratch_len()];
        assert!((p2.process(&x, &mut s).unwrap() - 0.918_295_834).abs() < 1e-8);
        let p3 = PermutationEntropyPlan::new(PermutationEntropyOptions::default()).unwrap();
        let mut s = vec![0.0; p3.scratch_len()];
        assert!((p3.process(&x, &mut s).unwrap() - 0.5888).abs() < 1e-4);
        let sine: Vec<f64> = (0..3000)
            .map(|n| (2.0 * std::f64::consts::PI * n as f64 / 100.0).sin())
            .collect();
        assert!((p3.process(&sine, &mut s).unwrap() - 0.4463).abs() < 1e-4);
        let mono: Vec<f64> = (0..100).map(f64::from).collect();
        assert_eq!(p3.process(&mono, &mut s).unwrap(), 0.0);
    }

    #[test]
    fn matches_reference_over_sweep_with_ties() {
        for m in 2..=6 {
            for tau in 1..=3 {
                for (seed, n) in [(1u64, 20usize), (2, 97), (3, 500)] {
                    if n < (m - 1) * tau + 1 {
                        continue;
                    }
                    // Few levels: lots of ties, which exercise the stable tie-break.
                    let x = lcg(seed + m as u64 * 31 + tau as u64, n, 4);
                    for weighted in [false, true] {
                        for normalize in [false, true] {
                            let plan = PermutationEntropyPlan::new(PermutationEntropyOptions {
                                order: m,
                                delay: tau,
                                normalize,
                                weighted,
                            })
                            .unwrap();
                            let mut s = vec![f64::NAN; plan.scratch_len()]; // dirty scratch
                            let got = plan.process(&x, &mut s).unwrap();
                            let want = reference_pe(&x, m, tau, weighted, normalize);
                            assert!(
                                (got - want).abs() < 1e-12,
                                "m {m} tau {tau} n {n}: {got} vs {want}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn coarse_graining_example() {
        // reference-values.md §6: [0,2,4,6,8,10] at s = 2 → [1,5,9].
        let mut out = [0.0; 3];
        assert_eq!(
            coarse_grain_into(&[0.0, 2.0, 4.0, 6.0, 8.0, 10.0], 2, &mut out),
            3
        );
        assert_eq!(out, [1.0, 5.0, 9.0]);
        let mut out = [0.0; 2];
        assert_eq!(
            coarse_grain_into(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], 3, &mut out),
            2
        );
        assert_eq!(out, [2.0, 5.0]);
    }

    #[test]
    fn multiscale_matches_pe_of_coarse_grained() {
        let x = lcg(9, 1000, 1000);
        let opts = MultiscaleOptions {
            pe: PermutationEntropyOptions::default(),
            scales: 5,
        };
        let plan = MultiscalePermutationEntropyPlan::new(opts, x.len()).unwrap();
        let mut s = vec![1e300; plan.scratch_len()];
        let mut out = [0.0; 5];
        plan.process(&x, &mut s, &mut out).unwrap();
        for (k, &o) in out.iter().enumerate() {
            let scale = k + 1;
            let y: Vec<f64> = x
                .chunks_exact(scale)
                .map(|c| c.iter().sum::<f64>() / scale as f64)
                .collect();
            assert!((o - reference_pe(&y, 3, 1, false, true)).abs() < 1e-12);
        }
    }

    #[test]
    fn errors_name_the_problem() {
        assert!(matches!(
            PermutationEntropyPlan::new(PermutationEntropyOptions {
                order: 1,
                ..Default::default()
            }),
            Err(PermutationEntropyError::Order { order: 1, .. })
        ));
        assert!(matches!(
            PermutationEntropyPlan::new(PermutationEntropyOptions {
                order: 9,
                ..Default::default()
            }),
            Err(PermutationEntropyError::Order { order: 9, .. })
        ));
        assert!(matches!(
            PermutationEntropyPlan::new(PermutationEntropyOptions {
                delay: 0,
                ..Default::default()
            }),
            Err(PermutationEntropyError::Delay { .. })
        ));
        let p = PermutationEntropyPlan::new(PermutationEntropyOptions::default()).unwrap();
        let mut s = vec![0.0; p.scratch_len()];
        assert!(matches!(
            p.process(&[1.0, 2.0], &mut s),
            Err(PermutationEntropyError::TooShort { needed: 3, .. })
        ));
        assert!(matches!(
            p.process(&[1.0, f64::NAN, 2.0], &mut s),
            Err(PermutationEntropyError::NonFinite { index: 1, .. })
        ));
        let e = MultiscalePermutationEntropyPlan::new(
            MultiscaleOptions {
                pe: PermutationEntropyOptions::default(),
                scales: 5,
            },
            14,
        )
        .unwrap_err();
        assert!(
            matches!(e, PermutationEntropyError::TooShort { scale: 5, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("scale 5"));
    }
}
