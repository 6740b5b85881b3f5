//! The wavelet packet transform (WPT), planned once for (wavelet, signal length, level, extension mode).
//!
//! Decomposition follows PyWavelets 1.9's `WaveletPacket` exactly (≤ 1e-10 in f64 on the golden vectors in
//! `tests/data/wpt/`): each node is split by PyWavelets' `dwt` in the chosen [`Mode`] into an approximation
//! (`'a'`, low-pass) and a detail (`'d'`, high-pass) child, of length `floor((n + F - 1) / 2)` (or `ceil(n / 2)`
//! in [`Mode::Periodization`]). Reconstruction follows `WaveletPacket.reconstruct(update=False)`: each parent is
//! PyWavelets' `idwt` of its two children, trimmed to the parent's length.
//!
//! Layout: the level-L nodes are one flat buffer of `nodes() × node_len()` values, node `i` (natural order, the
//! order of `WaveletPacket.get_level(L, "natural")`) at `i * node_len()`. Natural index `i` has path bits
//! `'a' = 0`, `'d' = 1`, most significant first (`"ada"` = 0b010 = 2). [`WptPlan::frequency_to_natural`] maps
//! frequency order (PyWavelets' `"freq"`, the Gray code) to natural.
//!
//! Speed: the analysis and synthesis kernels, the node energy and the input finiteness check are compiled for
//! AVX-512, AVX2 + FMA, AVX and NEON besides the baseline and picked at run time (the `multiversion` crate, no
//! `unsafe` here); fused multiply-adds are used only in the FMA builds. Results are deterministic per machine
//! but may differ in the last bits between CPUs (parity with PyWavelets holds on all of them).
//!
//! A "reconstructed node" (the first paper's §3.2) is the signal rebuilt from one level-L node with all the other
//! nodes of that level set to zero: [`WptPlan::process_reconstruct_node`].
//!
//! All six modes reconstruct perfectly (tested ≤ 1e-12 relative for every wavelet, mode and a sweep of lengths):
//! PyWavelets' redundant boundary coefficients make `symmetric`, `zero`, `constant`, `reflect` and `periodic`
//! invertible, and `periodization` is an orthogonal transform of the (odd-length: last sample repeated) signal.
//!
//! ```
//! use robodiag_dsp::wavelet::Wavelet;
//! use robodiag_dsp::wpt::{Mode, WptPlan};
//!
//! let x: Vec<f64> = (0..1050).map(|i| (i as f64 * 0.1).sin()).collect();
//! let plan = WptPlan::<f64>::new(&Wavelet::from_name("db4")?, x.len(), 3, Mode::Symmetric)?;
//! let mut coeffs = vec![0.0; plan.output_len()];
//! let mut scratch = vec![0.0; plan.scratch_len()];
//! plan.process_decompose(&x, &mut coeffs, &mut scratch)?;
//! let mut energies = vec![0.0; plan.nodes()];
//! plan.node_energies(&coeffs, &mut energies)?;
//! // Orthogonal-ish: node energies add up to about the signal energy.
//! let e: f64 = x.iter().map(|v| v * v).sum();
//! assert!((energies.iter().sum::<f64>() / e - 1.0).abs() < 0.05);
//! // Rebuild the signal.
//! let mut y = vec![0.0; x.len()];
//! plan.process_reconstruct(&coeffs, &mut y, &mut scratch)?;
//! assert!(x.iter().zip(&y).all(|(a, b)| (a - b).abs() < 1e-10));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use core::fmt;
use core::str::FromStr;

use multiversion::multiversion;
use multiversion::target::target_cfg_f;

use crate::real::{Real, first_non_finite};
use crate::wavelet::Wavelet;

/// Deepest supported decomposition level.
pub const MAX_LEVEL: usize = 8;

/// Signal extension mode at the boundaries (PyWavelets' names and definitions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Half-sample symmetric: `… x1 x0 | x0 x1 … xn-1 | xn-1 xn-2 …` (PyWavelets' default).
    Symmetric,
    /// Periodic with output length `ceil(n/2)`; odd `n` first repeats the last sample.
    Periodization,
    /// Zero padding.
    Zero,
    /// Edge values repeated.
    Constant,
    /// Whole-sample symmetric: `… x2 x1 | x0 x1 … xn-1 | xn-2 xn-3 …`.
    Reflect,
    /// Periodic extension with PyWavelets' redundant output length.
    Periodic,
}

impl Mode {
    /// All modes.
    pub const ALL: [Mode; 6] = [
        Mode::Symmetric,
        Mode::Periodization,
        Mode::Zero,
        Mode::Constant,
        Mode::Reflect,
        Mode::Periodic,
    ];

    /// PyWavelets' name of the mode.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Symmetric => "symmetric",
            Mode::Periodization => "periodization",
            Mode::Zero => "zero",
            Mode::Constant => "constant",
            Mode::Reflect => "reflect",
            Mode::Periodic => "periodic",
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Error from parsing a [`Mode`] or an [`Order`] name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseNameError {
    /// Not a known mode name.
    #[error(
        "unknown extension mode {name:?}; expected one of symmetric, periodization, zero, constant, reflect, periodic"
    )]
    Mode {
        /// What was given.
        name: String,
    },
    /// Not a known node order.
    #[error("unknown node order {name:?}; expected natural or freq")]
    Order {
        /// What was given.
        name: String,
    },
}

impl FromStr for Mode {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Mode::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| ParseNameError::Mode { name: s.to_owned() })
    }
}

/// Node order at a level.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Order {
    /// Natural (path) order: `aa, ad, da, dd`.
    #[default]
    Natural,
    /// Frequency order (Gray code): `aa, ad, dd, da`.
    Frequency,
}

impl FromStr for Order {
    type Err = ParseNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "natural" => Ok(Order::Natural),
            "freq" | "frequency" => Ok(Order::Frequency),
            _ => Err(ParseNameError::Order { name: s.to_owned() }),
        }
    }
}

/// Errors from [`WptPlan::new`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WptPlanError {
    /// Level 0 or deeper than [`MAX_LEVEL`].
    #[error("decomposition level {level} is out of range; expected 1..={max}")]
    LevelOutOfRange {
        /// Requested level.
        level: usize,
        /// Deepest supported level.
        max: usize,
    },
    /// The signal is too short for the level (PyWavelets' `dwt_max_level` rule).
    #[error(
        "signal of {len} samples is too short for a level-{level} decomposition with a {filter_len}-tap filter; \
         expected at least {min_len} samples (deepest level for {len} samples: {max_level})"
    )]
    SignalTooShort {
        /// Signal length.
        len: usize,
        /// Requested level.
        level: usize,
        /// Filter length.
        filter_len: usize,
        /// Shortest signal for that level: `(F - 1) · 2^level`.
        min_len: usize,
        /// Deepest level this length allows.
        max_level: usize,
    },
}

/// Errors from the `process_*` calls of [`WptPlan`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WptError {
    /// A buffer has the wrong length.
    #[error("{buffer} has {actual} values; expected {expected}")]
    Length {
        /// Which buffer (`"input"`, `"output"`, `"coefficients"`, …).
        buffer: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        actual: usize,
    },
    /// The scratch buffer is too short.
    #[error("scratch has {actual} values; expected at least {expected}")]
    Scratch {
        /// Required length ([`WptPlan::scratch_len`]).
        expected: usize,
        /// Given length.
        actual: usize,
    },
    /// A NaN or infinite input sample.
    #[error("input sample {index} is NaN or infinite; expected finite samples")]
    NonFinite {
        /// Index of the first bad sample.
        index: usize,
    },
    /// A node index past the level's node count.
    #[error("node {node} does not exist; expected 0..{nodes}")]
    NodeOutOfRange {
        /// Requested node.
        node: usize,
        /// Nodes at the level.
        nodes: usize,
    },
}

