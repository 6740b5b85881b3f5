//! Random-forest and extra-trees inference from scikit-learn's flat tree arrays.
//!
//! A forest file holds, per tree, the arrays of scikit-learn's `tree_` object as they are:
//! `children_left`, `children_right` (`-1` for a leaf), `feature`, `threshold` and `value` (flattened
//! `n_nodes × n_classes`; since scikit-learn 1.4 a classifier's `tree_.value` holds the class *fractions*
//! of each node, and 1.9's `DecisionTreeClassifier.predict_proba` returns the leaf's row as it is).
//! Random forests and extra trees differ only in training, so one type serves both.
//!
//! # Layout
//!
//! [`Forest::from_file`] validates each tree (children after their parent — scikit-learn's depth-first
//! numbering — so no cycles; each node with exactly one parent; features in range; finite values; leaves
//! that are fractions) and renumbers it breadth-first so that the two children of a node are adjacent.
//! All trees share one flat `Vec` of 12-byte nodes `{threshold: f32, feature: u32, left: u32}`: the
//! walk is `i = left + (x > threshold)` until a leaf, whose `left` indexes a flat table of leaf
//! probabilities. No pointers, no allocation per call.
//!
//! # Parity with scikit-learn
//!
//! scikit-learn casts the features to `float32` and tests `x32 <= threshold` with a `float64` threshold.
//! For a float32 `x`, `x <= t` holds exactly when `x <= t↓`, where `t↓` is the largest float32 not above
//! `t`, so each threshold is stored rounded *down* to float32 and the comparison is done in float32 —
//! the same branch for every input. `predict_proba` then sums the trees' leaf rows into zeros in tree
//! order and divides by the tree count; [`Forest::predict_into`] does the same operations in the same
//! order, so the probabilities are bit-identical to scikit-learn's.
//!
//! ```
//! use robodiag_models::forest::{Forest, ForestFile, ForestKind, TreeFile};
//! // One stump: x0 <= 0.5 → class 0, else class 1.
//! let tree = TreeFile {
//!     children_left: vec![1, -1, -1],
//!     children_right: vec![2, -1, -1],
//!     feature: vec![0, -2, -2],
//!     threshold: vec![0.5, -2.0, -2.0],
//!     value: vec![0.5, 0.5, 1.0, 0.0, 0.0, 1.0],
//! };
//! let file = ForestFile {
//!     format: "robodiag-forest".into(),
//!     version: 1,
//!     kind: ForestKind::RandomForest,
//!     n_features: 1,
//!     n_classes: 2,
//!     trees: vec![tree],
//!     feature_importances: None,
//! };
//! let forest = Forest::from_file(file).unwrap();
//! let mut p = [0.0; 2];
//! forest.predict_into(&[0.5], &mut p).unwrap();
//! assert_eq!(p, [1.0, 0.0]);
//! forest.predict_into(&[0.6], &mut p).unwrap();
//! assert_eq!(p, [0.0, 1.0]);
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{
    BundleProblem, Finite, InvalidField, PredictError, check_finite, check_io, check_len,
    check_row_finite,
};

/// The `format` value of a forest file.
pub const FOREST_FORMAT: &str = "robodiag-forest";
/// The forest file version this crate reads.
pub const FOREST_VERSION: u32 = 1;

/// Tolerance on a leaf's class fractions summing to 1.
const LEAF_SUM_TOLERANCE: f64 = 1e-6;

/// Which scikit-learn ensemble trained the trees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ForestKind {
    /// `RandomForestClassifier`.
    RandomForest,
    /// `ExtraTreesClassifier`.
    ExtraTrees,
}

impl ForestKind {
    /// The name used in bundle files: `random_forest` or `extra_trees`.
    pub fn name(self) -> &'static str {
        match self {
            Self::RandomForest => "random_forest",
            Self::ExtraTrees => "extra_trees",
        }
    }
}

