//! The edge daemon: samples in from shared memory, verdicts and health out.
//!
//! ```text
//! publishers ──"robodiag/samples"──▶ ingest thread ──lock-free SPSC rings──▶ worker thread ──▶ "robodiag/verdicts"
//!                                     (woken by events,    (queue: dropped      (engine; health     "robodiag/health"
//!                                      drains everything)   and counted on full) every period)
//! ```
//!
//! - **Ingest** ([`run`], on the calling thread) sleeps in [`Subscriber::wait`] until a publisher
//!   notifies (no busy polling), drains every pending block, validates it, copies it into the
//!   [`queue`] and unparks the worker. A full ring drops the block and counts it (`overruns`,
//!   `dropped_frames`); the sensor's next block shows a sequence jump, so the engine resets that
//!   sensor rather than splice across the hole. Every `maintenance_period` it removes dead iceoryx2 nodes and logs it.
//! - **Worker** (a scoped thread) pops blocks, feeds the [`Diagnoser`], publishes each verdict (with the
//!   latency from the publisher's send to now and the engine's compute time) and a [`wire::Health`] every
//!   `health_period`. Between blocks it parks; under a real-time policy it first spins briefly (yielding)
//!   when a sensor's next block is due, so the hand-off needs no cross-CPU wake-up ([`spin`]: bounded
//!   per block and per second, learnt from each sensor's cadence). Publishing never blocks: a
//!   subscriber whose buffer is full misses the verdict and the miss is counted
//!   (`verdicts_undelivered`); every computed verdict is published and counted.
//! - **Stop**: when `stop` is set (SIGINT/SIGTERM in the binary) and the ingest is woken (see
//!   [`Transport::wake`]), ingest drains what is pending and ends; the worker processes everything
//!   queued, publishes a last health report marked final and ends; [`run`] returns it.
//!
//! After start-up nothing here allocates per block or per window: rings, scratch, the verdict list and the
//! class-name tables are sized once (the allocation test in `tests/daemon_alloc.rs` checks it).
//!
//! **Logging** goes through [`tracing`] (the binary installs the subscriber; without one the events cost
//! nothing): `info` for start, stop and peers coming and going, `warn` for what loses data or
//! fails (overruns, refused blocks, engine and publish errors, dead peers). Events that can repeat per
//! block are rate-limited ([`throttle::LogThrottle`], each with the count of lines it suppressed); their
//! totals are in the health report regardless. Formatting an event may allocate; events happen only
//! on such occasions, not per window.
//!
//! ```
//! use std::sync::atomic::{AtomicBool, Ordering};
//! use std::time::Duration;
//! use robodiag_edge_daemon::daemon::{self, DaemonOptions, FakeDiagnoser};
//! use robodiag_edge_daemon::transport::inproc::InProcTransport;
//! use robodiag_edge_daemon::transport::Transport;
//!
//! let t = InProcTransport::new();
//! let opts = DaemonOptions { health_period: Duration::from_millis(50), ..DaemonOptions::default() };
//! let stop = AtomicBool::new(true); // stop at once: drain, final health, return
//! t.wake(&opts.services.samples).unwrap();
//! let health = daemon::run(&t, &opts, FakeDiagnoser::new(10, 4), &stop, None).unwrap();
//! assert_eq!(health.is_final, 1);
//! ```

pub mod diagnoser;
pub mod health;
pub mod publish;
pub mod queue;
pub mod spin;
pub mod throttle;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use robodiag::MAX_CLASSES;
use robodiag::stream::SampleBlockRef;
use serde::Deserialize;

pub use diagnoser::{DiagCounters, Diagnoser, FakeDiagnoser};

use crate::transport::{OnFull, Publisher, Subscriber, Transport, TransportError};
use crate::wire::{self, CLASS_NAME_LEN, HealthCounters};
use health::TwoIntervals;
use throttle::LogThrottle;
use tracing::{info, warn};

/// The `tracing` target of the daemon's reports: the final health (logged by the binary) and the
/// latency breakdown on stop, one line each (`final health {json}`, `latency breakdown {json}`) that
/// scripts and the latency bench read. The binary keeps this target at `info` whatever the filter.
pub const REPORT_TARGET: &str = "robodiag::daemon::report";

/// The three service names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Sample blocks in.
    pub samples: String,
    /// Verdicts out.
    pub verdicts: String,
    /// Health out.
    pub health: String,
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self::with_prefix("")
    }
}

impl ServiceNames {
    /// `<prefix>robodiag/samples`, `<prefix>robodiag/verdicts`, `<prefix>robodiag/health`.
    pub fn with_prefix(prefix: &str) -> Self {
        Self {
            samples: format!("{prefix}robodiag/samples"),
            verdicts: format!("{prefix}robodiag/verdicts"),
            health: format!("{prefix}robodiag/health"),
        }
    }
}

/// The daemon's own settings (the `[daemon]` section of the config).
#[derive(Debug, Clone, PartialEq)]
pub struct DaemonOptions {
    /// Service names.
    pub services: ServiceNames,
    /// Health report period.
    pub health_period: Duration,
    /// Dead-node cleanup period.
    pub maintenance_period: Duration,
    /// Sample ring capacity (samples = frames × channels).
    pub ring_samples: usize,
    /// Header ring capacity (blocks).
    pub ring_blocks: usize,
    /// Most sensors (sizes per-sensor tables; the engine has its own maximum).
    pub max_sensors: usize,
    /// Pin the ingest thread to this CPU.
    pub cpu_ingest: Option<usize>,
    /// Pin the worker thread to this CPU.
    pub cpu_worker: Option<usize>,
    /// The worker's spin window per expected block (see [`spin`]; only under SCHED_FIFO/SCHED_RR;
    /// `Duration::ZERO`: never spin).
    pub spin: Duration,
    /// Hold a PM QoS request for this CPU wake-up latency, µs, while running
    /// (`/dev/cpu_dma_latency`; see [`CpuLatencyRequest`]). `None`: leave the kernel's default.
    pub cpu_dma_latency_us: Option<u32>,
}

/// The memory the two rings between the ingest and worker threads may take before the daemon warns at
/// start (64 MiB: the default rings take 4 MiB of samples and a few hundred KiB of headers; a controller
/// with a few hundred MiB of RAM should not lose a quarter of it to a typo in `ring_samples`).
pub const RING_MEMORY_BUDGET: usize = 64 << 20;

/// The bytes the rings of `opts` take (samples are `f32`).
pub fn ring_memory(opts: &DaemonOptions) -> usize {
    opts.ring_samples.max(wire::BLOCK_CAPACITY) * std::mem::size_of::<f32>()
        + opts.ring_blocks.max(1) * std::mem::size_of::<queue::BlockHeader>()
}

