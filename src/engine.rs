//! The sans-IO worker: sample blocks in, one [`Verdict`] per window out.
//!
//! [`Engine::new`] loads every model bundle the configuration names, checks that each bundle's pipeline is
//! one robodiag can plan (its spec's hash must match the bundle's), and plans the fusion. Sensors are
//! registered the first time they publish (up to `max_sensors`): each gets its own stream front
//! ([`crate::stream`]), feature extractor, scratch, evidence history and counters, all allocated then.
//! After that, [`Engine::push`] allocates nothing per window (a counting-allocator test checks it).
//!
//! Per window: features → preprocessing → every model's class probabilities → one mass function per model,
//! Shafer-discounted by the model's reliability → the last `temporal_window` windows of the sensor and the
//! latest evidence of the other sensors of its group → the configured rule → the decision rule → a verdict.
//! A gap, a NaN block or a rate change resets that sensor's stream and its evidence history.
//!
//! The engine has no clock, thread or file in its hot path; the daemon and `robodiag replay` drive it
//! identically, so a replay reproduces the daemon's verdicts.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::fft::FftPlanners;
use robodiag_features::spec::{BlockSpec, PipelineSpec};
use robodiag_fusion::{
    AutoCombiner, CombineError, Decision, DecisionOptions, DecisionOptionsError, EvidenceError,
    EvidenceHistory, FusionPlan, FusionWorkspace, HistoryError, PlanError, Rule, RuleChoice,
};
use robodiag_models::Bundle;
use robodiag_physics::calibration::{Calibration, CalibrationSource};
use robodiag_physics::evidence::{EvidenceOptions, masses_from_exceedances};
use robodiag_physics::{PhysicsOptions, PhysicsPlan};

use crate::alarm::AlarmTracker;
use crate::channels::{ChannelError, ChannelMap, resolve_channels};
use crate::config::{EngineConfig, PhysicsSetup, PhysicsTuning, SensorConfig};
use crate::stream::{
    BlockError, BlockReport, MAX_PIPELINE_CHANNELS, SampleBlockRef, StreamFront, StreamOptions,
    StreamOptionsError, WindowRef,
};
use crate::verdict::{MAX_CLASSES, MAX_FUSED_BUNDLES, Verdict};

/// Most sensors in one fusion group.
pub const MAX_GROUP_MEMBERS: usize = 8;

/// Why an engine cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// A bundle failed to load.
    #[error("model bundle {dir}: {source}")]
    Bundle {
        /// The bundle directory.
        dir: PathBuf,
        /// What was wrong.
        #[source]
        source: robodiag_models::BundleError,
    },
    /// The bundle's pipeline spec is not one this build can plan, or not the one its models were
    /// trained on.
    #[error("model bundle {dir}: pipeline `{name}`: {source}")]
    Pipeline {
        /// The bundle directory.
        dir: PathBuf,
        /// The pipeline's name.
        name: String,
        /// What was wrong.
        #[source]
        source: Box<PipelineProblem>,
    },
    /// The bundle has more classes than a verdict holds.
    #[error("model bundle {dir}: {classes} classes, a verdict holds at most {MAX_CLASSES}")]
    TooManyClasses {
        /// The bundle directory.
        dir: PathBuf,
        /// Its class count.
        classes: usize,
    },
    /// The fusion settings are unusable.
    #[error("model bundle {dir}: fusion settings: {source}")]
    Fusion {
        /// The bundle directory.
        dir: PathBuf,
        /// What was wrong.
        #[source]
        source: FusionSetupError,
    },
}

/// Why a bundle's pipeline cannot be used ([`EngineError::Pipeline`]).
#[derive(Debug, thiserror::Error)]
pub enum PipelineProblem {
    /// The spec does not parse or validate.
    #[error(transparent)]
    Spec(#[from] robodiag_features::spec::SpecError),
    /// The spec's hash is not the one the bundle's models were trained on.
    #[error(transparent)]
    Mismatch(#[from] robodiag_models::PipelineMismatch),
}

/// Why a bundle's fusion settings (with the config's overrides) cannot be planned
/// ([`EngineError::Fusion`]).
#[derive(Debug, thiserror::Error)]
pub enum FusionSetupError {
    /// The fusion plan over the bundle's classes.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// The `auto` rule's conflict threshold.
    #[error(transparent)]
    Auto(#[from] CombineError),
    /// The decision rule's settings.
    #[error(transparent)]
    Decision(#[from] DecisionOptionsError),
    /// The plan lacks a class's singleton (a fusion-crate invariant).
    #[error("the fusion plan lacks the singleton of class {class}")]
    MissingSingleton {
        /// The class index.
        class: usize,
    },
    /// `fusion.models` in the config names a model the bundle does not have.
    #[error("config fusion.models names {name:?}, the bundle has {available}")]
    UnknownModel {
        /// The name given.
        name: String,
        /// The bundle's model names, comma-separated.
        available: String,
    },
    /// PCR5 combines exactly two evidences, but the bundle fuses more per verdict.
    #[error(
        "fusion rule pcr5 combines exactly two evidences, but this bundle fuses up to {per_window} per \
         verdict (models × temporal_window); use one model with temporal_window 2, two models with \
         temporal_window 1, or another rule"
    )]
    Pcr5TooManyEvidences {
        /// Evidences per verdict.
        per_window: usize,
    },
}

/// Why a sensor's pipeline could not be planned when it first published ([`EnginePushError::SensorSetup`]).
#[derive(Debug, thiserror::Error)]
pub enum SensorSetupError {
    /// Its bundle failed to load.
    #[error(transparent)]
    Engine(#[from] Box<EngineError>),
    /// The feature extractor for the sensor's rate.
    #[error(transparent)]
    Features(#[from] robodiag_features::spec::SpecError),
    /// The pipeline reads more channels than a stream front carries.
    #[error(
        "the pipeline reads {channels} channels, at most {MAX_PIPELINE_CHANNELS} are supported"
    )]
    TooManyChannels {
        /// Channels the pipeline reads.
        channels: usize,
    },
    /// The stream front's options.
    #[error(transparent)]
    Stream(#[from] StreamOptionsError),
    /// The evidence histories.
    #[error(transparent)]
    Plan(#[from] PlanError),
    /// A bearing is configured but the bundle's classes have no components to give its evidence to.
    #[error(
        "the physics evidence (bearing and rpm in the config) needs a bundle with a taxonomy (each class's component); this bundle has none — retrain it with robodiag-train, or drop the bundle to diagnose from the physics alone"
    )]
    PhysicsNeedsTaxonomy,
    /// The physics stage cannot be planned for the sensor's window and rate.
    #[error(transparent)]
    Physics(robodiag_physics::PhysicsPlanError),
    /// The order tracking of a speed channel cannot be planned.
    #[error("physics: order tracking: {0}")]
    OrderTracking(robodiag_physics::order::OrderError),
    /// Evidence of one bundle cannot be fused in another's frame (a sensor's several bundles, or a
    /// group whose sensors run different bundles).
    #[error(
        "the evidence of bundle {from} cannot be fused with bundle {to}'s: {problem} (fuse bundles whose classes are all classes of the first, by name)"
    )]
    FrameMismatch {
        /// The bundle whose evidence would be fused.
        from: String,
        /// The bundle of the frame it would be fused in.
        to: String,
        /// What has no place.
        problem: String,
    },
}

