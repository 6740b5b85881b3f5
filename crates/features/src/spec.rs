//! Pipeline specs: a serde/TOML description of a whole feature chain, validated, with a stable hash.
//!
//! A spec names the **channels** it reads (in order; see below), the **window** and **hop** in samples,
//! and a list of **feature blocks**. Each block reads one channel, runs its own optional denoising and
//! decomposition, and writes a fixed number of features; the feature vector is the blocks' outputs
//! concatenated in order. So a combined pipeline (WPT energy entropy *and* bearing physics on one channel,
//! or MPE of one channel plus the cloud of another) is just a longer block list.
//!
//! ```toml
//! name = "my-pipeline"
//! window = 1050
//! hop = 525
//! channels = ["DE"]
//!
//! [[blocks]]
//! kind = "wpt-energy-entropy"
//! channel = "DE"
//! wavelet = "db4"
//! level = 7
//!
//! [[blocks]]
//! kind = "statistics"
//! channel = "DE"
//! ```
//!
//! Block kinds (`kind`): `wpt-energy-entropy`, `mpe` (optionally of VMD modes), `cloud`, `statistics`,
//! `fault-bands`, `spectral-bands`, `defect-statistics`. Unknown kinds or fields are errors naming them; every field has a default except the
//! channel. [`PipelineSpec::validate`] checks everything that does not need the sample rate (lengths
//! against the window, embeddings, names), [`crate::extractor::FeatureExtractor::new`] the rest.
//!
//! # Channels
//!
//! `channels` are names. The `robodiag features` command maps a recording's channels onto them by name
//! first (a CWRU sensor `105_DE` has the one channel `DE`); a sensor whose channels do not all match by name
//! but has exactly as many channels as the spec is mapped by position (so the built-in single-channel
//! pipelines, whose channel is called `vibration`, run on any one-channel sensor).
//!
//! # Hash
//!
//! [`PipelineSpec::hash`] is the lowercase hex SHA-256 of [`PipelineSpec::canonical_json`]: the spec with
//! every default filled in, serialized as compact JSON in field-declaration order (so the same pipeline
//! written in TOML with or without its defaults, in any key order, hashes the same). The `description`
//! is not part of the hash. Fields added after a spec format was pinned are left out while they hold their
//! default (the wavelet denoiser's `basis`, `rule` and `noise`), so older specs keep their hashes.
//!
//! # Denoising
//!
//! A block's optional `denoise` runs before its features: `method = "kalman"` (the second paper's
//! sliding-window Kalman filter) or `method = "wavelet"`, wavelet (packet) threshold denoising with every
//! option of `robodiag dsp denoise`: `wavelet`, `level`, `mode`, `basis` (`level`: all level-L packet nodes,
//! the default; `dwt`; `best-shannon` / `best-log-energy`: the best basis for that cost), `rule`
//! (`universal`, the default; `sure`; `minimax`), `noise` (`finest`: one σ from the level-1 detail, the
//! default; `per-node`: level-dependent thresholds) and `soft` (false: hard).
//!
//! ```
//! use robodiag_features::spec::{PipelineSpec, wavelet_denoise_options};
//! use robodiag_dsp::denoise::{DenoiseBasis, ThresholdRule};
//! let spec = PipelineSpec::from_toml_str(r#"
//! name = "p"
//! window = 1050
//! hop = 1050
//! channels = ["x"]
//! [[blocks]]
//! kind = "wpt-energy-entropy"
//! channel = "x"
//! denoise = { method = "wavelet", basis = "best-shannon", rule = "sure" }
//! "#)?;
//! let o = wavelet_denoise_options(spec.blocks[0].denoise().unwrap())?;
//! assert_eq!(o.rule, ThresholdRule::Sure);
//! assert!(matches!(o.basis, DenoiseBasis::Best(_)));
//! assert!(spec.canonical_json().contains(r#""rule":"sure""#));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ```
//! use robodiag_features::spec::PipelineSpec;
//! let spec = PipelineSpec::builtin("wpt-energy-entropy").unwrap();
//! assert_eq!(spec.window, 1050);
//! let again = PipelineSpec::from_toml_str(&spec.to_toml_string().unwrap()).unwrap();
//! assert_eq!(spec.hash(), again.hash());
//! assert_eq!(spec.hash().len(), 64);
//! ```

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::bearing::{BearingGeometry, BearingGeometryError, FaultBandError, FaultBandOptions};
use crate::cloud::{CloudVariance, HyperEntropyPolicy};
use crate::energy::{EnergySource, EntropyNormalization, NormalizationError};
use crate::permutation::{
    MultiscaleOptions, MultiscalePermutationEntropyPlan, PermutationEntropyError,
    PermutationEntropyOptions,
};

/// The spec format version this build writes and reads.
pub const SPEC_VERSION: u32 = 1;

/// Names of the built-in pipelines.
pub const BUILTIN_NAMES: [&str; 4] = [
    "wpt-energy-entropy",
    "vmd-mpe-cloud",
    "bearing-physics",
    "generic-vibration",
];

/// A whole feature pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineSpec {
    /// The pipeline's name (written into feature sidecars and model bundles).
    pub name: String,
    /// Spec format version ([`SPEC_VERSION`]).
    #[serde(default = "spec_version")]
    pub version: u32,
    /// Free text; not hashed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// The sample rate the pipeline runs at: data at another rate is resampled to it. `"auto"` (or
    /// absent): fixed by the training data — `robodiag features` records the rate of the first sensor in
    /// the feature file's spec, so the bundle trained from it carries that rate.
    #[serde(default, deserialize_with = "rate_or_auto")]
    pub sample_rate_hz: Option<f64>,
    /// Low-pass cutoff in Hz applied to every channel before the blocks, in the stream (a causal
    /// 101-tap Hamming FIR run by `robodiag::stream::StreamFront`, so the engine and `robodiag features`
    /// filter identically); `None`: no filter. Not serialized when absent, so older hashes are unchanged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lowpass_hz: Option<f64>,
    /// Window length in samples.
    pub window: usize,
    /// Hop between window starts in samples (`hop = window`: no overlap).
    pub hop: usize,
    /// The channels the blocks read, in the order `process_window` takes them.
    pub channels: Vec<String>,
    /// The feature blocks; the feature vector is their outputs concatenated.
    pub blocks: Vec<BlockSpec>,
}

fn spec_version() -> u32 {
    SPEC_VERSION
}

/// One feature block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum BlockSpec {
    /// Wavelet-packet energy-entropy vector (first paper): `2^level` features.
    WptEnergyEntropy(WptEnergyEntropySpec),
    /// Multiscale permutation entropy of the signal or of selected VMD modes: `imfs × scales` features.
    Mpe(MpeSpec),
    /// Backward cloud (Ex, En, He): 3 features.
    Cloud(CloudSpec),
    /// Time-domain statistics: 11 features.
    Statistics(StatisticsSpec),
    /// Bearing fault-band levels of the envelope spectrum: `5 (harmonics + 1) + 2` features.
    FaultBands(FaultBandsSpec),
    /// Relative band powers of the window's spectrum: `bands` features.
    SpectralBands(SpectralBandsSpec),
    /// The physics stage's detection statistics at the bearing's defect frequencies (pre-whitening,
    /// kurtogram band, squared envelope spectrum; `robodiag_physics`): 5 features.
    DefectStatistics(DefectStatisticsSpec),
}

/// Denoising before a block's features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DenoiseSpec {
    /// Wavelet-packet threshold denoising (the first paper's §3.1).
    Wavelet {
        /// Wavelet name (PyWavelets' names).
        #[serde(default = "default_wavelet")]
        wavelet: String,
        /// Decomposition level of the denoiser.
        #[serde(default = "default_denoise_level")]
        level: usize,
        /// Extension mode.
        #[serde(default = "default_mode")]
        mode: String,
        /// Soft (true) or hard thresholding.
        #[serde(default = "yes")]
        soft: bool,
        /// Which basis is thresholded (default the full level-`level` packet; absent from the serialized
        /// form, and so from the hash, when it is the default).
        #[serde(default, skip_serializing_if = "is_default")]
        basis: DenoiseBasisName,
        /// How the threshold is chosen (default universal; absent from the serialized form when default).
        #[serde(default, skip_serializing_if = "is_default")]
        rule: ThresholdRuleName,
        /// Where σ comes from: one σ from the finest detail (default) or each node's own (level-dependent
        /// thresholds); absent from the serialized form when default.
        #[serde(default, skip_serializing_if = "is_default")]
        noise: NoiseEstimateName,
    },
    /// Sliding-window Kalman filter (the second paper), each window filtered on its own.
    Kalman {
        /// Process-noise variance `q`; with `measurement_noise`, fixed noise. Absent (both): estimated
        /// from each window (robodiag-dsp's default).
        #[serde(default)]
        process_noise: Option<f64>,
        /// Measurement-noise variance `r` (see `process_noise`).
        #[serde(default)]
        measurement_noise: Option<f64>,
        /// Constant-velocity model (level and slope) instead of constant level.
        #[serde(default)]
        velocity: bool,
        /// Multiplies the process noise (smaller = smoother; default 1).
        #[serde(default = "one")]
        q_scale: f64,
    },
}