/// The most the worker spins per second of wall time (10 % of one CPU).
pub const SPIN_BUDGET: Duration = Duration::from_millis(100);

impl Default for DaemonOptions {
    fn default() -> Self {
        Self {
            services: ServiceNames::default(),
            health_period: Duration::from_secs(1),
            maintenance_period: Duration::from_secs(1),
            ring_samples: 1 << 20,
            ring_blocks: 4096,
            max_sensors: robodiag::config::DEFAULT_MAX_SENSORS,
            cpu_ingest: None,
            cpu_worker: None,
            spin: Duration::from_micros(200),
            cpu_dma_latency_us: None,
        }
    }
}

/// `[daemon]` as written in TOML.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonSection {
    /// Prepended to every service name (e.g. `"test-1234/"`).
    pub service_prefix: Option<String>,
    /// Sample service (default `robodiag/samples`).
    pub samples_service: Option<String>,
    /// Verdict service (default `robodiag/verdicts`).
    pub verdicts_service: Option<String>,
    /// Health service (default `robodiag/health`).
    pub health_service: Option<String>,
    /// Health period, seconds (default 1).
    pub health_period_s: Option<f64>,
    /// Dead-node cleanup period, seconds (default 1).
    pub cleanup_period_s: Option<f64>,
    /// Sample ring capacity in samples (default 1 Mi = 4 MiB).
    pub ring_samples: Option<usize>,
    /// Header ring capacity in blocks (default 4096).
    pub ring_blocks: Option<usize>,
    /// CPU for the ingest thread.
    pub cpu_ingest: Option<usize>,
    /// CPU for the worker thread.
    pub cpu_worker: Option<usize>,
    /// The worker's spin window per expected block, µs (default 200; 0: never spin). Only under a
    /// real-time policy.
    pub spin_us: Option<f64>,
    /// The CPU wake-up latency to request while running, µs (`/dev/cpu_dma_latency`, e.g. 0: idle CPUs
    /// poll instead of entering sleep states). Unset: no request. Needs write access to the device.
    pub cpu_dma_latency_us: Option<i64>,
}

