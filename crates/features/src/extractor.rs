//! [`FeatureExtractor`]: a [`PipelineSpec`] planned for one sample rate, turning one window of samples per
//! channel into one feature vector, allocation-free.
//!
//! [`FeatureExtractor::new`] validates the spec, plans every stage (wavelet packets, VMD, FFTs, entropy
//! tables) and allocates all scratch. [`FeatureExtractor::process_window`] is the hot call the streaming
//! worker makes once per window: it takes one slice per spec channel (in [`PipelineSpec::channels`] order,
//! each exactly [`FeatureExtractor::window_len`] samples), a [`WindowContext`] (the shaft speed, when
//! known) and the output row (`n_features()` values), checks the input once (lengths, NaN/inf), and
//! runs the blocks in order. It performs no heap allocation (proved by `tests/alloc.rs`). The extractor is
//! `Send`; use one per worker thread.
//!
//! ```
//! use robodiag_features::extractor::{FeatureExtractor, WindowContext};
//! use robodiag_features::spec::PipelineSpec;
//! let spec = PipelineSpec::builtin("wpt-energy-entropy")?;
//! let mut fx = FeatureExtractor::new(&spec, 12_000.0)?;
//! let x: Vec<f64> = (0..fx.window_len()).map(|i| (i as f64 * 0.37).sin() + (i as f64 * 2.1).cos()).collect();
//! let mut row = vec![0.0; fx.n_features()];
//! fx.process_window(&[&x], &WindowContext::default(), &mut row)?;
//! assert_eq!(row.len(), 128);
//! assert!(row.iter().all(|v| (0.0..=1.0).contains(v)));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use robodiag_dsp::denoise::DenoisePlan;
use robodiag_dsp::envelope::{Complex, EdgeBins, EnvelopeError, EnvelopePlan};
use robodiag_dsp::kalman::{KalmanError, KalmanPlan};
use robodiag_dsp::real::first_non_finite;
use robodiag_dsp::vmd::{VmdOutput, VmdPlan, VmdProcessError, VmdScratch};
use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::wpt::{Mode, WptError, WptNodeEnergyPlan, WptPlan};

use robodiag_physics::detect::Defect;
use robodiag_physics::{PhysicsOptions, PhysicsPlan, PhysicsResult, PhysicsScratch};

use crate::bearing::{BearingGeometry, FaultBandError, FaultBandPlan};
use crate::cloud::{BackwardCloudOptions, CloudError, backward_cloud};
use crate::energy::{
    EnergySource, EntropyNormalization, energy, energy_entropy_into, normalize_in_place,
};
use crate::fft::FftPlanners;
use crate::permutation::{
    MultiscaleOptions, MultiscalePermutationEntropyPlan, PermutationEntropyError,
    PermutationEntropyOptions,
};
use crate::spec::{
    BlockSpec, DenoiseSpec, ImfSelection, NodeOrder, PipelineSpec, SpecError, SpecProblem,
    SpectralSource, SpeedSource,
};
use crate::spectrum::BandSpectrumPlan;
use crate::stats::{TimeStatsError, time_stats_into};

/// Per-window facts the features may need besides the samples.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WindowContext {
    /// Shaft speed in rpm (from the recording label or a tachometer), if known.
    pub rpm: Option<f64>,
}