/// A planned wavelet packet transform for one (wavelet, length, level, mode).
#[derive(Debug, Clone)]
pub struct WptPlan<T: Real> {
    wavelet: &'static str,
    f: usize,
    mode: Mode,
    level: usize,
    /// `lens[l]`: node length at level `l` (`lens[0]` = signal length).
    lens: Vec<usize>,
    /// `tree_offsets[l]`: start of level `l` in the tree layout; `tree_offsets[L+1]` = tree length.
    tree_offsets: Vec<usize>,
    /// Decomposition filters reversed (`dec_lo` reversed is `rec_lo`).
    an_lo: Vec<T>,
    an_hi: Vec<T>,
    /// Polyphase synthesis filters, reversed: `[lo even, lo odd, hi even, hi odd]`, each `F/2` long.
    syn: [Vec<T>; 4],
    pingpong: usize,
    ext: usize,
}

impl<T: Real> WptPlan<T> {
    /// Plans a level-`level` packet decomposition of `n`-sample signals.
    ///
    /// # Errors
    ///
    /// [`WptPlanError::LevelOutOfRange`] for level 0 or above [`MAX_LEVEL`]; [`WptPlanError::SignalTooShort`] when
    /// `n < (F - 1) · 2^level` (so also for `n = 0`).
    pub fn new(
        wavelet: &Wavelet,
        n: usize,
        level: usize,
        mode: Mode,
    ) -> Result<Self, WptPlanError> {
        if level == 0 || level > MAX_LEVEL {
            return Err(WptPlanError::LevelOutOfRange {
                level,
                max: MAX_LEVEL,
            });
        }
        let f = wavelet.filter_len();
        let max_level = wavelet.max_level(n);
        if level > max_level {
            return Err(WptPlanError::SignalTooShort {
                len: n,
                level,
                filter_len: f,
                min_len: (f - 1) << level,
                max_level,
            });
        }
        let mut lens = vec![n];
        for l in 0..level {
            let m = lens[l];
            lens.push(match mode {
                Mode::Periodization => m.div_ceil(2),
                _ => (m + f - 1) / 2,
            });
        }
        let mut tree_offsets = vec![0];
        for (l, &len) in lens.iter().enumerate() {
            let last = tree_offsets[l];
            tree_offsets.push(last + (len << l));
        }
        let conv = |v: &[f64]| v.iter().map(|&c| T::from_f64(c)).collect::<Vec<T>>();
        let an_lo = conv(&wavelet.dec_lo().iter().rev().copied().collect::<Vec<_>>());
        let an_hi = conv(&wavelet.dec_hi().iter().rev().copied().collect::<Vec<_>>());
        let h2 = f / 2;
        let poly = |g: &[f64], odd: usize| -> Vec<T> {
            (0..h2)
                .map(|t| T::from_f64(g[2 * (h2 - 1 - t) + odd]))
                .collect()
        };
        let syn = [
            poly(wavelet.rec_lo(), 0),
            poly(wavelet.rec_lo(), 1),
            poly(wavelet.rec_hi(), 0),
            poly(wavelet.rec_hi(), 1),
        ];
        let pingpong = (1..level).map(|l| lens[l] << l).max().unwrap_or(0).max(n);
        let ext = n + 2 * f + 2;
        Ok(Self {
            wavelet: wavelet.name(),
            f,
            mode,
            level,
            lens,
            tree_offsets,
            an_lo,
            an_hi,
            syn,
            pingpong,
            ext,
        })
    }