/// A bad daemon configuration or a failed run.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    /// The config file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The TOML is malformed or `[daemon]` has an unknown field.
    #[error("{path}: {message}")]
    Toml {
        /// The file.
        path: PathBuf,
        /// The parser's message (names the key).
        message: String,
    },
    /// A `[daemon]` field is out of range.
    #[error("config field `daemon.{field}`: {expected}, got {got}")]
    Invalid {
        /// The field.
        field: &'static str,
        /// What is allowed.
        expected: &'static str,
        /// What came.
        got: String,
    },
    /// The engine part of the config is invalid.
    #[error(transparent)]
    Engine(#[from] robodiag::ConfigError),
    /// A transport failure.
    #[error(transparent)]
    Transport(#[from] TransportError),
    /// CPU pinning failed.
    #[error("cannot pin the {thread} thread to CPU {cpu}: {source}")]
    Pin {
        /// `ingest` or `worker`.
        thread: &'static str,
        /// The CPU.
        cpu: usize,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The ring could not be made.
    #[error("the sample ring: {0}")]
    Ring(#[from] robodiag_ring::RingError),
    /// The worker thread panicked.
    #[error("the worker thread panicked")]
    WorkerPanicked,
    /// The worker thread failed while running: the daemon stops (exit non-zero) rather than live on
    /// without verdicts.
    #[error("the worker thread {worker:?} failed: {cause}; the daemon stops")]
    WorkerFailed {
        /// The thread's name.
        worker: &'static str,
        /// The panic message.
        cause: String,
    },
    /// `daemon.cpu_dma_latency_us` is set but the request could not be made.
    #[error(
        "config field `daemon.cpu_dma_latency_us` = {us}: cannot hold the request on {}: {source} \
         (the daemon needs write access to it: run as root or install deploy/90-robodiag-cpu-dma-latency.rules)",
        path.display()
    )]
    CpuLatency {
        /// The requested latency, µs.
        us: u32,
        /// The device.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

impl DaemonSection {
    /// Validates the section into options.
    ///
    /// # Errors
    ///
    /// [`DaemonError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<DaemonOptions, DaemonError> {
        let mut o = DaemonOptions::default();
        let prefix = self.service_prefix.as_deref().unwrap_or("");
        o.services = ServiceNames::with_prefix(prefix);
        for (field, value, slot) in [
            (
                "samples_service",
                &self.samples_service,
                &mut o.services.samples,
            ),
            (
                "verdicts_service",
                &self.verdicts_service,
                &mut o.services.verdicts,
            ),
            (
                "health_service",
                &self.health_service,
                &mut o.services.health,
            ),
        ] {
            if let Some(v) = value {
                if v.is_empty() || v.len() > 200 {
                    return Err(DaemonError::Invalid {
                        field,
                        expected: "a service name of 1..=200 bytes",
                        got: format!("{v:?}"),
                    });
                }
                *slot = format!("{prefix}{v}");
            }
        }
        let period = |field: &'static str, v: Option<f64>, default: Duration| match v {
            None => Ok(default),
            Some(s) if s.is_finite() && (0.01..=3600.0).contains(&s) => {
                Ok(Duration::from_secs_f64(s))
            }
            Some(s) => Err(DaemonError::Invalid {
                field,
                expected: "seconds in 0.01..=3600",
                got: s.to_string(),
            }),
        };
        o.health_period = period("health_period_s", self.health_period_s, o.health_period)?;
        o.maintenance_period = period(
            "cleanup_period_s",
            self.cleanup_period_s,
            o.maintenance_period,
        )?;
        if let Some(n) = self.ring_samples {
            if !(wire::BLOCK_CAPACITY..=(1 << 28)).contains(&n) {
                return Err(DaemonError::Invalid {
                    field: "ring_samples",
                    expected: "4096..=268435456 samples",
                    got: n.to_string(),
                });
            }
            o.ring_samples = n;
        }
        if let Some(n) = self.ring_blocks {
            if !(1..=(1 << 20)).contains(&n) {
                return Err(DaemonError::Invalid {
                    field: "ring_blocks",
                    expected: "1..=1048576 blocks",
                    got: n.to_string(),
                });
            }
            o.ring_blocks = n;
        }
        let n_cpus = std::thread::available_parallelism()
            .map_or(1024, |n| n.get())
            .max(1024);
        for (field, cpu) in [
            ("cpu_ingest", self.cpu_ingest),
            ("cpu_worker", self.cpu_worker),
        ] {
            if let Some(c) = cpu
                && c >= n_cpus
            {
                return Err(DaemonError::Invalid {
                    field,
                    expected: "a CPU index below 1024",
                    got: c.to_string(),
                });
            }
        }
        o.cpu_ingest = self.cpu_ingest;
        o.cpu_worker = self.cpu_worker;
        if let Some(us) = self.spin_us {
            if !(us.is_finite() && (0.0..=5000.0).contains(&us)) {
                return Err(DaemonError::Invalid {
                    field: "spin_us",
                    expected: "microseconds in 0..=5000",
                    got: us.to_string(),
                });
            }
            o.spin = Duration::from_secs_f64(us / 1e6);
        }
        if let Some(us) = self.cpu_dma_latency_us {
            o.cpu_dma_latency_us = Some(u32::try_from(us).ok().filter(|&u| u <= 1_000_000).ok_or(
                DaemonError::Invalid {
                    field: "cpu_dma_latency_us",
                    expected: "microseconds in 0..=1000000",
                    got: us.to_string(),
                },
            )?);
        }
        Ok(o)
    }
}

/// Reads a config file: the `[daemon]` section into [`DaemonOptions`], everything else into the engine's
/// [`robodiag::EngineConfig`] (relative bundle paths resolve against the file's directory).
///
/// The file is parsed once into one document (with the position of every key), from which both parts
/// are deserialized, so every error points at its line in the file.
///
/// # Errors
///
/// [`DaemonError`] naming the file or the field.
pub fn load_config(path: &Path) -> Result<(DaemonOptions, robodiag::EngineConfig), DaemonError> {
    let text = std::fs::read_to_string(path).map_err(|source| DaemonError::Io {
        path: path.to_owned(),
        source,
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    // The parser's message, on one line, with the file's line and a caret under the key or value.
    let message = |mut e: toml::de::Error| {
        e.set_input(Some(&text));
        e.to_string().trim_end().replace('\n', " ")
    };
    let mut doc = toml::de::DeTable::parse(&text).map_err(|e| DaemonError::Toml {
        path: path.to_owned(),
        message: message(e),
    })?;
    let section = match doc.get_mut().remove("daemon") {
        Some(v) => {
            DaemonSection::deserialize(toml::de::ValueDeserializer::from(v)).map_err(|e| {
                DaemonError::Toml {
                    path: path.to_owned(),
                    message: format!("[daemon]: {}", message(e)),
                }
            })?
        }
        None => DaemonSection::default(),
    };
    let opts = section.validate()?;
    let file = robodiag::config::EngineConfigFile::deserialize(toml::de::Deserializer::from(doc))
        .map_err(|e| robodiag::ConfigError::Toml {
        path: path.to_owned(),
        message: message(e),
    })?;
    let engine = file.validate(base)?;
    Ok((opts, engine))
}

/// Wall clock, ns since the Unix epoch.
pub fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Pins the calling thread to one CPU.
///
/// # Errors
///
/// The OS error (e.g. the CPU does not exist or is not allowed).
pub fn pin_current_thread(cpu: usize) -> std::io::Result<()> {
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(std::io::Error::from(std::io::ErrorKind::InvalidInput));
    }
    // SAFETY: cpu_set_t is a plain bit array for which all-zero is the valid empty set; `cpu` is below
    // CPU_SETSIZE (checked above), so CPU_SET stays inside it; `set` is a valid, initialized cpu_set_t
    // and the size passed is its size; pid 0 means the calling thread.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// The kernel's PM QoS interface for the CPU wake-up latency (Documentation/power/pm_qos_interface.rst).
pub const CPU_DMA_LATENCY: &str = "/dev/cpu_dma_latency";

/// A PM QoS request on the CPU wake-up latency, held while this value lives (the kernel drops it when
/// the file is closed, also when the process dies).
///
/// With a request of 0 µs, idle CPUs poll instead of entering sleep states (on a VM: instead of
/// halting the vCPU), so waking a thread on another CPU needs no interrupt and no exit from a sleep
/// state. It costs power: the CPUs stay busy while idle. Measured in `deploy/README.md`.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: std::fs::File,
    /// The latency asked for, µs.
    pub us: u32,
}

impl CpuLatencyRequest {
    /// Requests `us` on [`CPU_DMA_LATENCY`].
    ///
    /// # Errors
    ///
    /// [`DaemonError::CpuLatency`] when the device cannot be opened or written.
    pub fn new(us: u32) -> Result<Self, DaemonError> {
        Self::at(Path::new(CPU_DMA_LATENCY), us)
    }

    /// Requests `us` on `path` (a PM QoS device).
    ///
    /// # Errors
    ///
    /// [`DaemonError::CpuLatency`] when it cannot be opened or written.
    pub fn at(path: &Path, us: u32) -> Result<Self, DaemonError> {
        use std::io::Write;
        let err = |source| DaemonError::CpuLatency {
            us,
            path: path.to_owned(),
            source,
        };
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(err)?;
        // The value is a binary s32 (the kernel also takes a hex string); `us` ≤ 1e6 fits.
        let value = i32::try_from(us).unwrap_or(i32::MAX);
        file.write_all(&value.to_ne_bytes()).map_err(err)?;
        Ok(Self { _file: file, us })
    }
}

/// Counters the ingest thread shares with the worker.
#[derive(Debug, Default)]
struct IngestStats {
    blocks: AtomicU64,
    frames: AtomicU64,
    overruns: AtomicU64,
    dropped_frames: AtomicU64,
    bad_blocks: AtomicU64,
    publishers_gone: AtomicU64,
    dead_nodes_cleaned: AtomicU64,
    ring_max_fill: AtomicU64,
}

/// The name of the worker thread (in [`DaemonError::WorkerFailed`] and the OS's thread list).
pub const WORKER_THREAD: &str = "robodiag-worker";

/// A replacement diagnoser handed to a running worker (SIGHUP in the binary: the bundle reloaded from
/// disk). The worker swaps it in between blocks; the counters of the old one carry over.
#[derive(Debug)]
pub struct Reload<D> {
    slot: std::sync::Mutex<Option<D>>,
    pending: AtomicBool,
    done: AtomicU64,
    failed: AtomicU64,
}

impl<D> Default for Reload<D> {
    fn default() -> Self {
        Self {
            slot: std::sync::Mutex::new(None),
            pending: AtomicBool::new(false),
            done: AtomicU64::new(0),
            failed: AtomicU64::new(0),
        }
    }
}

impl<D> Reload<D> {
    /// Offers `diag` to the worker (replacing an offer not yet taken).
    pub fn offer(&self, diag: D) {
        let mut slot = self
            .slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        *slot = Some(diag);
        self.pending.store(true, Ordering::Release);
    }

    /// Counts a reload that was refused (the new bundle did not load); the worker keeps the old one.
    pub fn refused(&self) {
        self.failed.fetch_add(1, Ordering::Relaxed);
    }

    /// Reloads swapped in, and reloads refused, since start.
    pub fn counts(&self) -> (u64, u64) {
        (
            self.done.load(Ordering::Relaxed),
            self.failed.load(Ordering::Relaxed),
        )
    }

    fn take(&self) -> Option<D> {
        if !self.pending.swap(false, Ordering::AcqRel) {
            return None;
        }
        let mut slot = self
            .slot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let d = slot.take();
        if d.is_some() {
            self.done.fetch_add(1, Ordering::Relaxed);
        }
        d
    }
}

/// What the binary hooks into a run (all optional; [`run`] passes none).
pub struct RunHooks<'h, D> {
    /// Replacement diagnosers (SIGHUP).
    pub reload: Option<&'h Reload<D>>,
    /// Called once when every endpoint is open and the ingest starts (systemd's `READY=1`).
    pub on_ready: Option<&'h (dyn Fn() + Sync)>,
    /// Called by the worker at least every `tick_period` while it runs, blocks or not (systemd's
    /// `WATCHDOG=1`: a worker that hangs or dies stops calling it).
    pub on_tick: Option<&'h (dyn Fn() + Sync)>,
    /// The most time between two `on_tick` calls.
    pub tick_period: Duration,
    /// Testing aid: the worker panics when it has processed this many blocks (to test that a failed
    /// worker ends the daemon).
    pub fail_worker_after_blocks: Option<u64>,
}

impl<D> Default for RunHooks<'_, D> {
    fn default() -> Self {
        Self {
            reload: None,
            on_ready: None,
            on_tick: None,
            tick_period: Duration::from_secs(1),
            fail_worker_after_blocks: None,
        }
    }
}