/// One tree as scikit-learn stores it (`estimator.tree_`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TreeFile {
    /// `tree_.children_left`: the left child of each node, `-1` for a leaf.
    pub children_left: Vec<i64>,
    /// `tree_.children_right`: the right child of each node, `-1` for a leaf.
    pub children_right: Vec<i64>,
    /// `tree_.feature`: the split feature (`-2` at leaves; ignored there).
    pub feature: Vec<i64>,
    /// `tree_.threshold`: go left when `float32(x[feature]) <= threshold` (ignored at leaves).
    pub threshold: Vec<f64>,
    /// `tree_.value[:, 0, :].ravel()`: `n_nodes × n_classes` class fractions.
    pub value: Vec<f64>,
}

/// A forest file (`forest.json` / `extra_trees.json` in a bundle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForestFile {
    /// Must be `"robodiag-forest"`.
    pub format: String,
    /// Must be 1.
    pub version: u32,
    /// `random_forest` or `extra_trees`.
    pub kind: ForestKind,
    /// Input features (`n_features_in_`).
    pub n_features: usize,
    /// Classes (`n_classes_`); the columns of `value` and of the output.
    pub n_classes: usize,
    /// `estimators_[i].tree_`, in the forest's order.
    pub trees: Vec<TreeFile>,
    /// `feature_importances_`, for reports (optional; not used for inference).
    #[serde(default)]
    pub feature_importances: Option<Vec<f64>>,
}

/// Marks a leaf in [`Node::feature`].
const LEAF: u32 = u32::MAX;

/// A node of the flat layout: an internal node goes to `left` when `x32 <= threshold`, else to
/// `left + 1`; a leaf (`feature == LEAF`) has its leaf-table row in `left`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C)]
struct Node {
    threshold: f32,
    feature: u32,
    left: u32,
}

/// Shape statistics of one tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TreeStats {
    /// Nodes.
    pub nodes: usize,
    /// Leaves.
    pub leaves: usize,
    /// Depth (a lone leaf has depth 0).
    pub depth: usize,
}

/// A validated forest in the flat layout.
#[derive(Debug, Clone, PartialEq)]
pub struct Forest {
    kind: ForestKind,
    n_features: usize,
    n_classes: usize,
    nodes: Vec<Node>,
    /// Index of each tree's root in `nodes`.
    roots: Vec<u32>,
    /// `n_leaves × n_classes` leaf rows.
    leaf_values: Vec<f64>,
    stats: Vec<TreeStats>,
    feature_importances: Option<Vec<f64>>,
}

impl Forest {
    /// Validates a forest file and builds the flat layout.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] naming the field (`trees[3].children_left[17]`): wrong format or version, no
    /// trees, arrays of mismatched lengths, a child index not after its parent or past the end, a node
    /// with two parents or none, a feature index out of range, a non-finite threshold or value, a leaf
    /// whose values are negative or do not sum to 1.
    pub fn from_file(file: ForestFile) -> Result<Self, InvalidField> {
        if file.format != FOREST_FORMAT {
            return Err(InvalidField::new(
                "format",
                BundleProblem::Format {
                    expected: FOREST_FORMAT,
                    found: file.format,
                },
            ));
        }
        if file.version != FOREST_VERSION {
            return Err(InvalidField::new(
                "version",
                BundleProblem::Version {
                    expected: FOREST_VERSION,
                    found: file.version,
                },
            ));
        }
        if file.n_features == 0 || file.n_features >= LEAF as usize {
            let value = file.n_features as f64;
            return Err(InvalidField::new(
                "n_features",
                BundleProblem::OutOfRange {
                    value,
                    min: 1.0,
                    max: f64::from(LEAF - 1),
                },
            ));
        }
        if file.n_classes < 2 {
            let value = file.n_classes as f64;
            return Err(InvalidField::new(
                "n_classes",
                BundleProblem::OutOfRange {
                    value,
                    min: 2.0,
                    max: f64::MAX,
                },
            ));
        }
        if file.trees.is_empty() {
            return Err(InvalidField::new("trees", BundleProblem::Empty));
        }
        if let Some(imp) = &file.feature_importances {
            check_len("feature_importances", imp.len(), file.n_features)?;
            check_finite("feature_importances", imp)?;
        }
        let mut forest = Self {
            kind: file.kind,
            n_features: file.n_features,
            n_classes: file.n_classes,
            nodes: Vec::new(),
            roots: Vec::with_capacity(file.trees.len()),
            leaf_values: Vec::new(),
            stats: Vec::with_capacity(file.trees.len()),
            feature_importances: file.feature_importances,
        };
        for (t, tree) in file.trees.iter().enumerate() {
            forest
                .add_tree(tree)
                .map_err(|e| e.within(&format!("trees[{t}]")))?;
        }
        Ok(forest)
    }