    /// The wavelet's name.
    pub fn wavelet_name(&self) -> &'static str {
        self.wavelet
    }

    /// The extension mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The decomposition level L.
    pub fn level(&self) -> usize {
        self.level
    }

    /// Signal length.
    pub fn signal_len(&self) -> usize {
        self.lens[0]
    }

    /// Number of nodes at level L (`2^L`).
    pub fn nodes(&self) -> usize {
        1 << self.level
    }

    /// Length of one level-L node.
    pub fn node_len(&self) -> usize {
        self.lens[self.level]
    }

    /// Node length at level `l` (`0..=L`; level 0 is the signal).
    ///
    /// # Panics
    ///
    /// If `l > L` (a programming error, not input).
    pub fn level_len(&self, l: usize) -> usize {
        self.lens[l]
    }

    /// Length of the level-L coefficient buffer: `nodes() * node_len()`.
    pub fn output_len(&self) -> usize {
        self.nodes() * self.node_len()
    }

    /// Scratch length every `process_*` call of this plan needs.
    pub fn scratch_len(&self) -> usize {
        2 * self.pingpong + self.ext
    }

    /// Length of the full tree buffer (levels 0..=L) of [`process_decompose_tree`](Self::process_decompose_tree).
    pub fn tree_len(&self) -> usize {
        self.tree_offsets[self.level + 1]
    }

    /// Where node `index` of level `l` starts in the tree buffer (its length is [`level_len(l)`](Self::level_len)).
    ///
    /// # Panics
    ///
    /// If `l > L` (a programming error, not input).
    pub fn tree_node_offset(&self, l: usize, index: usize) -> usize {
        self.tree_offsets[l] + index * self.lens[l]
    }

    /// Natural index of the node at frequency position `p` (Gray code: `p ^ (p >> 1)`).
    pub fn frequency_to_natural(p: usize) -> usize {
        p ^ (p >> 1)
    }

    /// Frequency position of the node with natural index `i` (inverse Gray code).
    pub fn natural_to_frequency(i: usize) -> usize {
        let mut p = i;
        let mut shift = 1;
        while (i >> shift) > 0 {
            p ^= i >> shift;
            shift += 1;
        }
        p
    }

    /// The PyWavelets path (`'a'`/`'d'`, length L) of natural node `i`. Allocates.
    pub fn node_path(&self, i: usize) -> String {
        (0..self.level)
            .map(|k| {
                if (i >> (self.level - 1 - k)) & 1 == 0 {
                    'a'
                } else {
                    'd'
                }
            })
            .collect()
    }

    /// Natural index of a level-L path such as `"ada"`; `None` if it is not L letters of `a`/`d`.
    pub fn path_to_natural(&self, path: &str) -> Option<usize> {
        if path.len() != self.level {
            return None;
        }
        path.bytes().try_fold(0usize, |acc, b| match b {
            b'a' => Some(acc << 1),
            b'd' => Some((acc << 1) | 1),
            _ => None,
        })
    }

    /// Frequency band `[low, high)` in Hz of natural node `i` for a signal sampled at `sample_rate` Hz: frequency
    /// position `p` covers `[p, p + 1) · sample_rate / 2^(L+1)`. (The nominal band; real filters overlap.)
    pub fn node_band(&self, i: usize, sample_rate: f64) -> (f64, f64) {
        let p = Self::natural_to_frequency(i) as f64;
        let w = sample_rate / (2.0 * self.nodes() as f64);
        (p * w, (p + 1.0) * w)
    }

    /// Level-L node indices in the given order (natural indices). Allocates.
    pub fn node_order(&self, order: Order) -> Vec<usize> {
        (0..self.nodes())
            .map(|p| match order {
                Order::Natural => p,
                Order::Frequency => Self::frequency_to_natural(p),
            })
            .collect()
    }

    fn check(buffer: &'static str, expected: usize, actual: usize) -> Result<(), WptError> {
        if expected == actual {
            Ok(())
        } else {
            Err(WptError::Length {
                buffer,
                expected,
                actual,
            })
        }
    }

    fn check_scratch(&self, scratch: &[T]) -> Result<(), WptError> {
        if scratch.len() < self.scratch_len() {
            Err(WptError::Scratch {
                expected: self.scratch_len(),
                actual: scratch.len(),
            })
        } else {
            Ok(())
        }
    }

    fn check_input(&self, x: &[T]) -> Result<(), WptError> {
        Self::check("input", self.lens[0], x.len())?;
        match first_non_finite(x) {
            Some(index) => Err(WptError::NonFinite { index }),
            None => Ok(()),
        }
    }

    /// Decomposes `x` (length [`signal_len`](Self::signal_len)) into the level-L nodes, natural order, written to
    /// `out` (length [`output_len`](Self::output_len)). Does not allocate.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] / [`WptError::Scratch`] for wrong buffer lengths, [`WptError::NonFinite`] for a NaN or
    /// infinite sample.
    pub fn process_decompose(
        &self,
        x: &[T],
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        self.check_input(x)?;
        Self::check("output", self.output_len(), out.len())?;
        self.check_scratch(scratch)?;
        let (pa, rest) = scratch.split_at_mut(self.pingpong);
        let (pb, rest) = rest.split_at_mut(self.pingpong);
        let ext = &mut rest[..self.ext];
        if self.level == 1 {
            self.split_level(x, 0, out, ext);
            return Ok(());
        }
        self.split_level(x, 0, pa, ext);
        let mut src_is_a = true;
        for l in 1..self.level {
            let last = l + 1 == self.level;
            let (src, dst): (&[T], &mut [T]) = match (src_is_a, last) {
                (true, true) => (&*pa, &mut *out),
                (false, true) => (&*pb, &mut *out),
                (true, false) => (&*pa, &mut *pb),
                (false, false) => (&*pb, &mut *pa),
            };
            self.split_level(src, l, dst, ext);
            src_is_a = !src_is_a;
        }
        Ok(())
    }

    /// Decomposes `x` into every level 0..=L, written to `tree` (length [`tree_len`](Self::tree_len); node `i` of
    /// level `l` at [`tree_node_offset(l, i)`](Self::tree_node_offset); level 0 is a copy of `x`). Does not
    /// allocate. Best-basis selection and packet denoising work on this layout.
    ///
    /// # Errors
    ///
    /// As [`process_decompose`](Self::process_decompose).
    pub fn process_decompose_tree(
        &self,
        x: &[T],
        tree: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        self.check_input(x)?;
        Self::check("tree", self.tree_len(), tree.len())?;
        self.check_scratch(scratch)?;
        let ext = &mut scratch[..self.ext];
        tree[..x.len()].copy_from_slice(x);
        for l in 0..self.level {
            let (head, tail) = tree.split_at_mut(self.tree_offsets[l + 1]);
            let src = &head[self.tree_offsets[l]..];
            let dst = &mut tail[..self.lens[l + 1] << (l + 1)];
            self.split_level(src, l, dst, ext);
        }
        Ok(())
    }

    /// Reconstructs the signal from all level-L nodes (`coeffs`, natural order) into `out` (signal length), like
    /// PyWavelets' `WaveletPacket.reconstruct(update=False)`. Does not allocate.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] / [`WptError::Scratch`] for wrong buffer lengths.
    pub fn process_reconstruct(
        &self,
        coeffs: &[T],
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        Self::check("coefficients", self.output_len(), coeffs.len())?;
        Self::check("output", self.lens[0], out.len())?;
        self.check_scratch(scratch)?;
        let (pa, rest) = scratch.split_at_mut(self.pingpong);
        let (pb, rest) = rest.split_at_mut(self.pingpong);
        let ext = &mut rest[..self.ext];
        if self.level == 1 {
            self.merge_level(coeffs, 1, out, ext);
            return Ok(());
        }
        self.merge_level(coeffs, self.level, pa, ext);
        let mut src_is_a = true;
        for l in (1..self.level).rev() {
            let last = l == 1;
            let (src, dst): (&[T], &mut [T]) = match (src_is_a, last) {
                (true, true) => (&*pa, &mut *out),
                (false, true) => (&*pb, &mut *out),
                (true, false) => (&*pa, &mut *pb),
                (false, false) => (&*pb, &mut *pa),
            };
            self.merge_level(src, l, dst, ext);
            src_is_a = !src_is_a;
        }
        Ok(())
    }

    /// Reconstructs natural node `node` alone (every other level-L node zero) into `out` (signal length): the
    /// first paper's "reconstructed node". Does not allocate; costs about one full reconstruction of one path.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] / [`WptError::Scratch`] for wrong buffer lengths, [`WptError::NodeOutOfRange`].
    pub fn process_reconstruct_node(
        &self,
        coeffs: &[T],
        node: usize,
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        Self::check("coefficients", self.output_len(), coeffs.len())?;
        Self::check("output", self.lens[0], out.len())?;
        self.check_scratch(scratch)?;
        if node >= self.nodes() {
            return Err(WptError::NodeOutOfRange {
                node,
                nodes: self.nodes(),
            });
        }
        let nl = self.node_len();
        self.reconstruct_path(
            &coeffs[node * nl..(node + 1) * nl],
            self.level,
            node,
            out,
            scratch,
        );
        Ok(())
    }

    /// Reconstructs every level-L node alone: row `i` of `out` (`nodes() × signal_len()`, natural order) is
    /// [`process_reconstruct_node`](Self::process_reconstruct_node) of node `i`. The rows sum to the full
    /// reconstruction. Does not allocate.
    ///
    /// # Errors
    ///
    /// As [`process_reconstruct_node`](Self::process_reconstruct_node).
    pub fn process_reconstruct_nodes(
        &self,
        coeffs: &[T],
        out: &mut [T],
        scratch: &mut [T],
    ) -> Result<(), WptError> {
        Self::check("coefficients", self.output_len(), coeffs.len())?;
        Self::check("output", self.nodes() * self.lens[0], out.len())?;
        self.check_scratch(scratch)?;
        let nl = self.node_len();
        let n = self.lens[0];
        for (i, row) in out.chunks_exact_mut(n).enumerate() {
            self.reconstruct_path(&coeffs[i * nl..(i + 1) * nl], self.level, i, row, scratch);
        }
        Ok(())
    }

    /// Energy (sum of squares) of each level-L node of `coeffs` into `energies` (length [`nodes`](Self::nodes)),
    /// natural order.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] for wrong buffer lengths.
    pub fn node_energies(&self, coeffs: &[T], energies: &mut [T]) -> Result<(), WptError> {
        Self::check("coefficients", self.output_len(), coeffs.len())?;
        Self::check("energies", self.nodes(), energies.len())?;
        for (e, node) in energies
            .iter_mut()
            .zip(coeffs.chunks_exact(self.node_len()))
        {
            *e = energy(node);
        }
        Ok(())
    }

    /// Allocating convenience: decomposes `x` and returns the level-L nodes (natural order, flat).
    ///
    /// # Errors
    ///
    /// As [`process_decompose`](Self::process_decompose).
    pub fn decompose(&self, x: &[T]) -> Result<Vec<T>, WptError> {
        let mut out = vec![T::ZERO; self.output_len()];
        let mut scratch = vec![T::ZERO; self.scratch_len()];
        self.process_decompose(x, &mut out, &mut scratch)?;
        Ok(out)
    }

    // ---- internals -------------------------------------------------------------------------------------------

    /// Rebuilds a level-`level` node (natural index `node`, data `c`) alone up to level 0 in `out`.
    pub(crate) fn reconstruct_path(
        &self,
        c: &[T],
        level: usize,
        node: usize,
        out: &mut [T],
        scratch: &mut [T],
    ) {
        let (pa, rest) = scratch.split_at_mut(self.pingpong);
        let (pb, rest) = rest.split_at_mut(self.pingpong);
        let ext = &mut rest[..self.ext];
        let mut cur_in_a = None::<bool>;
        for l in (1..=level).rev() {
            let hi = (node >> (level - l)) & 1 == 1;
            let plen = self.lens[l - 1];
            let clen = self.lens[l];
            let (src, dst): (&[T], &mut [T]) = match (cur_in_a, l == 1) {
                (None, true) => (c, &mut *out),
                (None, false) => (c, &mut pa[..plen]),
                (Some(true), true) => (&pa[..clen], &mut *out),
                (Some(false), true) => (&pb[..clen], &mut *out),
                (Some(true), false) => (&pa[..clen], &mut pb[..plen]),
                (Some(false), false) => (&pb[..clen], &mut pa[..plen]),
            };
            let (e, o) = if hi {
                (&self.syn[2], &self.syn[3])
            } else {
                (&self.syn[0], &self.syn[1])
            };
            self.synth(src, e, o, None, &mut dst[..plen], ext);
            cur_in_a = Some(!cur_in_a.unwrap_or(false));
        }
    }

    /// Splits every node of level `l` (in `src`) into its two children at level `l + 1` (in `dst`).
    fn split_level(&self, src: &[T], l: usize, dst: &mut [T], ext: &mut [T]) {
        let n = self.lens[l];
        let nc = self.lens[l + 1];
        for (p, node) in src.chunks_exact(n).take(1 << l).enumerate() {
            let (lo, hi) = dst[2 * p * nc..(2 * p + 2) * nc].split_at_mut(nc);
            self.dwt(node, lo, hi, ext);
        }
    }

    /// Merges the children at level `l` (in `src`) into the nodes of level `l - 1` (in `dst`).
    pub(crate) fn merge_level(&self, src: &[T], l: usize, dst: &mut [T], ext: &mut [T]) {
        let nc = self.lens[l];
        let np = self.lens[l - 1];
        for (p, out) in dst.chunks_exact_mut(np).take(1 << (l - 1)).enumerate() {
            let a = &src[2 * p * nc..(2 * p + 1) * nc];
            let d = &src[(2 * p + 1) * nc..(2 * p + 2) * nc];
            self.synth(
                a,
                &self.syn[0],
                &self.syn[1],
                Some((d, &self.syn[2], &self.syn[3])),
                out,
                ext,
            );
        }
    }

    /// Merges two children into `out` (a parent of length `out.len()`): used by basis reconstruction.
    pub(crate) fn merge_pair(&self, a: &[T], d: &[T], out: &mut [T], ext: &mut [T]) {
        self.synth(
            a,
            &self.syn[0],
            &self.syn[1],
            Some((d, &self.syn[2], &self.syn[3])),
            out,
            ext,
        );
    }

    /// One DWT step of `x` into `lo` and `hi` (PyWavelets' `dwt`).
    fn dwt(&self, x: &[T], lo: &mut [T], hi: &mut [T], ext: &mut [T]) {
        dwt_kernel(self.mode, &self.an_lo, &self.an_hi, x, lo, hi, ext);
    }

    /// PyWavelets' `idwt` (one or two branches), first `out.len()` samples.
    fn synth(
        &self,
        a: &[T],
        ae: &[T],
        ao: &[T],
        d: Option<(&[T], &[T], &[T])>,
        out: &mut [T],
        ext: &mut [T],
    ) {
        let h2 = self.f / 2;
        let nc = a.len();
        match self.mode {
            Mode::Periodization => {
                // Periodic coefficients shifted by s, output offset r (see module notes in the tests).
                let s = h2 / 2; // ceil((h2 - 1) / 2)
                let r = 2 * s + 1 - h2;
                let elen = nc + h2;
                let (ea, ed) = ext.split_at_mut(elen);
                for (k, v) in ea.iter_mut().enumerate() {
                    *v = a[(k + nc * (s / nc + 1) - s) % nc];
                }
                let dd = d.map(|(d, de, dox)| {
                    let ed = &mut ed[..elen];
                    for (k, v) in ed.iter_mut().enumerate() {
                        *v = d[(k + nc * (s / nc + 1) - s) % nc];
                    }
                    (&*ed, de, dox)
                });
                synth_valid(&ea[..elen], ae, ao, dd, out, r);
            }
            _ => synth_valid(a, ae, ao, d, out, 0),
        }
    }
}