impl<D> std::fmt::Debug for RunHooks<'_, D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RunHooks")
            .field("reload", &self.reload.is_some())
            .field("on_ready", &self.on_ready.is_some())
            .field("on_tick", &self.on_tick.is_some())
            .field("tick_period", &self.tick_period)
            .field("fail_worker_after_blocks", &self.fail_worker_after_blocks)
            .finish()
    }
}

/// The message of a caught panic.
fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_owned()
    }
}

/// Runs the daemon until `stop` is set and the sample subscriber is woken; returns the final health.
/// `print` is called with every verdict published (the binary's `--print`).
///
/// # Errors
///
/// [`DaemonError::Transport`] when a service cannot be opened or fails, [`DaemonError::Pin`] when
/// pinning fails, [`DaemonError::WorkerFailed`] when the worker panics.
pub fn run<T: Transport, D: Diagnoser>(
    transport: &T,
    opts: &DaemonOptions,
    diag: D,
    stop: &AtomicBool,
    print: Option<&mut (dyn FnMut(&wire::WireVerdict) + Send)>,
) -> Result<wire::Health, DaemonError> {
    run_with(transport, opts, diag, stop, print, RunHooks::default())
}

/// [`run`] with the binary's hooks: reloads, readiness, a liveness tick.
///
/// A worker that panics is caught at its boundary: the ingest stops at once and this returns
/// [`DaemonError::WorkerFailed`] naming the thread and the panic message (the binary exits non-zero, so
/// a service manager restarts it) instead of running on without verdicts.
///
/// # Errors
///
/// As [`run`].
pub fn run_with<T: Transport, D: Diagnoser>(
    transport: &T,
    opts: &DaemonOptions,
    diag: D,
    stop: &AtomicBool,
    print: Option<&mut (dyn FnMut(&wire::WireVerdict) + Send)>,
    hooks: RunHooks<'_, D>,
) -> Result<wire::Health, DaemonError> {
    let _latency_request = match opts.cpu_dma_latency_us {
        Some(us) => {
            let r = CpuLatencyRequest::new(us)?;
            info!("holding a CPU wake-up latency request of {us} µs on {CPU_DMA_LATENCY}");
            Some(r)
        }
        None => None,
    };
    let stats = IngestStats::default();
    let ring_bytes = ring_memory(opts);
    if ring_bytes > RING_MEMORY_BUDGET {
        warn!(
            ring_samples = opts.ring_samples,
            ring_blocks = opts.ring_blocks,
            "the sample and header rings take {} MiB, more than the {} MiB budget (RING_MEMORY_BUDGET); \
             every page is touched at start",
            ring_bytes >> 20,
            RING_MEMORY_BUDGET >> 20
        );
    }
    let (mut producer, consumer) =
        queue::queue(opts.ring_samples, opts.ring_blocks, opts.max_sensors)?;
    let ring_capacity = producer.capacity() as u64;
    let mut sub = transport.subscriber::<wire::SampleBlock>(&opts.services.samples)?;
    let worker_failed = AtomicBool::new(false);
    let hooks = &hooks;
    std::thread::scope(|scope| {
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), DaemonError>>();
        let stats_ref = &stats;
        let failed_ref = &worker_failed;
        let worker = std::thread::Builder::new()
            .name(WORKER_THREAD.into())
            .spawn_scoped(scope, move || -> Result<wire::Health, DaemonError> {
                let setup = (|| {
                    if let Some(cpu) = opts.cpu_worker {
                        pin_current_thread(cpu).map_err(|source| DaemonError::Pin {
                            thread: "worker",
                            cpu,
                            source,
                        })?;
                    }
                    let v = transport
                        .publisher::<wire::WireVerdict>(&opts.services.verdicts, OnFull::Discard)?;
                    let h = transport
                        .publisher::<wire::Health>(&opts.services.health, OnFull::Discard)?;
                    Ok((v, h))
                })();
                let (vpub, hpub) = match setup {
                    Ok(p) => {
                        let _ = ready_tx.send(Ok(()));
                        p
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(e));
                        return Err(DaemonError::WorkerPanicked);
                    }
                };
                let mut w = Worker::new(diag, vpub, hpub, opts, stats_ref, ring_capacity, print);
                let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    w.run(consumer, hooks)
                }));
                match run {
                    Ok(h) => Ok(h),
                    Err(payload) => {
                        let cause = panic_message(&*payload);
                        failed_ref.store(true, Ordering::Release);
                        // Wake the ingest so it sees the failure now, not at its next tick.
                        let _ = transport.wake(&opts.services.samples);
                        Err(DaemonError::WorkerFailed {
                            worker: WORKER_THREAD,
                            cause,
                        })
                    }
                }
            })
            .map_err(|source| DaemonError::Io {
                path: PathBuf::from("<worker thread>"),
                source,
            })?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = worker.join();
                return Err(e);
            }
            Err(_) => {
                let _ = worker.join();
                return Err(DaemonError::WorkerPanicked);
            }
        }
        if let Some(cpu) = opts.cpu_ingest {
            pin_current_thread(cpu).map_err(|source| DaemonError::Pin {
                thread: "ingest",
                cpu,
                source,
            })?;
        }
        if let Some(f) = hooks.on_ready {
            f();
        }
        let ingest_result = ingest(
            &mut sub,
            &mut producer,
            opts,
            stop,
            &worker_failed,
            &stats,
            worker.thread(),
        );
        drop(producer);
        worker.thread().unpark();
        let health = worker.join().map_err(|_| DaemonError::WorkerPanicked)??;
        ingest_result?;
        Ok(health)
    })
}

