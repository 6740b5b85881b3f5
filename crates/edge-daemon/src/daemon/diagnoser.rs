//! What the worker drives: the engine, behind a small trait so the daemon's plumbing can be tested
//! without model bundles.
//!
//! [`Diagnoser`] is implemented for [`robodiag::engine::Engine`] (the real thing) and for
//! [`FakeDiagnoser`], a deterministic stand-in (one verdict per `window` frames, class from the sign of
//! the window's mean) with the engine's stream rules: a sequence gap, a NaN block or a rate change resets
//! the sensor, sensors beyond the maximum are refused.

use robodiag::stream::SampleBlockRef;
use robodiag::{MAX_CLASSES, Verdict};

/// The engine counters the daemon reports (all since start).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DiagCounters {
    /// Windows processed.
    pub windows: u64,
    /// Undecided verdicts.
    pub undecided: u64,
    /// Sequence gaps.
    pub gaps: u64,
    /// Non-finite samples.
    pub bad_samples: u64,
    /// Stream resets.
    pub resets: u64,
    /// Rate changes.
    pub rate_changes: u64,
    /// Blocks of refused sensors.
    pub refused_sensors: u64,
    /// Blocks refused or windows failed.
    pub errors: u64,
    /// Sensors registered.
    pub n_sensors: u32,
}

/// A sans-IO worker: blocks in, verdicts out.
pub trait Diagnoser: Send + 'static {
    /// The error of a refused block.
    type Error: std::fmt::Display;

    /// Feeds one block; `on_verdict` is called for every window it completes, in order.
    ///
    /// # Errors
    ///
    /// When the block or its sensor is refused; the diagnoser counts it and stays usable.
    fn push(
        &mut self,
        block: &SampleBlockRef<'_>,
        on_verdict: &mut dyn FnMut(&Verdict),
    ) -> Result<(), Self::Error>;

    /// The name of sensor `index`.
    fn sensor_name(&self, index: u32) -> &str;

    /// The class names of sensor `index`'s bundle.
    fn class_names(&self, index: u32) -> &[String];

    /// Counters since start.
    fn counters(&self) -> DiagCounters;

    /// The per-sensor alarm levels (`None`: this diagnoser has no alarm stage).
    fn alarms(&self) -> Option<&robodiag::AlarmTracker> {
        None
    }

    /// Marks sensors with no window for the alarm timeout STALE at `now_ns` (the samples' clock), and
    /// hands `on_event` every level change queued since the last call.
    fn drain_alarms(
        &mut self,
        now_ns: Option<u64>,
        on_event: &mut dyn FnMut(&robodiag::AlarmEvent),
    ) {
        let _ = (now_ns, on_event);
    }
}

/// Why [`FakeDiagnoser`] refused a block.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FakeError {
    /// Too many sensors.
    #[error("sensor refused: the maximum of {max} sensors is reached")]
    Refused {
        /// The maximum.
        max: usize,
    },
}

#[derive(Debug)]
struct FakeSensor {
    name: String,
    next_sequence: Option<u64>,
    rate: f64,
    window: u64,
    filled: usize,
    sum: f64,
    t_last: u64,
}

/// A deterministic stand-in for the engine (see the module docs).
#[derive(Debug)]
pub struct FakeDiagnoser {
    window_len: usize,
    max_sensors: usize,
    sensors: Vec<FakeSensor>,
    classes: Vec<String>,
    counters: DiagCounters,
}

impl FakeDiagnoser {
    /// One verdict per `window_len` frames of channel 0, up to `max_sensors` sensors.
    pub fn new(window_len: usize, max_sensors: usize) -> Self {
        Self {
            window_len: window_len.max(1),
            max_sensors,
            sensors: Vec::with_capacity(max_sensors),
            classes: vec!["negative".into(), "positive".into()],
            counters: DiagCounters::default(),
        }
    }
}

impl Diagnoser for FakeDiagnoser {
    type Error = FakeError;