// ---- analysis kernels -----------------------------------------------------------------------------------------
//
// The hot path of a decomposition is one DWT step per node: the node's samples are copied, with the boundary
// extension of the mode, into a scratch buffer split by phase (`[even samples | odd samples]`), then both filters
// run over it. `dwt_kernel` is compiled once per CPU feature set below and picks the best one at run time
// (`multiversion`: the first call detects the features, later calls are one atomic load and a direct call). Every
// helper it calls is `#[inline(always)]`, so it is compiled with the clone's features.

/// Multiply-add `acc + a·b`: one fused multiply-add (one rounding) when `FMA`, else a multiply and an add.
///
/// `FMA` is only ever true inside code compiled for a target with a hardware FMA (`x86_64+fma`, AArch64), where
/// `mul_add` is one instruction; elsewhere `mul_add` would be a slow library call. `T` is `f32` or `f64` (the
/// [`Real`] trait is sealed), so the size picks the type, and the conversions through `f64` are identities that
/// the compiler removes (`f32 → f64 → f32` is exact).
#[inline(always)]
fn mac<T: Real, const FMA: bool>(acc: T, a: T, b: T) -> T {
    if !FMA {
        acc + a * b
    } else if core::mem::size_of::<T>() == 4 {
        let (a, b, c) = (a.to_f64() as f32, b.to_f64() as f32, acc.to_f64() as f32);
        T::from_f64(f64::from(a.mul_add(b, c)))
    } else {
        T::from_f64(a.to_f64().mul_add(b.to_f64(), acc.to_f64()))
    }
}

/// One DWT step of `x` into `lo` and `hi` (PyWavelets' `dwt` in `mode`, filters `al`/`ah` = the decomposition
/// filters reversed), with `ext` as scratch (at least `2·lo.len() + F − 2` long).
///
/// Compiled for AVX-512, AVX2 + FMA, AVX and NEON besides the baseline, and dispatched at run time. Results:
/// within a few ulps of the direct sum `Σ_m al[m]·x̃[2o+m]` (the sum order is fixed per build target, and with
/// FMA each tap is one rounding), so they can differ in the last bits between CPUs, never between calls.
#[multiversion(targets(
    "x86_64+avx512f+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+avx",
    "aarch64+neon"
))]
fn dwt_kernel<T: Real>(
    mode: Mode,
    al: &[T],
    ah: &[T],
    x: &[T],
    lo: &mut [T],
    hi: &mut [T],
    ext: &mut [T],
) {
    const FMA: bool = target_cfg_f!(any(target_feature = "fma", target_arch = "aarch64"));
    // Vector register width in bytes; a block of outputs is two registers per accumulator.
    // (AVX-512 implies AVX: 16 + 16 + 32.)
    const VB: usize = 16
        + 16 * target_cfg_f!(target_feature = "avx") as usize
        + 32 * target_cfg_f!(target_feature = "avx512f") as usize;
    const B64: usize = 2 * VB / 8;
    const S64: usize = VB / 8;
    const B32: usize = 2 * VB / 4;
    const S32: usize = VB / 4;
    let f = al.len();
    let nc = lo.len();
    let ext = &mut ext[..2 * nc + f - 2];
    fill_ext(mode, f, x, ext);
    if core::mem::size_of::<T>() == 8 {
        conv2::<T, FMA, B64, S64>(ext, al, ah, lo, hi);
    } else {
        conv2::<T, FMA, B32, S32>(ext, al, ah, lo, hi);
    }
}

/// Fills `ext` (`2·nc + F − 2` long) with the extended signal split by phase: extended sample `e` goes to
/// `ext[e / 2]` (even `e`) or `ext[half + e / 2]` (odd), so the kernel reads each phase with unit stride.
#[inline(always)]
fn fill_ext<T: Real>(mode: Mode, f: usize, x: &[T], ext: &mut [T]) {
    let n = x.len();
    let half = ext.len() / 2;
    let (ev, od) = ext.split_at_mut(half);
    match mode {
        Mode::Periodization => {
            let m = n + n % 2;
            let shift = 1 - (f / 2) as isize;
            let at = |e: usize| {
                let i = (e as isize + shift).rem_euclid(m as isize) as usize;
                x[i.min(n - 1)]
            };
            for (j, (a, b)) in ev.iter_mut().zip(od.iter_mut()).enumerate() {
                *a = at(2 * j);
                *b = at(2 * j + 1);
            }
        }
        mode => {
            // ext sample e = X(e + 2 - F): copy the middle pairwise, extend the edges.
            let off = (f - 2) / 2;
            let pairs = (n / 2).min(half - off);
            for ((a, b), p) in ev[off..off + pairs]
                .iter_mut()
                .zip(od[off..off + pairs].iter_mut())
                .zip(x.chunks_exact(2))
            {
                *a = p[0];
                *b = p[1];
            }
            let at = |e: usize| extend(x, e as isize - 2 * off as isize, mode);
            for j in (0..off).chain(off + pairs..half) {
                ev[j] = at(2 * j);
                od[j] = at(2 * j + 1);
            }
        }
    }
}

