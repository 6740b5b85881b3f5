//! Deep belief network inference: stacked sigmoid layers (the pre-trained RBMs, fine-tuned by
//! back-propagation) and a softmax output layer, as in the first paper (§2.2; 128-100-36-7 in §5.2).
//!
//! Each layer computes `z = W·h + b` (`W` row-major `n_out × n_in`, so each output is one contiguous dot
//! product), then `sigmoid(z) = 1 / (1 + exp(-z))` for hidden layers and a max-shifted softmax for the
//! output. The hidden activations live in caller-provided scratch ([`Dbn::predict_scratch_len`]), so
//! [`Dbn::predict_into`] never allocates.
//!
//! ```
//! use robodiag_models::dbn::{Activation, Dbn, DbnFile, LayerFile};
//! let file = DbnFile {
//!     format: "robodiag-dbn".into(),
//!     version: 1,
//!     n_features: 2,
//!     n_classes: 2,
//!     layers: vec![
//!         LayerFile { n_in: 2, n_out: 3, activation: Activation::Sigmoid, weights: vec![0.1; 6], bias: vec![0.0; 3] },
//!         LayerFile { n_in: 3, n_out: 2, activation: Activation::Softmax, weights: vec![1.0, 1.0, 1.0, -1.0, -1.0, -1.0], bias: vec![0.0; 2] },
//!     ],
//! };
//! let dbn = Dbn::from_file(file).unwrap();
//! let mut scratch = vec![0.0; dbn.predict_scratch_len()];
//! let mut p = [0.0; 2];
//! dbn.predict_into(&[0.5, 0.5], &mut scratch, &mut p).unwrap();
//! assert!((p[0] + p[1] - 1.0).abs() < 1e-12 && p[0] > p[1]);
//! ```

use serde::{Deserialize, Serialize};

use crate::error::{
    BundleProblem, InvalidField, PredictError, check_features_finite, check_finite, check_io,
    check_len,
};
use crate::preprocess::dot;

/// The `format` value of a DBN file.
pub const DBN_FORMAT: &str = "robodiag-dbn";
/// The DBN file version this crate reads.
pub const DBN_VERSION: u32 = 1;

/// A layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    /// `1 / (1 + exp(-z))`: every hidden layer.
    Sigmoid,
    /// `exp(z - max) / Σ exp(z - max)`: the output layer.
    Softmax,
}

impl Activation {
    fn name(self) -> &'static str {
        match self {
            Self::Sigmoid => "sigmoid",
            Self::Softmax => "softmax",
        }
    }
}

/// One layer as stored in a DBN file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayerFile {
    /// Inputs (the previous layer's width).
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// `sigmoid` for hidden layers, `softmax` for the last.
    pub activation: Activation,
    /// Row-major `n_out × n_in`: `weights[o * n_in + i]` connects input `i` to output `o` (numpy's
    /// `W.T.ravel()` for a `W` of shape `(n_in, n_out)` used as `h @ W`).
    pub weights: Vec<f64>,
    /// One per output.
    pub bias: Vec<f64>,
}

/// A DBN file (`dbn.json` in a bundle).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DbnFile {
    /// Must be `"robodiag-dbn"`.
    pub format: String,
    /// Must be 1.
    pub version: u32,
    /// Input features (the first layer's `n_in`).
    pub n_features: usize,
    /// Classes (the last layer's `n_out`).
    pub n_classes: usize,
    /// The layers, input first.
    pub layers: Vec<LayerFile>,
}

#[derive(Debug, Clone, PartialEq)]
struct Layer {
    n_in: usize,
    n_out: usize,
    weights: Vec<f64>,
    bias: Vec<f64>,
}

/// A validated DBN.
#[derive(Debug, Clone, PartialEq)]
pub struct Dbn {
    n_features: usize,
    n_classes: usize,
    /// Hidden layers (sigmoid) then the output layer (softmax).
    layers: Vec<Layer>,
    /// Widest hidden layer.
    max_hidden: usize,
}