    fn push(
        &mut self,
        block: &SampleBlockRef<'_>,
        on_verdict: &mut dyn FnMut(&Verdict),
    ) -> Result<(), FakeError> {
        let idx = match self.sensors.iter().position(|s| s.name == block.sensor) {
            Some(i) => i,
            None => {
                if self.sensors.len() >= self.max_sensors {
                    self.counters.refused_sensors += 1;
                    return Err(FakeError::Refused {
                        max: self.max_sensors,
                    });
                }
                self.sensors.push(FakeSensor {
                    name: block.sensor.to_owned(),
                    next_sequence: None,
                    rate: block.sample_rate_hz,
                    window: 0,
                    filled: 0,
                    sum: 0.0,
                    t_last: 0,
                });
                self.counters.n_sensors += 1;
                self.sensors.len() - 1
            }
        };
        let c = &mut self.counters;
        let s = &mut self.sensors[idx];
        let mut reset = false;
        if let Some(next) = s.next_sequence
            && next != block.sequence
        {
            c.gaps += 1;
            reset = true;
        }
        if s.rate != block.sample_rate_hz {
            c.rate_changes += 1;
            reset = true;
        }
        s.next_sequence = Some(block.sequence.wrapping_add(1));
        s.rate = block.sample_rate_hz;
        let nch = block.n_channels.max(1);
        let bad = block.samples.iter().filter(|x| !x.is_finite()).count();
        if bad > 0 {
            c.bad_samples += bad as u64;
            reset = true;
        }
        if reset {
            c.resets += 1;
            s.window = 0;
            s.filled = 0;
            s.sum = 0.0;
        }
        if bad > 0 {
            return Ok(());
        }
        let dt = 1e9 / block.sample_rate_hz;
        for (f, frame) in block.samples.chunks_exact(nch).enumerate() {
            s.sum += f64::from(frame[0]);
            s.filled += 1;
            if s.filled == self.window_len {
                s.t_last = block.t_first_ns + (f as f64 * dt) as u64;
                let mut v = Verdict::EMPTY;
                v.sensor = idx as u32;
                v.window = s.window;
                v.t_end_ns = s.t_last;
                let positive = s.sum > 0.0;
                v.class_id = Some(u16::from(positive));
                v.n_classes = 2;
                v.masses[usize::from(positive)] = 0.9;
                v.masses[2] = 0.1;
                v.belief = 0.9;
                v.plausibility = 1.0;
                v.uncertainty = 0.1;
                v.rule = None;
                v.evidences = 1;
                c.windows += 1;
                on_verdict(&v);
                s.window += 1;
                s.filled = 0;
                s.sum = 0.0;
            }
        }
        Ok(())
    }

    fn sensor_name(&self, index: u32) -> &str {
        self.sensors
            .get(index as usize)
            .map_or("?", |s| s.name.as_str())
    }

    fn class_names(&self, _index: u32) -> &[String] {
        &self.classes[..2.min(MAX_CLASSES)]
    }

    fn counters(&self) -> DiagCounters {
        self.counters
    }
}

/// The real engine is the daemon's diagnoser.
impl Diagnoser for robodiag::Engine {
    type Error = robodiag::EnginePushError;

    fn push(
        &mut self,
        block: &SampleBlockRef<'_>,
        on_verdict: &mut dyn FnMut(&Verdict),
    ) -> Result<(), Self::Error> {
        robodiag::Engine::push(self, block, on_verdict).map(|_| ())
    }

    fn sensor_name(&self, index: u32) -> &str {
        robodiag::Engine::sensor_name(self, index)
    }

    fn class_names(&self, index: u32) -> &[String] {
        robodiag::Engine::class_names(self, index)
    }

    fn alarms(&self) -> Option<&robodiag::AlarmTracker> {
        Some(robodiag::Engine::alarms(self))
    }

    fn drain_alarms(
        &mut self,
        now_ns: Option<u64>,
        on_event: &mut dyn FnMut(&robodiag::AlarmEvent),
    ) {
        let a = self.alarms_mut();
        if let Some(now) = now_ns {
            a.check_stale(now);
        }
        a.drain_events(on_event);
    }

    fn counters(&self) -> DiagCounters {
        let h = self.health();
        DiagCounters {
            windows: h.windows,
            undecided: h.undecided,
            gaps: h.gaps,
            bad_samples: h.bad_samples,
            resets: h.resets,
            rate_changes: h.rate_changes,
            refused_sensors: h.refused_sensor_blocks,
            errors: h.refused_blocks + h.failed_windows,
            n_sensors: u32::try_from(self.n_sensors()).unwrap_or(u32::MAX),
        }
    }
}