/// Both analysis filters over the phase-split extension, with the filter length picked at compile time for every
/// built-in wavelet.
#[inline(always)]
fn conv2<T: Real, const FMA: bool, const B: usize, const S: usize>(
    ext: &[T],
    al: &[T],
    ah: &[T],
    lo: &mut [T],
    hi: &mut [T],
) {
    match al.len() {
        2 => conv2_poly::<T, 1, FMA, B, S>(ext, al, ah, lo, hi),
        4 => conv2_poly::<T, 2, FMA, B, S>(ext, al, ah, lo, hi),
        6 => conv2_poly::<T, 3, FMA, B, S>(ext, al, ah, lo, hi),
        8 => conv2_poly::<T, 4, FMA, B, S>(ext, al, ah, lo, hi),
        10 => conv2_poly::<T, 5, FMA, B, S>(ext, al, ah, lo, hi),
        12 => conv2_poly::<T, 6, FMA, B, S>(ext, al, ah, lo, hi),
        14 => conv2_poly::<T, 7, FMA, B, S>(ext, al, ah, lo, hi),
        16 => conv2_poly::<T, 8, FMA, B, S>(ext, al, ah, lo, hi),
        18 => conv2_poly::<T, 9, FMA, B, S>(ext, al, ah, lo, hi),
        20 => conv2_poly::<T, 10, FMA, B, S>(ext, al, ah, lo, hi),
        24 => conv2_poly::<T, 12, FMA, B, S>(ext, al, ah, lo, hi),
        30 => conv2_poly::<T, 15, FMA, B, S>(ext, al, ah, lo, hi),
        _ => conv2_dyn::<T, FMA>(ext, al, ah, lo, hi),
    }
}

/// `lo[o] = Σ_m al[m]·x̃[2o+m]`, `hi[o]` likewise, for a filter of `2H` taps known at compile time.
///
/// `ext` holds the extended signal `x̃` split by phase, `[even samples | odd samples]`, so tap `m = 2t + p` of
/// output `o` reads sample `o + t` of phase `p`. Outputs go in blocks of `B` (two vector registers per
/// accumulator), then blocks of `S` (one register), the last block of each size overlapping the previous one
/// (recomputing a few outputs to the same values) instead of a scalar tail; only nodes shorter than `S` run
/// one output at a time. Every output is computed by the same sequence of operations whatever its block, so
/// the result does not depend on where a block starts.
#[inline(always)]
fn conv2_poly<T: Real, const H: usize, const FMA: bool, const B: usize, const S: usize>(
    ext: &[T],
    al: &[T],
    ah: &[T],
    lo: &mut [T],
    hi: &mut [T],
) {
    let nc = lo.len();
    debug_assert_eq!(hi.len(), nc);
    debug_assert_eq!(ext.len(), 2 * (nc + H - 1));
    debug_assert!(al.len() == 2 * H && ah.len() == 2 * H);
    // Taps by filter and phase: [lo even, lo odd, hi even, hi odd][t] = al[2t], al[2t + 1], ah[2t], ah[2t + 1].
    let mut taps = [[T::ZERO; H]; 4];
    for t in 0..H {
        taps[0][t] = al[2 * t];
        taps[1][t] = al[2 * t + 1];
        taps[2][t] = ah[2 * t];
        taps[3][t] = ah[2 * t + 1];
    }
    let (ev, od) = ext.split_at(nc + H - 1);
    if nc >= B {
        conv2_blocks::<T, H, FMA, B>(ev, od, &taps, lo, hi);
    } else if nc >= S {
        conv2_blocks::<T, H, FMA, S>(ev, od, &taps, lo, hi);
    } else {
        for o in 0..nc {
            conv2_block::<T, H, FMA, 1>(ev, od, &taps, o, lo, hi);
        }
    }
}

/// Blocks of `B` outputs over `lo.len() ≥ B`, the last one overlapping.
#[inline(always)]
fn conv2_blocks<T: Real, const H: usize, const FMA: bool, const B: usize>(
    ev: &[T],
    od: &[T],
    taps: &[[T; H]; 4],
    lo: &mut [T],
    hi: &mut [T],
) {
    let nc = lo.len();
    debug_assert!(nc >= B);
    let mut base = 0;
    while base + B <= nc {
        conv2_block::<T, H, FMA, B>(ev, od, taps, base, lo, hi);
        base += B;
    }
    if base < nc {
        conv2_block::<T, H, FMA, B>(ev, od, taps, nc - B, lo, hi);
    }
}

/// Outputs `base..base + B`: for each tap, one unit-stride multiply-add per phase and filter, with the even and
/// the odd phase in separate accumulators (independent dependency chains), added at the end.
#[inline(always)]
fn conv2_block<T: Real, const H: usize, const FMA: bool, const B: usize>(
    ev: &[T],
    od: &[T],
    taps: &[[T; H]; 4],
    base: usize,
    lo: &mut [T],
    hi: &mut [T],
) {
    let e = &ev[base..base + B + H - 1];
    let o = &od[base..base + B + H - 1];
    let mut le = [T::ZERO; B];
    let mut lod = [T::ZERO; B];
    let mut he = [T::ZERO; B];
    let mut hod = [T::ZERO; B];
    for j in 0..B {
        le[j] = e[j] * taps[0][0];
        lod[j] = o[j] * taps[1][0];
        he[j] = e[j] * taps[2][0];
        hod[j] = o[j] * taps[3][0];
    }
    for t in 1..H {
        let (we, wo) = (&e[t..t + B], &o[t..t + B]);
        for j in 0..B {
            le[j] = mac::<T, FMA>(le[j], we[j], taps[0][t]);
            lod[j] = mac::<T, FMA>(lod[j], wo[j], taps[1][t]);
            he[j] = mac::<T, FMA>(he[j], we[j], taps[2][t]);
            hod[j] = mac::<T, FMA>(hod[j], wo[j], taps[3][t]);
        }
    }
    let (lb, hb) = (&mut lo[base..base + B], &mut hi[base..base + B]);
    for j in 0..B {
        lb[j] = le[j] + lod[j];
        hb[j] = he[j] + hod[j];
    }
}

/// [`conv2_poly`] for any filter length (not used by the built-in wavelets).
#[inline(always)]
fn conv2_dyn<T: Real, const FMA: bool>(ext: &[T], al: &[T], ah: &[T], lo: &mut [T], hi: &mut [T]) {
    let h = al.len() / 2;
    let (ev, od) = ext.split_at(ext.len() / 2);
    for (o, (l, hv)) in lo.iter_mut().zip(hi.iter_mut()).enumerate() {
        let (mut le, mut lod, mut he, mut hod) = (T::ZERO, T::ZERO, T::ZERO, T::ZERO);
        for (t, (&e, &d)) in ev[o..o + h].iter().zip(&od[o..o + h]).enumerate() {
            le = mac::<T, FMA>(le, e, al[2 * t]);
            lod = mac::<T, FMA>(lod, d, al[2 * t + 1]);
            he = mac::<T, FMA>(he, e, ah[2 * t]);
            hod = mac::<T, FMA>(hod, d, ah[2 * t + 1]);
        }
        *l = le + lod;
        *hv = he + hod;
    }
}