/// What failed in one window ([`EnginePushError::Window`]).
#[derive(Debug, thiserror::Error)]
pub enum WindowError {
    /// Feature extraction (non-finite features, for instance).
    #[error("features: {0}")]
    Features(#[from] robodiag_features::extractor::FeatureError),
    /// Model inference.
    #[error("inference: {0}")]
    Predict(#[from] robodiag_models::PredictError),
    /// A model's probabilities as evidence.
    #[error("evidence: {0}")]
    Evidence(#[from] EvidenceError),
    /// The evidence history.
    #[error("evidence history: {0}")]
    History(#[from] HistoryError),
    /// The combination of the window's evidences.
    #[error("fusion: {0}")]
    Combine(#[from] CombineError),
    /// The physics stage.
    #[error("physics: {0}")]
    Physics(#[from] robodiag_physics::PhysicsError),
}

/// Why a block was refused. The engine keeps running; the counters say what happened.
#[derive(Debug, thiserror::Error)]
pub enum EnginePushError {
    /// A new sensor beyond `max_sensors`, or a sensor the config does not know and no default applies.
    #[error("sensor {sensor}: refused ({reason})")]
    SensorRefused {
        /// The sensor.
        sensor: String,
        /// Why.
        reason: &'static str,
    },
    /// The sensor's pipeline could not be planned for it.
    #[error("sensor {sensor}: {source}")]
    SensorSetup {
        /// The sensor.
        sensor: String,
        /// What was wrong.
        #[source]
        source: Box<SensorSetupError>,
    },
    /// The block could not be used (shape, channel, rate); the sensor's stream was reset.
    #[error(transparent)]
    Block(#[from] BlockError),
    /// The block's channels cannot feed the pipeline's (a channel missing by name, unnamed channels
    /// where names are needed); the sensor's stream was reset.
    #[error(transparent)]
    Channels(#[from] ChannelError),
    /// A window's features or inference failed (non-finite features, for instance); the sensor's stream
    /// was reset.
    #[error("sensor {sensor}, window {window}: {source}")]
    Window {
        /// The sensor.
        sensor: String,
        /// The window index.
        window: u64,
        /// What failed.
        #[source]
        source: WindowError,
    },
}

/// Counters since the engine started.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EngineHealth {
    /// Blocks received.
    pub blocks: u64,
    /// Windows processed.
    pub windows: u64,
    /// Verdicts with a class.
    pub decided: u64,
    /// Verdicts left undecided.
    pub undecided: u64,
    /// Sequence gaps.
    pub gaps: u64,
    /// Non-finite samples (their blocks were dropped).
    pub bad_samples: u64,
    /// Blocks dropped for non-finite samples.
    pub bad_blocks: u64,
    /// Sample-rate changes.
    pub rate_changes: u64,
    /// Stream resets (gaps, bad blocks, rate changes, unusable blocks, failed windows).
    pub resets: u64,
    /// Blocks refused (unusable shape, rate or channel).
    pub refused_blocks: u64,
    /// Blocks from sensors refused (over `max_sensors`, or unknown with no default).
    pub refused_sensor_blocks: u64,
    /// Windows whose features or inference failed.
    pub failed_windows: u64,
    /// Another member's (a group sensor's, a second bundle's) evidence left out of a window's fusion
    /// for being older than the maximum age ([`crate::config::FusionOverrides::max_evidence_age_ns`]).
    pub stale_evidence: u64,
}

/// A loaded bundle with its planned fusion.
#[derive(Debug)]
struct BundleRuntime {
    /// The bundle's directory; `None` for the physics-only frame.
    dir: Option<PathBuf>,
    /// The bundle; `None` for the physics-only frame (no models: physics evidence alone).
    bundle: Option<Bundle>,
    /// The class names (the bundle's, or the physics-only frame's components).
    classes: Vec<String>,
    /// The pipeline; for the physics-only frame a template whose window is set per sensor's rate.
    spec: PipelineSpec,
    /// For each physics component ([`robodiag_physics::evidence::Component`] order, Θ excluded): the plan
    /// set its mass goes to (`None`: to Θ, the frame has no such class).
    physics_sets: [Option<usize>; 5],
    plan: FusionPlan,
    rule: Combiner,
    decision: DecisionOptions,
    temporal_window: usize,
    across_group: bool,
    /// Which of the bundle's models give evidence (the config may pick a subset).
    use_model: Vec<bool>,
    /// `plan.sets()` index of each singleton class, and of Θ.
    singleton_index: Vec<usize>,
    theta_index: usize,
    /// Whether the bundle's healthy baseline (if any) guards healthy verdicts.
    healthy_baseline: bool,
    /// The taxonomy's components (empty without a taxonomy).
    components: ComponentLevel,
}

/// A bundle's classes by component, for the component level of its verdicts.
#[derive(Debug, Clone, Default)]
struct ComponentLevel {
    /// Each component's name and set of classes.
    components: Vec<(String, robodiag_fusion::FocalSet)>,
    /// The component of each class.
    class_component: Vec<usize>,
}

/// The planned form of the bundle's (or config's) [`RuleChoice`].
#[derive(Debug, Clone, Copy)]
enum Combiner {
    Fixed(Rule),
    Auto(AutoCombiner),
}

/// One sensor's state, allocated when it first publishes.
#[derive(Debug)]
struct Sensor {
    name: String,
    bundle: usize,
    group: Option<usize>,
    /// The sensor's further bundles, each run as a silent companion entry fed the same blocks: their
    /// newest evidence joins this sensor's windows ([`SensorConfig::extra_bundles`]).
    companions: Vec<usize>,
    /// Whether this entry is another sensor's companion (no verdicts of its own, no alarms).
    companion: bool,
    front: StreamFront,
    work: SensorWork,
    /// How the sensor's channels feed the pipeline's: the config's renamings and position.
    channel_map: ChannelMap,
    channel_position: Option<usize>,
    /// The block channel layout (names, count) the front's channel mapping was resolved for; `None`
    /// until a block resolved (or after a block's channels failed to resolve).
    layout: Option<usize>,
    layout_names: String,
}

/// Another engine entry whose newest evidence joins a sensor's windows.
#[derive(Debug, Clone, Copy, Default)]
struct Source {
    /// Its index.
    sensor: usize,
    /// Its frame map in [`Engine::frame_maps`] (`None`: the same bundle).
    map: Option<usize>,
    /// Its bundle's slot in the verdict's per-bundle counts.
    slot: usize,
}

/// Most sources of one window: the group's other members and the sensor's other bundles.
const MAX_SOURCES: usize = MAX_GROUP_MEMBERS + crate::config::MAX_SENSOR_BUNDLES;

/// What one window fuses besides its own evidence.
struct Fusing<'a> {
    sources: &'a [Source],
    maps: &'a [(usize, usize, Vec<usize>)],
    max_age_ns: u64,
    /// The bundles' names by slot; empty unless the window fuses more than its own bundle's.
    slot_names: &'a [&'a str],
    /// A companion's window: only its evidence is needed (for the sensor it belongs to), no fusion or
    /// decision of its own.
    evidence_only: bool,
}

/// The per-window working state of a sensor (split from the stream front so both can be borrowed).
#[derive(Debug)]
struct SensorWork {
    extractor: FeatureExtractor,
    context: WindowContext,
    features: Vec<f64>,
    scratch: Vec<f64>,
    per_model: Vec<f64>,
    voted: Vec<f64>,
    row: Vec<f64>,
    /// Another bundle's evidence row mapped into this bundle's plan.
    mapped: Vec<f64>,
    /// The last `temporal_window` windows' evidence rows (one per model per window).
    history: EvidenceHistory,
    /// This window's rows plus the group's, assembled for one combination.
    batch: EvidenceHistory,
    ws: FusionWorkspace,
    fused: Vec<f64>,
    /// Scratch of the healthy baseline's distance (empty without one).
    baseline_scratch: Vec<f64>,
    class_counts: Vec<u64>,
    /// The physics stage of a sensor whose bearing is configured.
    physics: Option<PhysicsWork>,
}

/// One sensor's physics stage: the plan for its window and rate, its bearing and speed, its buffers.
#[derive(Debug)]
struct PhysicsWork {
    plan: PhysicsPlan,
    /// Its working buffers' slot in the engine's [`PhysicsScratchPool`].
    scratch: usize,
    result: robodiag_physics::PhysicsResult,
    geometry: robodiag_features::bearing::BearingGeometry,
    fr_hz: f64,
    calibration: Calibration,
    options: EvidenceOptions,
    /// With a bundle: the stage's own stream front (its own window of about 0.68 s, no overlap), so
    /// the envelope analysis gets the frequency resolution and the impacts it needs and runs at its own
    /// cadence; the latest evidence is fused with each model window. `None` in the physics-only frame,
    /// where the stage runs on the sensor's windows.
    front: Option<StreamFront>,
    /// The latest evidence of the own front (`masses_from_exceedances` order); `None` until the first
    /// physics window and after a reset.
    latest: Option<[f64; 6]>,
    /// A detected defect decides the component ([`crate::config::PhysicsTuning::decides_component`]).
    decides_component: bool,
    /// With a speed channel: each window's speed from it, and order tracking when it changes.
    speed: Option<SpeedWork>,
    /// The speed channel's name among the sensor's channels.
    speed_channel: Option<String>,
    /// The mean SES of the last windows ([`crate::config::PhysicsTuning::average_windows`]).
    average: robodiag_physics::SesAverage,
    /// Every how many windows one joins the mean: 1 with the own front (no overlap), 2 in the
    /// physics-only frame (half-overlapping windows: every other one, so the mean's windows are
    /// disjoint, as its null assumes).
    average_every: usize,
    /// Windows since the last reset, for `average_every`.
    windows_seen: usize,
}

/// The physics stage's speed channel: the factor to revolutions per second, and the order-tracking
/// stage a window whose speed changes by more than [`ORDER_TRACKING_SPREAD`] goes through.
#[derive(Debug)]
struct SpeedWork {
    reading: crate::config::SpeedReading,
    speed_hz: Vec<f64>,
    /// Rising-edge times (s) of a tachometer channel (at most one per two samples).
    pulses: Vec<f64>,
    fs: f64,
    tracker: robodiag_physics::order::OrderResampler,
    tracker_scratch: Vec<f64>,
    orders: Vec<f64>,
    /// The stage planned in orders: `samples_per_rev` "Hz", shaft rate 1, with its buffers.
    plan: PhysicsPlan,
    /// Its working buffers' slot in the engine's [`PhysicsScratchPool`].
    scratch: usize,
    result: robodiag_physics::PhysicsResult,
    /// Whether the latest evidence came from the order plan.
    ordered: bool,
    /// Windows that covered too few revolutions for the order plan (no evidence from them).
    short: u64,
}

/// A window's speed spread `(max − min) / mean` above which it is order-tracked (1 %: half the line
/// search's ±2 % tolerance).
const ORDER_TRACKING_SPREAD: f64 = 0.01;

/// The physics stage's working buffers, shared by every sensor whose plan has the same lengths: the
/// engine analyses one window at a time, and a scratch keeps nothing between windows
/// ([`PhysicsPlan::fits_scratch`]). A sensor's own state (its mean SES, its latest result) stays its
/// own; this saves some 0.5 MB a sensor at 12 kHz (2 MB at 51.2 kHz).
#[derive(Debug, Default)]
struct PhysicsScratchPool(Vec<robodiag_physics::PhysicsScratch>);

impl PhysicsScratchPool {
    /// The slot of a scratch that fits `plan`, made on first need.
    fn slot_for(&mut self, plan: &PhysicsPlan) -> usize {
        match self.0.iter().position(|s| plan.fits_scratch(s)) {
            Some(i) => i,
            None => {
                self.0.push(plan.make_scratch());
                self.0.len() - 1
            }
        }
    }
}

impl PhysicsWork {
    /// Runs the stage on `x` and returns its masses.
    fn evidence(
        &mut self,
        x: &[f64],
        pool: &mut PhysicsScratchPool,
    ) -> Result<[f64; 6], robodiag_physics::PhysicsError> {
        let scratch = &mut pool.0[self.scratch];
        self.plan
            .process(x, self.fr_hz, &self.geometry, scratch, &mut self.result)?;
        let join = self.windows_seen.is_multiple_of(self.average_every);
        self.windows_seen = self.windows_seen.wrapping_add(1);
        self.plan
            .average(&mut self.average, join, scratch, &mut self.result);
        Ok(self.masses())
    }

    fn masses(&self) -> [f64; 6] {
        self.masses_of(&self.result)
    }

    /// The evidence of one window's result, by this sensor's calibration.
    fn masses_of(&self, result: &robodiag_physics::PhysicsResult) -> [f64; 6] {
        masses_from_exceedances(
            self.calibration.exceedances(result),
            result.band.kurtosis,
            &self.options,
        )
    }

    /// Runs the stage on `x` with the speed channel `speed` (its own unit): at the window's mean speed
    /// when the speed is steady, else resampled to constant shaft angle and analysed in orders. `None`
    /// when the speed is not positive and finite throughout, or the window covered too few revolutions.
    fn evidence_with_speed(
        &mut self,
        x: &[f64],
        speed: &[f64],
        pool: &mut PhysicsScratchPool,
    ) -> Result<Option<[f64; 6]>, robodiag_physics::PhysicsError> {
        let Some(sw) = self.speed.as_mut() else {
            return self.evidence(x, pool).map(Some);
        };
        match sw.reading {
            crate::config::SpeedReading::Speed(to_hz) => {
                for (o, &v) in sw.speed_hz.iter_mut().zip(speed) {
                    *o = v * to_hz;
                }
            }
            crate::config::SpeedReading::Pulses(ppr) => {
                // Rising edges through the middle of the train's range, timed by linear
                // interpolation between the two samples around the crossing.
                let (min, max) = speed
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                        (a.min(v), b.max(v))
                    });
                let mid = 0.5 * (min + max);
                sw.pulses.clear();
                for (i, w) in speed.windows(2).enumerate() {
                    if w[0] < mid && w[1] >= mid && sw.pulses.len() < sw.pulses.capacity() {
                        let frac = (mid - w[0]) / (w[1] - w[0]);
                        sw.pulses.push((i as f64 + frac) / sw.fs);
                    }
                }
                if max <= min
                    || robodiag_physics::order::speed_from_tacho_into(
                        &sw.pulses,
                        ppr,
                        sw.fs,
                        &mut sw.speed_hz,
                    )
                    .is_err()
                {
                    return Ok(None); // fewer than two pulses in the window: no speed
                }
            }
        }
        let (mut lo, mut hi, mut sum) = (f64::INFINITY, 0.0f64, 0.0);
        for &o in &sw.speed_hz {
            lo = lo.min(o);
            hi = hi.max(o);
            sum += o;
        }
        if !(lo > 0.0 && hi.is_finite()) {
            return Ok(None);
        }
        let mean = sum / speed.len() as f64;
        if (hi - lo) / mean <= ORDER_TRACKING_SPREAD {
            sw.ordered = false;
            self.fr_hz = mean;
            return self.evidence(x, pool).map(Some);
        }
        let m = match sw
            .tracker
            .process(x, &sw.speed_hz, &mut sw.tracker_scratch, &mut sw.orders)
        {
            Ok(m) => m,
            Err(_) => return Ok(None),
        };
        let need = sw.plan.window_len();
        if m < need {
            sw.short += 1;
            return Ok(None);
        }
        sw.plan.process(
            &sw.orders[..need],
            1.0,
            &self.geometry,
            &mut pool.0[sw.scratch],
            &mut sw.result,
        )?;
        sw.ordered = true;
        // An order-tracked window is not in the mean, which holds consecutive windows in Hz.
        self.average.clear();
        self.fr_hz = mean;
        Ok(Some(self.masses_of(self.current().0)))
    }

    /// The latest window's result and the factor from its frequencies to Hz (the mean shaft rate when
    /// it was analysed in orders).
    fn current(&self) -> (&robodiag_physics::PhysicsResult, f64) {
        match &self.speed {
            Some(sw) if sw.ordered => (&sw.result, self.fr_hz),
            _ => (&self.result, 1.0),
        }
    }

    /// The speed from now on is a measured one (a label's, a driver's): no refinement to the window's shaft
    /// harmonics, which could only move it to a line that is not the shaft's.
    fn measured_speed(&mut self) {
        let off = robodiag_physics::speed::SpeedSearch::default();
        let done = self.plan.set_speed_search(off);
        debug_assert!(done.is_ok(), "{done:?}");
    }

    /// Forgets the own front's stream and evidence.
    fn reset(&mut self) {
        if let Some(f) = &mut self.front {
            f.reset();
        }
        self.forget();
    }

    /// Forgets the evidence (the latest masses and the mean SES).
    fn forget(&mut self) {
        self.latest = None;
        self.average.clear();
        self.windows_seen = 0;
    }
}

/// A sensor's physics stage, read-only, for tools that redraw its windows (`robodiag report`): the plan
/// as it stands (window, rate, options; the speed search off once a measured speed was given), the
/// bearing, the nominal shaft rate and the windowing of the front that feeds it (its first channel
/// is the vibration). Feeding a [`crate::stream::StreamFront`] with `stream` and the plan with its
/// windows gives the stage's own results, apart from order tracking (a speed channel's windows).
#[derive(Debug, Clone, Copy)]
pub struct PhysicsStageView<'a> {
    /// The stage's plan.
    pub plan: &'a PhysicsPlan,
    /// The bearing.
    pub geometry: robodiag_features::bearing::BearingGeometry,
    /// The nominal shaft rate (Hz): the config's, the bundle's or the last one set with
    /// [`Engine::set_rpm`].
    pub fr_hz: f64,
    /// The detection thresholds (dB, [`robodiag_physics::detect::Defect::ALL`] order).
    pub thresholds_db: [f64; 4],
    /// How the stage's windows are cut.
    pub stream: &'a crate::stream::StreamOptions,
}

/// The streaming worker. See the module docs.
#[derive(Debug)]
pub struct Engine {
    config: EngineConfig,
    bundles: Vec<BundleRuntime>,
    sensors: Vec<Sensor>,
    /// Each sensor's latest window's evidence rows, for the other members of its group; empty after a
    /// reset. Kept apart from `sensors` so a sensor can read its group's while it is being processed.
    latest: Vec<EvidenceHistory>,
    by_name: HashMap<String, usize>,
    /// Group name and its member sensors.
    groups: Vec<(String, Vec<usize>)>,
    health: EngineHealth,
    /// The FFT plans of every sensor's extractor: each transform length is planned once.
    planners: FftPlanners,
    /// Shaft speeds given with [`Engine::set_rpm`] for sensors not registered yet.
    rpm_hints: HashMap<String, f64>,
    /// Each sensor's alarm level ([`crate::alarm`]), fed by every window.
    alarms: AlarmTracker,
    /// The sample time of each sensor's `latest` evidence (ns).
    latest_t: Vec<u64>,
    /// Where the plan sets of one bundle go in another's plan: `(from, to, map)`, for evidence fused
    /// across bundles (a sensor's several bundles, a group of sensors with different bundles).
    frame_maps: Vec<(usize, usize, Vec<usize>)>,
    /// The physics stage's working buffers, shared by the sensors.
    physics_scratch: PhysicsScratchPool,
}

impl Engine {
    /// Loads the bundles of `config` and plans their fusion.
    ///
    /// # Errors
    ///
    /// [`EngineError`] naming the bundle and what was wrong with it.
    pub fn new(config: &EngineConfig) -> Result<Self, EngineError> {
        let mut engine = Engine {
            config: config.clone(),
            bundles: Vec::new(),
            sensors: Vec::new(),
            latest: Vec::new(),
            by_name: HashMap::new(),
            groups: Vec::new(),
            health: EngineHealth::default(),
            planners: FftPlanners::new(),
            rpm_hints: HashMap::new(),
            alarms: AlarmTracker::new(config.alarm.clone()),
            latest_t: Vec::new(),
            frame_maps: Vec::new(),
            physics_scratch: PhysicsScratchPool::default(),
        };
        let dirs: Vec<Option<PathBuf>> = config
            .default_sensor
            .iter()
            .chain(config.sensors.iter().map(|(_, s)| s))
            .flat_map(|s| {
                std::iter::once(s.bundle.clone()).chain(s.extra_bundles.iter().cloned().map(Some))
            })
            .collect();
        for dir in dirs {
            engine.bundle_index(dir.as_deref())?;
        }
        Ok(engine)
    }

    /// The index of the bundle at `dir` (`None`: the physics-only frame), loading it on first use.
    fn bundle_index(&mut self, dir: Option<&Path>) -> Result<usize, EngineError> {
        if let Some(i) = self.bundles.iter().position(|b| b.dir.as_deref() == dir) {
            return Ok(i);
        }
        let rt = match dir {
            Some(dir) => load_bundle(dir, &self.config)?,
            None => physics_only_runtime(&self.config)?,
        };
        self.bundles.push(rt);
        Ok(self.bundles.len() - 1)
    }

    /// Sets the shaft speed (rpm) the physics evidence of `sensor` uses from now on, instead of the
    /// config's — for a replay whose labels know each recording's speed, or a driver that measures it.
    /// A sensor not registered yet takes it when it first publishes. Returns `false` (and keeps
    /// nothing) for a speed that is not positive and finite. Allocates only for an unregistered sensor.
    pub fn set_rpm(&mut self, sensor: &str, rpm: f64) -> bool {
        if !(rpm.is_finite() && rpm > 0.0) {
            return false;
        }
        match self.by_name.get(sensor) {
            Some(&i) => {
                if let Some(p) = &mut self.sensors[i].work.physics {
                    p.fr_hz = rpm / 60.0;
                    p.measured_speed();
                }
            }
            None => {
                self.rpm_hints.insert(sensor.to_owned(), rpm);
            }
        }
        true
    }

    /// The counters.
    pub fn health(&self) -> &EngineHealth {
        &self.health
    }

    /// Number of sensors registered so far.
    pub fn n_sensors(&self) -> usize {
        self.sensors.len()
    }

    /// The name of sensor `index` (as in [`Verdict::sensor`]); `"?"` for an unknown index.
    pub fn sensor_name(&self, index: u32) -> &str {
        self.sensors
            .get(index as usize)
            .map_or("?", |s| s.name.as_str())
    }

    /// The index of a registered sensor.
    pub fn sensor_index(&self, name: &str) -> Option<u32> {
        self.by_name
            .get(name)
            .map(|&i| u32::try_from(i).unwrap_or(u32::MAX))
    }

    /// The class names of sensor `index`'s bundle (empty for an unknown index).
    pub fn class_names(&self, index: u32) -> &[String] {
        self.sensors
            .get(index as usize)
            .map_or(&[], |s| self.bundles[s.bundle].classes.as_slice())
    }

    /// The recordings sensor `index`'s bundle was fitted on, when the bundle says (`None` for an
    /// unknown index).
    pub fn trained_on(&self, index: u32) -> Option<&robodiag_models::TrainedOn> {
        self.sensors
            .get(index as usize)
            .and_then(|s| self.bundles[s.bundle].bundle.as_ref()?.trained_on())
    }

    /// Whether any loaded bundle says which recordings it was fitted on.
    pub fn any_trained_on(&self) -> bool {
        self.bundles
            .iter()
            .any(|b| b.bundle.as_ref().is_some_and(|b| b.trained_on().is_some()))
    }

    /// The time from a window's first frame to its last, ns, for sensor `index` (`window − 1` frames at
    /// the pipeline's rate): a window's first frame is at its verdict's `t_end_ns` minus this, as the
    /// rows of `robodiag features` have it; 0 for an unknown index.
    pub fn window_span_ns(&self, index: u32) -> u64 {
        self.sensors.get(index as usize).map_or(0, |s| {
            let o = s.front.options();
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let ns =
                (o.window_len.saturating_sub(1) as f64 * 1e9 / o.pipeline_rate_hz).round() as u64;
            ns
        })
    }

    /// The physics stage's detection thresholds (dB, [`robodiag_physics::detect::Defect::ALL`] order) of
    /// sensor `index`: a verdict's `physics_db` plus these are the window's statistics. `None` for an
    /// unknown index or a sensor without the physics evidence.
    pub fn physics_thresholds(&self, index: u32) -> Option<[f64; 4]> {
        self.sensors
            .get(index as usize)
            .and_then(|s| s.work.physics.as_ref())
            .map(|p| p.calibration.thresholds_db)
    }

    /// Sensor `index`'s physics stage as a report redraws it ([`PhysicsStageView`]); `None` for an
    /// unknown index or a sensor without the physics evidence.
    pub fn physics_stage(&self, index: u32) -> Option<PhysicsStageView<'_>> {
        let s = self.sensors.get(index as usize)?;
        let p = s.work.physics.as_ref()?;
        Some(PhysicsStageView {
            plan: &p.plan,
            geometry: p.geometry,
            fr_hz: p.fr_hz,
            thresholds_db: p.calibration.thresholds_db,
            stream: p.front.as_ref().unwrap_or(&s.front).options(),
        })
    }

    /// Verdict counts per class of sensor `index` (empty for an unknown index).
    pub fn class_counts(&self, index: u32) -> &[u64] {
        self.sensors
            .get(index as usize)
            .map_or(&[], |s| s.work.class_counts.as_slice())
    }

    /// The sensors' alarm levels and their pending change events ([`crate::alarm`]).
    pub fn alarms(&self) -> &AlarmTracker {
        &self.alarms
    }

    /// The alarm tracker, to drain its events ([`AlarmTracker::drain_events`]) or check staleness at a
    /// driver's "now" ([`AlarmTracker::check_stale`]).
    pub fn alarms_mut(&mut self) -> &mut AlarmTracker {
        &mut self.alarms
    }

    /// Feeds one block; `on_verdict` is called for every window it completes, in order, each verdict
    /// carrying its sensor's alarm level after it ([`Verdict::alarm`]).
    ///
    /// # Errors
    ///
    /// [`EnginePushError`] when the block or its sensor is refused, or a window fails; the engine counts it,
    /// resets what it must and stays usable.
    pub fn push(
        &mut self,
        block: &SampleBlockRef<'_>,
        on_verdict: &mut dyn FnMut(&Verdict),
    ) -> Result<BlockReport, EnginePushError> {
        let result = self.push_block(block, on_verdict);
        // The alarm stage: a failed window counts as one; then every sensor's staleness at this block.
        if let Some(&i) = self.by_name.get(block.sensor) {
            let i = u32::try_from(i).unwrap_or(u32::MAX);
            if let Err(EnginePushError::Window { .. }) = &result {
                self.alarms.on_failed_window(i, block.t_first_ns);
            }
            self.alarms.on_block(i, block.t_first_ns);
        }
        result
    }

    fn push_block(
        &mut self,
        block: &SampleBlockRef<'_>,
        on_verdict: &mut dyn FnMut(&Verdict),
    ) -> Result<BlockReport, EnginePushError> {
        self.health.blocks += 1;
        let idx = match self.by_name.get(block.sensor) {
            Some(&i) => i,
            None => match self.register(block.sensor, block.sample_rate_hz) {
                Ok(i) => i,
                Err(e) => {
                    self.health.refused_sensor_blocks += 1;
                    return Err(e);
                }
            },
        };
        // The sensor's other bundles first, so its windows fuse their newest evidence.
        let companions = std::mem::take(&mut self.sensors[idx].companions);
        let mut companion_failure = None;
        for &c in &companions {
            if let Err(e) = self.push_sensor(c, block, &mut |_| {})
                && companion_failure.is_none()
            {
                companion_failure = Some(e);
            }
        }
        self.sensors[idx].companions = companions;
        let report = self.push_sensor(idx, block, on_verdict)?;
        match companion_failure {
            Some(e) => Err(e),
            None => Ok(report),
        }
    }

    /// One engine entry's share of a block (a sensor, or a companion: another bundle of one).
    fn push_sensor(
        &mut self,
        idx: usize,
        block: &SampleBlockRef<'_>,
        on_verdict: &mut dyn FnMut(&Verdict),
    ) -> Result<BlockReport, EnginePushError> {
        let Engine {
            bundles,
            sensors,
            latest,
            latest_t,
            groups,
            health,
            alarms,
            frame_maps,
            config,
            physics_scratch,
            ..
        } = self;
        // Whose newest evidence joins this sensor's windows: its group's members and its companions,
        // each with its frame map (when its bundle is another) and its bundle's slot in the verdict.
        let me_bundle = sensors[idx].bundle;
        let mut sources = [Source::default(); MAX_SOURCES];
        let mut n_sources = 0;
        let mut slots = [usize::MAX; MAX_FUSED_BUNDLES];
        slots[0] = me_bundle;
        let mut n_slots = 1;
        let members: &[usize] = match sensors[idx].group {
            Some(g) if bundles[me_bundle].across_group => &groups[g].1,
            _ => &[],
        };
        for &g in members.iter().chain(&sensors[idx].companions) {
            if g == idx || n_sources == MAX_SOURCES {
                continue;
            }
            let from = sensors[g].bundle;
            let map = if from == me_bundle {
                None
            } else {
                match frame_maps
                    .iter()
                    .position(|(f, t, _)| (*f, *t) == (from, me_bundle))
                {
                    Some(m) => Some(m),
                    None => continue, // not fusable (refused when the sensors registered)
                }
            };
            let slot = match slots[..n_slots].iter().position(|&b| b == from) {
                Some(s) => s,
                None if n_slots < MAX_FUSED_BUNDLES => {
                    slots[n_slots] = from;
                    n_slots += 1;
                    n_slots - 1
                }
                None => MAX_FUSED_BUNDLES - 1,
            };
            sources[n_sources] = Source {
                sensor: g,
                map,
                slot,
            };
            n_sources += 1;
        }
        let mut slot_names = [""; MAX_FUSED_BUNDLES];
        if n_slots > 1 {
            for (n, &b) in slot_names.iter_mut().zip(&slots[..n_slots]) {
                *n = bundles[b]
                    .dir
                    .as_deref()
                    .and_then(Path::file_name)
                    .and_then(|f| f.to_str())
                    .unwrap_or("physics");
            }
        }
        let fuse = Fusing {
            sources: &sources[..n_sources],
            maps: frame_maps,
            max_age_ns: config
                .fusion
                .max_evidence_age_ns
                .unwrap_or(crate::config::DEFAULT_MAX_EVIDENCE_AGE_NS),
            slot_names: &slot_names[..n_slots],
            evidence_only: sensors[idx].companion,
        };
        let sensor = &mut sensors[idx];
        let is_companion = sensor.companion;
        let bundle = &bundles[sensor.bundle];
        let Sensor {
            front,
            work,
            channel_map,
            channel_position,
            layout,
            layout_names,
            ..
        } = sensor;
        if block.n_channels > 0
            && (*layout != Some(block.n_channels) || layout_names.as_str() != block.channel_names)
        {
            let pipeline = work.extractor.channels();
            let mut map = [0usize; MAX_PIPELINE_CHANNELS];
            // The physics front reads the vibration, and the speed channel (if any) by its name.
            let speed_channel = work.physics.as_ref().and_then(|p| p.speed_channel.as_ref());
            let resolved = resolve_channels(
                block.sensor,
                pipeline,
                channel_map,
                *channel_position,
                block.channel_names,
                block.n_channels,
                &mut map,
            )
            .and_then(|()| match speed_channel {
                None => Ok(None),
                Some(name) => block
                    .channel_names
                    .split(',')
                    .position(|c| c == name)
                    .map(Some)
                    .ok_or_else(|| crate::channels::ChannelError::Missing {
                        sensor: block.sensor.to_owned(),
                        pipeline_channel: "speed_channel".to_owned(),
                        wanted: name.clone(),
                        available: if block.channel_names.is_empty() {
                            "no names".to_owned()
                        } else {
                            block.channel_names.to_owned()
                        },
                    }),
            });
            let speed_at = match resolved {
                Ok(at) => at,
                Err(e) => {
                    *layout = None;
                    health.refused_blocks += 1;
                    health.resets += 1;
                    front.reset();
                    work.reset_evidence();
                    latest[idx].clear();
                    return Err(e.into());
                }
            };
            if let Some(pf) = work.physics.as_mut().and_then(|p| p.front.as_mut()) {
                match speed_at {
                    Some(at) => pf.set_channels(&[map[0], at]),
                    None => pf.set_channels(&map[..1]),
                };
            }
            if front.set_channels(&map[..pipeline.len()]) && layout.is_some() {
                // A new layout mid-stream: the front reset itself; so does the evidence.
                health.resets += 1;
                work.reset_evidence();
                latest[idx].clear();
            }
            *layout = Some(block.n_channels);
            layout_names.clear();
            layout_names.push_str(block.channel_names);
        }
        let mut failure: Option<EnginePushError> = None;
        let sensor_id = u32::try_from(idx).unwrap_or(u32::MAX);
        // The physics stage's own front first, so this block's model windows fuse its newest evidence.
        // Its gaps, resets and bad samples are the model front's too (the same block), and counted there.
        if let Some(p) = work.physics.as_mut()
            && let Some(mut pf) = p.front.take()
        {
            let mut physics_failure = None;
            let pushed = pf.push(block, &mut |w: WindowRef<'_>| {
                if physics_failure.is_some() {
                    return;
                }
                let mut refs: [&[f64]; MAX_PIPELINE_CHANNELS] = [&[]; MAX_PIPELINE_CHANNELS];
                let x = w.channels_into(&mut refs);
                let done = if x.len() > 1 {
                    p.evidence_with_speed(x[0], x[1], physics_scratch)
                } else {
                    p.evidence(x[0], physics_scratch).map(Some)
                };
                match done {
                    Ok(m) => p.latest = m,
                    Err(e) => physics_failure = Some(e),
                }
            });
            if pushed.as_ref().is_ok_and(|r| r.reset) {
                p.forget();
            }
            if pushed.is_err() {
                pf.reset();
                p.forget();
            }
            p.front = Some(pf);
            if let Some(e) = physics_failure {
                health.failed_windows += 1;
                health.resets += 1;
                front.reset();
                work.reset_evidence();
                latest[idx].clear();
                return Err(EnginePushError::Window {
                    sensor: block.sensor.to_owned(),
                    window: 0,
                    source: e.into(),
                });
            }
        }
        let pushed = front.push(block, &mut |w: WindowRef<'_>| {
            if failure.is_some() {
                return;
            }
            health.windows += 1;
            match work.process(
                bundle,
                &w,
                idx,
                &fuse,
                latest,
                latest_t,
                &mut health.stale_evidence,
                sensor_id,
                physics_scratch,
            ) {
                Ok(_) if is_companion => {}
                Ok(mut v) => {
                    let class = v.class_id.and_then(|c| bundle.classes.get(usize::from(c)));
                    alarms.on_verdict(&mut v, class.map(String::as_str));
                    if v.class_id.is_some() {
                        health.decided += 1;
                    } else {
                        health.undecided += 1;
                    }
                    on_verdict(&v);
                }
                Err(source) => {
                    failure = Some(EnginePushError::Window {
                        sensor: block.sensor.to_owned(),
                        window: w.index,
                        source,
                    });
                }
            }
        });
        let report = match pushed {
            Ok(r) => r,
            Err(e) => {
                health.refused_blocks += 1;
                health.resets += 1;
                work.reset_evidence();
                latest[idx].clear();
                return Err(e.into());
            }
        };
        if report.gap {
            health.gaps += 1;
        }
        if report.rate_changed {
            health.rate_changes += 1;
        }
        if report.bad_samples > 0 {
            health.bad_samples += report.bad_samples as u64;
            health.bad_blocks += 1;
        }
        if report.reset {
            health.resets += 1;
            if report.windows == 0 {
                // No window restarted the stream yet: forget its evidence now, for the group's sake.
                work.reset_evidence();
                latest[idx].clear();
            }
        }
        if let Some(err) = failure {
            health.failed_windows += 1;
            health.resets += 1;
            front.reset();
            work.reset_evidence();
            latest[idx].clear();
            return Err(err);
        }
        Ok(report)
    }

    /// Registers a new sensor. A pipeline without a fixed rate runs at the rate of the sensor's first block.
    fn register(&mut self, name: &str, first_rate_hz: f64) -> Result<usize, EnginePushError> {
        let sc: SensorConfig = match self.config.sensors.iter().find(|(n, _)| n == name) {
            Some((_, s)) => s.clone(),
            None => match &self.config.default_sensor {
                Some(d) => d.clone(),
                None => {
                    return Err(EnginePushError::SensorRefused {
                        sensor: name.to_owned(),
                        reason: "not in the config and no [default_sensor]",
                    });
                }
            },
        };
        let setup = |source: SensorSetupError| EnginePushError::SensorSetup {
            sensor: name.to_owned(),
            source: Box::new(source),
        };
        // A sensor with several bundles is one entry per bundle (the others silent companions of the
        // first), so it takes that many of `max_sensors`.
        if self.sensors.len() + 1 + sc.extra_bundles.len() > self.config.max_sensors {
            return Err(EnginePushError::SensorRefused {
                sensor: name.to_owned(),
                reason: "max_sensors reached",
            });
        }
        let primary = self
            .bundle_index(sc.bundle.as_deref())
            .map_err(|e| setup(Box::new(e).into()))?;
        for dir in &sc.extra_bundles {
            let b = self
                .bundle_index(Some(dir))
                .map_err(|e| setup(Box::new(e).into()))?;
            self.frame_map(b, primary).map_err(setup)?;
        }
        let before = self.sensors.len();
        let idx = self.register_with(name, first_rate_hz, &sc, false)?;
        for (k, dir) in sc.extra_bundles.iter().enumerate() {
            let c = SensorConfig {
                bundle: Some(dir.clone()),
                extra_bundles: Vec::new(),
                physics: None,
                physics_from_bundle: None,
                group: None,
                ..sc.clone()
            };
            match self.register_with(&format!("{name}+{}", k + 1), first_rate_hz, &c, true) {
                Ok(ci) => self.sensors[idx].companions.push(ci),
                Err(e) => {
                    // All of the sensor or none of it: forget what was registered.
                    self.sensors.truncate(before);
                    self.latest.truncate(before);
                    self.latest_t.truncate(before);
                    self.by_name.retain(|_, &mut i| i < before);
                    for (_, members) in &mut self.groups {
                        members.retain(|&m| m < before);
                    }
                    return Err(e);
                }
            }
        }
        Ok(idx)
    }

    /// Where the plan sets of bundle `from` go in bundle `to`'s plan (cached): each class by name, Θ to
    /// Θ (what `from` does not know stays unknown), a set of classes to the same set if `to`'s plan has
    /// it. `Ok(())` for the same bundle.
    fn frame_map(&mut self, from: usize, to: usize) -> Result<(), SensorSetupError> {
        if from == to
            || self
                .frame_maps
                .iter()
                .any(|(f, t, _)| (*f, *t) == (from, to))
        {
            return Ok(());
        }
        let (a, b) = (&self.bundles[from], &self.bundles[to]);
        let name = |rt: &BundleRuntime| {
            rt.dir
                .as_deref()
                .map_or_else(|| "(physics only)".to_owned(), |d| d.display().to_string())
        };
        let mismatch = |problem: String| SensorSetupError::FrameMismatch {
            from: name(a),
            to: name(b),
            problem,
        };
        let mut map = Vec::with_capacity(a.plan.sets().len());
        for (j, set) in a.plan.sets().iter().enumerate() {
            if j == a.theta_index {
                map.push(b.theta_index);
                continue;
            }
            let mut image = 0u64;
            for (c, class) in a.classes.iter().enumerate() {
                if c < 64 && set.0 & (1 << c) != 0 {
                    let Some(p) = b.classes.iter().position(|x| x == class) else {
                        return Err(mismatch(format!("its class {class:?} is not one of them")));
                    };
                    image |= 1 << p;
                }
            }
            let Some(i) = b.plan.sets().iter().position(|s| s.0 == image) else {
                return Err(mismatch(format!(
                    "its set of classes {:?} has no place in the other's plan",
                    a.classes
                        .iter()
                        .enumerate()
                        .filter(|(c, _)| *c < 64 && set.0 & (1 << c) != 0)
                        .map(|(_, n)| n.as_str())
                        .collect::<Vec<_>>()
                )));
            };
            map.push(i);
        }
        self.frame_maps.push((from, to, map));
        Ok(())
    }

    /// Registers one engine entry: a sensor, or (`companion`) another bundle of one.
    fn register_with(
        &mut self,
        name: &str,
        first_rate_hz: f64,
        sc: &SensorConfig,
        companion: bool,
    ) -> Result<usize, EnginePushError> {
        let setup = |source: SensorSetupError| EnginePushError::SensorSetup {
            sensor: name.to_owned(),
            source: Box::new(source),
        };
        let b = self
            .bundle_index(sc.bundle.as_deref())
            .map_err(|e| setup(Box::new(e).into()))?;
        let rt = &self.bundles[b];
        let rate = rt.spec.sample_rate_hz.unwrap_or(first_rate_hz);
        // The physics-only frame's window: about 0.68 s (8192 samples at 12 kHz), a power of two.
        let physics_only_spec;
        let spec = if rt.bundle.is_none() {
            physics_only_spec = physics_only_spec_for(&rt.spec, rate);
            &physics_only_spec
        } else {
            &rt.spec
        };
        let extractor = FeatureExtractor::with_planners(spec, rate, &mut self.planners)
            .map_err(|e| setup(e.into()))?;
        // The configured bearing, else (unless turned off) the bundle's own: its pipeline's fault-bands
        // block, for a bundle whose taxonomy names components.
        let from_bundle = match (&sc.physics, sc.physics_from_bundle) {
            (None, Some(tuning)) if rt.physics_sets.iter().any(Option::is_some) => {
                bundle_bearing(&rt.spec, tuning)
            }
            _ => None,
        };
        let physics = match sc.physics.as_ref().or(from_bundle.as_ref()) {
            None => None,
            Some(p) => {
                if rt.physics_sets.iter().all(Option::is_none) {
                    return Err(setup(SensorSetupError::PhysicsNeedsTaxonomy));
                }
                // With a bundle (or a speed channel) the stage has a front of its own: the
                // physics-only window, no overlap; its channels are the vibration and the speed.
                let (window, front) = if rt.bundle.is_some() || p.speed.is_some() {
                    let n = physics_window_len(rate);
                    let front = StreamFront::new(StreamOptions {
                        window_len: n,
                        hop: n,
                        pipeline_rate_hz: rate,
                        channels: if p.speed.is_some() {
                            vec![0, 1]
                        } else {
                            vec![0]
                        },
                        resample_auto: self.config.resample_auto,
                        lowpass_hz: None,
                    })
                    .map_err(|e| setup(e.into()))?;
                    (n, Some(front))
                } else {
                    (extractor.window_len(), None)
                };
                let speed = match &p.speed {
                    None => None,
                    Some((_, reading)) => {
                        // Samples per revolution: the rate at the nominal speed (a power of two), so a
                        // window at that speed keeps its bandwidth; the order plan takes half the window,
                        // so speeds down to about half the nominal still fill it.
                        let fr = p.rpm / 60.0;
                        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                        let spr =
                            (1usize << ((rate / fr).log2().round().clamp(3.0, 16.0) as u32)).max(8);
                        let tracker =
                            robodiag_physics::order::OrderResampler::new(window, rate, spr)
                                .map_err(|e| setup(SensorSetupError::OrderTracking(e)))?;
                        let mut opts = physics_options(rate);
                        // The band limits in orders; the speed is measured, not refined.
                        opts.kurtogram.band_lo_hz /= fr;
                        opts.speed = robodiag_physics::speed::SpeedSearch::default();
                        let plan = PhysicsPlan::with_planners(
                            opts,
                            window / 2,
                            spr as f64,
                            &mut self.planners,
                        )
                        .map_err(|e| setup(SensorSetupError::Physics(e)))?;
                        Some(SpeedWork {
                            scratch: self.physics_scratch.slot_for(&plan),
                            result: plan.make_result(),
                            ordered: false,
                            reading: *reading,
                            speed_hz: vec![0.0; window],
                            pulses: Vec::with_capacity(window / 2 + 1),
                            fs: rate,
                            tracker_scratch: vec![0.0; tracker.scratch_len()],
                            orders: vec![0.0; 2 * window],
                            tracker,
                            plan,
                            short: 0,
                        })
                    }
                };
                let mut opts = physics_options(rate);
                let hint = self.rpm_hints.get(name).copied();
                opts.speed.range = if hint.is_some() {
                    // A measured speed (a label's): not refined (see `PhysicsWork::measured_speed`).
                    0.0
                } else {
                    p.tuning.rpm_search
                };
                let plan = PhysicsPlan::with_planners(opts, window, rate, &mut self.planners)
                    .map_err(|e| setup(SensorSetupError::Physics(e)))?;
                let calibration = match p.tuning.thresholds_db {
                    Some(thresholds_db) => Calibration {
                        thresholds_db,
                        n_windows: 0,
                        source: CalibrationSource::Healthy,
                        alpha: robodiag_physics::calibration::DEFAULT_ALPHA,
                    },
                    None => Calibration::white_noise_default(),
                };
                let average = plan
                    .make_average(p.tuning.average_windows)
                    .map_err(|e| setup(SensorSetupError::Physics(e)))?;
                let average_every = if front.is_some() { 1 } else { 2 };
                Some(PhysicsWork {
                    scratch: self.physics_scratch.slot_for(&plan),
                    result: plan.make_result(),
                    average,
                    average_every,
                    windows_seen: 0,
                    plan,
                    geometry: p.geometry,
                    fr_hz: hint.unwrap_or(p.rpm) / 60.0,
                    options: EvidenceOptions {
                        normal_without_baseline: p.tuning.normal_without_baseline,
                        ..EvidenceOptions::default()
                    }
                    .for_calibration(&calibration),
                    calibration,
                    front,
                    latest: None,
                    decides_component: p.tuning.decides_component,
                    speed,
                    speed_channel: p.speed.as_ref().map(|(c, _)| c.clone()),
                })
            }
        };
        if rt.bundle.is_none() && physics.is_none() {
            return Err(setup(SensorSetupError::PhysicsNeedsTaxonomy));
        }
        let n_pipeline_channels = extractor.channels().len();
        if n_pipeline_channels > MAX_PIPELINE_CHANNELS {
            return Err(setup(SensorSetupError::TooManyChannels {
                channels: n_pipeline_channels,
            }));
        }
        let front = StreamFront::new(StreamOptions {
            window_len: extractor.window_len(),
            hop: extractor.hop(),
            pipeline_rate_hz: rate,
            // Placeholder: the first block's channel names decide (see `push`).
            channels: (0..n_pipeline_channels).collect(),
            resample_auto: self.config.resample_auto,
            lowpass_hz: spec.lowpass_hz,
        })
        .map_err(|e| setup(e.into()))?;
        let n_models = rt.bundle.as_ref().map_or(0, Bundle::n_models);
        let k = rt.classes.len();
        let width = rt.plan.width();
        let members_max = if rt.across_group {
            MAX_GROUP_MEMBERS
        } else {
            1
        };
        let per_window =
            rt.use_model.iter().filter(|&&u| u).count() + usize::from(physics.is_some());
        let history_cap = rt.temporal_window * per_window;
        // Another member's newest window: its bundle's models (and physics) rows, whichever bundle.
        let member_rows = self
            .bundles
            .iter()
            .map(|r| r.use_model.iter().filter(|&&u| u).count() + 1)
            .max()
            .unwrap_or(1)
            .max(per_window);
        let batch_cap = history_cap + (members_max - 1 + sc.extra_bundles.len()) * member_rows;
        let history = rt.plan.history(history_cap).map_err(|e| setup(e.into()))?;
        let batch = rt.plan.history(batch_cap).map_err(|e| setup(e.into()))?;
        let latest = rt.plan.history(per_window).map_err(|e| setup(e.into()))?;
        let work = SensorWork {
            features: vec![0.0; extractor.n_features()],
            context: WindowContext::default(),
            extractor,
            scratch: vec![0.0; rt.bundle.as_ref().map_or(0, Bundle::predict_scratch_len)],
            per_model: vec![0.0; n_models * k],
            voted: vec![0.0; k],
            row: vec![0.0; width],
            mapped: vec![0.0; width],
            history,
            batch,
            ws: rt.plan.workspace(batch_cap),
            fused: vec![0.0; width],
            baseline_scratch: vec![
                0.0;
                rt.bundle
                    .as_ref()
                    .and_then(Bundle::baseline)
                    .map_or(0, |b| b.scratch_len())
            ],
            class_counts: vec![0; k],
            physics,
        };
        let idx = self.sensors.len();
        let group = match sc.group.as_deref() {
            None => None,
            Some(template) => {
                let gname = group_name(template, name);
                let g = match self.groups.iter().position(|(n, _)| *n == gname) {
                    Some(g) => g,
                    None => {
                        self.groups
                            .push((gname, Vec::with_capacity(MAX_GROUP_MEMBERS)));
                        self.groups.len() - 1
                    }
                };
                // Members with another bundle fuse each other's evidence through the frame maps; a
                // member whose classes cannot be mapped is a setup error, not a silent loner.
                let others: Vec<usize> = self.groups[g]
                    .1
                    .iter()
                    .map(|&m| self.sensors[m].bundle)
                    .filter(|&o| o != b)
                    .collect();
                for o in others {
                    self.frame_map(o, b).map_err(setup)?;
                    self.frame_map(b, o).map_err(setup)?;
                }
                let members = &mut self.groups[g].1;
                if members.len() < MAX_GROUP_MEMBERS {
                    members.push(idx);
                    Some(g)
                } else {
                    None
                }
            }
        };
        self.sensors.push(Sensor {
            name: name.to_owned(),
            bundle: b,
            group,
            companions: Vec::with_capacity(sc.extra_bundles.len()),
            companion,
            front,
            work,
            channel_map: sc.channels.clone(),
            channel_position: sc.channel,
            layout: None,
            layout_names: String::with_capacity(256),
        });
        self.latest.push(latest);
        self.latest_t.push(0);
        if !companion {
            self.by_name.insert(name.to_owned(), idx);
        }
        Ok(idx)
    }
}