fn ingest<S: Subscriber<wire::SampleBlock>>(
    sub: &mut S,
    producer: &mut queue::QueueProducer,
    opts: &DaemonOptions,
    stop: &AtomicBool,
    worker_failed: &AtomicBool,
    stats: &IngestStats,
    worker: &std::thread::Thread,
) -> Result<(), DaemonError> {
    let mut next_maintenance = Instant::now() + opts.maintenance_period;
    // When the last wait returned (for the breakdown: the ingest's own share of the wake-up).
    let woken_ns = std::cell::Cell::new(0u64);
    let (mut refused_log, mut overrun_log) = (LogThrottle::default(), LogThrottle::default());
    let mut handle = |b: &wire::SampleBlock| {
        let now = wall_ns();
        if let Err(e) = b.validate() {
            let n = stats.bad_blocks.fetch_add(1, Ordering::Relaxed) + 1;
            if let Some(suppressed) = refused_log.admit(Instant::now()) {
                warn!(
                    error = %e,
                    total = n,
                    suppressed,
                    "refused a sample block"
                );
            }
            return;
        }
        stats.blocks.fetch_add(1, Ordering::Relaxed);
        stats
            .frames
            .fetch_add(u64::from(b.n_frames), Ordering::Relaxed);
        match producer.push(b, woken_ns.get(), now) {
            queue::PushOutcome::Queued => {
                // Wake the worker for this block now rather than after draining the rest: with several
                // blocks pending it starts on the first while this thread copies the others. Cheap
                // when it is awake (one atomic swap; the futex call only when it is parked).
                worker.unpark();
                let fill = producer.fill() as u64;
                stats.ring_max_fill.fetch_max(fill, Ordering::Relaxed);
            }
            queue::PushOutcome::Dropped => {
                let n = stats.overruns.fetch_add(1, Ordering::Relaxed) + 1;
                stats
                    .dropped_frames
                    .fetch_add(u64::from(b.n_frames), Ordering::Relaxed);
                stats
                    .ring_max_fill
                    .store(producer.capacity() as u64, Ordering::Relaxed);
                if let Some(suppressed) = overrun_log.admit(Instant::now()) {
                    warn!(
                        sensor = b.sensor_name().unwrap_or("?"),
                        sequence = b.sequence,
                        frames = b.n_frames,
                        total = n,
                        suppressed,
                        "overrun: the ring is full, the block is dropped"
                    );
                }
            }
        }
    };
    loop {
        if worker_failed.load(Ordering::Acquire) {
            return Ok(());
        }
        let stopping = stop.load(Ordering::Acquire);
        let timeout = if stopping {
            Duration::ZERO
        } else {
            next_maintenance.saturating_duration_since(Instant::now())
        };
        let woke = sub.wait(timeout)?;
        woken_ns.set(wall_ns());
        if woke.publishers_died > 0 {
            stats
                .publishers_gone
                .fetch_add(woke.publishers_died, Ordering::Relaxed);
            warn!(
                "{} sample publisher(s) died; their resources were cleaned up",
                woke.publishers_died
            );
        }
        // A wake-up's own notifier leaves right after waking us: not a sample publisher.
        let left = woke.publishers_left.saturating_sub(u64::from(woke.woken));
        if left > 0 {
            stats.publishers_gone.fetch_add(left, Ordering::Relaxed);
            info!("{left} sample publisher(s) left");
        }
        while sub.receive(&mut handle)? {}
        if Instant::now() >= next_maintenance {
            let m = sub.maintain();
            if m.cleaned > 0 || m.failed > 0 {
                stats
                    .dead_nodes_cleaned
                    .fetch_add(m.cleaned, Ordering::Relaxed);
                if m.failed > 0 {
                    warn!(
                        "cleaned up {} dead iceoryx2 node(s), {} could not be cleaned",
                        m.cleaned, m.failed
                    );
                } else {
                    info!("cleaned up {} dead iceoryx2 node(s)", m.cleaned);
                }
            }
            next_maintenance = Instant::now() + opts.maintenance_period;
        }
        if stopping {
            return Ok(());
        }
    }
}

/// Where a verdict's latency goes, since start (logged on stop, one line; the bench reads it).
#[derive(Debug, Default)]
struct Breakdown {
    /// Per block: publisher's send → the ingest thread has it (iceoryx2 event wake-up + receive).
    wake: health::LatencyHistogram,
    /// Per block: the ingest's wait returned → it has the block (its share of `wake`).
    ingest: health::LatencyHistogram,
    /// Per block: ingest has it → the worker pops it (ring + unpark + worker wake-up + queueing).
    handoff: health::LatencyHistogram,
    /// Per verdict: latency − the engine's compute time for the block (everything that is not compute).
    excess: health::LatencyHistogram,
    /// Per verdict: `wake` and `handoff` of the block that completed its window.
    verdict_wake: health::LatencyHistogram,
    verdict_handoff: health::LatencyHistogram,
    /// Per verdict: filling and publishing it (loan, copy, send, notify), after `excess` ends.
    publish: health::LatencyHistogram,
    /// The worker's spins before expected blocks.
    spin: spin::SpinStats,
}