/// `out[i] = z[i + r]` with `z[2q] = Σ_t c[q+t]·e[t]` and `z[2q+1] = Σ_t c[q+t]·o[t]` (plus the second branch),
/// `r` 0 or 1. Compiled per CPU feature set like the analysis kernel.
///
/// Written as output pairs: `out[2k] = Σ_t a[k+t]·f0[t]` and `out[2k+1] = Σ_t a[k+s+t]·f1[t]` with
/// `(f0, f1, s) = (e, o, 0)` for `r = 0` and `(o, e, 1)` for `r = 1`, so a block of `k` reads each tap with unit
/// stride (vectorised), the branches in separate accumulators added at the end.
#[multiversion(targets(
    "x86_64+avx512f+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+avx",
    "aarch64+neon"
))]
fn synth_valid<T: Real>(
    a: &[T],
    ae: &[T],
    ao: &[T],
    d: Option<(&[T], &[T], &[T])>,
    out: &mut [T],
    r: usize,
) {
    const FMA: bool = target_cfg_f!(any(target_feature = "fma", target_arch = "aarch64"));
    // (AVX-512 implies AVX: 16 + 16 + 32.)
    const VB: usize = 16
        + 16 * target_cfg_f!(target_feature = "avx") as usize
        + 32 * target_cfg_f!(target_feature = "avx512f") as usize;
    const B64: usize = VB / 8;
    const B32: usize = VB / 4;
    debug_assert!(r <= 1);
    let (f0, f1, s) = if r == 0 { (ae, ao, 0) } else { (ao, ae, 1) };
    let two = d.is_some();
    let (d, g0, g1) = match d {
        Some((d, de, dox)) if r == 0 => (d, de, dox),
        Some((d, de, dox)) => (d, dox, de),
        None => (a, f0, f1),
    };
    match (two, core::mem::size_of::<T>() == 8) {
        (true, true) => synth_pairs::<T, FMA, true, B64>(a, f0, f1, d, g0, g1, s, out),
        (true, false) => synth_pairs::<T, FMA, true, B32>(a, f0, f1, d, g0, g1, s, out),
        (false, true) => synth_pairs::<T, FMA, false, B64>(a, f0, f1, d, g0, g1, s, out),
        (false, false) => synth_pairs::<T, FMA, false, B32>(a, f0, f1, d, g0, g1, s, out),
    }
}

/// Output pairs `k0..k0 + B` of [`synth_pairs`] into `out[2·k0..2·(k0 + B)]`.
#[inline(always)]
fn synth_block<T: Real, const FMA: bool, const TWO: bool, const B: usize>(
    a: &[T],
    (f0, f1): (&[T], &[T]),
    (d, g0, g1): (&[T], &[T], &[T]),
    s: usize,
    k0: usize,
    out: &mut [T],
) {
    let mut x0 = [T::ZERO; B];
    let mut x1 = [T::ZERO; B];
    let mut y0 = [T::ZERO; B];
    let mut y1 = [T::ZERO; B];
    for t in 0..f0.len() {
        let (wa0, wa1) = (&a[k0 + t..k0 + t + B], &a[k0 + s + t..k0 + s + t + B]);
        for j in 0..B {
            x0[j] = mac::<T, FMA>(x0[j], wa0[j], f0[t]);
            x1[j] = mac::<T, FMA>(x1[j], wa1[j], f1[t]);
        }
        if TWO {
            let (wd0, wd1) = (&d[k0 + t..k0 + t + B], &d[k0 + s + t..k0 + s + t + B]);
            for j in 0..B {
                y0[j] = mac::<T, FMA>(y0[j], wd0[j], g0[t]);
                y1[j] = mac::<T, FMA>(y1[j], wd1[j], g1[t]);
            }
        }
    }
    let ob = &mut out[2 * k0..2 * k0 + 2 * B];
    for j in 0..B {
        ob[2 * j] = if TWO { x0[j] + y0[j] } else { x0[j] };
        ob[2 * j + 1] = if TWO { x1[j] + y1[j] } else { x1[j] };
    }
}

/// The body of [`synth_valid`]: blocks of `B` output pairs (the last overlapping), then a last odd output.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn synth_pairs<T: Real, const FMA: bool, const TWO: bool, const B: usize>(
    a: &[T],
    f0: &[T],
    f1: &[T],
    d: &[T],
    g0: &[T],
    g1: &[T],
    s: usize,
    out: &mut [T],
) {
    let len = out.len();
    let pairs = len / 2;
    let (fs, gs) = ((f0, f1), (d, g0, g1));
    if pairs >= B {
        let mut k0 = 0;
        while k0 + B <= pairs {
            synth_block::<T, FMA, TWO, B>(a, fs, gs, s, k0, out);
            k0 += B;
        }
        if k0 < pairs {
            synth_block::<T, FMA, TWO, B>(a, fs, gs, s, pairs - B, out);
        }
    } else {
        for k0 in 0..pairs {
            synth_block::<T, FMA, TWO, 1>(a, fs, gs, s, k0, out);
        }
    }
    if len % 2 == 1 {
        // out[len - 1] = out[2k] for k = len / 2: the even branch only.
        let k = pairs;
        let mut x = T::ZERO;
        let mut y = T::ZERO;
        for t in 0..f0.len() {
            x = mac::<T, FMA>(x, a[k + t], f0[t]);
            if TWO {
                y = mac::<T, FMA>(y, d[k + t], g0[t]);
            }
        }
        out[len - 1] = if TWO { x + y } else { x };
    }
}

/// The extended signal at index `i` (outside `0..n`) for a non-periodization mode.
#[inline(always)]
fn extend<T: Real>(x: &[T], i: isize, mode: Mode) -> T {
    let n = x.len() as isize;
    if (0..n).contains(&i) {
        return x[i as usize];
    }
    match mode {
        Mode::Zero => T::ZERO,
        Mode::Constant => {
            if i < 0 {
                x[0]
            } else {
                x[n as usize - 1]
            }
        }
        Mode::Periodic => x[i.rem_euclid(n) as usize],
        // One reflection away (every edge sample of a signal longer than the filter): no division.
        Mode::Symmetric if (-n..0).contains(&i) => x[(-1 - i) as usize],
        Mode::Symmetric if (n..2 * n).contains(&i) => x[(2 * n - 1 - i) as usize],
        Mode::Symmetric => {
            let m = i.rem_euclid(2 * n);
            x[if m < n { m } else { 2 * n - 1 - m } as usize]
        }
        Mode::Reflect => {
            if n == 1 {
                return x[0];
            }
            let m = i.rem_euclid(2 * n - 2);
            x[if m < n { m } else { 2 * n - 2 - m } as usize]
        }
        Mode::Periodization => unreachable!("periodization is handled separately"),
    }
}

/// Sum of squares.
///
/// Summed in 32 interleaved partial sums (then added pairwise, then the tail), so the loop vectorises and is
/// not bound by the latency of one running sum; compiled per CPU feature set like the decomposition kernel (fused
/// multiply-adds where the CPU has them). The result may differ from a sequential sum in the last bits.
#[multiversion(targets(
    "x86_64+avx512f+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+avx",
    "aarch64+neon"
))]
pub fn energy<T: Real>(x: &[T]) -> T {
    const FMA: bool = target_cfg_f!(any(target_feature = "fma", target_arch = "aarch64"));
    energy_body::<T, FMA, 32>(x)
}

/// Sum of squares in `L` partial sums (`L` a power of two).
#[inline(always)]
fn energy_body<T: Real, const FMA: bool, const L: usize>(x: &[T]) -> T {
    let chunks = x.chunks_exact(L);
    let tail = chunks.remainder();
    let mut acc = [T::ZERO; L];
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a = mac::<T, FMA>(*a, v, v);
        }
    }
    let mut w = L;
    while w > 1 {
        w /= 2;
        for j in 0..w {
            acc[j] += acc[j + w];
        }
    }
    let mut s = acc[0];
    for &v in tail {
        s = mac::<T, FMA>(s, v, v);
    }
    s
}