/// The basis a wavelet denoiser thresholds (robodiag-dsp's [`DenoiseBasis`](robodiag_dsp::denoise::DenoiseBasis)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DenoiseBasisName {
    /// The ordinary DWT.
    Dwt,
    /// All level-L packet nodes.
    #[default]
    Level,
    /// The best basis for the Shannon entropy cost (the first paper's §3.1 step 2).
    BestShannon,
    /// The best basis for the log-energy cost.
    BestLogEnergy,
}

/// The threshold rule of a wavelet denoiser (robodiag-dsp's [`ThresholdRule`](robodiag_dsp::denoise::ThresholdRule)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ThresholdRuleName {
    /// VisuShrink `σ √(2 ln n)`.
    #[default]
    Universal,
    /// The SURE-minimising threshold per node.
    Sure,
    /// Minimax.
    Minimax,
}

/// The noise estimate of a wavelet denoiser (robodiag-dsp's [`NoiseEstimate`](robodiag_dsp::denoise::NoiseEstimate)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseEstimateName {
    /// One σ for all nodes, from the level-1 detail.
    #[default]
    Finest,
    /// Each node's own σ (level-dependent thresholds).
    PerNode,
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

fn one() -> f64 {
    1.0
}

fn default_wavelet() -> String {
    "db4".to_owned()
}
fn default_mode() -> String {
    "symmetric".to_owned()
}
fn default_denoise_level() -> usize {
    3
}
fn yes() -> bool {
    true
}

/// The fields every block kind has, written once: the channel it reads, its feature-name prefix and its
/// optional denoising. Each kind's spec carries it flattened (`#[serde(flatten)]`), so in TOML and JSON the
/// three fields stay beside the kind's own, first, in this order (the canonical JSON and the hash are those of
/// the flat block; `tests/golden.rs` pins them). Unknown fields of a block are still refused and named, though
/// without the list of the kind's fields that serde gives for a struct without a flattened part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockCommon {
    /// Input channel (one of the spec's `channels`).
    pub channel: String,
    /// Feature-name prefix; absent: the kind's ([`BlockSpec::default_prefix`]).
    #[serde(default)]
    pub prefix: Option<String>,
    /// Optional denoising first.
    #[serde(default)]
    pub denoise: Option<DenoiseSpec>,
}

impl BlockCommon {
    /// A block on `channel` with the kind's prefix and no denoising.
    pub fn new(channel: impl Into<String>) -> Self {
        Self {
            channel: channel.into(),
            prefix: None,
            denoise: None,
        }
    }
}

/// Node order of the energy-entropy vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NodeOrder {
    /// Rising frequency band (PyWavelets' `"freq"`).
    #[default]
    Frequency,
    /// Path order (`a…a`, `a…ad`, …; PyWavelets' `"natural"`).
    Natural,
}

/// `kind = "wpt-energy-entropy"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WptEnergyEntropySpec {
    /// The channel, the prefix (default `wpt_ee`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
    /// Wavelet name (default `db4`).
    #[serde(default = "default_wavelet")]
    pub wavelet: String,
    /// Decomposition level `K` (default 7 → 128 features).
    #[serde(default = "default_wpt_level")]
    pub level: usize,
    /// Extension mode (default `symmetric`, PyWavelets' default).
    #[serde(default = "default_mode")]
    pub mode: String,
    /// Energies from reconstructed nodes (the paper) or from coefficients.
    #[serde(default)]
    pub energy: EnergySource,
    /// Output node order.
    #[serde(default)]
    pub order: NodeOrder,
    /// Scaling of the entropy vector (default: the paper's eq. 4, within the window).
    #[serde(default)]
    pub normalization: EntropyNormalization,
}

fn default_wpt_level() -> usize {
    7
}

/// Which VMD modes the MPE block uses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "by", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ImfSelection {
    /// The `count` lowest-frequency modes (the second paper's "first three IMFs").
    Lowest {
        /// How many.
        count: usize,
    },
    /// The `count` modes with the most energy in the window, most energetic first.
    Energy {
        /// How many.
        count: usize,
    },
    /// These modes (0-based, rising centre frequency).
    Indices {
        /// Mode indices.
        indices: Vec<usize>,
    },
}

impl ImfSelection {
    /// Number of modes selected.
    pub fn count(&self) -> usize {
        match self {
            Self::Lowest { count } | Self::Energy { count } => *count,
            Self::Indices { indices } => indices.len(),
        }
    }
}

/// VMD settings of an MPE block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VmdSpec {
    /// Number of modes `K` (default 8).
    #[serde(default = "default_vmd_modes")]
    pub modes: usize,
    /// Bandwidth penalty `α` (default 2000).
    #[serde(default = "default_vmd_alpha")]
    pub alpha: f64,
    /// Dual-ascent step `τ` (default 0).
    #[serde(default)]
    pub tau: f64,
    /// Convergence tolerance (default 1e-7, vmdpy's absolute measure).
    #[serde(default = "default_vmd_tol")]
    pub tol: f64,
    /// Sweep cap (default 499, vmdpy's).
    #[serde(default = "default_vmd_iter")]
    pub max_iterations: usize,
    /// Which modes feed the MPE (default the 3 lowest).
    #[serde(default = "default_imfs")]
    pub imfs: ImfSelection,
}

fn default_vmd_modes() -> usize {
    8
}
fn default_vmd_alpha() -> f64 {
    2000.0
}
fn default_vmd_tol() -> f64 {
    1e-7
}
fn default_vmd_iter() -> usize {
    499
}
fn default_imfs() -> ImfSelection {
    ImfSelection::Lowest { count: 3 }
}

/// `kind = "mpe"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpeSpec {
    /// The channel, the prefix (default `mpe`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
    /// Decompose by VMD and take the MPE of the selected modes; absent: MPE of the signal itself.
    #[serde(default)]
    pub vmd: Option<VmdSpec>,
    /// Embedding order `m` (default 3).
    #[serde(default = "default_order")]
    pub order: usize,
    /// Embedding delay (default 1).
    #[serde(default = "default_delay")]
    pub delay: usize,
    /// Scales `1..=S` (default 5).
    #[serde(default = "default_scales")]
    pub scales: usize,
    /// Weighted PE (default false).
    #[serde(default)]
    pub weighted: bool,
    /// Normalize by `log₂ m!` (default true).
    #[serde(default = "yes")]
    pub normalize: bool,
}

fn default_order() -> usize {
    3
}
fn default_delay() -> usize {
    1
}
fn default_scales() -> usize {
    5
}

/// `kind = "cloud"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CloudSpec {
    /// The channel, the prefix (default `cloud`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
    /// Variance used for He.
    #[serde(default)]
    pub variance: CloudVariance,
    /// The `S² < En²` case.
    #[serde(default)]
    pub negative: HyperEntropyPolicy,
}

/// `kind = "statistics"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatisticsSpec {
    /// The channel, the prefix (default `stat`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
}

/// Where the shaft speed of a fault-band block comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpeedSource {
    /// The window context's rpm (the recording label's), falling back to `rpm` when it has none.
    #[default]
    Label,
    /// Always the configured `rpm`.
    Fixed,
}

/// `kind = "fault-bands"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultBandsSpec {
    /// The channel, the prefix (default `fb`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
    /// The bearing (default: the CWRU drive-end SKF 6205).
    #[serde(default = "default_bearing")]
    pub bearing: BearingGeometry,
    /// Speed source.
    #[serde(default)]
    pub speed: SpeedSource,
    /// Configured shaft speed in rpm.
    #[serde(default)]
    pub rpm: Option<f64>,
    /// Band-pass (Hz) applied before the envelope, to isolate the resonance the impacts excite; absent:
    /// the whole band.
    #[serde(default)]
    pub envelope_band_hz: Option<[f64; 2]>,
    /// Band layout and scale.
    #[serde(default)]
    pub bands: FaultBandOptions,
}

/// `kind = "defect-statistics"`: the physics stage ([`robodiag_physics::PhysicsPlan`], with
/// [`robodiag_physics::PhysicsOptions::nominal_speed`], the options the engine's physics evidence runs) on
/// the block's window; its features are each defect family's statistic (dB over the local floor of the
/// squared envelope spectrum, in [`DEFECT_STATISTIC_NAMES`] order) and the kurtosis of the band the
/// kurtogram chose. Unlike `fault-bands`, which reads fixed bands of the raw envelope spectrum, the
/// statistic follows the defect's harmonics and sidebands within the slip tolerance, relative to the
/// noise floor, so its scale does not depend on the machine's level or resonances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DefectStatisticsSpec {
    /// The channel, the prefix (default `ds`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
    /// The bearing (default: the CWRU drive-end SKF 6205).
    #[serde(default = "default_bearing")]
    pub bearing: BearingGeometry,
    /// Speed source.
    #[serde(default)]
    pub speed: SpeedSource,
    /// Configured shaft speed in rpm (with `speed = "label"`, the fallback when the window has none).
    #[serde(default)]
    pub rpm: Option<f64>,
}