impl std::fmt::Display for Breakdown {
    /// `{"wake_us":{"n":..,"p50":..,"p99":..,"max":..},"ingest_us":{..},"handoff_us":{..},
    /// "excess_us":{..},"publish_us":{..},"verdict_wake_us":{..},"verdict_handoff_us":{..},"spin":{"spins":..,"hits":..,"spent_ms":..}}`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let us = |ns: u64| ns as f64 / 1e3;
        write!(f, "{{")?;
        for (i, (name, h)) in [
            ("wake_us", &self.wake),
            ("ingest_us", &self.ingest),
            ("handoff_us", &self.handoff),
            ("excess_us", &self.excess),
            ("publish_us", &self.publish),
            ("verdict_wake_us", &self.verdict_wake),
            ("verdict_handoff_us", &self.verdict_handoff),
        ]
        .into_iter()
        .enumerate()
        {
            write!(
                f,
                "{}\"{name}\":{{\"n\":{},\"p50\":{:.1},\"p99\":{:.1},\"max\":{:.1}}}",
                if i > 0 { "," } else { "" },
                h.count(),
                us(h.quantile(0.5)),
                us(h.quantile(0.99)),
                us(h.max())
            )?;
        }
        write!(
            f,
            ",\"spin\":{{\"spins\":{},\"hits\":{},\"spent_ms\":{:.1}}}}}",
            self.spin.spins,
            self.spin.hits,
            self.spin.spent.as_secs_f64() * 1e3
        )
    }
}

type ClassTable = [[u8; CLASS_NAME_LEN]; MAX_CLASSES];

struct Worker<'a, 'p, D: Diagnoser, VP, HP> {
    diag: D,
    vpub: VP,
    hpub: HP,
    opts: &'a DaemonOptions,
    stats: &'a IngestStats,
    ring_capacity: u64,
    print: Option<&'p mut (dyn FnMut(&wire::WireVerdict) + Send)>,
    scratch: Vec<f32>,
    verdicts: Vec<robodiag::Verdict>,
    tables: Vec<Option<Box<ClassTable>>>,
    health_table: Option<(u16, Box<ClassTable>)>,
    out: Box<wire::WireVerdict>,
    latency: TwoIntervals,
    compute: TwoIntervals,
    breakdown: Breakdown,
    cadence: spin::Cadence,
    verdict_count: u64,
    undecided: u64,
    per_class: [u64; MAX_CLASSES],
    prev: HealthCounters,
    health_seq: u64,
    started: Instant,
    last_report: Instant,
    rss_start: u64,
    engine_errors: LogThrottle,
    publish_errors: LogThrottle,
    /// The counters of diagnosers swapped out by reloads (added to the current one's).
    retired: DiagCounters,
    reloads: u64,
    /// The samples' clock at the end of the newest block and the instant it was processed: between
    /// blocks, "now" on the samples' clock for the alarms' STALE check.
    sample_clock: Option<(u64, Instant)>,
    /// Alarm level changes drained from the diagnoser, to log (capacity reserved at start).
    alarm_events: Vec<robodiag::AlarmEvent>,
}