/// Expands a group template: `{prefix}` is the sensor name up to its last `_` (`105_DE` → `105`).
fn group_name(template: &str, sensor: &str) -> String {
    let prefix = sensor.rsplit_once('_').map_or(sensor, |(p, _)| p);
    template.replace("{prefix}", prefix)
}

impl SensorWork {
    /// Forgets the evidence of past windows (the models' history and the physics stage's stream).
    fn reset_evidence(&mut self) {
        self.history.clear();
        if let Some(p) = &mut self.physics {
            p.reset();
        }
    }

    /// Features, inference, evidence, fusion and decision for one window.
    #[allow(clippy::too_many_arguments)]
    fn process(
        &mut self,
        rt: &BundleRuntime,
        w: &WindowRef<'_>,
        me: usize,
        fuse: &Fusing<'_>,
        latest: &mut [EvidenceHistory],
        latest_t: &mut [u64],
        stale: &mut u64,
        sensor_id: u32,
        physics_scratch: &mut PhysicsScratchPool,
    ) -> Result<Verdict, WindowError> {
        let mut refs: [&[f64]; MAX_PIPELINE_CHANNELS] = [&[]; MAX_PIPELINE_CHANNELS];
        let channels = w.channels_into(&mut refs);
        let k = rt.classes.len();
        let reliabilities: &[f64] = match &rt.bundle {
            Some(bundle) => {
                self.extractor
                    .process_window(channels, &self.context, &mut self.features)?;
                bundle.predict_models_into(
                    &self.features,
                    &mut self.scratch,
                    &mut self.per_model,
                    &mut self.voted,
                )?;
                bundle.reliabilities()
            }
            None => &[],
        };
        if w.index == 0 {
            // The first window of a (re)started stream: nothing older belongs with it.
            self.history.clear();
        }
        // This window's evidence: one row per model, discounted by the model's reliability.
        let mine = &mut latest[me];
        mine.clear();
        latest_t[me] = w.t_end_ns;
        for (m, probs) in self.per_model.chunks_exact(k).enumerate() {
            if !rt.use_model[m] {
                continue;
            }
            rt.plan
                .evidence_from_probabilities(probs, reliabilities[m], &mut self.row)?;
            // The ring holds whole windows: W × models rows, the oldest window overwritten first.
            self.history.push(&self.row)?;
            mine.push(&self.row)?;
        }
        // The physics evidence: mass on each damaged component's classes, on normal, on Θ. In the
        // physics-only frame the stage runs on this window and its row joins the history; with a bundle
        // its own front's latest evidence is fused once with this window's (not kept in the history,
        // where the same evidence would count again in every model window until the next).
        let mut own_physics = None;
        if let Some(p) = &mut self.physics {
            let m = match p.front {
                None => Some(p.evidence(channels[0], physics_scratch)?),
                Some(_) => p.latest,
            };
            if let Some(m) = m {
                self.row.fill(0.0);
                for (c, set) in rt.physics_sets.iter().enumerate() {
                    match set {
                        Some(i) => self.row[*i] += m[c],
                        None => self.row[rt.theta_index] += m[c],
                    }
                }
                self.row[rt.theta_index] += m[5];
                if p.front.is_none() {
                    self.history.push(&self.row)?;
                } else {
                    own_physics = Some(());
                }
                mine.push(&self.row)?;
            }
        }
        if fuse.evidence_only {
            return Ok(Verdict::EMPTY);
        }
        self.batch.clear();
        for row in self.history.iter_oldest_first() {
            self.batch.push(row)?;
        }
        if own_physics.is_some() {
            self.batch.push(&self.row)?;
        }
        // The other members' newest evidence, mapped into this bundle's frame where theirs is another,
        // if it is recent enough.
        let mut counts = [0u32; MAX_FUSED_BUNDLES];
        counts[0] = u32::try_from(self.batch.len()).unwrap_or(u32::MAX);
        for s in fuse.sources {
            let g = s.sensor;
            if latest[g].is_empty() {
                continue;
            }
            if w.t_end_ns.saturating_sub(latest_t[g]) > fuse.max_age_ns {
                *stale += 1;
                continue;
            }
            for row in latest[g].iter_oldest_first() {
                if self.batch.len() >= self.batch.capacity() {
                    break;
                }
                match s.map {
                    None => self.batch.push(row)?,
                    Some(m) => {
                        self.mapped.fill(0.0);
                        for (&to, &x) in fuse.maps[m].2.iter().zip(row) {
                            self.mapped[to] += x;
                        }
                        self.batch.push(&self.mapped)?;
                    }
                }
                counts[s.slot] += 1;
            }
        }
        let summary = if self.batch.is_empty() {
            // No evidence at all (the physics-only frame before its stage gave any, or a window whose
            // speed channel held no valid speed): the vacuous mass, an undecided verdict.
            self.fused.fill(0.0);
            self.fused[rt.theta_index] = 1.0;
            None
        } else if self.batch.len() == 1 {
            self.fused.copy_from_slice(self.batch.evidences());
            None
        } else {
            Some(match rt.rule {
                Combiner::Fixed(rule) => rt.plan.process_combine(
                    rule,
                    self.batch.evidences(),
                    &mut self.ws,
                    &mut self.fused,
                ),
                Combiner::Auto(auto) => rt.plan.process_auto(
                    &auto,
                    self.batch.evidences(),
                    &mut self.ws,
                    &mut self.fused,
                ),
            }?)
        };
        let decision = rt.plan.decide(&self.fused, &rt.decision);
        // The healthy baseline: "healthy" only for features near the healthy training windows.
        let mut novel = false;
        if let (Decision::Class { class, .. }, Some(b)) =
            (decision, rt.bundle.as_ref().and_then(Bundle::baseline))
            && rt.healthy_baseline
            && class == b.class()
        {
            let d = b.distance(&self.features, &mut self.baseline_scratch);
            novel = b.is_novel(d);
        }
        let mut v = Verdict::EMPTY;
        v.sensor = sensor_id;
        v.window = w.index;
        v.t_end_ns = w.t_end_ns;
        v.decimation = w.decimation;
        v.novel = novel;
        v.n_classes = u16::try_from(k).unwrap_or(u16::MAX);
        if fuse.slot_names.len() > 1 {
            v.set_bundle_evidences(fuse.slot_names, &counts);
        }
        for (c, &i) in rt.singleton_index.iter().enumerate() {
            v.masses[c] = self.fused[i];
        }
        v.masses[k] = self.fused[rt.theta_index];
        let theta = v.masses[k];
        let (class, best) = match decision {
            Decision::Class { class, .. } if !novel => (Some(class), class),
            Decision::Class { class, .. } => (None, class),
            Decision::Undecided { best, .. } => (None, best),
        };
        v.class_id = class.and_then(|c| u16::try_from(c).ok());
        if let Some(c) = class {
            self.class_counts[c] += 1;
        }
        // Singletons and Θ only: Bel({c}) = m({c}), Pl({c}) = m({c}) + m(Θ).
        v.belief = v.masses[best];
        v.plausibility = v.masses[best] + theta;
        v.uncertainty = theta;
        if let Some(p) = &self.physics
            && (p.front.is_none() || p.latest.is_some())
        {
            let (result, to_hz) = p.current();
            v.physics = true;
            v.physics_db = p.calibration.exceedances(result);
            let half = result.band.bandwidth_hz / 2.0;
            v.physics_band_hz = [
                (result.band.centre_hz - half) * to_hz,
                (result.band.centre_hz + half) * to_hz,
            ];
            v.physics_rpm = result.fr_hz * to_hz * 60.0;
            v.physics_kurtosis = result.band.kurtosis;
        }
        rt.components.apply(
            rt.plan.sets(),
            &rt.decision,
            &self.fused,
            (class, best, novel),
            &mut v,
        );
        // A defect the physics stage detects decides the component (with a bundle): envelope analysis
        // at the bearing's own defect frequencies carries across the positions, sizes, speeds and
        // machines the models never saw, while a model trained on one rig can be confidently wrong on
        // another. The models' class stands only if it is of that component.
        if let Some(p) = &self.physics
            && p.decides_component
            && p.front.is_some()
            && let Some(m) = p.latest
            && let Some(c) = rt.components.physics_component(&m)
        {
            let name = rt.components.components[c].0.as_str();
            if v.component() != Some(name) {
                if let Some(id) = v.class_id
                    && rt.components.class_component[usize::from(id)] != c
                {
                    v.class_id = None;
                    self.class_counts[usize::from(id)] -= 1;
                }
                v.set_component(Some(name));
                // The physics evidence's belief and plausibility of the component.
                let fault = 1 + robodiag_physics::evidence::Component::ALL[1..5]
                    .iter()
                    .position(|x| x.name() == name)
                    .unwrap_or(0);
                v.component_belief = m[fault];
                v.component_plausibility =
                    1.0 - (0..5).filter(|&i| i != fault).map(|i| m[i]).sum::<f64>();
            }
        }
        match summary {
            Some(s) => {
                v.conflict = s.conflict;
                v.rule = Some(s.rule);
                v.evidences = u32::try_from(s.evidences).unwrap_or(u32::MAX);
            }
            None => {
                v.conflict = 0.0;
                v.rule = None;
                v.evidences = 1;
            }
        }
        Ok(v)
    }
}

