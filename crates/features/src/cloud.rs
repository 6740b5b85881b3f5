//! The normal cloud model (Li Deyi): the backward generator turns samples ("cloud drops") into the three
//! numerical characteristics (Ex, En, He); the forward generator turns (Ex, En, He) back into drops with
//! their certainty degrees, for plots and augmentation.
//!
//! # Backward generator (no certainty degrees needed)
//!
//! `Ex = mean(x)`, `En = √(π/2) · mean|x − Ex|`, `S² = Σ(x − Ex)² / (n − 1)` (the sample variance, as in
//! the second paper's §3.3; [`CloudVariance::Population`] uses `1/n`), `He = √(S² − En²)`.
//!
//! When `S² < En²` the square root is imaginary: the drops are *less* spread than a normal cloud with that
//! `En` (e.g. uniform or two-point data). [`HyperEntropyPolicy`] picks what to do: `Clamp` (the default)
//! returns `He = 0`; `Signed` returns `−√(En² − S²)`, a continuous feature that keeps the information;
//! `Error` refuses. Every result also says whether it happened ([`BackwardCloud::he_imaginary`]).
//!
//! ```
//! use robodiag_features::cloud::{backward_cloud, BackwardCloudOptions};
//! // reference-values.md §7: [1..5] → Ex 3, En 1.50398, He 0.48791 (1/(n−1) variance).
//! let c = backward_cloud(&[1.0, 2.0, 3.0, 4.0, 5.0], BackwardCloudOptions::default()).unwrap();
//! assert!((c.ex - 3.0).abs() < 1e-12);
//! assert!((c.en - 1.50398).abs() < 1e-5 && (c.he - 0.48791).abs() < 1e-5);
//! ```

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Which variance the backward generator compares with `En²`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CloudVariance {
    /// `1 / (n − 1)` (the second paper, and the usual backward cloud generator).
    #[default]
    Sample,
    /// `1 / n`.
    Population,
}

/// What to do when `S² < En²` (the hyper-entropy would be imaginary).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HyperEntropyPolicy {
    /// `He = 0`.
    #[default]
    Clamp,
    /// `He = −√(En² − S²)`.
    Signed,
    /// Return [`CloudError::ImaginaryHyperEntropy`].
    Error,
}

/// Options of the backward cloud generator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackwardCloudOptions {
    /// The variance used for `S²`.
    #[serde(default)]
    pub variance: CloudVariance,
    /// The `S² < En²` case.
    #[serde(default)]
    pub negative: HyperEntropyPolicy,
}

/// The numerical characteristics of a normal cloud.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BackwardCloud {
    /// Expectation.
    pub ex: f64,
    /// Entropy.
    pub en: f64,
    /// Hyper-entropy (see [`HyperEntropyPolicy`] for `S² < En²`).
    pub he: f64,
    /// Whether `S² < En²` was found.
    pub he_imaginary: bool,
}

/// Bad cloud-model input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    /// Too few drops.
    #[error("cloud model: need at least {needed} samples, got {got}")]
    TooShort {
        /// Samples needed.
        needed: usize,
        /// Samples given.
        got: usize,
    },
    /// A sample is NaN or infinite.
    #[error("cloud model: sample {index} is not finite ({value})")]
    NonFinite {
        /// Index of the first bad sample.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `S² < En²` with [`HyperEntropyPolicy::Error`].
    #[error("cloud model: S² = {s2} < En² = {en2}, the hyper-entropy is imaginary")]
    ImaginaryHyperEntropy {
        /// The variance.
        s2: f64,
        /// The squared entropy.
        en2: f64,
    },
    /// Invalid characteristics for the forward generator.
    #[error(
        "cloud model: forward generator needs finite Ex, En ≥ 0 and He ≥ 0, got ({ex}, {en}, {he})"
    )]
    Characteristics {
        /// Ex given.
        ex: f64,
        /// En given.
        en: f64,
        /// He given.
        he: f64,
    },
    /// Output buffers of different lengths.
    #[error("cloud model: drops ({drops}) and certainty ({certainty}) buffers differ in length")]
    Buffers {
        /// Drops length.
        drops: usize,
        /// Certainty length.
        certainty: usize,
    },
}

/// The backward normal cloud generator (two passes, allocates nothing).
///
/// # Errors
///
/// [`CloudError::TooShort`] for fewer than 2 samples, [`CloudError::NonFinite`] on NaN/inf,
/// [`CloudError::ImaginaryHyperEntropy`] under [`HyperEntropyPolicy::Error`].
pub fn backward_cloud(x: &[f64], opts: BackwardCloudOptions) -> Result<BackwardCloud, CloudError> {
    if x.len() < 2 {
        return Err(CloudError::TooShort {
            needed: 2,
            got: x.len(),
        });
    }
    if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(CloudError::NonFinite { index, value });
    }
    let n = x.len() as f64;
    let ex = x.iter().sum::<f64>() / n;
    let (mut abs, mut sq) = (0.0, 0.0);
    for &v in x {
        let d = v - ex;
        abs += d.abs();
        sq += d * d;
    }
    let en = (std::f64::consts::PI / 2.0).sqrt() * abs / n;
    let s2 = match opts.variance {
        CloudVariance::Sample => sq / (n - 1.0),
        CloudVariance::Population => sq / n,
    };
    let en2 = en * en;
    let diff = s2 - en2;
    let imaginary = diff < 0.0;
    let he = if !imaginary {
        diff.sqrt()
    } else {
        match opts.negative {
            HyperEntropyPolicy::Clamp => 0.0,
            HyperEntropyPolicy::Signed => -(-diff).sqrt(),
            HyperEntropyPolicy::Error => return Err(CloudError::ImaginaryHyperEntropy { s2, en2 }),
        }
    };
    Ok(BackwardCloud {
        ex,
        en,
        he,
        he_imaginary: imaginary,
    })
}