impl Dbn {
    /// Validates a DBN file.
    ///
    /// # Errors
    ///
    /// [`InvalidField`] naming the field: wrong format or version, no layers, widths that do not chain
    /// (`layers[i].n_in` must be `layers[i-1].n_out`, the first `n_features`, the last `n_out`
    /// `n_classes`), weights or biases of the wrong length or not finite, a softmax hidden layer or a
    /// sigmoid output layer.
    pub fn from_file(file: DbnFile) -> Result<Self, InvalidField> {
        if file.format != DBN_FORMAT {
            return Err(InvalidField::new(
                "format",
                BundleProblem::Format {
                    expected: DBN_FORMAT,
                    found: file.format,
                },
            ));
        }
        if file.version != DBN_VERSION {
            return Err(InvalidField::new(
                "version",
                BundleProblem::Version {
                    expected: DBN_VERSION,
                    found: file.version,
                },
            ));
        }
        if file.n_features == 0 {
            return Err(InvalidField::new(
                "n_features",
                BundleProblem::OutOfRange {
                    value: 0.0,
                    min: 1.0,
                    max: f64::MAX,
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
        if file.layers.is_empty() {
            return Err(InvalidField::new("layers", BundleProblem::Empty));
        }
        let n_layers = file.layers.len();
        let mut expected_in = file.n_features;
        let mut layers = Vec::with_capacity(n_layers);
        for (l, layer) in file.layers.into_iter().enumerate() {
            let field = |name: &str| format!("layers[{l}].{name}");
            if layer.n_in != expected_in {
                let (value, want) = (layer.n_in as f64, expected_in as f64);
                return Err(InvalidField::new(
                    field("n_in"),
                    BundleProblem::OutOfRange {
                        value,
                        min: want,
                        max: want,
                    },
                ));
            }
            let last = l + 1 == n_layers;
            let want = if last {
                Activation::Softmax
            } else {
                Activation::Sigmoid
            };
            if layer.activation != want {
                return Err(InvalidField::new(
                    field("activation"),
                    BundleProblem::Activation {
                        expected: want.name(),
                        found: layer.activation.name(),
                    },
                ));
            }
            if layer.n_out == 0 {
                return Err(InvalidField::new(
                    field("n_out"),
                    BundleProblem::OutOfRange {
                        value: 0.0,
                        min: 1.0,
                        max: f64::MAX,
                    },
                ));
            }
            if last && layer.n_out != file.n_classes {
                return Err(InvalidField::new(
                    field("n_out"),
                    BundleProblem::ClassCount {
                        expected: file.n_classes,
                        found: layer.n_out,
                    },
                ));
            }
            let Some(n_weights) = layer.n_in.checked_mul(layer.n_out) else {
                return Err(InvalidField::new(
                    field("n_out"),
                    BundleProblem::OutOfRange {
                        value: layer.n_out as f64,
                        min: 1.0,
                        max: (usize::MAX / layer.n_in.max(1)) as f64,
                    },
                ));
            };
            check_len(&field("weights"), layer.weights.len(), n_weights)?;
            check_len(&field("bias"), layer.bias.len(), layer.n_out)?;
            check_finite(&field("weights"), &layer.weights)?;
            check_finite(&field("bias"), &layer.bias)?;
            expected_in = layer.n_out;
            layers.push(Layer {
                n_in: layer.n_in,
                n_out: layer.n_out,
                weights: layer.weights,
                bias: layer.bias,
            });
        }
        let max_hidden = layers[..n_layers - 1]
            .iter()
            .map(|l| l.n_out)
            .max()
            .unwrap_or(0);
        Ok(Self {
            n_features: file.n_features,
            n_classes: file.n_classes,
            layers,
            max_hidden,
        })
    }

    /// Input feature count.
    pub fn n_features(&self) -> usize {
        self.n_features
    }

    /// Class count.
    pub fn n_classes(&self) -> usize {
        self.n_classes
    }

    /// Layer widths, input first: `[128, 100, 36, 7]` for the paper's network.
    pub fn widths(&self) -> Vec<usize> {
        std::iter::once(self.n_features)
            .chain(self.layers.iter().map(|l| l.n_out))
            .collect()
    }

    /// Weights and biases in all layers.
    pub fn n_parameters(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weights.len() + l.bias.len())
            .sum()
    }

    /// Scratch [`Dbn::predict_into`] needs: two buffers of the widest hidden layer.
    pub fn predict_scratch_len(&self) -> usize {
        2 * self.max_hidden
    }

    /// Class probabilities for one row of features. Allocates nothing; `scratch` (at least
    /// [`Dbn::predict_scratch_len`]) may hold anything on entry.
    ///
    /// # Errors
    ///
    /// [`PredictError`] on wrong lengths or non-finite features; `out` is then untouched.
    pub fn predict_into(
        &self,
        features: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), PredictError> {
        check_io(features.len(), self.n_features, out.len(), self.n_classes)?;
        let need = self.predict_scratch_len();
        if scratch.len() < need {
            return Err(PredictError::ScratchLen {
                expected: need,
                found: scratch.len(),
            });
        }
        check_features_finite(features)?;
        self.forward(features, &mut scratch[..need], out);
        Ok(())
    }

    /// The forward pass on checked slices.
    pub(crate) fn forward(&self, features: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        let (mut a, mut b) = scratch.split_at_mut(self.max_hidden);
        let (output, hidden) = self
            .layers
            .split_last()
            .expect("validated: at least one layer");
        // `cur` is the current input: the features, then `a` or `b` alternately.
        let mut cur_len = self.n_features;
        let mut first = true;
        for layer in hidden {
            {
                let input: &[f64] = if first { features } else { &a[..cur_len] };
                affine(layer, input, &mut b[..layer.n_out]);
            }
            for z in &mut b[..layer.n_out] {
                *z = sigmoid(*z);
            }
            std::mem::swap(&mut a, &mut b);
            cur_len = layer.n_out;
            first = false;
        }
        let input: &[f64] = if first { features } else { &a[..cur_len] };
        affine(output, input, out);
        softmax_in_place(out);
    }
}

/// `out = W·input + b`, one [`dot8`] per row. Compiled for AVX and AVX-512 as well (runtime dispatch: the
/// eight partial sums of a row fill two or one vector registers instead of four); no FMA and the same
/// operations in the same order on every target, so the outputs are the same bits on every CPU. (Four rows
/// interleaved were slower: the compiler then packs the wrong lanes together.)
#[multiversion::multiversion(targets("x86_64+avx512f+avx2", "x86_64+avx2", "x86_64+avx"))]
fn affine(layer: &Layer, input: &[f64], out: &mut [f64]) {
    debug_assert_eq!(input.len(), layer.n_in);
    debug_assert_eq!(out.len(), layer.n_out);
    for ((o, row), b) in out
        .iter_mut()
        .zip(layer.weights.chunks_exact(layer.n_in))
        .zip(&layer.bias)
    {
        *o = dot8(row, input) + b;
    }
}

/// A dot product with eight independent accumulators: the compiler vectorises it, and with eight partial
/// sums the loop is bound by the multiply/add throughput rather than by the latency of each running sum. The
/// result differs from a sequential sum only by rounding, well inside the 1e-6 parity tolerance.
#[inline(always)]
fn dot8(a: &[f64], b: &[f64]) -> f64 {
    const L: usize = 8;
    let mut acc = [0.0f64; L];
    let ca = a.chunks_exact(L);
    let cb = b.chunks_exact(L);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..L {
            acc[k] += x[k] * y[k];
        }
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7])) + dot(ra, rb)
}