impl ComponentLevel {
    /// From a bundle's taxonomy (empty without one).
    fn new(taxonomy: Option<&robodiag_models::Taxonomy>, n_classes: usize) -> Self {
        let Some(t) = taxonomy else {
            return Self::default();
        };
        let components = (0..t.components().len())
            .map(|c| {
                let set = t
                    .classes_of(c)
                    .fold(robodiag_fusion::FocalSet::EMPTY, |s, i| {
                        s.union(robodiag_fusion::FocalSet::singleton(i))
                    });
                (t.components()[c].clone(), set)
            })
            .collect();
        let class_component = (0..n_classes)
            .map(|i| t.component_of(i).unwrap_or(0))
            .collect();
        Self {
            components,
            class_component,
        }
    }

    /// The component of the defect the physics evidence `m` (`masses_from_exceedances` order) detects:
    /// the fault component with the largest mass, if any is positive and the taxonomy has it.
    fn physics_component(&self, m: &[f64; 6]) -> Option<usize> {
        let (best, mass) = (1..5)
            .map(|i| (i, m[i]))
            .max_by(|a, b| a.1.total_cmp(&b.1))?;
        if mass <= 0.0 {
            return None;
        }
        let name = robodiag_physics::evidence::Component::ALL[best].name();
        self.components.iter().position(|(n, _)| n == name)
    }