/// The features of a `defect-statistics` block, after its prefix: the inner-race, outer-race, ball and
/// cage statistics (dB) and the selected band's kurtosis.
pub const DEFECT_STATISTIC_NAMES: [&str; 5] = [
    "inner_race_db",
    "outer_race_db",
    "ball_db",
    "cage_db",
    "band_kurtosis",
];

/// `kind = "spectral-bands"`: see [`crate::spectrum`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpectralBandsSpec {
    /// The channel, the prefix (default `spec`) and the denoising.
    #[serde(flatten)]
    pub common: BlockCommon,
    /// Number of equal bands.
    pub bands: usize,
    /// The range `[lo, hi)` Hz the bands cover; absent: 0 to Nyquist.
    #[serde(default)]
    pub range_hz: Option<[f64; 2]>,
    /// `log-relative` (default) or `relative`.
    #[serde(default)]
    pub scale: crate::spectrum::SpectralScale,
    /// `power` (default): the window's power spectrum; `envelope`: the power spectrum of its squared
    /// Hilbert envelope (where bearing defects show as lines at their repetition rates, whatever
    /// resonance they excite). Not serialized when `power`, so older hashes are unchanged.
    #[serde(default, skip_serializing_if = "SpectralSource::is_power")]
    pub source: SpectralSource,
}

/// What a `spectral-bands` block takes the spectrum of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SpectralSource {
    /// The window itself.
    #[default]
    Power,
    /// The squared Hilbert envelope of the window.
    Envelope,
}

impl SpectralSource {
    /// Whether this is the default, `power`.
    pub fn is_power(&self) -> bool {
        *self == Self::Power
    }
}

/// `sample_rate_hz`: a number, `"auto"` or null.
fn rate_or_auto<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Rate {
        Hz(f64),
        Word(String),
    }
    match Option::<Rate>::deserialize(d)? {
        None => Ok(None),
        Some(Rate::Hz(hz)) => Ok(Some(hz)),
        Some(Rate::Word(w)) if w == "auto" => Ok(None),
        Some(Rate::Word(w)) => Err(serde::de::Error::custom(format!(
            "sample_rate_hz: expected a rate in Hz or \"auto\", got {w:?}"
        ))),
    }
}

fn default_bearing() -> BearingGeometry {
    BearingGeometry::SKF_6205
}

/// Default of [`SpecLimits::max_window`]: 2^20 samples (8 MiB of `f64` per channel and window; 22 s at
/// 48 kHz). The largest built-in window is 8192.
pub const DEFAULT_MAX_WINDOW: usize = 1 << 20;
/// Default of [`SpecLimits::max_hop`]: the default window limit.
pub const DEFAULT_MAX_HOP: usize = DEFAULT_MAX_WINDOW;
/// Default of [`SpecLimits::max_level`]: a wavelet (packet) level of 12 (4096 nodes).
pub const DEFAULT_MAX_LEVEL: usize = 12;
/// Default of [`SpecLimits::max_bands`]: 4096 spectral bands per block.
pub const DEFAULT_MAX_BANDS: usize = 4096;
/// Default of [`SpecLimits::max_scales`]: 1024 MPE scales (a scale also needs a window long enough for
/// its coarse-grained series, checked after the limits).
pub const DEFAULT_MAX_SCALES: usize = 1024;
/// Default of [`SpecLimits::max_vmd_modes`]: 64 VMD modes `K` (the papers use 8).
pub const DEFAULT_MAX_VMD_MODES: usize = 64;
/// Default of [`SpecLimits::max_vmd_work`]: VMD modes × window at most 2^24 (each mode keeps a complex
/// spectrum of the mirrored window: about 512 MiB of state at the limit).
pub const DEFAULT_MAX_VMD_WORK: u64 = 1 << 24;
/// Default of [`SpecLimits::max_vmd_iterations`]: 10,000 VMD sweeps (vmdpy's default is 500).
pub const DEFAULT_MAX_VMD_ITERATIONS: usize = 10_000;
/// Default of [`SpecLimits::max_harmonics`]: 64 fault-band harmonics (and sidebands).
pub const DEFAULT_MAX_HARMONICS: usize = 64;
/// Default of [`SpecLimits::max_channels`]: 64 channels per spec.
pub const DEFAULT_MAX_CHANNELS: usize = 64;
/// Default of [`SpecLimits::max_blocks`]: 256 feature blocks per spec.
pub const DEFAULT_MAX_BLOCKS: usize = 256;
/// Default of [`SpecLimits::max_features`]: 16,384 features per window (the frame the models read).
pub const DEFAULT_MAX_FEATURES: usize = 16_384;

/// The largest values a spec may hold, checked by [`PipelineSpec::validate_with`] before any plan is built
/// (so a spec with `window = 2^62` is refused without allocating). [`PipelineSpec::validate`] and the
/// parsers use [`SpecLimits::default`], the `DEFAULT_MAX_*` constants; a caller that needs more passes its
/// own.
///
/// ```
/// use robodiag_features::spec::{PipelineSpec, SpecLimits, SpecError, SpecProblem};
/// let mut spec = PipelineSpec::builtin("bearing-physics").unwrap();
/// spec.window = 1 << 31;
/// let err = spec.validate().unwrap_err();
/// assert!(matches!(err, SpecError::Invalid { problem: SpecProblem::TooLarge { .. }, .. }));
/// assert!(err.to_string().contains("`window`: must be at most 1048576"), "{err}");
/// spec.window = 1 << 21;
/// let roomy = SpecLimits { max_window: 1 << 22, ..SpecLimits::default() };
/// spec.validate_with(&roomy).unwrap();
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SpecLimits {
    /// The largest `window` ([`DEFAULT_MAX_WINDOW`]).
    pub max_window: usize,
    /// The largest `hop` ([`DEFAULT_MAX_HOP`]).
    pub max_hop: usize,
    /// The largest WPT or denoiser `level` ([`DEFAULT_MAX_LEVEL`]).
    pub max_level: usize,
    /// The largest `bands` of a spectral-bands block ([`DEFAULT_MAX_BANDS`]).
    pub max_bands: usize,
    /// The largest MPE `scales` ([`DEFAULT_MAX_SCALES`]).
    pub max_scales: usize,
    /// The largest VMD `modes` ([`DEFAULT_MAX_VMD_MODES`]).
    pub max_vmd_modes: usize,
    /// The largest VMD `modes × window` ([`DEFAULT_MAX_VMD_WORK`]).
    pub max_vmd_work: u64,
    /// The largest VMD `max_iterations` ([`DEFAULT_MAX_VMD_ITERATIONS`]).
    pub max_vmd_iterations: usize,
    /// The largest fault-band `harmonics` and `bpfi_sidebands` ([`DEFAULT_MAX_HARMONICS`]).
    pub max_harmonics: usize,
    /// The most `channels` ([`DEFAULT_MAX_CHANNELS`]).
    pub max_channels: usize,
    /// The most `blocks` ([`DEFAULT_MAX_BLOCKS`]).
    pub max_blocks: usize,
    /// The most features per window, all blocks together ([`DEFAULT_MAX_FEATURES`]).
    pub max_features: usize,
}

impl Default for SpecLimits {
    fn default() -> Self {
        Self {
            max_window: DEFAULT_MAX_WINDOW,
            max_hop: DEFAULT_MAX_HOP,
            max_level: DEFAULT_MAX_LEVEL,
            max_bands: DEFAULT_MAX_BANDS,
            max_scales: DEFAULT_MAX_SCALES,
            max_vmd_modes: DEFAULT_MAX_VMD_MODES,
            max_vmd_work: DEFAULT_MAX_VMD_WORK,
            max_vmd_iterations: DEFAULT_MAX_VMD_ITERATIONS,
            max_harmonics: DEFAULT_MAX_HARMONICS,
            max_channels: DEFAULT_MAX_CHANNELS,
            max_blocks: DEFAULT_MAX_BLOCKS,
            max_features: DEFAULT_MAX_FEATURES,
        }
    }
}

/// A number as an error message prints it: plainly at ordinary sizes, else in scientific notation with 6
/// significant digits (`1e308` is `1.000000e308`, not 309 digits).
#[derive(Debug, Clone, Copy)]
struct Compact(f64);

impl std::fmt::Display for Compact {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (x, a) = (self.0, self.0.abs());
        if x.is_finite() && (a == 0.0 || (1e-4..1e15).contains(&a)) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:.6e}")
        }
    }
}

/// `Err(TooLarge)` when `got > max`.
fn at_most(got: impl TryInto<u64>, max: impl TryInto<u64>) -> Result<(), SpecProblem> {
    let got = got.try_into().unwrap_or(u64::MAX);
    let max = max.try_into().unwrap_or(u64::MAX);
    if got > max {
        Err(SpecProblem::TooLarge { max, got })
    } else {
        Ok(())
    }
}