impl<'a, 'p, D: Diagnoser, VP: Publisher<wire::WireVerdict>, HP: Publisher<wire::Health>>
    Worker<'a, 'p, D, VP, HP>
{
    fn new(
        diag: D,
        vpub: VP,
        hpub: HP,
        opts: &'a DaemonOptions,
        stats: &'a IngestStats,
        ring_capacity: u64,
        print: Option<&'p mut (dyn FnMut(&wire::WireVerdict) + Send)>,
    ) -> Self {
        let now = Instant::now();
        Self {
            diag,
            vpub,
            hpub,
            opts,
            stats,
            ring_capacity,
            print,
            scratch: vec![0.0; wire::BLOCK_CAPACITY],
            verdicts: Vec::with_capacity(256),
            tables: (0..opts.max_sensors.max(1)).map(|_| None).collect(),
            health_table: None,
            out: Box::default(),
            latency: TwoIntervals::default(),
            compute: TwoIntervals::default(),
            breakdown: Breakdown::default(),
            cadence: spin::Cadence::new(opts.max_sensors, opts.spin, SPIN_BUDGET),
            verdict_count: 0,
            undecided: 0,
            per_class: [0; MAX_CLASSES],
            prev: HealthCounters::default(),
            health_seq: 0,
            started: now,
            last_report: now,
            rss_start: health::rss_bytes(),
            engine_errors: LogThrottle::default(),
            publish_errors: LogThrottle::default(),
            retired: DiagCounters::default(),
            reloads: 0,
            sample_clock: None,
            alarm_events: Vec::with_capacity(robodiag::alarm::MAX_PENDING_EVENTS),
        }
    }

    /// Drains the diagnoser's alarm level changes (after a STALE check at `now_ns`, when given) and logs
    /// them, one line each (they are rare: hysteresis holds a level for several windows).
    fn drain_alarms(&mut self, now_ns: Option<u64>) {
        let events = &mut self.alarm_events;
        events.clear();
        self.diag.drain_alarms(now_ns, &mut |e| {
            if events.len() < events.capacity() {
                events.push(*e);
            }
        });
        for e in &self.alarm_events {
            info!(
                sensor = self.diag.sensor_name(e.sensor),
                from = e.from.name(),
                to = e.to.name(),
                t_ns = e.t_ns,
                "alarm level changed"
            );
        }
    }

    /// Swaps in a reloaded diagnoser: the old one's counters carry over, the class tables are rebuilt
    /// from the new one on its first verdicts.
    fn swap_diagnoser(&mut self, new: D) {
        // Every alarm restarts at OK with the new bundle (its verdicts earn their own levels; the old
        // bundle's ERROR is not carried over silently): the resets are logged as level changes, and
        // the health's `reloads` count tells a consumer (the bridge) to reset what it holds.
        if let Some(alarms) = self.diag.alarms() {
            for (i, a) in alarms.sensors().iter().enumerate() {
                if a.level != robodiag::AlarmLevel::Ok {
                    info!(
                        sensor = self.diag.sensor_name(u32::try_from(i).unwrap_or(u32::MAX)),
                        from = a.level.name(),
                        to = robodiag::AlarmLevel::Ok.name(),
                        reason = "reload",
                        "alarm level changed"
                    );
                }
            }
        }
        let old = std::mem::replace(&mut self.diag, new);
        let c = old.counters();
        let r = &mut self.retired;
        r.windows += c.windows;
        r.undecided += c.undecided;
        r.gaps += c.gaps;
        r.bad_samples += c.bad_samples;
        r.resets += c.resets;
        r.rate_changes += c.rate_changes;
        r.refused_sensors += c.refused_sensors;
        r.errors += c.errors;
        self.tables.iter_mut().for_each(|t| *t = None);
        self.health_table = None;
        self.reloads += 1;
        info!(
            reloads = self.reloads,
            "the worker swapped in the reloaded bundle"
        );
    }

    fn diag_counters(&self) -> DiagCounters {
        let c = self.diag.counters();
        let r = &self.retired;
        DiagCounters {
            windows: c.windows + r.windows,
            undecided: c.undecided + r.undecided,
            gaps: c.gaps + r.gaps,
            bad_samples: c.bad_samples + r.bad_samples,
            resets: c.resets + r.resets,
            rate_changes: c.rate_changes + r.rate_changes,
            refused_sensors: c.refused_sensors + r.refused_sensors,
            errors: c.errors + r.errors,
            n_sensors: c.n_sensors,
        }
    }

    fn run(&mut self, mut consumer: queue::QueueConsumer, hooks: &RunHooks<'_, D>) -> wire::Health {
        let mut next_health = Instant::now() + self.opts.health_period;
        let mut scratch = std::mem::take(&mut self.scratch);
        // Spin before expected blocks only under a real-time policy (see `spin`).
        let spin = self.cadence.enabled() && spin::realtime_policy();
        let mut next_tick = Instant::now();
        let mut blocks_done = 0u64;
        loop {
            if let Some(tick) = hooks.on_tick
                && Instant::now() >= next_tick
            {
                tick();
                next_tick = Instant::now() + hooks.tick_period;
            }
            if let Some(new) = hooks.reload.and_then(Reload::take) {
                self.swap_diagnoser(new);
            }
            let mut worked = false;
            while let Some((header, samples)) = consumer.pop(&mut scratch) {
                worked = true;
                blocks_done += 1;
                if hooks.fail_worker_after_blocks == Some(blocks_done) {
                    panic!("injected failure after {blocks_done} block(s) (--fail-worker-after)");
                }
                if spin {
                    let t = if header.t_sent_ns > 0 {
                        header.t_sent_ns
                    } else {
                        header.t_received_ns
                    };
                    self.cadence.observe(&header.sensor, t);
                }
                self.process(&header, samples);
                if Instant::now() >= next_health {
                    self.publish_health(false, hooks);
                    next_health = Instant::now() + self.opts.health_period;
                }
            }
            if Instant::now() >= next_health {
                self.publish_health(false, hooks);
                next_health = Instant::now() + self.opts.health_period;
            }
            if consumer.is_abandoned() && consumer.is_empty() {
                break;
            }
            if !worked {
                let mut health_in = next_health.saturating_duration_since(Instant::now());
                if hooks.on_tick.is_some() || hooks.reload.is_some() {
                    health_in = health_in.min(hooks.tick_period);
                }
                if spin {
                    self.idle(&mut consumer, health_in);
                } else {
                    std::thread::park_timeout(health_in);
                }
            }
        }
        self.scratch = scratch;
        if self.breakdown.excess.count() > 0 {
            self.breakdown.spin = self.cadence.stats();
            // One line the latency bench reads (`latency breakdown {json}`).
            info!(target: REPORT_TARGET, "latency breakdown {}", self.breakdown);
        }
        self.publish_health(true, hooks)
    }

    /// Nothing queued: spin (yielding) if a block is due now, else park until the next spin window, the
    /// next health report or the ingest's unpark, whichever comes first.
    fn idle(&mut self, consumer: &mut queue::QueueConsumer, health_in: Duration) {
        let now = wall_ns();
        match self.cadence.plan(now) {
            spin::Plan::Spin { until_ns } => {
                let mut t = now;
                let hit = loop {
                    if !consumer.is_empty() {
                        break true;
                    }
                    if t >= until_ns || consumer.is_abandoned() {
                        break false;
                    }
                    std::thread::yield_now();
                    t = wall_ns();
                };
                self.cadence.spun(t.saturating_sub(now), hit);
            }
            spin::Plan::Park { until_ns } => {
                let window_in = until_ns.map(|u| Duration::from_nanos(u.saturating_sub(now)));
                match window_in {
                    Some(d) if d < health_in => {
                        std::thread::park_timeout(d);
                        let woke = wall_ns();
                        let asked = now + u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
                        // Returned by the timer (not by a block): learn how late it is.
                        if woke >= asked && consumer.is_empty() {
                            self.cadence.timer_returned(asked, woke);
                        }
                    }
                    _ => std::thread::park_timeout(health_in),
                }
            }
        }
    }

    fn process(&mut self, header: &queue::BlockHeader, samples: &[f32]) {
        let popped_ns = wall_ns();
        let wake_ns =
            (header.t_sent_ns > 0).then(|| header.t_received_ns.saturating_sub(header.t_sent_ns));
        let handoff_ns = popped_ns.saturating_sub(header.t_received_ns);
        if let Some(w) = wake_ns {
            self.breakdown.wake.record(w);
        }
        if header.t_woken_ns > 0 {
            self.breakdown
                .ingest
                .record(header.t_received_ns.saturating_sub(header.t_woken_ns));
        }
        self.breakdown.handoff.record(handoff_ns);
        let sensor = wire::decode_name(&header.sensor).unwrap_or("?");
        let n_channels = usize::from(header.n_channels);
        let block = SampleBlockRef {
            sensor,
            n_channels,
            sample_rate_hz: header.sample_rate_hz,
            t_first_ns: header.t_first_ns,
            sequence: header.sequence,
            // Validated at ingest with the rest of the block.
            channel_names: wire::decode_channel_names(&header.channel_names, n_channels)
                .unwrap_or(""),
            samples,
        };
        self.verdicts.clear();
        let verdicts = &mut self.verdicts;
        let t0 = Instant::now();
        let res = self.diag.push(&block, &mut |v| verdicts.push(*v));
        let compute_ns = u64::try_from(t0.elapsed().as_nanos()).unwrap_or(u64::MAX);
        let frames = samples.len() / n_channels.max(1);
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let span_ns = (frames as f64 * 1e9 / header.sample_rate_hz) as u64;
        self.sample_clock = Some((header.t_first_ns.saturating_add(span_ns), Instant::now()));
        self.drain_alarms(None);
        if let Err(e) = res
            && let Some(suppressed) = self.engine_errors.admit(Instant::now())
        {
            warn!(sensor, error = %e, suppressed, "the engine refused a block");
        }
        for i in 0..self.verdicts.len() {
            let v = self.verdicts[i];
            let idx = v.sensor as usize;
            if idx >= self.tables.len() {
                self.tables.resize_with(idx + 1, || None);
            }
            if self.tables[idx].is_none() {
                let mut t: Box<ClassTable> = Box::new([[0; CLASS_NAME_LEN]; MAX_CLASSES]);
                let names = self.diag.class_names(v.sensor);
                if let Err(e) = wire::encode_class_names(names, &mut t) {
                    warn!(sensor, error = %e, "class names do not fit the wire verdict");
                }
                if self.health_table.is_none() {
                    self.health_table = Some((names.len().min(MAX_CLASSES) as u16, t.clone()));
                }
                self.tables[idx] = Some(t);
            }
            let Some(table) = self.tables[idx].as_deref() else {
                continue;
            };
            let now = wall_ns();
            let since = if header.t_sent_ns > 0 {
                header.t_sent_ns
            } else {
                header.t_received_ns
            };
            let latency_ns = now.saturating_sub(since);
            let name = self.diag.sensor_name(v.sensor);
            if let Err(e) = self.out.fill_from(&v, name, table)
                && let Some(suppressed) = self.publish_errors.admit(Instant::now())
            {
                warn!(sensor = name, error = %e, suppressed, "the verdict does not fit the wire verdict");
            }
            self.out.latency_ns = latency_ns;
            self.out.compute_ns = compute_ns;
            self.out.sequence = self.verdict_count;
            let out = &*self.out;
            if let Err(e) = self
                .vpub
                .publish(&mut |w: &mut wire::WireVerdict| *w = *out)
                && let Some(suppressed) = self.publish_errors.admit(Instant::now())
            {
                warn!(error = %e, suppressed, "publishing a verdict failed");
            }
            self.breakdown.publish.record(wall_ns().saturating_sub(now));
            self.verdict_count += 1;
            match v.class_id {
                Some(c) if usize::from(c) < MAX_CLASSES => self.per_class[usize::from(c)] += 1,
                Some(_) => {}
                None => self.undecided += 1,
            }
            self.latency.record(latency_ns);
            self.compute.record(compute_ns);
            self.breakdown
                .excess
                .record(latency_ns.saturating_sub(compute_ns));
            if let Some(w) = wake_ns {
                self.breakdown.verdict_wake.record(w);
            }
            self.breakdown.verdict_handoff.record(handoff_ns);
            if let Some(p) = self.print.as_mut() {
                p(&self.out);
            }
        }
    }

    fn totals(&self) -> HealthCounters {
        let d = self.diag_counters();
        let s = self.stats;
        let ld = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let mut c = HealthCounters {
            blocks: ld(&s.blocks),
            frames: ld(&s.frames),
            windows: d.windows,
            verdicts: self.verdict_count,
            undecided: self.undecided,
            gaps: d.gaps,
            overruns: ld(&s.overruns),
            dropped_frames: ld(&s.dropped_frames),
            bad_samples: d.bad_samples,
            bad_blocks: ld(&s.bad_blocks),
            rate_changes: d.rate_changes,
            resets: d.resets,
            refused_sensors: d.refused_sensors,
            engine_errors: d.errors,
            verdicts_undelivered: self.vpub.undelivered(),
            publishers_gone: ld(&s.publishers_gone),
            dead_nodes_cleaned: ld(&s.dead_nodes_cleaned),
            per_class: self.per_class,
            ..HealthCounters::default()
        };
        health::fill_latency(&self.latency.total, &self.compute.total, &mut c);
        c
    }

    fn publish_health(&mut self, is_final: bool, hooks: &RunHooks<'_, D>) -> wire::Health {
        let refused = hooks.reload.map_or(0, |r| r.counts().1);
        let now = Instant::now();
        // STALE between blocks: the samples' clock advanced by the wall time since the newest block.
        let stale_now = self.sample_clock.map(|(t, at)| {
            t.saturating_add(u64::try_from(now.duration_since(at).as_nanos()).unwrap_or(u64::MAX))
        });
        self.drain_alarms(if is_final { None } else { stale_now });
        let total = self.totals();
        let mut last = health::delta(&total, &self.prev);
        health::fill_latency(&self.latency.last, &self.compute.last, &mut last);
        self.latency.last.clear();
        self.compute.last.clear();
        self.prev = total;
        let mut h = wire::Health {
            sequence: self.health_seq,
            t_ns: wall_ns(),
            uptime_ns: u64::try_from(now.duration_since(self.started).as_nanos())
                .unwrap_or(u64::MAX),
            interval_ns: u64::try_from(now.duration_since(self.last_report).as_nanos())
                .unwrap_or(u64::MAX),
            rss_bytes: health::rss_bytes(),
            rss_start_bytes: self.rss_start,
            ring_capacity: self.ring_capacity,
            ring_max_fill: self.stats.ring_max_fill.load(Ordering::Relaxed),
            total,
            last,
            n_sensors: self.diag.counters().n_sensors,
            is_final: u8::from(is_final),
            reloads: u32::try_from(self.reloads).unwrap_or(u32::MAX),
            reload_failures: u16::try_from(refused).unwrap_or(u16::MAX),
            ..wire::Health::default()
        };
        if let Some((n, t)) = &self.health_table {
            h.n_classes = *n;
            h.class_names = **t;
        }
        if let Some(a) = self.diag.alarms() {
            let sensors = a.sensors();
            let n = sensors.len().min(wire::MAX_HEALTH_ALARMS);
            for (i, (slot, s)) in h.alarms.iter_mut().zip(sensors).enumerate() {
                let name = self.diag.sensor_name(u32::try_from(i).unwrap_or(u32::MAX));
                // A name that does not fit stays empty (the engine's names come from wire blocks: they fit).
                let _ = wire::encode_name(name, &mut slot.sensor);
                slot.level = s.level.code();
                slot.changes = u32::try_from(s.changes).unwrap_or(u32::MAX);
            }
            h.n_alarms = u32::try_from(n).unwrap_or(0);
            h.alarm_events_dropped = u32::try_from(a.dropped_events()).unwrap_or(u32::MAX);
        }
        self.health_seq += 1;
        self.last_report = now;
        if let Err(e) = self.hpub.publish(&mut |w: &mut wire::Health| *w = h) {
            warn!(error = %e, "publishing the health report failed");
        }
        h
    }
}

#[cfg(test)]
mod ring_budget_tests {
    use super::*;

    #[test]
    fn the_default_rings_fit_the_budget_and_the_largest_allowed_does_not() {
        let d = DaemonOptions::default();
        assert!(ring_memory(&d) <= RING_MEMORY_BUDGET, "{}", ring_memory(&d));
        let big = DaemonOptions {
            ring_samples: 1 << 28,
            ..d
        };
        assert_eq!(
            ring_memory(&big) - ring_memory(&DaemonOptions::default()),
            ((1 << 28) - (1 << 20)) * 4
        );
        assert!(ring_memory(&big) > RING_MEMORY_BUDGET);
    }
}