    /// Fills the component fields of `v` from the fused masses over `sets`: the belief and
    /// plausibility of each component's set of classes; the decided class's component, or — when the
    /// class is undecided (`outcome.0` is `None`; `outcome.1` the best class, `outcome.2` whether the
    /// baseline called the window novel) — the component the evidence is sure of, by the decision rule's
    /// minimum belief, maximum uncertainty and minimum margin over the next component (never the healthy
    /// component of a novel window). Allocates nothing.
    fn apply(
        &self,
        sets: &[robodiag_fusion::FocalSet],
        decision: &DecisionOptions,
        fused: &[f64],
        outcome: (Option<usize>, usize, bool),
        v: &mut Verdict,
    ) {
        if self.components.is_empty() {
            return;
        }
        let (class, best_class, novel) = outcome;
        v.n_components = u8::try_from(self.components.len()).unwrap_or(u8::MAX);
        let bel_pl = |set: robodiag_fusion::FocalSet| {
            let (mut bel, mut pl) = (0.0, 0.0);
            for (s, &m) in sets.iter().zip(fused) {
                if s.is_subset_of(set) {
                    bel += m;
                }
                if !s.intersection(set).is_empty() {
                    pl += m;
                }
            }
            (bel, pl)
        };
        let (mut best, mut best_bel, mut second_bel) =
            (self.class_component[best_class], -1.0, -1.0);
        for (c, (_, set)) in self.components.iter().enumerate() {
            let (bel, _) = bel_pl(*set);
            if bel > best_bel {
                second_bel = best_bel;
                best_bel = bel;
                best = c;
            } else if bel > second_bel {
                second_bel = bel;
            }
        }
        let chosen = match class {
            Some(c) => Some(self.class_component[c]),
            None => {
                let healthy_novel =
                    novel && self.components[best].0 == robodiag_models::HEALTHY_COMPONENT;
                (best_bel >= decision.min_belief
                    && v.uncertainty <= decision.max_uncertainty
                    && best_bel - second_bel.max(0.0) >= decision.min_margin
                    && !healthy_novel)
                    .then_some(best)
            }
        };
        let shown = chosen.unwrap_or(best);
        let (bel, pl) = bel_pl(self.components[shown].1);
        v.component_belief = bel;
        v.component_plausibility = pl;
        v.set_component(chosen.map(|c| self.components[c].0.as_str()));
    }
}