    fn add_tree(&mut self, tree: &TreeFile) -> Result<(), InvalidField> {
        let n = tree.children_left.len();
        if n == 0 {
            return Err(InvalidField::new("children_left", BundleProblem::Empty));
        }
        check_len("children_right", tree.children_right.len(), n)?;
        check_len("feature", tree.feature.len(), n)?;
        check_len("threshold", tree.threshold.len(), n)?;
        check_len("value", tree.value.len(), n.saturating_mul(self.n_classes))?;
        check_finite("value", &tree.value)?;
        let base = self.nodes.len();
        if base + n >= LEAF as usize {
            return Err(InvalidField::new(
                "children_left",
                BundleProblem::Length {
                    expected: LEAF as usize - base,
                    found: n,
                },
            ));
        }
        // Structure: children after their parent (depth-first numbering), each non-root node with one parent.
        let mut parents = vec![0usize; n];
        for i in 0..n {
            let (l, r) = (tree.children_left[i], tree.children_right[i]);
            match (l, r) {
                (-1, -1) => {
                    let row = &tree.value[i * self.n_classes..(i + 1) * self.n_classes];
                    if let Some(k) = row.iter().position(|&v| v < 0.0) {
                        let value = row[k];
                        return Err(InvalidField::new(
                            format!("value[{}]", i * self.n_classes + k),
                            BundleProblem::OutOfRange {
                                value,
                                min: 0.0,
                                max: 1.0,
                            },
                        ));
                    }
                    let sum: f64 = row.iter().sum();
                    if (sum - 1.0).abs() > LEAF_SUM_TOLERANCE {
                        return Err(InvalidField::new(
                            format!(
                                "value[{}..{}]",
                                i * self.n_classes,
                                (i + 1) * self.n_classes
                            ),
                            BundleProblem::LeafSum { sum },
                        ));
                    }
                }
                (-1, _) | (_, -1) => {
                    let (name, found, other) = if l == -1 {
                        ("children_left", l, r)
                    } else {
                        ("children_right", r, l)
                    };
                    return Err(InvalidField::new(
                        format!("{name}[{i}]"),
                        BundleProblem::HalfLeaf { found, other },
                    ));
                }
                _ => {
                    for (name, c) in [("children_left", l), ("children_right", r)] {
                        if c <= i as i64 || c >= n as i64 {
                            return Err(InvalidField::new(
                                format!("{name}[{i}]"),
                                BundleProblem::Child {
                                    node: i,
                                    found: c,
                                    min: i + 1,
                                    n_nodes: n,
                                },
                            ));
                        }
                        parents[c as usize] += 1;
                    }
                    let f = tree.feature[i];
                    if f < 0 || f >= self.n_features as i64 {
                        return Err(InvalidField::new(
                            format!("feature[{i}]"),
                            BundleProblem::FeatureIndex {
                                found: f,
                                n_features: self.n_features,
                            },
                        ));
                    }
                    let t = tree.threshold[i];
                    if !t.is_finite() {
                        return Err(InvalidField::new(
                            format!("threshold[{i}]"),
                            BundleProblem::NotFinite { value: t },
                        ));
                    }
                }
            }
        }
        if let Some(node) = (1..n).find(|&i| parents[i] != 1) {
            let field = if parents[node] == 0 {
                format!("children_left[..{node}]")
            } else {
                format!("children_left[{node}]")
            };
            return Err(InvalidField::new(
                field,
                BundleProblem::Parents {
                    node,
                    parents: parents[node],
                },
            ));
        }
        // Breadth-first renumbering: the children of a node get two adjacent slots.
        let mut order = Vec::with_capacity(n); // old index of each new slot
        let mut depth_of = vec![0usize; n];
        order.push(0usize);
        self.nodes.resize(
            base + n,
            Node {
                threshold: 0.0,
                feature: LEAF,
                left: 0,
            },
        );
        let (mut leaves, mut depth) = (0usize, 0usize);
        let mut slot = 0;
        while slot < order.len() {
            let old = order[slot];
            depth = depth.max(depth_of[old]);
            let node = if tree.children_left[old] == -1 {
                let row = self.leaf_values.len() / self.n_classes;
                self.leaf_values.extend_from_slice(
                    &tree.value[old * self.n_classes..(old + 1) * self.n_classes],
                );
                leaves += 1;
                Node {
                    threshold: 0.0,
                    feature: LEAF,
                    left: u32::try_from(row).unwrap_or(u32::MAX),
                }
            } else {
                let (l, r) = (
                    tree.children_left[old] as usize,
                    tree.children_right[old] as usize,
                );
                let left = base + order.len();
                order.push(l);
                order.push(r);
                depth_of[l] = depth_of[old] + 1;
                depth_of[r] = depth_of[old] + 1;
                Node {
                    threshold: f32_at_or_below(tree.threshold[old]),
                    feature: tree.feature[old] as u32,
                    left: left as u32,
                }
            };
            self.nodes[base + slot] = node;
            slot += 1;
        }
        debug_assert_eq!(order.len(), n, "every node reached once (checked above)");
        if self.leaf_values.len() / self.n_classes >= u32::MAX as usize {
            return Err(InvalidField::new(
                "value",
                BundleProblem::Length {
                    expected: u32::MAX as usize,
                    found: self.leaf_values.len(),
                },
            ));
        }
        self.roots.push(base as u32);
        self.stats.push(TreeStats {
            nodes: n,
            leaves,
            depth,
        });
        Ok(())
    }