/// The energy of each level-L node reconstructed alone — what [`WptPlan::process_reconstruct_node`] followed by
/// [`energy`] gives — computed from the node's coefficients without reconstructing anything.
///
/// Rebuilding node `i` from its `m` coefficients `c` is linear, `y = S_i c` (`S_i` is `n × m`), so its energy is
/// the quadratic form `‖y‖² = cᵀ G_i c` with the Gram matrix `G_i = S_iᵀ S_i`. The plan computes the `G_i` once
/// (one reconstruction per unit coefficient vector, with the plan's own synthesis, so every boundary mode and
/// trimming is the plan's) and keeps their upper triangles; a call then costs `nodes · m (m + 1) / 2`
/// multiply-adds instead of `nodes` reconstructions of `≈ 2 n · F / 2` each (db4 level 7 of 1050 samples:
/// 128 · 120 ≈ 15 k multiply-adds against ≈ 1 M). The two agree to rounding (tested ≤ 1e-9 relative); a form that
/// rounds below zero for a node of (near) zero energy is returned as 0.
///
/// Planning allocates `nodes · m (m + 1) / 2` values (db4 level 7 of 1050 samples: 15 360, 123 kB in f64) and
/// does `nodes · m` path reconstructions; [`process`](Self::process) does not allocate.
///
/// ```
/// use robodiag_dsp::wavelet::Wavelet;
/// use robodiag_dsp::wpt::{Mode, WptNodeEnergyPlan, WptPlan, energy};
///
/// let x: Vec<f64> = (0..1050).map(|i| (i as f64 * 0.37).sin()).collect();
/// let plan = WptPlan::<f64>::new(&Wavelet::from_name("db4").unwrap(), 1050, 7, Mode::Symmetric).unwrap();
/// let coeffs = plan.decompose(&x).unwrap();
/// let gram = WptNodeEnergyPlan::new(&plan);
/// let mut fast = vec![0.0; plan.nodes()];
/// gram.process(&coeffs, &mut fast).unwrap();
/// let (mut y, mut scratch) = (vec![0.0; 1050], vec![0.0; plan.scratch_len()]);
/// plan.process_reconstruct_node(&coeffs, 5, &mut y, &mut scratch).unwrap();
/// assert!((fast[5] - energy(&y)).abs() <= 1e-9 * energy(&y).max(1e-300));
/// ```
#[derive(Debug, Clone)]
pub struct WptNodeEnergyPlan<T: Real> {
    nodes: usize,
    node_len: usize,
    /// Per node, the upper triangle of `G_i` row by row, off-diagonal entries doubled.
    gram: Vec<T>,
}

impl<T: Real> WptNodeEnergyPlan<T> {
    /// Plans the node energies of `plan`'s level-L nodes (allocates; see the type's docs for the cost).
    pub fn new(plan: &WptPlan<T>) -> Self {
        let (nodes, m, n) = (plan.nodes(), plan.node_len(), plan.signal_len());
        let mut columns = vec![T::ZERO; m * n];
        let mut unit = vec![T::ZERO; m];
        let mut scratch = vec![T::ZERO; plan.scratch_len()];
        let mut gram = Vec::with_capacity(nodes * m * (m + 1) / 2);
        for node in 0..nodes {
            for (j, column) in columns.chunks_exact_mut(n).enumerate() {
                unit.fill(T::ZERO);
                unit[j] = T::ONE;
                plan.reconstruct_path(&unit, plan.level, node, column, &mut scratch);
            }
            for a in 0..m {
                let ca = &columns[a * n..(a + 1) * n];
                for b in a..m {
                    let cb = &columns[b * n..(b + 1) * n];
                    let dot: f64 = ca
                        .iter()
                        .zip(cb)
                        .map(|(&u, &v)| u.to_f64() * v.to_f64())
                        .sum();
                    gram.push(T::from_f64(if a == b { dot } else { 2.0 * dot }));
                }
            }
        }
        Self {
            nodes,
            node_len: m,
            gram,
        }
    }

    /// Number of level-L nodes (the length of `energies`).
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// The energy of each level-L node of `coeffs` (natural order, `nodes() × node_len()` as
    /// [`WptPlan::process_decompose`] writes them) reconstructed alone, into `energies` (length
    /// [`nodes`](Self::nodes), natural order). Does not allocate.
    ///
    /// # Errors
    ///
    /// [`WptError::Length`] for wrong buffer lengths.
    pub fn process(&self, coeffs: &[T], energies: &mut [T]) -> Result<(), WptError> {
        let m = self.node_len;
        WptPlan::<T>::check("coefficients", self.nodes * m, coeffs.len())?;
        WptPlan::<T>::check("energies", self.nodes, energies.len())?;
        let tri = m * (m + 1) / 2;
        for ((e, c), g) in energies
            .iter_mut()
            .zip(coeffs.chunks_exact(m))
            .zip(self.gram.chunks_exact(tri))
        {
            let mut total = T::ZERO;
            let mut at = 0;
            for a in 0..m {
                let row = &g[at..at + (m - a)];
                let mut s = T::ZERO;
                for (&gab, &cb) in row.iter().zip(&c[a..]) {
                    s += gab * cb;
                }
                total += c[a] * s;
                at += m - a;
            }
            *e = if total > T::ZERO { total } else { T::ZERO };
        }
        Ok(())
    }
}

#[cfg(test)]
mod node_energy_tests {
    use super::*;
    use crate::wavelet::Wavelet;

    fn signal(n: usize) -> Vec<f64> {
        let mut s = 0x5EED_u64;
        (0..n)
            .map(|i| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (i as f64 * 0.37).sin()
                    + 0.1 * (i as f64 * 3.1).cos()
                    + ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
            .collect()
    }

    /// The Gram path equals reconstructing each node and summing its squares, to 1e-9 relative, for the
    /// first paper's setting and a sweep of wavelets, modes, lengths and levels.
    #[test]
    fn gram_energies_equal_the_reconstructed_node_energies() {
        let cases = [
            ("db4", 1050, 7, Mode::Symmetric),
            ("db4", 1050, 3, Mode::Symmetric),
            ("db4", 1000, 5, Mode::Periodization),
            ("sym5", 777, 4, Mode::Reflect),
            ("db1", 512, 6, Mode::Zero),
            ("db2", 301, 3, Mode::Periodic),
            ("coif1", 400, 4, Mode::Constant),
        ];
        for (name, n, level, mode) in cases {
            let w = Wavelet::from_name(name).unwrap();
            let plan = WptPlan::<f64>::new(&w, n, level, mode).unwrap();
            let x = signal(n);
            let coeffs = plan.decompose(&x).unwrap();
            let gram = WptNodeEnergyPlan::new(&plan);
            let mut fast = vec![0.0; plan.nodes()];
            gram.process(&coeffs, &mut fast).unwrap();
            let mut y = vec![0.0; n];
            let mut scratch = vec![0.0; plan.scratch_len()];
            let total: f64 = x.iter().map(|v| v * v).sum();
            for (node, &f) in fast.iter().enumerate() {
                plan.process_reconstruct_node(&coeffs, node, &mut y, &mut scratch)
                    .unwrap();
                let slow = energy(&y);
                assert!(
                    (f - slow).abs() <= 1e-9 * slow.max(1e-12 * total),
                    "{name} n={n} L={level} {mode:?} node {node}: gram {f}, reconstructed {slow}"
                );
            }
        }
    }

    #[test]
    fn wrong_lengths_are_errors() {
        let w = Wavelet::from_name("db4").unwrap();
        let plan = WptPlan::<f64>::new(&w, 100, 2, Mode::Symmetric).unwrap();
        let gram = WptNodeEnergyPlan::new(&plan);
        let mut e = vec![0.0; 4];
        assert!(matches!(
            gram.process(&vec![0.0; plan.output_len() - 1], &mut e),
            Err(WptError::Length { .. })
        ));
        assert!(matches!(
            gram.process(&vec![0.0; plan.output_len()], &mut e[..3]),
            Err(WptError::Length { .. })
        ));
        gram.process(&vec![0.0; plan.output_len()], &mut e).unwrap();
        assert_eq!(e, [0.0; 4]);
    }

    #[test]
    fn f32_plan_agrees_with_f64_to_f32_precision() {
        let w = Wavelet::from_name("db4").unwrap();
        let x = signal(1050);
        let p64 = WptPlan::<f64>::new(&w, 1050, 7, Mode::Symmetric).unwrap();
        let p32 = WptPlan::<f32>::new(&w, 1050, 7, Mode::Symmetric).unwrap();
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let (c64, c32) = (p64.decompose(&x).unwrap(), p32.decompose(&x32).unwrap());
        let (mut e64, mut e32) = (vec![0.0; 128], vec![0f32; 128]);
        WptNodeEnergyPlan::new(&p64)
            .process(&c64, &mut e64)
            .unwrap();
        WptNodeEnergyPlan::new(&p32)
            .process(&c32, &mut e32)
            .unwrap();
        let total: f64 = e64.iter().sum();
        for (a, b) in e64.iter().zip(&e32) {
            assert!(
                (a - f64::from(*b)).abs() <= 1e-4 * a.max(1e-6 * total),
                "{a} vs {b}"
            );
        }
    }
}

#[cfg(test)]
mod kernel_tests {
    //! The run-time dispatch runs one clone per machine, so the others' code paths (block sizes, FMA or not) are
    //! exercised here directly: the same generic bodies with every configuration a clone can pick, against the
    //! direct sums. (Target features change instruction selection, not these semantics.)
    use super::*;