/// The physics setup the bundle at `dir` brings — its pipeline's first fault-bands block's bearing and
/// nominal rpm, tuned by `tuning` (see [`SensorConfig::physics_from_bundle`]); `None` when its pipeline
/// has no such block. For tools that run the physics stage without the models (`replay
/// --calibrate-physics`).
///
/// # Errors
///
/// [`EngineError::Bundle`] or [`EngineError::Pipeline`] when the bundle does not load.
pub fn bundle_physics(
    dir: &Path,
    tuning: PhysicsTuning,
) -> Result<Option<PhysicsSetup>, EngineError> {
    let bundle = Bundle::load(dir).map_err(|source| EngineError::Bundle {
        dir: dir.to_owned(),
        source,
    })?;
    let pipe = bundle.pipeline();
    let spec =
        PipelineSpec::from_json_str(&pipe.spec.to_string()).map_err(|e| EngineError::Pipeline {
            dir: dir.to_owned(),
            name: pipe.name.clone(),
            source: Box::new(e.into()),
        })?;
    Ok(bundle_bearing(&spec, tuning))
}

fn load_bundle(dir: &Path, config: &EngineConfig) -> Result<BundleRuntime, EngineError> {
    let bundle = Bundle::load(dir).map_err(|source| EngineError::Bundle {
        dir: dir.to_owned(),
        source,
    })?;
    let pipe = bundle.pipeline();
    let pipeline_err = |source: PipelineProblem| EngineError::Pipeline {
        dir: dir.to_owned(),
        name: pipe.name.clone(),
        source: Box::new(source),
    };
    let spec =
        PipelineSpec::from_json_str(&pipe.spec.to_string()).map_err(|e| pipeline_err(e.into()))?;
    let hash = spec.hash();
    bundle
        .check_pipeline(&hash)
        .map_err(|e| pipeline_err(e.into()))?;
    let k = bundle.n_classes();
    if k > MAX_CLASSES {
        return Err(EngineError::TooManyClasses {
            dir: dir.to_owned(),
            classes: k,
        });
    }
    let physics_used = config
        .default_sensor
        .iter()
        .chain(config.sensors.iter().map(|(_, s)| s))
        .any(|s| {
            s.bundle.as_deref() == Some(dir)
                && (s.physics.is_some()
                    || s.physics_from_bundle
                        .is_some_and(|t| bundle_bearing(&spec, t).is_some()))
        });
    let classes = bundle.classes().to_vec();
    let components = ComponentLevel::new(bundle.taxonomy(), k);
    let names: Vec<String> = bundle.models().iter().map(|m| m.name.clone()).collect();
    let fs = *bundle.fusion();
    build_runtime(
        Some(dir.to_owned()),
        Some(bundle),
        classes,
        components,
        spec,
        &fs,
        &names,
        config,
        physics_used,
    )
}