/// A window the extractor cannot process.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    /// Wrong number of channel slices.
    #[error("features: pipeline {pipeline:?} reads {expected} channels, got {got}")]
    Channels {
        /// Pipeline name.
        pipeline: String,
        /// Channels the spec names.
        expected: usize,
        /// Slices given.
        got: usize,
    },
    /// A channel slice of the wrong length.
    #[error("features: channel {channel:?} has {got} samples, the window is {expected}")]
    WindowLength {
        /// Channel name.
        channel: String,
        /// Window length.
        expected: usize,
        /// Samples given.
        got: usize,
    },
    /// A NaN or infinite sample.
    #[error("features: channel {channel:?} sample {index} is not finite ({value})")]
    NonFinite {
        /// Channel name.
        channel: String,
        /// Index in the window.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Output row of the wrong length.
    #[error("features: the output row needs {expected} values, got {got}")]
    Output {
        /// `n_features()`.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// A fault-band or defect-statistics block has no shaft speed.
    #[error(
        "features: block {block} ({kind}) needs the shaft speed: the window has no rpm and the spec sets none"
    )]
    MissingRpm {
        /// Block index.
        block: usize,
        /// Block kind.
        kind: &'static str,
    },
    /// A stage failed on this window.
    #[error("features: block {block} ({kind}): {error}")]
    Stage {
        /// Block index.
        block: usize,
        /// Block kind.
        kind: &'static str,
        /// The stage's error (included in the message, so not also a `source`).
        error: StageError,
    },
}