    /// Which ensemble trained it.
    pub fn kind(&self) -> ForestKind {
        self.kind
    }

    /// Input feature count.
    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Class count.
    pub fn n_classes(&self) -> usize {
        self.n_classes
    }

    /// Tree count.
    pub fn n_trees(&self) -> usize {
        self.roots.len()
    }

    /// Each tree's node count, leaf count and depth.
    pub fn tree_stats(&self) -> &[TreeStats] {
        &self.stats
    }

    /// `feature_importances_` from the file, if it had them.
    pub fn feature_importances(&self) -> Option<&[f64]> {
        self.feature_importances.as_deref()
    }

    /// Bytes of the flat layout (nodes and leaf table).
    pub fn layout_bytes(&self) -> usize {
        self.nodes.len() * std::mem::size_of::<Node>()
            + self.leaf_values.len() * 8
            + self.roots.len() * 4
    }

    /// Class probabilities for one row, as scikit-learn's `predict_proba`. Allocates nothing, needs no
    /// scratch.
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths, or a feature that is not finite or overflows float32; `out` is
    /// then untouched.
    pub fn predict_into(&self, features: &[f64], out: &mut [f64]) -> Result<(), PredictError> {
        check_io(features.len(), self.n_features, out.len(), self.n_classes)?;
        check_f32_finite(features, 0)?;
        self.predict_checked(features, out);
        Ok(())
    }