/// The frame of a sensor with physics evidence and no bundle: the components the stage tells apart,
/// fused over consecutive windows with the improved rule (the config's `[fusion]` may override).
fn physics_only_runtime(config: &EngineConfig) -> Result<BundleRuntime, EngineError> {
    component_frame_runtime(&PHYSICS_ONLY_CLASSES, config)
}

/// A frame without models whose classes are the named components, one class each, with the physics
/// evidence on them: the improved rule over the last 3 windows, a verdict at a belief of 0.5 with at most
/// 0.5 on Θ and a margin of 0.1.
fn component_frame_runtime(
    names: &[&str],
    config: &EngineConfig,
) -> Result<BundleRuntime, EngineError> {
    let classes: Vec<String> = names.iter().map(|c| (*c).to_owned()).collect();
    let components = ComponentLevel {
        components: classes
            .iter()
            .enumerate()
            .map(|(i, c)| (c.clone(), robodiag_fusion::FocalSet::singleton(i)))
            .collect(),
        class_component: (0..classes.len()).collect(),
    };
    let spec =
        PipelineSpec::from_toml_str(PHYSICS_ONLY_SPEC).map_err(|e| EngineError::Pipeline {
            dir: PathBuf::from("<physics>"),
            name: "physics".to_owned(),
            source: Box::new(e.into()),
        })?;
    let fs = robodiag_models::FusionSettings {
        rule: RuleChoice::Fixed(Rule::Improved),
        conflict_threshold: 0.95,
        temporal_window: 3,
        min_belief: 0.5,
        max_uncertainty: 0.5,
        min_margin: 0.1,
    };
    build_runtime(
        None,
        None,
        classes,
        components,
        spec,
        &fs,
        &[],
        config,
        true,
    )
}

/// The physics stage's options in the engine: the crate's defaults, with demodulation bands from 1 kHz
/// up (bearing resonances lie in the kHz range; a band lower down holds shaft and gear harmonics,
/// whose beating mimics defect lines — seen on simulated healthy bearings at 25.6 kHz).
///
/// The demodulation bands start at 1 kHz, or at a quarter of Nyquist when that is lower: a sensor
/// sampled at 2–8 kHz (a robot joint's accelerometer) has its resonances lower, and at 2 kHz or less no
/// band would start at 1 kHz at all (12 kHz and up: 1 kHz; 4 kHz: 500 Hz).
fn physics_options(rate: f64) -> PhysicsOptions {
    // The configured (or labelled) speed is a nominal one: refined to the window's shaft harmonics.
    let mut o = PhysicsOptions::nominal_speed();
    o.kurtogram.band_lo_hz = o.kurtogram.band_lo_hz.min(rate / 8.0);
    o
}

/// The classes of the physics-only frame: the components the physics stage tells apart (no cage: its
/// lines sit too near DC to be told apart reliably; the cage family's evidence goes to the ball).
pub const PHYSICS_ONLY_CLASSES: [&str; 4] = ["normal", "inner_race", "outer_race", "ball"];

/// The physics-only frame's pipeline template; its window is set per sensor from the rate
/// ([`physics_only_spec_for`]). The features are not used (there are no models).
const PHYSICS_ONLY_SPEC: &str = r#"
name = "physics"
window = 8192
hop = 4096
channels = ["vibration"]

[[blocks]]
kind = "statistics"
channel = "vibration"
"#;

/// The physics setup a bundle declares: the bearing and nominal rpm of its pipeline's first fault-bands
/// or defect-statistics block (see [`SensorConfig::physics_from_bundle`]); `None` without one, or
/// without an rpm.
fn bundle_bearing(spec: &PipelineSpec, tuning: PhysicsTuning) -> Option<PhysicsSetup> {
    spec.blocks.iter().find_map(|b| {
        let (bearing, rpm) = match b {
            BlockSpec::FaultBands(fb) => (fb.bearing, fb.rpm),
            BlockSpec::DefectStatistics(ds) => (ds.bearing, ds.rpm),
            _ => return None,
        };
        rpm.filter(|r| r.is_finite() && *r > 0.0 && *r <= 1e6)
            .filter(|_| bearing.validate().is_ok())
            .map(|rpm| PhysicsSetup {
                geometry: bearing,
                rpm,
                speed: None,
                tuning,
            })
    })
}