/// The forward normal cloud generator, seeded (xoshiro256++ from `rand`, so a seed gives the same drops on
/// every platform).
///
/// Drop `i`: `En'ᵢ ~ N(En, He²)`, `xᵢ ~ N(Ex, En'ᵢ²)`, certainty `μᵢ = exp(−(xᵢ − Ex)² / (2 En'ᵢ²))`
/// (`μ = 1` when `En'ᵢ = 0`).
///
/// ```
/// use robodiag_features::cloud::ForwardCloudGenerator;
/// let mut g = ForwardCloudGenerator::new(0.0, 1.0, 0.1, 42).unwrap();
/// let (mut x, mut mu) = (vec![0.0; 1000], vec![0.0; 1000]);
/// g.fill(&mut x, &mut mu).unwrap();
/// assert!(mu.iter().all(|&m| (0.0..=1.0).contains(&m)));
/// ```
#[derive(Debug, Clone)]
pub struct ForwardCloudGenerator {
    ex: f64,
    en: f64,
    he: f64,
    rng: Xoshiro256PlusPlus,
}

impl ForwardCloudGenerator {
    /// A generator for the cloud (Ex, En, He) with a seed.
    ///
    /// # Errors
    ///
    /// [`CloudError::Characteristics`] unless `Ex` is finite and `En`, `He` are finite and non-negative.
    pub fn new(ex: f64, en: f64, he: f64, seed: u64) -> Result<Self, CloudError> {
        if !(ex.is_finite() && en.is_finite() && he.is_finite() && en >= 0.0 && he >= 0.0) {
            return Err(CloudError::Characteristics { ex, en, he });
        }
        Ok(Self {
            ex,
            en,
            he,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        })
    }

    /// Fills `drops` and their `certainty` degrees. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`CloudError::Buffers`] when the two slices differ in length.
    pub fn fill(&mut self, drops: &mut [f64], certainty: &mut [f64]) -> Result<(), CloudError> {
        if drops.len() != certainty.len() {
            return Err(CloudError::Buffers {
                drops: drops.len(),
                certainty: certainty.len(),
            });
        }
        for (x, mu) in drops.iter_mut().zip(certainty.iter_mut()) {
            let z1: f64 = StandardNormal.sample(&mut self.rng);
            let z2: f64 = StandardNormal.sample(&mut self.rng);
            let en_i = self.en + self.he * z1;
            *x = self.ex + en_i.abs() * z2;
            *mu = if en_i == 0.0 {
                1.0
            } else {
                let d = *x - self.ex;
                (-(d * d) / (2.0 * en_i * en_i)).exp()
            };
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn published_case_and_population_variance_edge() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let c = backward_cloud(&x, BackwardCloudOptions::default()).unwrap();
        assert!((c.ex - 3.0).abs() < 1e-12);
        assert!((c.en - 1.503_98).abs() < 1e-5, "{}", c.en);
        assert!((c.he - 0.487_91).abs() < 1e-5, "{}", c.he);
        assert!(!c.he_imaginary);
        // 1/n variance: S² = 2.0 < En² ≈ 2.262 → imaginary.
        let pop = |negative| BackwardCloudOptions {
            variance: CloudVariance::Population,
            negative,
        };
        let c = backward_cloud(&x, pop(HyperEntropyPolicy::Clamp)).unwrap();
        assert!(c.he_imaginary && c.he == 0.0);
        let c = backward_cloud(&x, pop(HyperEntropyPolicy::Signed)).unwrap();
        let en2 = (std::f64::consts::PI / 2.0) * 1.2 * 1.2;
        assert!((c.he + (en2 - 2.0_f64).sqrt()).abs() < 1e-12);
        assert!(matches!(
            backward_cloud(&x, pop(HyperEntropyPolicy::Error)),
            Err(CloudError::ImaginaryHyperEntropy { .. })
        ));
    }

    #[test]
    fn bad_input() {
        assert!(matches!(
            backward_cloud(&[1.0], BackwardCloudOptions::default()),
            Err(CloudError::TooShort { .. })
        ));
        assert!(matches!(
            backward_cloud(&[1.0, f64::INFINITY], BackwardCloudOptions::default()),
            Err(CloudError::NonFinite { index: 1, .. })
        ));
        assert!(ForwardCloudGenerator::new(0.0, -1.0, 0.0, 1).is_err());
    }

    #[test]
    fn forward_then_backward_round_trip() {
        // reference-values.md §7: (0, 1, 0.1), 200k drops → about (0.004, 1.000, 0.105).
        let mut g = ForwardCloudGenerator::new(0.0, 1.0, 0.1, 7).unwrap();
        let n = 200_000;
        let (mut x, mut mu) = (vec![0.0; n], vec![0.0; n]);
        g.fill(&mut x, &mut mu).unwrap();
        let c = backward_cloud(&x, BackwardCloudOptions::default()).unwrap();
        assert!(c.ex.abs() < 0.01, "{c:?}");
        assert!((c.en - 1.0).abs() < 0.01, "{c:?}");
        assert!((c.he - 0.1).abs() < 0.03, "{c:?}");
        // Same seed, same drops.
        let mut g2 = ForwardCloudGenerator::new(0.0, 1.0, 0.1, 7).unwrap();
        let (mut y, mut nu) = (vec![0.0; 10], vec![0.0; 10]);
        g2.fill(&mut y, &mut nu).unwrap();
        assert_eq!(&y[..], &x[..10]);
        assert_eq!(&nu[..], &mu[..10]);
    }
}