/// The error of one stage inside [`FeatureError::Stage`].
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// Wavelet packet transform (also the wavelet denoiser).
    #[error(transparent)]
    Wpt(#[from] WptError),
    /// Kalman filter.
    #[error(transparent)]
    Kalman(#[from] KalmanError),
    /// VMD.
    #[error(transparent)]
    Vmd(#[from] VmdProcessError),
    /// Permutation entropy.
    #[error(transparent)]
    Permutation(#[from] PermutationEntropyError),
    /// Cloud model.
    #[error(transparent)]
    Cloud(#[from] CloudError),
    /// Statistics.
    #[error(transparent)]
    Stats(#[from] TimeStatsError),
    /// Envelope spectrum.
    #[error(transparent)]
    Envelope(#[from] EnvelopeError),
    /// Fault bands.
    #[error(transparent)]
    FaultBand(#[from] FaultBandError),
    /// Normalization.
    #[error(transparent)]
    Normalization(#[from] crate::energy::NormalizationError),
    /// Spectral bands.
    #[error(transparent)]
    Spectrum(#[from] crate::spectrum::SpectrumError),
    /// The physics stage (defect statistics).
    #[error(transparent)]
    Physics(#[from] robodiag_physics::PhysicsError),
}

/// The largest Gram table (values) a `wpt-energy-entropy` block with reconstructed energies plans
/// (8 MiB of f64); past it the nodes are reconstructed.
const MAX_GRAM_VALUES: usize = 1 << 20;

struct WptRunner {
    plan: WptPlan<f64>,
    /// With `energy = "reconstructed"`: each node's reconstructed energy from its coefficients
    /// ([`WptNodeEnergyPlan`], the node's Gram matrix; equal to reconstructing it to 1e-9).
    gram: Option<WptNodeEnergyPlan<f64>>,
    energy_source: EnergySource,
    /// Output position j reads natural node `order[j]`.
    order: Vec<usize>,
    normalization: EntropyNormalization,
    coeffs: Vec<f64>,
    scratch: Vec<f64>,
    node_signal: Vec<f64>,
    energies: Vec<f64>,
    ordered: Vec<f64>,
}

struct VmdStage {
    plan: VmdPlan<f64>,
    scratch: VmdScratch<f64>,
    out: VmdOutput<f64>,
    selection: ImfSelection,
    /// Selected mode indices for this window.
    chosen: Vec<usize>,
    /// Mode energies for energy selection.
    energies: Vec<f64>,
    by_energy: Vec<usize>,
}

struct MpeRunner {
    vmd: Option<Box<VmdStage>>,
    plan: MultiscalePermutationEntropyPlan,
    scratch: Vec<f64>,
}

struct FaultRunner {
    /// Positive frequencies of the band only ([`EdgeBins::Drop`]); its power spectrum is what the bands read.
    envelope: EnvelopePlan,
    envelope_scratch: Vec<Complex<f64>>,
    bands: FaultBandPlan,
    speed: SpeedSource,
    rpm: Option<f64>,
    power: Vec<f64>,
    scratch: Vec<f64>,
}

/// A `defect-statistics` block: the physics stage on the window.
struct DefectRunner {
    plan: PhysicsPlan,
    scratch: PhysicsScratch,
    result: PhysicsResult,
    bearing: BearingGeometry,
    speed: SpeedSource,
    rpm: Option<f64>,
}

enum Runner {
    Wpt(Box<WptRunner>),
    Defect(Box<DefectRunner>),
    Mpe(MpeRunner),
    Cloud(BackwardCloudOptions),
    Stats,
    Fault(Box<FaultRunner>),
    Spectrum(Box<SpectrumRunner>),
}

/// A `spectral-bands` block: the band powers of the window's spectrum, or of its squared envelope's.
struct SpectrumRunner {
    plan: BandSpectrumPlan,
    /// For `source = "envelope"`: the Hilbert envelope plan, the squared envelope and the scratch.
    envelope: Option<(EnvelopePlan, Vec<f64>, Vec<Complex<f64>>)>,
}

enum Denoiser {
    Kalman {
        plan: KalmanPlan,
        scratch: Vec<f64>,
    },
    Wavelet {
        plan: Box<DenoisePlan<f64>>,
        scratch: Vec<f64>,
    },
}

struct Block {
    kind: &'static str,
    denoiser: Option<Denoiser>,
    denoised: Vec<f64>,
    channel: usize,
    n_out: usize,
    runner: Runner,
}

/// A planned pipeline (see the module docs).
pub struct FeatureExtractor {
    spec: PipelineSpec,
    sample_rate_hz: f64,
    names: Vec<String>,
    blocks: Vec<Block>,
}

impl std::fmt::Debug for FeatureExtractor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FeatureExtractor")
            .field("pipeline", &self.spec.name)
            .field("sample_rate_hz", &self.sample_rate_hz)
            .field("n_features", &self.names.len())
            .finish_non_exhaustive()
    }
}

fn invalid(spec: &PipelineSpec, field: String, problem: impl Into<SpecProblem>) -> SpecError {
    SpecError::Invalid {
        pipeline: spec.name.clone(),
        field,
        problem: problem.into(),
    }
}

impl FeatureExtractor {
    /// Validates `spec` for data at `sample_rate_hz`, plans every stage and allocates all scratch.
    ///
    /// # Errors
    ///
    /// [`SpecError::Invalid`] naming the field: anything [`PipelineSpec::validate`] refuses, a sample rate
    /// that is not positive or differs from the spec's `sample_rate_hz`, an envelope band above Nyquist, or
    /// or denoising settings the DSP stage refuses.
    pub fn new(spec: &PipelineSpec, sample_rate_hz: f64) -> Result<Self, SpecError> {
        Self::with_planners(spec, sample_rate_hz, &mut FftPlanners::new())
    }

    /// [`FeatureExtractor::new`] taking the FFT plans from `planners`: extractors planned with the same
    /// planners share one plan per transform length (planning is most of what building an extractor costs).
    ///
    /// # Errors
    ///
    /// As [`FeatureExtractor::new`].
    pub fn with_planners(
        spec: &PipelineSpec,
        sample_rate_hz: f64,
        planners: &mut FftPlanners,
    ) -> Result<Self, SpecError> {
        spec.validate()?;
        if !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
            return Err(invalid(
                spec,
                "sample_rate_hz".into(),
                SpecProblem::NotPositive {
                    got: sample_rate_hz,
                },
            ));
        }
        if let Some(want) = spec.sample_rate_hz
            && (want - sample_rate_hz).abs() > 1e-9 * want
        {
            return Err(invalid(
                spec,
                "sample_rate_hz".into(),
                SpecProblem::SampleRate {
                    spec: want,
                    data: sample_rate_hz,
                },
            ));
        }
        let n = spec.window;
        let mut blocks = Vec::with_capacity(spec.blocks.len());
        for (i, b) in spec.blocks.iter().enumerate() {
            let at = |f: &str| format!("blocks[{i}].{f}");
            let denoiser = match b.denoise() {
                None => None,
                Some(d @ DenoiseSpec::Kalman { .. }) => {
                    let plan = crate::spec::kalman_options(d)
                        .and_then(|o| KalmanPlan::new(n, o).map_err(SpecProblem::dsp))
                        .map_err(|p| invalid(spec, at("denoise"), p))?;
                    Some(Denoiser::Kalman {
                        scratch: vec![0.0; plan.scratch_len()],
                        plan,
                    })
                }
                Some(d @ DenoiseSpec::Wavelet { .. }) => {
                    let plan = crate::spec::wavelet_denoise_options(d)
                        .and_then(|o| DenoisePlan::<f64>::new(n, &o).map_err(SpecProblem::dsp))
                        .map_err(|p| invalid(spec, at("denoise"), p))?;
                    Some(Denoiser::Wavelet {
                        scratch: vec![0.0; plan.scratch_len()],
                        plan: Box::new(plan),
                    })
                }
            };
            let channel = spec
                .channels
                .iter()
                .position(|c| c == b.channel())
                .expect("validated: the block's channel is in channels");
            let n_out = b.feature_names().len();
            let runner = match b {
                BlockSpec::WptEnergyEntropy(w) => {
                    let wavelet = Wavelet::from_name(&w.wavelet)
                        .map_err(|e| invalid(spec, at("wavelet"), SpecProblem::dsp(e)))?;
                    let mode: Mode = w
                        .mode
                        .parse()
                        .map_err(|e| invalid(spec, at("mode"), SpecProblem::dsp(e)))?;
                    let plan = WptPlan::<f64>::new(&wavelet, n, w.level, mode)
                        .map_err(|e| invalid(spec, at("level"), SpecProblem::dsp(e)))?;
                    let nodes = plan.nodes();
                    let order = match w.order {
                        NodeOrder::Natural => (0..nodes).collect(),
                        NodeOrder::Frequency => (0..nodes)
                            .map(WptPlan::<f64>::frequency_to_natural)
                            .collect(),
                    };
                    // The Gram matrices hold `nodes · m (m + 1) / 2` values (m coefficients per node):
                    // small for the deep trees the papers use (db4 level 7 of 1050: 15 k), but they grow
                    // with the square of m, so a shallow tree of a long window reconstructs instead.
                    let m = plan.node_len();
                    let gram_len = nodes.saturating_mul(m.saturating_mul(m + 1) / 2);
                    let gram = (w.energy == EnergySource::Reconstructed
                        && gram_len <= MAX_GRAM_VALUES)
                        .then(|| WptNodeEnergyPlan::new(&plan));
                    Runner::Wpt(Box::new(WptRunner {
                        gram,
                        coeffs: vec![0.0; plan.output_len()],
                        scratch: vec![0.0; plan.scratch_len()],
                        node_signal: vec![0.0; n],
                        energies: vec![0.0; nodes],
                        ordered: vec![0.0; nodes],
                        energy_source: w.energy,
                        order,
                        normalization: w.normalization.clone(),
                        plan,
                    }))
                }
                BlockSpec::Mpe(m) => {
                    let opts = MultiscaleOptions {
                        pe: PermutationEntropyOptions {
                            order: m.order,
                            delay: m.delay,
                            normalize: m.normalize,
                            weighted: m.weighted,
                        },
                        scales: m.scales,
                    };
                    let plan = MultiscalePermutationEntropyPlan::new(opts, n)
                        .map_err(|e| invalid(spec, at("scales"), e))?;
                    let vmd = match &m.vmd {
                        None => None,
                        Some(v) => {
                            let vplan = VmdPlan::<f64>::new(n, crate::spec::vmd_options(v))
                                .map_err(|e| invalid(spec, at("vmd"), SpecProblem::dsp(e)))?;
                            Some(Box::new(VmdStage {
                                scratch: vplan.make_scratch(),
                                out: vplan.make_output(),
                                chosen: vec![0; v.imfs.count()],
                                energies: vec![0.0; v.modes],
                                by_energy: (0..v.modes).collect(),
                                selection: v.imfs.clone(),
                                plan: vplan,
                            }))
                        }
                    };
                    Runner::Mpe(MpeRunner {
                        scratch: vec![0.0; plan.scratch_len()],
                        plan,
                        vmd,
                    })
                }
                BlockSpec::Cloud(c) => Runner::Cloud(BackwardCloudOptions {
                    variance: c.variance,
                    negative: c.negative,
                }),
                BlockSpec::Statistics(_) => Runner::Stats,
                BlockSpec::FaultBands(f) => {
                    let envelope = EnvelopePlan::with_planners(n, planners)
                        .map(|p| p.with_edge_bins(EdgeBins::Drop))
                        .and_then(|p| match f.envelope_band_hz {
                            None => Ok(p),
                            Some([lo, hi]) => p.with_band(sample_rate_hz, lo, hi),
                        })
                        .map_err(|e| invalid(spec, at("envelope_band_hz"), SpecProblem::dsp(e)))?;
                    let bands = FaultBandPlan::new(
                        f.bearing,
                        f.bands,
                        envelope.spectrum_len(),
                        envelope.bin_frequency(1, sample_rate_hz),
                    )
                    .map_err(|e| invalid(spec, at("bands"), e))?;
                    Runner::Fault(Box::new(FaultRunner {
                        power: vec![0.0; envelope.spectrum_len()],
                        scratch: vec![0.0; bands.scratch_len()],
                        envelope_scratch: vec![Complex::default(); envelope.scratch_len()],
                        envelope,
                        bands,
                        speed: f.speed,
                        rpm: f.rpm,
                    }))
                }
                BlockSpec::DefectStatistics(d) => {
                    let plan = PhysicsPlan::with_planners(
                        PhysicsOptions::nominal_speed(),
                        n,
                        sample_rate_hz,
                        planners,
                    )
                    .map_err(|e| invalid(spec, "window".into(), SpecProblem::dsp(e)))?;
                    Runner::Defect(Box::new(DefectRunner {
                        scratch: plan.make_scratch(),
                        result: plan.make_result(),
                        plan,
                        bearing: d.bearing,
                        speed: d.speed,
                        rpm: d.rpm,
                    }))
                }
                BlockSpec::SpectralBands(b) => {
                    let envelope = match b.source {
                        SpectralSource::Power => None,
                        SpectralSource::Envelope => {
                            let plan = EnvelopePlan::with_planners(n, planners)
                                .map_err(|e| invalid(spec, at("source"), SpecProblem::dsp(e)))?;
                            let scratch = vec![Complex::default(); plan.scratch_len()];
                            Some((plan, vec![0.0; n], scratch))
                        }
                    };
                    let range = b.range_hz.unwrap_or([0.0, sample_rate_hz / 2.0]);
                    let plan = BandSpectrumPlan::with_planners(
                        n,
                        sample_rate_hz,
                        b.bands,
                        range,
                        b.scale,
                        planners,
                    )
                    .map_err(|e| invalid(spec, at("bands"), SpecProblem::dsp(e)))?;
                    Runner::Spectrum(Box::new(SpectrumRunner { plan, envelope }))
                }
            };
            blocks.push(Block {
                kind: b.kind(),
                denoised: vec![0.0; if denoiser.is_some() { n } else { 0 }],
                denoiser,
                channel,
                n_out,
                runner,
            });
        }
        Ok(Self {
            names: spec.feature_names(),
            spec: spec.clone(),
            sample_rate_hz,
            blocks,
        })
    }

    /// The spec this extractor runs.
    pub fn spec(&self) -> &PipelineSpec {
        &self.spec
    }

    /// The sample rate it was planned for.
    pub fn sample_rate_hz(&self) -> f64 {
        self.sample_rate_hz
    }

    /// Features per window.
    pub fn n_features(&self) -> usize {
        self.names.len()
    }

    /// Feature names, in output order.
    pub fn feature_names(&self) -> &[String] {
        &self.names
    }

    /// Window length in samples.
    pub fn window_len(&self) -> usize {
        self.spec.window
    }

    /// Hop in samples.
    pub fn hop(&self) -> usize {
        self.spec.hop
    }

    /// The channel names `process_window` takes, in order.
    pub fn channels(&self) -> &[String] {
        &self.spec.channels
    }

    /// Computes one window's features into `out`. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`FeatureError::Channels`] / [`FeatureError::WindowLength`] / [`FeatureError::Output`] for wrong
    /// shapes, [`FeatureError::NonFinite`] for a NaN or infinite sample (naming channel and index),
    /// [`FeatureError::MissingRpm`] for a fault-band block without a speed, [`FeatureError::Stage`] when a
    /// stage fails. On error `out` holds partial results.
    pub fn process_window(
        &mut self,
        channels: &[&[f64]],
        ctx: &WindowContext,
        out: &mut [f64],
    ) -> Result<(), FeatureError> {
        if channels.len() != self.spec.channels.len() {
            return Err(FeatureError::Channels {
                pipeline: self.spec.name.clone(),
                expected: self.spec.channels.len(),
                got: channels.len(),
            });
        }
        if out.len() != self.names.len() {
            return Err(FeatureError::Output {
                expected: self.names.len(),
                got: out.len(),
            });
        }
        for (c, x) in channels.iter().enumerate() {
            if x.len() != self.spec.window {
                return Err(FeatureError::WindowLength {
                    channel: self.spec.channels[c].clone(),
                    expected: self.spec.window,
                    got: x.len(),
                });
            }
            if let Some(index) = first_non_finite(x) {
                return Err(FeatureError::NonFinite {
                    channel: self.spec.channels[c].clone(),
                    index,
                    value: x[index],
                });
            }
        }
        let mut offset = 0;
        for (bi, block) in self.blocks.iter_mut().enumerate() {
            let o = &mut out[offset..offset + block.n_out];
            offset += block.n_out;
            let kind = block.kind;
            let stage = |error: StageError| FeatureError::Stage {
                block: bi,
                kind,
                error,
            };
            let raw = channels[block.channel];
            let x: &[f64] = match &mut block.denoiser {
                None => raw,
                Some(Denoiser::Kalman { plan, scratch }) => {
                    plan.process_window(raw, &mut block.denoised, scratch)
                        .map_err(|e| stage(e.into()))?;
                    &block.denoised
                }
                Some(Denoiser::Wavelet { plan, scratch }) => {
                    plan.process_denoise(raw, &mut block.denoised, scratch)
                        .map_err(|e| stage(e.into()))?;
                    &block.denoised
                }
            };
            match &mut block.runner {
                Runner::Wpt(w) => run_wpt(w, x, o).map_err(stage)?,
                Runner::Mpe(m) => run_mpe(m, x, o).map_err(stage)?,
                Runner::Cloud(opts) => {
                    let c = backward_cloud(x, *opts).map_err(|e| stage(e.into()))?;
                    o.copy_from_slice(&[c.ex, c.en, c.he]);
                }
                Runner::Stats => time_stats_into(x, o).map_err(|e| stage(e.into()))?,
                Runner::Fault(f) => {
                    let rpm = block_rpm(f.speed, f.rpm, ctx)
                        .ok_or(FeatureError::MissingRpm { block: bi, kind })?;
                    f.envelope
                        .envelope_power_spectrum(x, &mut f.power, &mut f.envelope_scratch)
                        .map_err(|e| stage(e.into()))?;
                    f.bands
                        .process(&f.power, rpm / 60.0, &mut f.scratch, o)
                        .map_err(|e| stage(e.into()))?;
                }
                Runner::Defect(d) => {
                    let rpm = block_rpm(d.speed, d.rpm, ctx)
                        .ok_or(FeatureError::MissingRpm { block: bi, kind })?;
                    d.plan
                        .process(x, rpm / 60.0, &d.bearing, &mut d.scratch, &mut d.result)
                        .map_err(|e| stage(e.into()))?;
                    for (slot, defect) in o.iter_mut().zip(Defect::ALL) {
                        *slot = d.result.detection(defect).statistic_db;
                    }
                    o[Defect::ALL.len()] = d.result.band.kurtosis;
                }
                Runner::Spectrum(r) => match &mut r.envelope {
                    None => r.plan.process(x, o).map_err(|e| stage(e.into()))?,
                    Some((env, squared, scratch)) => {
                        env.process_envelope(x, squared, scratch)
                            .map_err(|e| stage(e.into()))?;
                        for v in squared.iter_mut() {
                            *v *= *v;
                        }
                        r.plan.process(squared, o).map_err(|e| stage(e.into()))?;
                    }
                },
            }
        }
        debug_assert_eq!(offset, out.len());
        Ok(())
    }
}

/// A block's shaft speed: the configured one, or with `speed = "label"` the window's, else the configured.
fn block_rpm(speed: SpeedSource, rpm: Option<f64>, ctx: &WindowContext) -> Option<f64> {
    match speed {
        SpeedSource::Fixed => rpm,
        SpeedSource::Label => ctx.rpm.or(rpm),
    }
}

fn run_wpt(w: &mut WptRunner, x: &[f64], o: &mut [f64]) -> Result<(), StageError> {
    w.plan.process_decompose(x, &mut w.coeffs, &mut w.scratch)?;
    match w.energy_source {
        EnergySource::Coefficients => w.plan.node_energies(&w.coeffs, &mut w.energies)?,
        EnergySource::Reconstructed if w.gram.is_some() => {
            if let Some(g) = &w.gram {
                g.process(&w.coeffs, &mut w.energies)?;
            }
        }
        EnergySource::Reconstructed => {
            for node in 0..w.plan.nodes() {
                w.plan.process_reconstruct_node(
                    &w.coeffs,
                    node,
                    &mut w.node_signal,
                    &mut w.scratch,
                )?;
                w.energies[node] = energy(&w.node_signal);
            }
        }
    }
    for (dst, &src) in w.ordered.iter_mut().zip(&w.order) {
        *dst = w.energies[src];
    }
    energy_entropy_into(&w.ordered, o);
    normalize_in_place(o, &w.normalization)?;
    Ok(())
}

fn run_mpe(m: &mut MpeRunner, x: &[f64], o: &mut [f64]) -> Result<(), StageError> {
    let scales = m.plan.n_outputs();
    let Some(v) = m.vmd.as_deref_mut() else {
        m.plan.process(x, &mut m.scratch, o)?;
        return Ok(());
    };
    v.plan.process(x, &mut v.out, &mut v.scratch)?;
    match &v.selection {
        ImfSelection::Lowest { count } => {
            for (k, c) in v.chosen.iter_mut().enumerate().take(*count) {
                *c = k;
            }
        }
        ImfSelection::Indices { indices } => v.chosen.copy_from_slice(indices),
        ImfSelection::Energy { count } => {
            for (k, e) in v.energies.iter_mut().enumerate() {
                *e = energy(v.out.mode(k));
            }
            for (k, b) in v.by_energy.iter_mut().enumerate() {
                *b = k;
            }
            let energies = &v.energies;
            // Most energetic first; ties by index (unstable sort: no allocation, total order).
            v.by_energy
                .sort_unstable_by(|&a, &b| energies[b].total_cmp(&energies[a]).then(a.cmp(&b)));
            v.chosen.copy_from_slice(&v.by_energy[..*count]);
        }
    }
    for (j, &k) in v.chosen.iter().enumerate() {
        m.plan.process(
            v.out.mode(k),
            &mut m.scratch,
            &mut o[j * scales..(j + 1) * scales],
        )?;
    }
    Ok(())
}