/// The physics stage's window at `rate`: about 0.68 s (8192 samples at 12 kHz, some 20 shaft turns at
/// 1800 rpm and a 1.5 Hz SES resolution), the nearest power of two in 1024..=65536 (0.45–0.9 s).
fn physics_window_len(rate: f64) -> usize {
    // The power of two nearest to 0.68 s in log terms (34953 samples at 51.2 kHz: 32768, not 65536).
    let ideal = (rate * 8192.0 / 12_000.0).max(1.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let n = 1usize << (ideal.log2().round().clamp(10.0, 16.0) as u32);
    n
}

/// The physics-only pipeline at `rate`: a window of about 0.68 s (8192 samples at 12 kHz), a power of
/// two in 1024..=65536, hop half of it.
fn physics_only_spec_for(template: &PipelineSpec, rate: f64) -> PipelineSpec {
    let n = physics_window_len(rate);
    PipelineSpec {
        window: n,
        hop: n / 2,
        sample_rate_hz: Some(rate),
        ..template.clone()
    }
}

/// A bundle's (or the physics-only frame's) fusion runtime.
#[allow(clippy::too_many_arguments)]
fn build_runtime(
    dir: Option<PathBuf>,
    bundle: Option<Bundle>,
    classes: Vec<String>,
    components: ComponentLevel,
    spec: PipelineSpec,
    fs: &robodiag_models::FusionSettings,
    model_names: &[String],
    config: &EngineConfig,
    physics_used: bool,
) -> Result<BundleRuntime, EngineError> {
    let k = classes.len();
    let shown = dir.clone().unwrap_or_else(|| PathBuf::from("<physics>"));
    let fusion_err = |source: FusionSetupError| EngineError::Fusion {
        dir: shown.clone(),
        source,
    };
    // With physics evidence, each component's set of classes is a focal set of its own.
    let mut focal: Vec<robodiag_fusion::FocalSet> =
        (0..k).map(robodiag_fusion::FocalSet::singleton).collect();
    let component_set = |name: &str| {
        components
            .components
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, set)| *set)
    };
    // The cage family's evidence (lines at the cage rate FTF) is evidence for the rolling elements or
    // the cage: a ball defect travels with the cage and passes in and out of the load zone at FTF
    // (Randall & Antoni, MSSP 25 (2011), §2.3), as a cage defect does. With both components, the union of
    // their classes is a focal set too.
    let ball_or_cage = match (
        component_set(robodiag_physics::evidence::Component::Ball.name()),
        component_set(robodiag_physics::evidence::Component::Cage.name()),
    ) {
        (Some(b), Some(c)) => Some(b.union(c)),
        (b, c) => b.or(c),
    };
    if physics_used {
        focal.extend(components.components.iter().map(|(_, set)| *set));
        if let Some(u) = ball_or_cage.filter(|u| !focal.contains(u)) {
            focal.push(u);
        }
    }
    let plan = FusionPlan::new(k, &focal).map_err(|e| fusion_err(e.into()))?;
    let o = &config.fusion;
    let threshold = o.conflict_threshold.unwrap_or(fs.conflict_threshold);
    let rule = match o.rule.unwrap_or(fs.rule) {
        RuleChoice::Fixed(r) => Combiner::Fixed(r),
        RuleChoice::Auto => {
            Combiner::Auto(AutoCombiner::new(threshold).map_err(|e| fusion_err(e.into()))?)
        }
    };
    let decision = DecisionOptions {
        min_belief: o.min_belief.unwrap_or(fs.min_belief),
        max_uncertainty: o.max_uncertainty.unwrap_or(fs.max_uncertainty),
        min_margin: o.min_margin.unwrap_or(fs.min_margin),
        ..DecisionOptions::default()
    };
    decision.validate().map_err(|e| fusion_err(e.into()))?;
    let sets = plan.sets();
    let singleton_index: Vec<usize> = (0..k)
        .map(|c| {
            sets.iter()
                .position(|s| *s == robodiag_fusion::FocalSet::singleton(c))
                .ok_or(FusionSetupError::MissingSingleton { class: c })
        })
        .collect::<Result<_, _>>()
        .map_err(fusion_err)?;
    let names: Vec<&str> = model_names.iter().map(String::as_str).collect();
    let use_model = match &o.models {
        None => vec![true; names.len()],
        Some(wanted) => {
            if let Some(w) = wanted.iter().find(|w| !names.contains(&w.as_str())) {
                return Err(fusion_err(FusionSetupError::UnknownModel {
                    name: w.clone(),
                    available: names.join(", "),
                }));
            }
            names
                .iter()
                .map(|n| wanted.iter().any(|w| w == n))
                .collect()
        }
    };
    let temporal_window = o.temporal_window.unwrap_or(fs.temporal_window);
    if let Combiner::Fixed(Rule::Pcr5) = rule {
        let per_window = use_model.iter().filter(|&&u| u).count() * temporal_window;
        if per_window > 2 {
            return Err(fusion_err(FusionSetupError::Pcr5TooManyEvidences {
                per_window,
            }));
        }
    }
    // Where each physics component's mass goes: the plan set of that component's classes; the cage
    // family's, the set of the ball's and the cage's classes (above).
    let mut physics_sets = [None; 5];
    if physics_used {
        for (c, slot) in physics_sets.iter_mut().enumerate() {
            let component = robodiag_physics::evidence::Component::ALL[c];
            let set = if component == robodiag_physics::evidence::Component::Cage {
                ball_or_cage
            } else {
                component_set(component.name())
            };
            *slot = set.and_then(|set| plan.sets().iter().position(|s| *s == set));
        }
    }
    Ok(BundleRuntime {
        components,
        classes,
        physics_sets,
        use_model,
        dir,
        theta_index: plan.theta_index(),
        singleton_index,
        temporal_window,
        across_group: o.across_group.unwrap_or(true),
        healthy_baseline: o.healthy_baseline.unwrap_or(true),
        bundle,
        spec,
        plan,
        rule,
        decision,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use robodiag_fusion::FocalSet;

    fn level() -> ComponentLevel {
        // normal | inner_0.007, inner_0.014 | outer_0.007
        ComponentLevel {
            components: vec![
                ("normal".into(), FocalSet::singleton(0)),
                (
                    "inner_race".into(),
                    FocalSet::singleton(1).union(FocalSet::singleton(2)),
                ),
                ("outer_race".into(), FocalSet::singleton(3)),
            ],
            class_component: vec![0, 1, 1, 2],
        }
    }

    #[test]
    fn the_component_is_decided_when_the_size_is_not() {
        let sets: Vec<FocalSet> = (0..4)
            .map(FocalSet::singleton)
            .chain([FocalSet::theta(4)])
            .collect();
        let decision = DecisionOptions {
            min_belief: 0.5,
            max_uncertainty: 0.3,
            min_margin: 0.1,
            ..DecisionOptions::default()
        };
        // The two inner-race sizes split the evidence: no class, but the inner race for sure.
        let fused = [0.05, 0.4, 0.4, 0.05, 0.1];
        let mut v = Verdict::EMPTY;
        v.uncertainty = 0.1;
        level().apply(&sets, &decision, &fused, (None, 1, false), &mut v);
        assert_eq!(v.component(), Some("inner_race"));
        assert!((v.component_belief - 0.8).abs() < 1e-12);
        assert!((v.component_plausibility - 0.9).abs() < 1e-12);
        assert_eq!(v.n_components, 3);
        // Split between two components: undecided, the best one's belief shown.
        let fused = [0.05, 0.4, 0.0, 0.45, 0.1];
        level().apply(&sets, &decision, &fused, (None, 3, false), &mut v);
        assert_eq!(v.component(), None);
        assert!((v.component_belief - 0.45).abs() < 1e-12);
        // A decided class decides its component.
        level().apply(&sets, &decision, &fused, (Some(3), 3, false), &mut v);
        assert_eq!(v.component(), Some("outer_race"));
        // A novel window is never called healthy at the component level either.
        let fused = [0.9, 0.0, 0.0, 0.0, 0.1];
        level().apply(&sets, &decision, &fused, (None, 0, true), &mut v);
        assert_eq!(v.component(), None);
        // Without a taxonomy nothing is written.
        let mut w = Verdict::EMPTY;
        ComponentLevel::default().apply(&sets, &decision, &fused, (None, 0, false), &mut w);
        assert_eq!((w.n_components, w.component()), (0, None));
    }

    #[test]
    fn the_cage_familys_evidence_goes_to_the_ball_or_the_cage() {
        use robodiag_physics::evidence::Component;
        let config = EngineConfig::builtin_default("unused");
        // The physics-only frame has no cage: the cage family's mass goes to the ball.
        let rt = physics_only_runtime(&config).unwrap();
        let ball = rt.physics_sets[Component::Ball.index()].unwrap();
        assert_eq!(rt.physics_sets[Component::Cage.index()], Some(ball));
        assert_eq!(rt.plan.sets()[ball], FocalSet::singleton(3));
        let runtime = |names: &[&str]| component_frame_runtime(names, &config).unwrap();
        // A frame with both: the union of their classes, a focal set of its own.
        let rt = runtime(&["normal", "ball", "cage"]);
        let cage = rt.physics_sets[Component::Cage.index()].unwrap();
        assert_eq!(
            rt.plan.sets()[cage],
            FocalSet::singleton(1).union(FocalSet::singleton(2))
        );
        assert_eq!(
            rt.plan.sets()[rt.physics_sets[Component::Ball.index()].unwrap()],
            FocalSet::singleton(1)
        );
        // No rolling element and no cage in the frame: Θ.
        let rt = runtime(&["normal", "outer_race"]);
        assert_eq!(rt.physics_sets[Component::Cage.index()], None);
    }

    #[test]
    fn a_bundles_fault_bands_or_defect_statistics_block_brings_its_bearing() {
        let spec = |block: &str| {
            PipelineSpec::from_toml_str(&format!(
                "name = \"b\"\nwindow = 2048\nhop = 1024\nchannels = [\"vibration\"]\n\
                 [[blocks]]\nkind = \"statistics\"\nchannel = \"vibration\"\n{block}"
            ))
            .unwrap()
        };
        let tuning = PhysicsTuning::default();
        assert!(bundle_bearing(&spec(""), tuning).is_none());
        let ds = spec(
            "[[blocks]]\nkind = \"defect-statistics\"\nchannel = \"vibration\"\nspeed = \"fixed\"\nrpm = 1500.0\n\
             bearing = { balls = 8, ball_diameter = 7.9, pitch_diameter = 33.5, contact_angle_deg = 0.0 }\n",
        );
        let got = bundle_bearing(&ds, tuning).expect("a defect-statistics block with an rpm");
        assert_eq!((got.geometry.balls, got.rpm), (8, 1500.0));
        // The first block with a bearing and an rpm wins; one without an rpm brings nothing.
        let both = spec(
            "[[blocks]]\nkind = \"fault-bands\"\nchannel = \"vibration\"\n\
             [[blocks]]\nkind = \"defect-statistics\"\nchannel = \"vibration\"\nrpm = 1200.0\n",
        );
        let got = bundle_bearing(&both, tuning).expect("the defect-statistics block's rpm");
        assert_eq!(
            (got.geometry, got.rpm),
            (
                robodiag_features::bearing::BearingGeometry::SKF_6205,
                1200.0
            )
        );
    }
}