    /// [`Forest::predict_into`] on many rows: `features` is `rows × n_features` row-major, `out`
    /// `rows × n_classes`.
    ///
    /// # Errors
    ///
    /// As [`Forest::predict_into`]; the index in [`PredictError::NotFinite`] counts over the whole batch.
    pub fn predict_batch_into(
        &self,
        features: &[f64],
        out: &mut [f64],
    ) -> Result<(), PredictError> {
        let rows = batch_rows(features.len(), self.n_features, out.len(), self.n_classes)?;
        check_f32_finite(features, 0)?;
        for r in 0..rows {
            self.predict_checked(
                &features[r * self.n_features..(r + 1) * self.n_features],
                &mut out[r * self.n_classes..(r + 1) * self.n_classes],
            );
        }
        Ok(())
    }

    /// The walk on checked slices. The features are cast to float32 once (the walk compares in float32;
    /// casting at each node put the conversion in every step's dependency chain), then trees are walked
    /// four at a time in lockstep (four independent dependency chains hide the load latency of each step);
    /// the leaf rows are still added in tree order, so the sums are the same as one tree at a time.
    #[inline]
    pub(crate) fn predict_checked(&self, features: &[f64], out: &mut [f64]) {
        debug_assert_eq!(features.len(), self.n_features);
        debug_assert_eq!(out.len(), self.n_classes);
        /// Features cast on the stack up to this many (more: cast at each node, as the same comparisons).
        const STACK: usize = 256;
        if features.len() <= STACK {
            let mut x32 = [0.0f32; STACK];
            for (d, &v) in x32.iter_mut().zip(features) {
                *d = v as f32;
            }
            self.walk_all(&x32[..features.len()], out);
        } else {
            self.walk_all(features, out);
        }
    }

    #[inline]
    fn walk_all<X: AsF32>(&self, features: &[X], out: &mut [f64]) {
        out.fill(0.0);
        let k = self.n_classes;
        let mut add = |row: usize| {
            for (o, v) in out.iter_mut().zip(&self.leaf_values[row * k..row * k + k]) {
                *o += v;
            }
        };
        // Eight trees walked side by side (their node loads overlap), then four, then one at a time;
        // the leaves are added in tree order whatever the grouping, so the sums are the same.
        let mut eights = self.roots.chunks_exact(8);
        for q in &mut eights {
            let idx: [u32; 8] = q.try_into().expect("chunks of 8");
            for row in self.leaf_rows(idx, features) {
                add(row);
            }
        }
        let mut quads = eights.remainder().chunks_exact(4);
        for q in &mut quads {
            for row in self.leaf_rows([q[0], q[1], q[2], q[3]], features) {
                add(row);
            }
        }
        for &root in quads.remainder() {
            add(self.leaf_row(root, features));
        }
        let n = self.roots.len() as f64;
        for o in out.iter_mut() {
            *o /= n;
        }
    }

    #[inline]
    fn leaf_rows<X: AsF32, const L: usize>(&self, mut idx: [u32; L], features: &[X]) -> [usize; L] {
        loop {
            let mut moved = false;
            for i in &mut idx {
                debug_assert!((*i as usize) < self.nodes.len());
                let node = self.nodes[*i as usize];
                if node.feature != LEAF {
                    let x = features[node.feature as usize].as_f32();
                    *i = node.left + u32::from(x > node.threshold);
                    moved = true;
                }
            }
            if !moved {
                return idx.map(|i| self.nodes[i as usize].left as usize);
            }
        }
    }

    #[inline]
    fn leaf_row<X: AsF32>(&self, root: u32, features: &[X]) -> usize {
        let mut i = root as usize;
        loop {
            debug_assert!(i < self.nodes.len());
            let node = self.nodes[i];
            if node.feature == LEAF {
                return node.left as usize;
            }
            let x = features[node.feature as usize].as_f32();
            i = node.left as usize + usize::from(x > node.threshold);
        }
    }
}

/// A feature value as the walk compares it: scikit-learn's float32 cast.
trait AsF32: Copy {
    fn as_f32(self) -> f32;
}

impl AsF32 for f32 {
    #[inline(always)]
    fn as_f32(self) -> f32 {
        self
    }
}

impl AsF32 for f64 {
    #[inline(always)]
    fn as_f32(self) -> f32 {
        self as f32
    }
}