    fn values(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
            })
            .collect()
    }

    type Conv = fn(&[f64], &[f64], &[f64], &mut [f64], &mut [f64]);
    type Conv32 = fn(&[f32], &[f32], &[f32], &mut [f32], &mut [f32]);

    #[test]
    fn analysis_every_block_configuration_matches_the_direct_sum() {
        let configs: [(&str, Conv); 6] = [
            ("sse2", conv2::<f64, false, 4, 2>),
            ("sse2+fma", conv2::<f64, true, 4, 2>),
            ("avx", conv2::<f64, false, 8, 4>),
            ("avx2+fma", conv2::<f64, true, 8, 4>),
            ("avx512", conv2::<f64, false, 16, 8>),
            ("avx512+fma", conv2::<f64, true, 16, 8>),
        ];
        let configs32: [(&str, Conv32); 3] = [
            ("sse2 f32", conv2::<f32, false, 8, 4>),
            ("avx2+fma f32", conv2::<f32, true, 16, 8>),
            ("avx512+fma f32", conv2::<f32, true, 32, 16>),
        ];
        // Every built-in filter length, plus 22 (the generic-length path).
        for f in [2usize, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 30] {
            let h = f / 2;
            for nc in [1usize, 2, 3, 5, 7, 8, 9, 15, 16, 17, 31, 33, 40, 100] {
                let ext = values(2 * (nc + h - 1), (f * 1000 + nc) as u64);
                let al = values(f, f as u64 + 1);
                let ah = values(f, f as u64 + 2);
                let (ev, od) = ext.split_at(nc + h - 1);
                let xe = |e: usize| {
                    if e.is_multiple_of(2) {
                        ev[e / 2]
                    } else {
                        od[e / 2]
                    }
                };
                let want_lo: Vec<f64> = (0..nc)
                    .map(|o| (0..f).map(|m| al[m] * xe(2 * o + m)).sum())
                    .collect();
                let want_hi: Vec<f64> = (0..nc)
                    .map(|o| (0..f).map(|m| ah[m] * xe(2 * o + m)).sum())
                    .collect();
                for (name, conv) in configs {
                    let (mut lo, mut hi) = (vec![f64::NAN; nc], vec![f64::NAN; nc]);
                    conv(&ext, &al, &ah, &mut lo, &mut hi);
                    for o in 0..nc {
                        assert!(
                            (lo[o] - want_lo[o]).abs() < 1e-13
                                && (hi[o] - want_hi[o]).abs() < 1e-13,
                            "{name} F={f} nc={nc} o={o}: {} vs {}, {} vs {}",
                            lo[o],
                            want_lo[o],
                            hi[o],
                            want_hi[o]
                        );
                    }
                }
                let e32: Vec<f32> = ext.iter().map(|&v| v as f32).collect();
                let (al32, ah32): (Vec<f32>, Vec<f32>) = (
                    al.iter().map(|&v| v as f32).collect(),
                    ah.iter().map(|&v| v as f32).collect(),
                );
                for (name, conv) in configs32 {
                    let (mut lo, mut hi) = (vec![f32::NAN; nc], vec![f32::NAN; nc]);
                    conv(&e32, &al32, &ah32, &mut lo, &mut hi);
                    for o in 0..nc {
                        assert!(
                            (f64::from(lo[o]) - want_lo[o]).abs() < 1e-4
                                && (f64::from(hi[o]) - want_hi[o]).abs() < 1e-4,
                            "{name} F={f} nc={nc} o={o}"
                        );
                    }
                }
            }
        }
    }

    type Synth = fn(&[f64], &[f64], &[f64], &[f64], &[f64], &[f64], usize, &mut [f64]);

    #[test]
    fn synthesis_every_block_configuration_matches_the_direct_sum() {
        let one: [(&str, Synth); 6] = [
            ("sse2", synth_pairs::<f64, false, false, 2>),
            ("avx2+fma", synth_pairs::<f64, true, false, 4>),
            ("avx512+fma", synth_pairs::<f64, true, false, 8>),
            ("sse2 two", synth_pairs::<f64, false, true, 2>),
            ("avx2+fma two", synth_pairs::<f64, true, true, 4>),
            ("avx512 two", synth_pairs::<f64, false, true, 8>),
        ];
        for h2 in [1usize, 2, 3, 4, 5, 7, 15] {
            for len in [1usize, 2, 3, 4, 5, 8, 9, 16, 17, 33, 64, 101] {
                for r in 0..2 {
                    let nc = (len + r).div_ceil(2) + h2;
                    let a = values(nc, (h2 * 100 + len) as u64);
                    let d = values(nc, (h2 * 100 + len) as u64 + 7);
                    let (ae, ao) = (values(h2, 1), values(h2, 2));
                    let (de, dox) = (values(h2, 3), values(h2, 4));
                    // out[i] = z[i + r], z[2q] = Σ_t c[q+t]·e[t], z[2q+1] = Σ_t c[q+t]·o[t].
                    let z = |c: &[f64], e: &[f64], o: &[f64], k: usize| -> f64 {
                        let f = if k.is_multiple_of(2) { e } else { o };
                        (0..h2).map(|t| c[k / 2 + t] * f[t]).sum()
                    };
                    let (f0, f1, s) = if r == 0 { (&ae, &ao, 0) } else { (&ao, &ae, 1) };
                    let (g0, g1) = if r == 0 { (&de, &dox) } else { (&dox, &de) };
                    for (name, synth) in one {
                        let two = name.ends_with("two");
                        let mut out = vec![f64::NAN; len];
                        synth(&a, f0, f1, &d, g0, g1, s, &mut out);
                        for (i, &y) in out.iter().enumerate() {
                            let mut want = z(&a, &ae, &ao, i + r);
                            if two {
                                want += z(&d, &de, &dox, i + r);
                            }
                            assert!(
                                (y - want).abs() < 1e-13,
                                "{name} h2={h2} len={len} r={r} i={i}: {y} vs {want}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn energy_bodies() {
        for n in [0usize, 1, 7, 31, 32, 33, 100, 1096] {
            let x = values(n, n as u64);
            let want: f64 = x.iter().map(|v| v * v).sum();
            for got in [
                energy_body::<f64, false, 32>(&x),
                energy_body::<f64, true, 32>(&x),
                energy(&x),
            ] {
                assert!((got - want).abs() < 1e-12 * (1.0 + want), "n={n}");
            }
        }
    }
}