/// The logistic function; saturates cleanly to 0 and 1.
#[inline]
pub fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// Max-shifted softmax in place.
pub fn softmax_in_place(z: &mut [f64]) {
    let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    for v in z.iter_mut() {
        *v = (*v - m).exp();
        sum += *v;
    }
    for v in z.iter_mut() {
        *v /= sum;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(widths: &[usize], seed: u64) -> DbnFile {
        let mut s = seed;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let layers = widths
            .windows(2)
            .enumerate()
            .map(|(l, w)| LayerFile {
                n_in: w[0],
                n_out: w[1],
                activation: if l + 2 == widths.len() {
                    Activation::Softmax
                } else {
                    Activation::Sigmoid
                },
                weights: (0..w[0] * w[1]).map(|_| next()).collect(),
                bias: (0..w[1]).map(|_| next()).collect(),
            })
            .collect();
        DbnFile {
            format: DBN_FORMAT.into(),
            version: 1,
            n_features: widths[0],
            n_classes: *widths.last().unwrap(),
            layers,
        }
    }

    /// Slow, obviously correct forward pass.
    fn reference(f: &DbnFile, x: &[f64]) -> Vec<f64> {
        let mut h = x.to_vec();
        for layer in &f.layers {
            let mut z: Vec<f64> = (0..layer.n_out)
                .map(|o| {
                    (0..layer.n_in)
                        .map(|i| layer.weights[o * layer.n_in + i] * h[i])
                        .sum::<f64>()
                        + layer.bias[o]
                })
                .collect();
            match layer.activation {
                Activation::Sigmoid => z.iter_mut().for_each(|v| *v = 1.0 / (1.0 + (-*v).exp())),
                Activation::Softmax => {
                    let e: Vec<f64> = z.iter().map(|v| v.exp()).collect();
                    let s: f64 = e.iter().sum();
                    z = e.iter().map(|v| v / s).collect();
                }
            }
            h = z;
        }
        h
    }

    #[test]
    fn affine_is_dot8_per_row_bitwise() {
        // Inputs with and without a remainder past the last eight: each output is the bits of the baseline
        // `dot8(row, input) + bias`, whichever CPU clone `affine` runs.
        for (n_in, n_out) in [(129, 100), (100, 36), (36, 10), (8, 4), (3, 7), (17, 1)] {
            let f = file(&[n_in, n_out], (n_in * 1000 + n_out) as u64);
            let l = &f.layers[0];
            let layer = Layer {
                n_in,
                n_out,
                weights: l.weights.clone(),
                bias: l.bias.clone(),
            };
            let input: Vec<f64> = (0..n_in).map(|i| (i as f64 * 0.37).sin()).collect();
            let mut out = vec![f64::NAN; n_out];
            affine(&layer, &input, &mut out);
            for (r, o) in out.iter().enumerate() {
                let want = dot8(&l.weights[r * n_in..(r + 1) * n_in], &input) + l.bias[r];
                assert_eq!(o.to_bits(), want.to_bits(), "{n_in}x{n_out} row {r}");
            }
        }
    }

    #[test]
    fn matches_reference_over_sizes_with_dirty_scratch() {
        for (seed, widths) in [
            vec![3, 2],
            vec![5, 4, 3],
            vec![128, 100, 36, 7],
            vec![7, 1, 9, 2],
            vec![16, 33, 5, 3],
        ]
        .into_iter()
        .enumerate()
        {
            let f = file(&widths, seed as u64 + 1);
            let dbn = Dbn::from_file(f.clone()).unwrap();
            assert_eq!(dbn.widths(), widths);
            let x: Vec<f64> = (0..widths[0])
                .map(|i| (i as f64 * 0.37).sin().abs())
                .collect();
            let mut scratch = vec![f64::NAN; dbn.predict_scratch_len() + 3];
            let mut out = vec![f64::NAN; dbn.n_classes()];
            dbn.predict_into(&x, &mut scratch, &mut out).unwrap();
            let want = reference(&f, &x);
            for (g, w) in out.iter().zip(&want) {
                assert!((g - w).abs() < 1e-12, "{widths:?}: {g} vs {w}");
            }
        }
    }

    #[test]
    fn refuses_bad_layers() {
        let mut f = file(&[4, 3, 2], 9);
        f.layers[0].weights[5] = f64::NAN;
        assert_eq!(Dbn::from_file(f).unwrap_err().field, "layers[0].weights[5]");
        let mut f = file(&[4, 3, 2], 9);
        f.layers[1].n_in = 4;
        assert_eq!(Dbn::from_file(f).unwrap_err().field, "layers[1].n_in");
        let mut f = file(&[4, 3, 2], 9);
        f.layers[0].activation = Activation::Softmax;
        assert_eq!(Dbn::from_file(f).unwrap_err().field, "layers[0].activation");
        let mut f = file(&[4, 3, 2], 9);
        f.n_classes = 3;
        let e = Dbn::from_file(f).unwrap_err();
        assert_eq!(
            e.problem,
            BundleProblem::ClassCount {
                expected: 3,
                found: 2
            }
        );
    }

    #[test]
    fn predict_refusals() {
        let dbn = Dbn::from_file(file(&[4, 3, 2], 9)).unwrap();
        let mut s = vec![0.0; dbn.predict_scratch_len()];
        let mut out = [0.0; 2];
        assert!(matches!(
            dbn.predict_into(&[0.0; 3], &mut s, &mut out),
            Err(PredictError::FeatureLen { .. })
        ));
        assert!(matches!(
            dbn.predict_into(&[0.0; 4], &mut s[..1], &mut out),
            Err(PredictError::ScratchLen { .. })
        ));
        let e = dbn
            .predict_into(&[0.0, f64::NAN, 0.0, 0.0], &mut s, &mut out)
            .unwrap_err();
        assert!(matches!(e, PredictError::NotFinite { index: 1, .. }));
        assert_eq!(out, [0.0; 2]);
    }
}