/// The largest float32 not above `t` (so `x32 <= t` ⇔ `x32 <= f32_at_or_below(t)` for every float32 `x32`).
pub fn f32_at_or_below(t: f64) -> f32 {
    let r = t as f32;
    if f64::from(r) > t { r.next_down() } else { r }
}

/// Rows of a batch call, checking the lengths.
pub(crate) fn batch_rows(
    features: usize,
    n_in: usize,
    out: usize,
    n_out: usize,
) -> Result<usize, PredictError> {
    if n_in == 0 || !features.is_multiple_of(n_in) {
        return Err(PredictError::FeatureLen {
            expected: features.div_ceil(n_in.max(1)) * n_in,
            found: features,
        });
    }
    let rows = features / n_in;
    if out != rows * n_out {
        return Err(PredictError::OutputLen {
            expected: rows * n_out,
            found: out,
        });
    }
    Ok(rows)
}

/// Refuses features that are not finite once cast to float32 (scikit-learn refuses them too).
pub(crate) fn check_f32_finite(features: &[f64], offset: usize) -> Result<(), PredictError> {
    check_row_finite(features, Finite::F32, offset)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_rounding_gives_the_float64_comparison() {
        let ts = [
            0.1,
            -0.1,
            0.5,
            1e-40,
            -1e-40,
            1e39,
            -1e39,
            3.4028234663852886e38,
            0.0,
            -0.0,
            1.0 / 3.0,
        ];
        for &t in &ts {
            let d = f32_at_or_below(t);
            let mut x = (t as f32).next_down().next_down();
            for _ in 0..5 {
                assert_eq!(f64::from(x) <= t, x <= d, "t={t} x={x}");
                x = x.next_up();
            }
            for x in [f32::MAX, -f32::MAX, 0.0] {
                assert_eq!(f64::from(x) <= t, x <= d, "t={t} x={x}");
            }
        }
    }

    #[test]
    fn refuses_cycles_and_shared_children() {
        let base = TreeFile {
            children_left: vec![1, -1, -1],
            children_right: vec![2, -1, -1],
            feature: vec![0, -2, -2],
            threshold: vec![0.5, -2.0, -2.0],
            value: vec![0.5, 0.5, 1.0, 0.0, 0.0, 1.0],
        };
        let file = |tree: TreeFile| ForestFile {
            format: FOREST_FORMAT.into(),
            version: 1,
            kind: ForestKind::ExtraTrees,
            n_features: 1,
            n_classes: 2,
            trees: vec![tree.clone(), tree],
            feature_importances: None,
        };
        assert!(Forest::from_file(file(base.clone())).is_ok());
        let mut t = base.clone();
        t.children_left[0] = 0;
        let e = Forest::from_file(file(t)).unwrap_err();
        assert_eq!(e.field, "trees[0].children_left[0]");
        let mut t = base.clone();
        t.children_right[0] = 1;
        let e = Forest::from_file(file(t)).unwrap_err();
        assert!(
            matches!(
                e.problem,
                BundleProblem::Parents {
                    node: 1,
                    parents: 2
                }
            ),
            "{e}"
        );
        let mut t = base.clone();
        t.children_right[0] = 3;
        assert!(matches!(
            Forest::from_file(file(t)).unwrap_err().problem,
            BundleProblem::Child { .. }
        ));
        let mut t = base.clone();
        t.feature[0] = 1;
        assert!(matches!(
            Forest::from_file(file(t)).unwrap_err().problem,
            BundleProblem::FeatureIndex { .. }
        ));
        let mut t = base.clone();
        t.value[2] = 2.0;
        assert!(matches!(
            Forest::from_file(file(t)).unwrap_err().problem,
            BundleProblem::LeafSum { .. }
        ));
        let mut t = base;
        t.children_right[0] = -1;
        assert!(matches!(
            Forest::from_file(file(t)).unwrap_err().problem,
            BundleProblem::HalfLeaf { .. }
        ));
    }
}