/// What is wrong with one field.
#[derive(Debug, thiserror::Error)]
pub enum SpecProblem {
    /// Empty string or list.
    #[error("must not be empty")]
    Empty,
    /// Below a minimum.
    #[error("must be at least {min}, got {got}")]
    TooSmall {
        /// Minimum.
        min: usize,
        /// Given.
        got: usize,
    },
    /// Above a limit of [`SpecLimits`] (raise it with [`PipelineSpec::validate_with`]).
    #[error("must be at most {max}, got {got}")]
    TooLarge {
        /// The limit.
        max: u64,
        /// Given.
        got: u64,
    },
    /// Not a positive finite number.
    #[error("must be a positive finite number, got {}", Compact(*got))]
    NotPositive {
        /// Given.
        got: f64,
    },
    /// A channel name not in `channels`.
    #[error("channel {name:?} is not one of the spec's channels {known:?}")]
    UnknownChannel {
        /// The name.
        name: String,
        /// The spec's channels.
        known: Vec<String>,
    },
    /// A repeated name.
    #[error("{name:?} appears twice")]
    Duplicate {
        /// The name.
        name: String,
    },
    /// Unsupported version.
    #[error("version {got} is not supported (this build reads {supported})")]
    Version {
        /// Given.
        got: u32,
        /// Supported.
        supported: u32,
    },
    /// The window is too short for what the block needs.
    #[error("the window of {window} samples is too short: at least {needed} needed")]
    WindowTooShort {
        /// Window.
        window: usize,
        /// Needed.
        needed: usize,
    },
    /// A mode index is out of range.
    #[error("mode index {index} is out of range for {modes} modes")]
    ModeIndex {
        /// Index.
        index: usize,
        /// Modes.
        modes: usize,
    },
    /// The data's sample rate differs from the spec's.
    #[error("the spec is for {} Hz, the data is at {} Hz", Compact(*spec), Compact(*data))]
    SampleRate {
        /// The spec's rate.
        spec: f64,
        /// The data's rate.
        data: f64,
    },
    /// `speed = "fixed"` without `rpm`.
    #[error("speed = \"fixed\" needs `rpm`")]
    MissingRpm,
    /// A band `[lo, hi]` that is not `0 <= lo < hi`.
    #[error("band [{}, {}] Hz must have 0 <= lo < hi", Compact(*lo), Compact(*hi))]
    Band {
        /// Low edge.
        lo: f64,
        /// High edge.
        hi: f64,
    },
    /// Unsupported here (the name of the thing).
    #[error("{what} is not supported")]
    Unsupported {
        /// What.
        what: &'static str,
    },
    /// Permutation-entropy settings.
    #[error(transparent)]
    Permutation(#[from] PermutationEntropyError),
    /// Normalization bounds.
    #[error(transparent)]
    Normalization(#[from] NormalizationError),
    /// Bearing geometry.
    #[error(transparent)]
    Bearing(#[from] BearingGeometryError),
    /// Fault-band options.
    #[error(transparent)]
    FaultBand(#[from] FaultBandError),
    /// A DSP stage refused its settings (wavelet, WPT, VMD, …).
    #[error("{0}")]
    Dsp(Box<dyn std::error::Error + Send + Sync>),
}

impl SpecProblem {
    /// Wraps a DSP error.
    pub fn dsp(err: impl std::error::Error + Send + Sync + 'static) -> Self {
        Self::Dsp(Box::new(err))
    }
}

/// A spec that does not parse or does not validate.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    /// TOML syntax, an unknown stage (`kind`) or field, or a wrong type (the message names the key).
    #[error("pipeline spec: line {line}, column {column}: {message}")]
    Toml {
        /// 1-based line of the offending key or value (0 when unknown).
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message (names the unknown variant or field and what was expected).
        message: String,
    },
    /// JSON syntax, an unknown stage or field, or a wrong type.
    #[error("pipeline spec (JSON): {0}")]
    Json(serde_json::Error),
    /// Not a built-in name.
    #[error("unknown built-in pipeline {name:?}; expected one of {expected:?}")]
    UnknownBuiltin {
        /// The name given.
        name: String,
        /// The built-ins.
        expected: [&'static str; 4],
    },
    /// A field with a bad value.
    #[error("pipeline spec {pipeline:?}: `{field}`: {problem}")]
    Invalid {
        /// The pipeline's name.
        pipeline: String,
        /// The field's path, e.g. `blocks[0].level`.
        field: String,
        /// What is wrong.
        problem: SpecProblem,
    },
}

impl BlockSpec {
    /// The block's kind as written in TOML.
    pub fn kind(&self) -> &'static str {
        match self {
            Self::WptEnergyEntropy(_) => "wpt-energy-entropy",
            Self::Mpe(_) => "mpe",
            Self::Cloud(_) => "cloud",
            Self::Statistics(_) => "statistics",
            Self::FaultBands(_) => "fault-bands",
            Self::SpectralBands(_) => "spectral-bands",
            Self::DefectStatistics(_) => "defect-statistics",
        }
    }

    /// The fields every kind has (channel, prefix, denoising).
    pub fn common(&self) -> &BlockCommon {
        match self {
            Self::WptEnergyEntropy(b) => &b.common,
            Self::Mpe(b) => &b.common,
            Self::Cloud(b) => &b.common,
            Self::Statistics(b) => &b.common,
            Self::FaultBands(b) => &b.common,
            Self::SpectralBands(b) => &b.common,
            Self::DefectStatistics(b) => &b.common,
        }
    }

    /// The fields every kind has, to change.
    pub fn common_mut(&mut self) -> &mut BlockCommon {
        match self {
            Self::WptEnergyEntropy(b) => &mut b.common,
            Self::Mpe(b) => &mut b.common,
            Self::Cloud(b) => &mut b.common,
            Self::Statistics(b) => &mut b.common,
            Self::FaultBands(b) => &mut b.common,
            Self::SpectralBands(b) => &mut b.common,
            Self::DefectStatistics(b) => &mut b.common,
        }
    }

    /// The channel it reads.
    pub fn channel(&self) -> &str {
        &self.common().channel
    }

    /// Its denoising stage.
    pub fn denoise(&self) -> Option<&DenoiseSpec> {
        self.common().denoise.as_ref()
    }

    /// The feature-name prefix of the kind, used when the block sets none.
    pub fn default_prefix(&self) -> &'static str {
        match self {
            Self::WptEnergyEntropy(_) => "wpt_ee",
            Self::Mpe(_) => "mpe",
            Self::Cloud(_) => "cloud",
            Self::Statistics(_) => "stat",
            Self::FaultBands(_) => "fb",
            Self::SpectralBands(_) => "spec",
            Self::DefectStatistics(_) => "ds",
        }
    }

    /// The feature-name prefix: the block's, or the kind's default.
    pub fn prefix(&self) -> &str {
        self.common()
            .prefix
            .as_deref()
            .unwrap_or(self.default_prefix())
    }

    /// The block's feature names, in output order (allocates).
    pub fn feature_names(&self) -> Vec<String> {
        let p = self.prefix();
        match self {
            Self::WptEnergyEntropy(b) => {
                let n = 1usize << b.level.min(16);
                (0..n).map(|j| format!("{p}_{j:03}")).collect()
            }
            Self::Mpe(b) => match &b.vmd {
                None => (1..=b.scales).map(|s| format!("{p}_s{s}")).collect(),
                Some(v) => {
                    let mut names = Vec::new();
                    for k in 0..v.imfs.count() {
                        let tag = match &v.imfs {
                            ImfSelection::Lowest { .. } => format!("imf{}", k + 1),
                            ImfSelection::Energy { .. } => format!("imf_e{}", k + 1),
                            ImfSelection::Indices { indices } => format!("imf{}", indices[k] + 1),
                        };
                        for s in 1..=b.scales {
                            names.push(format!("{p}_{tag}_s{s}"));
                        }
                    }
                    names
                }
            },
            Self::Cloud(_) => ["ex", "en", "he"]
                .iter()
                .map(|s| format!("{p}_{s}"))
                .collect(),
            Self::Statistics(_) => crate::stats::TIME_STAT_NAMES
                .iter()
                .map(|s| format!("{p}_{s}"))
                .collect(),
            Self::FaultBands(b) => {
                let mut names = Vec::new();
                for kind in crate::bearing::FaultKind::ALL {
                    names.push(format!("{p}_{}", kind.name()));
                    for h in 1..=b.bands.harmonics {
                        names.push(format!("{p}_{}_h{h}", kind.name()));
                    }
                }
                names.push(format!("{p}_bpfi_sidebands"));
                names.push(format!("{p}_broadband_db"));
                names
            }
            Self::SpectralBands(b) => (0..b.bands).map(|j| format!("{p}_{j:03}")).collect(),
            Self::DefectStatistics(_) => DEFECT_STATISTIC_NAMES
                .iter()
                .map(|s| format!("{p}_{s}"))
                .collect(),
        }
    }
}

impl PipelineSpec {
    /// A built-in pipeline:
    ///
    /// - `wpt-energy-entropy` — the first paper: db4, level 7 → 128 features, window 1050 (hop 1050), channel
    ///   `vibration`, energies of the reconstructed nodes, eq. (4) normalization. The paper's wavelet
    ///   denoising is an option: add `denoise = { method = "wavelet" }` to the block.
    /// - `vmd-mpe-cloud` — the second paper at 512 Hz: window 2500, hop 410 (0.8 s); channel `vibration`:
    ///   Kalman filter, VMD α 2000 K 8, MPE m 3 scales 1..5 of the three lowest modes → 15; channel
    ///   `inductance`: Kalman filter, backward cloud → 3; 18 in all. Choose the modes by energy with
    ///   `imfs = { by = "energy", count = 3 }`.
    /// - `bearing-physics` — time-domain statistics (11) and envelope fault bands (22; CWRU SKF 6205, speed
    ///   from the label, envelope of the 2–5.5 kHz band) on channel `vibration`, window 8192, hop 4096.
    ///
    /// # Errors
    ///
    /// [`SpecError::UnknownBuiltin`].
    pub fn builtin(name: &str) -> Result<Self, SpecError> {
        let vib = || "vibration".to_owned();
        match name {
            "wpt-energy-entropy" => Ok(Self {
                name: name.to_owned(),
                version: SPEC_VERSION,
                description: Some(
                    "First paper: WPT db4 level 7 energy-entropy vector (128)".to_owned(),
                ),
                sample_rate_hz: None,
                lowpass_hz: None,
                window: 1050,
                hop: 1050,
                channels: vec![vib()],
                blocks: vec![BlockSpec::WptEnergyEntropy(WptEnergyEntropySpec {
                    common: BlockCommon::new(vib()),
                    wavelet: default_wavelet(),
                    level: 7,
                    mode: default_mode(),
                    energy: EnergySource::Reconstructed,
                    order: NodeOrder::Frequency,
                    normalization: EntropyNormalization::WindowMinMax,
                })],
            }),
            "vmd-mpe-cloud" => {
                let kalman = DenoiseSpec::Kalman {
                    process_noise: None,
                    measurement_noise: None,
                    velocity: false,
                    q_scale: 1.0,
                };
                Ok(Self {
                    name: name.to_owned(),
                    version: SPEC_VERSION,
                    description: Some(
                        "Second paper: Kalman, VMD a2000 K8, MPE m3 s1..5 of IMF 1-3 (15) + cloud of channel 2 (3)"
                            .to_owned(),
                    ),
                    sample_rate_hz: Some(512.0),
                lowpass_hz: None,
                    window: 2500,
                    hop: 410,
                    channels: vec![vib(), "inductance".to_owned()],
                    blocks: vec![
                        BlockSpec::Mpe(MpeSpec {
                            common: BlockCommon {
                                denoise: Some(kalman.clone()),
                                ..BlockCommon::new(vib())
                            },
                            vmd: Some(VmdSpec {
                                modes: 8,
                                alpha: 2000.0,
                                tau: 0.0,
                                tol: default_vmd_tol(),
                                max_iterations: default_vmd_iter(),
                                imfs: ImfSelection::Lowest { count: 3 },
                            }),
                            order: 3,
                            delay: 1,
                            scales: 5,
                            weighted: false,
                            normalize: true,
                        }),
                        BlockSpec::Cloud(CloudSpec {
                            common: BlockCommon {
                                denoise: Some(kalman),
                                ..BlockCommon::new("inductance")
                            },
                            variance: CloudVariance::Sample,
                            negative: HyperEntropyPolicy::Clamp,
                        }),
                    ],
                })
            }
            "bearing-physics" => Ok(Self {
                name: name.to_owned(),
                version: SPEC_VERSION,
                description: Some(
                    "Time-domain statistics + envelope fault bands (SKF 6205)".to_owned(),
                ),
                sample_rate_hz: None,
                lowpass_hz: None,
                window: 8192,
                hop: 4096,
                channels: vec![vib()],
                blocks: vec![
                    BlockSpec::Statistics(StatisticsSpec {
                        common: BlockCommon::new(vib()),
                    }),
                    BlockSpec::FaultBands(FaultBandsSpec {
                        common: BlockCommon::new(vib()),
                        bearing: BearingGeometry::SKF_6205,
                        speed: SpeedSource::Label,
                        rpm: None,
                        envelope_band_hz: Some([2000.0, 5500.0]),
                        bands: FaultBandOptions::default(),
                    }),
                ],
            }),
            "generic-vibration" => Ok(Self {
                name: name.to_owned(),
                version: SPEC_VERSION,
                description: Some(
                    "Any machine: time statistics, relative spectral bands, envelope-spectrum bands; \
                     no bearing geometry; at the training data's rate"
                        .to_owned(),
                ),
                sample_rate_hz: None,
                lowpass_hz: None,
                window: 4096,
                hop: 2048,
                channels: vec![vib()],
                blocks: vec![
                    BlockSpec::Statistics(StatisticsSpec {
                        common: BlockCommon::new(vib()),
                    }),
                    BlockSpec::SpectralBands(SpectralBandsSpec {
                        common: BlockCommon::new(vib()),
                        bands: 32,
                        range_hz: None,
                        scale: crate::spectrum::SpectralScale::LogRelative,
                        source: SpectralSource::Power,
                    }),
                    BlockSpec::SpectralBands(SpectralBandsSpec {
                        common: BlockCommon {
                            prefix: Some("env".to_owned()),
                            ..BlockCommon::new(vib())
                        },
                        bands: 32,
                        range_hz: Some([0.0, 1000.0]),
                        scale: crate::spectrum::SpectralScale::LogRelative,
                        source: SpectralSource::Envelope,
                    }),
                ],
            }),
            _ => Err(SpecError::UnknownBuiltin {
                name: name.to_owned(),
                expected: BUILTIN_NAMES,
            }),
        }
    }

    /// Parses and validates a TOML spec.
    ///
    /// # Errors
    ///
    /// [`SpecError::Toml`] (syntax, unknown `kind` or field — the message names it) or
    /// [`SpecError::Invalid`] from [`Self::validate`].
    pub fn from_toml_str(text: &str) -> Result<Self, SpecError> {
        let spec: Self = toml::from_str(text).map_err(|e| {
            let (line, column) = e.span().map_or((0, 0), |span| {
                let before = &text[..span.start.min(text.len())];
                let line = before.matches('\n').count() + 1;
                let column = before.len() - before.rfind('\n').map_or(0, |i| i + 1) + 1;
                (line, column)
            });
            SpecError::Toml {
                line,
                column,
                message: e.message().trim().replace('\n', " "),
            }
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Parses and validates a JSON spec (as written into sidecars and bundles).
    ///
    /// # Errors
    ///
    /// [`SpecError::Json`] or [`SpecError::Invalid`].
    pub fn from_json_str(text: &str) -> Result<Self, SpecError> {
        let spec: Self = serde_json::from_str(text).map_err(SpecError::Json)?;
        spec.validate()?;
        Ok(spec)
    }

    /// The spec as TOML (all defaults written out).
    ///
    /// # Errors
    ///
    /// Only if a value has no TOML form (never for a validated spec).
    pub fn to_toml_string(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// The spec as a JSON value (all defaults written out), as the sidecar's `pipeline.spec`.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("a spec always serializes to JSON")
    }

    /// The canonical serialization that [`Self::hash`] digests: compact JSON, defaults filled in, fields
    /// in declaration order, without `description`.
    pub fn canonical_json(&self) -> String {
        let mut copy = self.clone();
        copy.description = None;
        serde_json::to_string(&copy).expect("a spec always serializes to JSON")
    }

    /// Lowercase hex SHA-256 of [`Self::canonical_json`].
    pub fn hash(&self) -> String {
        let digest = Sha256::digest(self.canonical_json().as_bytes());
        digest.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The feature names of the whole pipeline, in output order (allocates).
    pub fn feature_names(&self) -> Vec<String> {
        self.blocks
            .iter()
            .flat_map(BlockSpec::feature_names)
            .collect()
    }

    /// The number of features.
    pub fn n_features(&self) -> usize {
        self.blocks.iter().map(|b| b.feature_names().len()).sum()
    }

    fn invalid(&self, field: impl Into<String>, problem: impl Into<SpecProblem>) -> SpecError {
        SpecError::Invalid {
            pipeline: self.name.clone(),
            field: field.into(),
            problem: problem.into(),
        }
    }

    /// A block's bearing and speed source: a valid geometry, a positive `rpm` if any, and one with
    /// `speed = "fixed"` (`at` names a field of the block).
    fn check_bearing_speed(
        &self,
        at: &dyn Fn(&str) -> String,
        bearing: &BearingGeometry,
        speed: SpeedSource,
        rpm: Option<f64>,
    ) -> Result<(), SpecError> {
        bearing
            .validate()
            .map_err(|e| self.invalid(at("bearing"), e))?;
        if let Some(rpm) = rpm
            && !(rpm.is_finite() && rpm > 0.0)
        {
            return Err(self.invalid(at("rpm"), SpecProblem::NotPositive { got: rpm }));
        }
        if speed == SpeedSource::Fixed && rpm.is_none() {
            return Err(self.invalid(at("rpm"), SpecProblem::MissingRpm));
        }
        Ok(())
    }

    /// Checks everything that does not depend on the sample rate: names, channels, window and hop, every
    /// block's settings against the window (WPT level, embedding × scales, VMD modes), and duplicate
    /// feature names.
    ///
    /// # Errors
    ///
    /// [`SpecError::Invalid`] naming the field, e.g. `blocks[0].level`; a value above the default
    /// [`SpecLimits`] is [`SpecProblem::TooLarge`].
    pub fn validate(&self) -> Result<(), SpecError> {
        self.validate_with(&SpecLimits::default())
    }

    /// [`Self::validate`] with these limits: the sizes are checked against `limits` first, before any
    /// plan is built, so no value makes the check itself allocate beyond the limits.
    ///
    /// # Errors
    ///
    /// As [`Self::validate`]; [`SpecProblem::TooLarge`] names the field, its value and the limit.
    pub fn validate_with(&self, limits: &SpecLimits) -> Result<(), SpecError> {
        self.check_limits(limits)?;
        if self.name.trim().is_empty() {
            return Err(self.invalid("name", SpecProblem::Empty));
        }
        if self.version != SPEC_VERSION {
            return Err(self.invalid(
                "version",
                SpecProblem::Version {
                    got: self.version,
                    supported: SPEC_VERSION,
                },
            ));
        }
        if let Some(fs) = self.sample_rate_hz
            && !(fs.is_finite() && fs > 0.0)
        {
            return Err(self.invalid("sample_rate_hz", SpecProblem::NotPositive { got: fs }));
        }
        if self.window < 2 {
            return Err(self.invalid(
                "window",
                SpecProblem::TooSmall {
                    min: 2,
                    got: self.window,
                },
            ));
        }
        if self.hop < 1 {
            return Err(self.invalid(
                "hop",
                SpecProblem::TooSmall {
                    min: 1,
                    got: self.hop,
                },
            ));
        }
        if self.channels.is_empty() {
            return Err(self.invalid("channels", SpecProblem::Empty));
        }
        for (i, c) in self.channels.iter().enumerate() {
            if c.trim().is_empty() {
                return Err(self.invalid(format!("channels[{i}]"), SpecProblem::Empty));
            }
            if self.channels[..i].contains(c) {
                return Err(self.invalid(
                    format!("channels[{i}]"),
                    SpecProblem::Duplicate { name: c.clone() },
                ));
            }
        }
        if self.blocks.is_empty() {
            return Err(self.invalid("blocks", SpecProblem::Empty));
        }
        for (i, block) in self.blocks.iter().enumerate() {
            let at = |f: &str| format!("blocks[{i}].{f}");
            self.validate_common(block.common(), &at)?;
            self.validate_block(block, &at)?;
        }
        let names = self.feature_names();
        let mut sorted: Vec<&String> = names.iter().collect();
        sorted.sort();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(self.invalid(
                "blocks[].prefix",
                SpecProblem::Duplicate { name: w[0].clone() },
            ));
        }
        Ok(())
    }

    /// The sizes against `limits`, before anything is planned or counted.
    fn check_limits(&self, limits: &SpecLimits) -> Result<(), SpecError> {
        let check = |field: String, got: u64, max: u64| {
            at_most(got, max).map_err(|p| self.invalid(field, p))
        };
        let n = |v: usize| v as u64;
        check("window".into(), n(self.window), n(limits.max_window))?;
        check("hop".into(), n(self.hop), n(limits.max_hop))?;
        check(
            "channels".into(),
            n(self.channels.len()),
            n(limits.max_channels),
        )?;
        check("blocks".into(), n(self.blocks.len()), n(limits.max_blocks))?;
        let mut features: u64 = 0;
        for (i, block) in self.blocks.iter().enumerate() {
            let at = |f: &str| format!("blocks[{i}].{f}");
            if let Some(DenoiseSpec::Wavelet { level, .. }) = block.denoise() {
                check(at("denoise.level"), n(*level), n(limits.max_level))?;
            }
            let count: u64 = match block {
                BlockSpec::WptEnergyEntropy(b) => {
                    check(at("level"), n(b.level), n(limits.max_level))?;
                    1u64 << b.level
                }
                BlockSpec::Mpe(b) => {
                    check(at("scales"), n(b.scales), n(limits.max_scales))?;
                    match &b.vmd {
                        None => n(b.scales),
                        Some(v) => {
                            check(at("vmd.modes"), n(v.modes), n(limits.max_vmd_modes))?;
                            check(
                                at("vmd.modes × window"),
                                n(v.modes).saturating_mul(n(self.window)),
                                limits.max_vmd_work,
                            )?;
                            check(
                                at("vmd.max_iterations"),
                                n(v.max_iterations),
                                n(limits.max_vmd_iterations),
                            )?;
                            // More modes selected than computed is refused later, naming the index.
                            let imfs = n(v.imfs.count()).min(n(v.modes));
                            imfs.saturating_mul(n(b.scales))
                        }
                    }
                }
                BlockSpec::Cloud(_) => 3,
                BlockSpec::Statistics(_) => n(crate::stats::TIME_STAT_NAMES.len()),
                BlockSpec::DefectStatistics(_) => n(DEFECT_STATISTIC_NAMES.len()),
                BlockSpec::FaultBands(b) => {
                    check(
                        at("bands.harmonics"),
                        n(b.bands.harmonics),
                        n(limits.max_harmonics),
                    )?;
                    check(
                        at("bands.bpfi_sidebands"),
                        n(b.bands.bpfi_sidebands),
                        n(limits.max_harmonics),
                    )?;
                    5 * (n(b.bands.harmonics) + 1) + 2
                }
                BlockSpec::SpectralBands(b) => {
                    check(at("bands"), n(b.bands), n(limits.max_bands))?;
                    n(b.bands)
                }
            };
            features = features.saturating_add(count);
        }
        check(
            "blocks (features per window)".into(),
            features,
            n(limits.max_features),
        )
    }

    /// The checks of the fields every kind has: the channel is one of the spec's, the denoising fits the
    /// window.
    fn validate_common(
        &self,
        common: &BlockCommon,
        at: &dyn Fn(&str) -> String,
    ) -> Result<(), SpecError> {
        if !self.channels.contains(&common.channel) {
            return Err(self.invalid(
                at("channel"),
                SpecProblem::UnknownChannel {
                    name: common.channel.clone(),
                    known: self.channels.clone(),
                },
            ));
        }
        if let Some(d) = &common.denoise {
            self.validate_denoise(d, &at("denoise"))?;
        }
        Ok(())
    }

    fn validate_denoise(&self, d: &DenoiseSpec, at: &str) -> Result<(), SpecError> {
        match d {
            DenoiseSpec::Wavelet {
                wavelet,
                level,
                mode,
                ..
            } => {
                let w = robodiag_dsp::wavelet::Wavelet::from_name(wavelet)
                    .map_err(|e| self.invalid(format!("{at}.wavelet"), SpecProblem::dsp(e)))?;
                let mode: robodiag_dsp::wpt::Mode = mode
                    .parse()
                    .map_err(|e| self.invalid(format!("{at}.mode"), SpecProblem::dsp(e)))?;
                robodiag_dsp::wpt::WptPlan::<f64>::new(&w, self.window, *level, mode)
                    .map_err(|e| self.invalid(format!("{at}.level"), SpecProblem::dsp(e)))?;
            }
            DenoiseSpec::Kalman { .. } => {
                kalman_options(d)
                    .and_then(|o| {
                        robodiag_dsp::kalman::KalmanPlan::new(self.window, o)
                            .map_err(SpecProblem::dsp)
                    })
                    .map_err(|p| self.invalid(at.to_owned(), p))?;
            }
        }
        Ok(())
    }

    fn validate_block(
        &self,
        block: &BlockSpec,
        at: &dyn Fn(&str) -> String,
    ) -> Result<(), SpecError> {
        match block {
            BlockSpec::WptEnergyEntropy(b) => {
                let w = robodiag_dsp::wavelet::Wavelet::from_name(&b.wavelet)
                    .map_err(|e| self.invalid(at("wavelet"), SpecProblem::dsp(e)))?;
                let mode: robodiag_dsp::wpt::Mode = b
                    .mode
                    .parse()
                    .map_err(|e| self.invalid(at("mode"), SpecProblem::dsp(e)))?;
                robodiag_dsp::wpt::WptPlan::<f64>::new(&w, self.window, b.level, mode)
                    .map_err(|e| self.invalid(at("level"), SpecProblem::dsp(e)))?;
                b.normalization
                    .validate(1 << b.level)
                    .map_err(|e| self.invalid(at("normalization"), e))?;
            }
            BlockSpec::Mpe(b) => {
                let opts = MultiscaleOptions {
                    pe: PermutationEntropyOptions {
                        order: b.order,
                        delay: b.delay,
                        normalize: b.normalize,
                        weighted: b.weighted,
                    },
                    scales: b.scales,
                };
                if let Err(e) = MultiscalePermutationEntropyPlan::new(opts, self.window) {
                    let field = match e {
                        PermutationEntropyError::Order { .. } => "order",
                        PermutationEntropyError::Delay { .. } => "delay",
                        PermutationEntropyError::Scales { .. } => "scales",
                        PermutationEntropyError::TooShort { needed, .. } => {
                            return Err(self.invalid(
                                at("scales"),
                                SpecProblem::WindowTooShort {
                                    window: self.window,
                                    needed,
                                },
                            ));
                        }
                        _ => "order",
                    };
                    return Err(self.invalid(at(field), e));
                }
                if let Some(v) = &b.vmd {
                    let count = v.imfs.count();
                    if count == 0 {
                        return Err(self.invalid(at("vmd.imfs"), SpecProblem::Empty));
                    }
                    if count > v.modes {
                        return Err(self.invalid(
                            at("vmd.imfs"),
                            SpecProblem::ModeIndex {
                                index: count - 1,
                                modes: v.modes,
                            },
                        ));
                    }
                    if let ImfSelection::Indices { indices } = &v.imfs {
                        for (j, &index) in indices.iter().enumerate() {
                            if index >= v.modes {
                                return Err(self.invalid(
                                    at(&format!("vmd.imfs.indices[{j}]")),
                                    SpecProblem::ModeIndex {
                                        index,
                                        modes: v.modes,
                                    },
                                ));
                            }
                        }
                    }
                    robodiag_dsp::vmd::VmdPlan::<f64>::new(self.window, vmd_options(v))
                        .map_err(|e| self.invalid(at("vmd"), SpecProblem::dsp(e)))?;
                }
            }
            BlockSpec::Cloud(_) | BlockSpec::Statistics(_) => {}
            BlockSpec::SpectralBands(b) => {
                if b.bands == 0 {
                    return Err(self.invalid(at("bands"), SpecProblem::Empty));
                }
                if let Some([lo, hi]) = b.range_hz
                    && !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi)
                {
                    return Err(self.invalid(at("range_hz"), SpecProblem::Band { lo, hi }));
                }
                // Bins per band and the Nyquist limit are checked with the sample rate.
            }
            BlockSpec::DefectStatistics(b) => {
                self.check_bearing_speed(&at, &b.bearing, b.speed, b.rpm)?;
            }
            BlockSpec::FaultBands(b) => {
                self.check_bearing_speed(&at, &b.bearing, b.speed, b.rpm)?;
                if let Some([lo, hi]) = b.envelope_band_hz
                    && !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi)
                {
                    return Err(self.invalid(at("envelope_band_hz"), SpecProblem::Band { lo, hi }));
                }
                // Checks the band options (the spectrum layout is checked with the sample rate).
                crate::bearing::FaultBandPlan::new(b.bearing, b.bands, 2, 1.0)
                    .map_err(|e| self.invalid(at("bands"), e))?;
            }
        }
        Ok(())
    }
}

/// The Kalman options of a `method = "kalman"` stage.
///
/// # Errors
///
/// [`SpecProblem::NotPositive`] for a bad variance or scale, [`SpecProblem::Unsupported`] when only one of the two
/// noise variances is given.
pub fn kalman_options(d: &DenoiseSpec) -> Result<robodiag_dsp::kalman::KalmanOptions, SpecProblem> {
    use robodiag_dsp::kalman::{KalmanModel, KalmanNoise, KalmanOptions};
    let DenoiseSpec::Kalman {
        process_noise,
        measurement_noise,
        velocity,
        q_scale,
    } = d
    else {
        return Err(SpecProblem::Unsupported {
            what: "a non-Kalman stage",
        });
    };
    let noise = match (process_noise, measurement_noise) {
        (None, None) => KalmanNoise::Estimated,
        (Some(q), Some(r)) => {
            for v in [*q, *r] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(SpecProblem::NotPositive { got: v });
                }
            }
            KalmanNoise::Fixed { q: *q, r: *r }
        }
        _ => {
            return Err(SpecProblem::Unsupported {
                what: "giving only one of process_noise / measurement_noise",
            });
        }
    };
    if !(q_scale.is_finite() && *q_scale > 0.0) {
        return Err(SpecProblem::NotPositive { got: *q_scale });
    }
    Ok(KalmanOptions {
        model: if *velocity {
            KalmanModel::ConstantVelocity
        } else {
            KalmanModel::ConstantLevel
        },
        noise,
        q_scale: *q_scale,
    })
}

/// The denoising options of a `method = "wavelet"` stage.
///
/// # Errors
///
/// [`SpecProblem::Dsp`] for an unknown extension mode.
pub fn wavelet_denoise_options(
    d: &DenoiseSpec,
) -> Result<robodiag_dsp::denoise::DenoiseOptions, SpecProblem> {
    use robodiag_dsp::basis::Cost;
    use robodiag_dsp::denoise::{
        DenoiseBasis, DenoiseOptions, NoiseEstimate, ThresholdRule, Thresholding,
    };
    let DenoiseSpec::Wavelet {
        wavelet,
        level,
        mode,
        soft,
        basis,
        rule,
        noise,
    } = d
    else {
        return Err(SpecProblem::Unsupported {
            what: "a non-wavelet stage",
        });
    };
    Ok(DenoiseOptions {
        wavelet: wavelet.clone(),
        level: *level,
        mode: mode.parse().map_err(SpecProblem::dsp)?,
        thresholding: if *soft {
            Thresholding::Soft
        } else {
            Thresholding::Hard
        },
        basis: match basis {
            DenoiseBasisName::Dwt => DenoiseBasis::Dwt,
            DenoiseBasisName::Level => DenoiseBasis::FullLevel,
            DenoiseBasisName::BestShannon => DenoiseBasis::Best(Cost::Shannon),
            DenoiseBasisName::BestLogEnergy => DenoiseBasis::Best(Cost::LogEnergy),
        },
        rule: match rule {
            ThresholdRuleName::Universal => ThresholdRule::Universal,
            ThresholdRuleName::Sure => ThresholdRule::Sure,
            ThresholdRuleName::Minimax => ThresholdRule::Minimax,
        },
        noise: match noise {
            NoiseEstimateName::Finest => NoiseEstimate::FinestDetail,
            NoiseEstimateName::PerNode => NoiseEstimate::PerNode,
        },
    })
}

/// The VMD options of a spec.
pub fn vmd_options(v: &VmdSpec) -> robodiag_dsp::vmd::VmdOptions {
    robodiag_dsp::vmd::VmdOptions {
        tau: v.tau,
        tol: v.tol,
        max_iterations: v.max_iterations,
        ..robodiag_dsp::vmd::VmdOptions::reference(v.modes, v.alpha)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_rate_auto_is_a_floating_rate() {
        let base = "name = \"r\"\nwindow = 64\nhop = 64\nchannels = [\"vibration\"]\n[[blocks]]\nkind = \"statistics\"\nchannel = \"vibration\"\n";
        let auto =
            PipelineSpec::from_toml_str(&format!("sample_rate_hz = \"auto\"\n{base}")).unwrap();
        assert_eq!(auto.sample_rate_hz, None);
        assert_eq!(auto, PipelineSpec::from_toml_str(base).unwrap());
        let fixed =
            PipelineSpec::from_toml_str(&format!("sample_rate_hz = 12000\n{base}")).unwrap();
        assert_eq!(fixed.sample_rate_hz, Some(12_000.0));
        let e =
            PipelineSpec::from_toml_str(&format!("sample_rate_hz = \"fast\"\n{base}")).unwrap_err();
        assert!(e.to_string().contains("auto"), "{e}");
    }

    #[test]
    fn builtins_validate_and_count() {
        for (name, n) in [
            ("wpt-energy-entropy", 128),
            ("vmd-mpe-cloud", 18),
            ("bearing-physics", 33),
            ("generic-vibration", 75),
        ] {
            let s = PipelineSpec::builtin(name).unwrap();
            s.validate().unwrap();
            assert_eq!(s.n_features(), n, "{name}");
            // TOML and JSON round trips keep the hash.
            let t = PipelineSpec::from_toml_str(&s.to_toml_string().unwrap()).unwrap();
            assert_eq!(t, s);
            let j = PipelineSpec::from_json_str(&s.to_json().to_string()).unwrap();
            assert_eq!(j.hash(), s.hash());
        }
        assert!(matches!(
            PipelineSpec::builtin("nope"),
            Err(SpecError::UnknownBuiltin { .. })
        ));
        assert_eq!(
            PipelineSpec::builtin("wpt-energy-entropy")
                .unwrap()
                .feature_names()[0],
            "wpt_ee_000"
        );
    }

    #[test]
    fn defaults_and_key_order_do_not_change_the_hash() {
        let short = "name = \"wpt-energy-entropy\"\nwindow = 1050\nhop = 1050\nchannels = [\"vibration\"]\n\
                     [[blocks]]\nkind = \"wpt-energy-entropy\"\nchannel = \"vibration\"\n";
        let mut a = PipelineSpec::from_toml_str(short).unwrap();
        a.description = None;
        let b = PipelineSpec::builtin("wpt-energy-entropy").unwrap();
        assert_eq!(a.hash(), b.hash());
        let reordered = "hop = 1050\nchannels = [\"vibration\"]\nwindow = 1050\nname = \"wpt-energy-entropy\"\n\
                     [[blocks]]\nchannel = \"vibration\"\nlevel = 7\nkind = \"wpt-energy-entropy\"\n";
        assert_eq!(
            PipelineSpec::from_toml_str(reordered).unwrap().hash(),
            b.hash()
        );
        let other = short.replace("hop = 1050", "hop = 525");
        assert_ne!(
            PipelineSpec::from_toml_str(&other).unwrap().hash(),
            b.hash()
        );
    }

    fn err(text: &str) -> String {
        PipelineSpec::from_toml_str(text).unwrap_err().to_string()
    }

    const HEAD: &str = "name = \"t\"\nwindow = 1050\nhop = 100\nchannels = [\"DE\"]\n[[blocks]]\n";

    #[test]
    fn errors_name_the_field() {
        let e = err(&format!(
            "{HEAD}kind = \"fourier-magic\"\nchannel = \"DE\"\n"
        ));
        assert!(e.contains("fourier-magic"), "{e}");
        let e = err(&format!(
            "{HEAD}kind = \"statistics\"\nchannel = \"DE\"\ncolour = 3\n"
        ));
        assert!(e.contains("colour"), "{e}");
        // Beside the common fields (flattened), a kind's own unknown field, and one in the denoiser.
        let e = err(&format!(
            "{HEAD}kind = \"wpt-energy-entropy\"\nchannel = \"DE\"\nlevle = 3\n"
        ));
        assert!(e.contains("unknown field `levle`"), "{e}");
        let e = err(&format!(
            "{HEAD}kind = \"cloud\"\nchannel = \"DE\"\ndenoise = {{ method = \"kalman\", bogus = 1 }}\n"
        ));
        assert!(e.contains("bogus"), "{e}");
        // A misspelt channel: the required field is named.
        let e = err(&format!("{HEAD}kind = \"statistics\"\nchanel = \"DE\"\n"));
        assert!(e.contains("missing field `channel`"), "{e}");
        let e = err(&format!("{HEAD}kind = \"statistics\"\nchannel = \"FE\"\n"));
        assert!(e.contains("blocks[0].channel") && e.contains("FE"), "{e}");
        let e = err(&format!(
            "{HEAD}kind = \"wpt-energy-entropy\"\nchannel = \"DE\"\nlevel = 8\n"
        ));
        assert!(e.contains("blocks[0].level"), "{e}");
        let e = err(&format!(
            "{HEAD}kind = \"mpe\"\nchannel = \"DE\"\nscales = 400\n"
        ));
        assert!(
            e.contains("blocks[0].scales") && e.contains("too short"),
            "{e}"
        );
        let e = err(&format!(
            "{HEAD}kind = \"mpe\"\nchannel = \"DE\"\norder = 12\n"
        ));
        assert!(e.contains("blocks[0].order"), "{e}");
        let e = err(&format!(
            "{HEAD}kind = \"fault-bands\"\nchannel = \"DE\"\nspeed = \"fixed\"\n"
        ));
        assert!(e.contains("blocks[0].rpm"), "{e}");
        let e = err(&HEAD
            .replace("window = 1050", "window = 1")
            .replace("[[blocks]]\n", "blocks = []\n"));
        assert!(e.contains("`window`"), "{e}");
        let e = err(&format!(
            "{HEAD}kind = \"statistics\"\nchannel = \"DE\"\n[[blocks]]\nkind = \"statistics\"\nchannel = \"DE\"\n"
        ));
        assert!(e.contains("appears twice"), "{e}");
    }

    /// The issue #20 cases: one number asking for gigabytes is refused by the limits before any plan is
    /// built (so the check itself is bounded), naming the field, the value and the limit.
    #[test]
    fn sizes_above_the_limits_are_refused_before_planning() {
        fn too_large(spec: &PipelineSpec) -> (String, u64, u64) {
            match spec.validate() {
                Err(SpecError::Invalid {
                    field,
                    problem: SpecProblem::TooLarge { max, got },
                    ..
                }) => (field, got, max),
                other => panic!("expected TooLarge, got {other:?}"),
            }
        }
        let base = PipelineSpec::builtin("generic-vibration").unwrap();
        for window in [1usize << 31, 1 << 62] {
            let mut s = base.clone();
            s.window = window;
            assert_eq!(
                too_large(&s),
                ("window".into(), window as u64, DEFAULT_MAX_WINDOW as u64)
            );
        }
        let mut s = base.clone();
        s.hop = usize::MAX;
        assert_eq!(too_large(&s).0, "hop");
        let mut s = base.clone();
        let BlockSpec::SpectralBands(b) = &mut s.blocks[1] else {
            unreachable!()
        };
        b.bands = 1 << 31;
        assert_eq!(
            too_large(&s),
            ("blocks[1].bands".into(), 1 << 31, DEFAULT_MAX_BANDS as u64)
        );
        let mut s = PipelineSpec::builtin("vmd-mpe-cloud").unwrap();
        let BlockSpec::Mpe(m) = &mut s.blocks[0] else {
            unreachable!()
        };
        m.vmd.as_mut().unwrap().modes = 1 << 31;
        assert_eq!(too_large(&s).0, "blocks[0].vmd.modes");
        let BlockSpec::Mpe(m) = &mut s.blocks[0] else {
            unreachable!()
        };
        m.vmd.as_mut().unwrap().modes = 64;
        s.window = 1 << 20;
        assert_eq!(too_large(&s).0, "blocks[0].vmd.modes × window");
        s.window = 2500;
        let BlockSpec::Mpe(m) = &mut s.blocks[0] else {
            unreachable!()
        };
        m.vmd.as_mut().unwrap().modes = 8;
        m.vmd.as_mut().unwrap().max_iterations = 1_000_000_000;
        assert_eq!(too_large(&s).0, "blocks[0].vmd.max_iterations");
        let BlockSpec::Mpe(m) = &mut s.blocks[0] else {
            unreachable!()
        };
        m.vmd.as_mut().unwrap().max_iterations = 499;
        m.scales = 1 << 40;
        assert_eq!(too_large(&s).0, "blocks[0].scales");
        let mut s = PipelineSpec::builtin("wpt-energy-entropy").unwrap();
        let BlockSpec::WptEnergyEntropy(w) = &mut s.blocks[0] else {
            unreachable!()
        };
        w.level = 63;
        assert_eq!(
            too_large(&s),
            ("blocks[0].level".into(), 63, DEFAULT_MAX_LEVEL as u64)
        );
        let mut s = PipelineSpec::builtin("bearing-physics").unwrap();
        let BlockSpec::FaultBands(f) = &mut s.blocks[1] else {
            unreachable!()
        };
        f.bands.harmonics = usize::MAX;
        assert_eq!(too_large(&s).0, "blocks[1].bands.harmonics");
        let mut s = base.clone();
        s.channels = (0..100).map(|i| format!("c{i}")).collect();
        assert_eq!(too_large(&s).0, "channels");
        // Many blocks each within the limits, too many features together.
        let mut s = base.clone();
        let BlockSpec::SpectralBands(b) = &mut s.blocks[1] else {
            unreachable!()
        };
        b.bands = DEFAULT_MAX_BANDS;
        let more = s.blocks[1].clone();
        for i in 0..4 {
            let mut m = more.clone();
            m.common_mut().prefix = Some(format!("b{i}"));
            s.blocks.push(m);
        }
        assert_eq!(too_large(&s).0, "blocks (features per window)");
        // The message names the field, the value and the limit; from a TOML file too.
        let text = format!("{HEAD}kind = \"statistics\"\nchannel = \"DE\"\n")
            .replace("window = 1050", "window = 4611686018427387904");
        let e = err(&text);
        assert!(
            e.contains("`window`: must be at most 1048576, got 4611686018427387904"),
            "{e}"
        );
        // A huge rate is printed compactly, not as 309 digits.
        let mut s = base.clone();
        s.sample_rate_hz = Some(-1e308);
        let e = s.validate().unwrap_err().to_string();
        assert!(e.ends_with("got -1.000000e308"), "{e}");
        // Raised limits let a large spec through.
        let mut s = base.clone();
        s.window = 1 << 21;
        s.hop = 1 << 21;
        assert!(s.validate().is_err());
        let roomy = SpecLimits {
            max_window: 1 << 21,
            max_hop: 1 << 21,
            ..SpecLimits::default()
        };
        s.validate_with(&roomy).unwrap();
    }
}
