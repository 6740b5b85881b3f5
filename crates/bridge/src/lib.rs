//! robodiag on the robot's network: verdicts and alarm levels as ROS 2 `/diagnostics` over Zenoh (with
//! rmw_zenoh's conventions, so a ROS 2 node on `rmw_zenoh_cpp` sees them), and on plain Zenoh keys for a
//! fleet.
//!
//! # Main types
//!
//! - [`config::BridgeConfig`]: the `[zenoh]` and `[ros2]` sections (of the daemon's TOML or a file of
//!   their own).
//! - [`state::BridgeState`]: one alarm state per sensor, from verdict JSON lines (and the daemon's
//!   health reports, which carry `STALE`); the levels are the engine's ([`robodiag::alarm`]).
//! - [`cdr`]: `diagnostic_msgs/msg/DiagnosticArray` in little-endian CDR.
//! - [`ros2`]: rmw_zenoh's key expressions, attachment and liveliness tokens.
//! - [`input`]: ROS 2 topics into the daemon.
//! - [`Bridge`]: the Zenoh session and what it publishes:
//!
//! | key expression | payload | when |
//! |---|---|---|
//! | `<domain_id>/diagnostics/diagnostic_msgs::msg::dds_::DiagnosticArray_/RIHS01_…` | CDR `DiagnosticArray`, one status per sensor, rmw_zenoh attachment | every `diagnostics_period_s` and on every level change |
//! | `robodiag/<robot>/<sensor>/verdict` | the verdict's JSON line | every verdict |
//! | `robodiag/<robot>/<sensor>/alarm` | `{"robot","sensor","level","from","t_end_ns"}` | every level change |
//! | `robodiag/<robot>/health` | the daemon's health JSON (shared-memory input), else the levels | every health report, or every period |
//! | `robodiag/<robot>/state` (queryable) | every sensor's level and latest verdict | on a query |
//! | `robodiag/<robot>/bridge` | the ROS 2 inputs' counters ([`input::InputStats`]) | every period, with inputs |
//!
//! And in: [`input`] subscribes to the `[[ros2.input]]` topics and publishes their messages to the
//! daemon as sample blocks over iceoryx2 ([`Bridge::start_inputs`]).
//!
//! Sensor names become key chunks with [`config::chunk_of`].
//!
//! ```
//! use robodiag_bridge::cdr::DiagnosticArray;
//! use robodiag_bridge::state::BridgeState;
//!
//! let mut s = BridgeState::default();
//! s.on_verdict_line(r#"{"sensor":"joint3","window":0,"class":"normal","belief":0.99,"alarm":"ok"}"#)?;
//! let msg = s.diagnostic_array("robot1", 0);
//! assert_eq!(msg.status[0].name, "robodiag: joint3");
//! let mut cdr = Vec::new();
//! msg.encode_into(&mut cdr);
//! assert_eq!(DiagnosticArray::decode(&cdr)?, msg);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod cdr;
pub mod config;
pub mod input;
pub mod ros2;
pub mod state;

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use zenoh::Wait as _;

use crate::config::{BridgeConfig, Mode, chunk_of};
use crate::state::{BridgeState, LevelChange, LineError};

/// What went wrong in the bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// A Zenoh operation failed.
    #[error("zenoh: {what}: {source}")]
    Zenoh {
        /// The operation.
        what: &'static str,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// A line was not a verdict.
    #[error(transparent)]
    Line(#[from] LineError),
    /// The shared-memory transport failed.
    #[error("shared memory: {0}")]
    Transport(#[from] robodiag_edge_daemon::transport::TransportError),
    /// A ROS 2 input could not start.
    #[error("ROS 2 input: {0}")]
    Input(String),
}

pub(crate) fn zerr(what: &'static str) -> impl FnOnce(zenoh::Error) -> BridgeError {
    move |source| BridgeError::Zenoh { what, source }
}

/// Counters of a bridge.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeStats {
    /// Verdicts taken.
    pub verdicts: u64,
    /// `/diagnostics` messages published.
    pub diagnostics: u64,
    /// Level changes seen.
    pub level_changes: u64,
    /// Lines refused (not verdicts).
    pub refused_lines: u64,
}

/// The /diagnostics period (a config built by hand with a period that is not a duration gets 1 s).
fn period_of(cfg: &BridgeConfig) -> Duration {
    Duration::try_from_secs_f64(cfg.diagnostics_period_s)
        .ok()
        .filter(|d| !d.is_zero())
        .unwrap_or(Duration::from_secs(1))
}

/// Nanoseconds since the Unix epoch, now.
pub fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// The Zenoh session configuration of a bridge config: mode, endpoints, multicast scouting off unless
/// asked.
///
/// # Errors
///
/// [`BridgeError::Zenoh`] when Zenoh refuses a value.
pub fn zenoh_config(cfg: &BridgeConfig) -> Result<zenoh::Config, BridgeError> {
    let mut z = zenoh::Config::default();
    let json = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".to_owned());
    let mode = match cfg.mode {
        Mode::Peer => "\"peer\"",
        Mode::Client => "\"client\"",
    };
    z.insert_json5("mode", mode).map_err(zerr("config mode"))?;
    z.insert_json5("connect/endpoints", &json(&cfg.connect))
        .map_err(zerr("config connect/endpoints"))?;
    z.insert_json5("listen/endpoints", &json(&cfg.listen))
        .map_err(zerr("config listen/endpoints"))?;
    let multicast = if cfg.multicast_scouting {
        "true"
    } else {
        "false"
    };
    z.insert_json5("scouting/multicast/enabled", multicast)
        .map_err(zerr("config scouting/multicast/enabled"))?;
    Ok(z)
}

/// The bridge: a Zenoh session, its publishers, liveliness tokens and queryable (see the crate docs).
pub struct Bridge {
    cfg: BridgeConfig,
    session: zenoh::Session,
    diagnostics_key: String,
    diagnostics: Option<zenoh::pubsub::Publisher<'static>>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    _queryable: zenoh::query::Queryable<()>,
    state: Arc<Mutex<BridgeState>>,
    sequence: i64,
    gid: [u8; 16],
    cdr: Vec<u8>,
    next_period: Instant,
    /// Health comes from the daemon (shared-memory input): the periodic fleet health is not made up.
    daemon_health: bool,
    stats: BridgeStats,
    inputs: Option<input::Inputs>,
    /// Input drops already warned about.
    drops_reported: u64,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge")
            .field("diagnostics_key", &self.diagnostics_key)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl Bridge {
    /// Opens the session and declares the `/diagnostics` publisher (when `[ros2] diagnostics`), its
    /// liveliness tokens and the state queryable.
    ///
    /// # Errors
    ///
    /// [`BridgeError::Zenoh`].
    pub fn open(cfg: BridgeConfig) -> Result<Self, BridgeError> {
        let session = zenoh::open(zenoh_config(&cfg)?)
            .wait()
            .map_err(zerr("open the session"))?;
        let zid = session.zid().to_string();
        let diagnostics_key = ros2::topic_key(
            cfg.domain_id,
            ros2::DIAGNOSTICS_TOPIC,
            ros2::DIAGNOSTIC_ARRAY_DDS_TYPE,
            ros2::DIAGNOSTIC_ARRAY_TYPE_HASH,
        );
        let mut tokens = Vec::new();
        let diagnostics = if cfg.diagnostics {
            let p = session
                .declare_publisher(diagnostics_key.clone())
                .wait()
                .map_err(zerr("declare the /diagnostics publisher"))?;
            for t in [
                ros2::node_token(cfg.domain_id, &zid, 0, &cfg.namespace),
                ros2::publisher_token(
                    cfg.domain_id,
                    &zid,
                    0,
                    1,
                    &cfg.namespace,
                    ros2::DIAGNOSTICS_TOPIC,
                ),
            ] {
                tokens.push(
                    session
                        .liveliness()
                        .declare_token(t)
                        .wait()
                        .map_err(zerr("declare a liveliness token"))?,
                );
            }
            Some(p)
        } else {
            None
        };
        let state = Arc::new(Mutex::new(BridgeState::default()));
        let robot = cfg.robot.clone();
        let for_queries = Arc::clone(&state);
        let queryable = session
            .declare_queryable(format!("robodiag/{}/state", cfg.robot))
            .callback(move |query| {
                let body = for_queries
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .state_json(&robot)
                    .to_string();
                let key = query.key_expr().clone();
                if let Err(e) = query.reply(key, body).wait() {
                    tracing::warn!(error = %e, "answering a state query failed");
                }
            })
            .wait()
            .map_err(zerr("declare the state queryable"))?;
        let gid = ros2::gid(&zid, 1);
        let period = period_of(&cfg);
        Ok(Self {
            cfg,
            session,
            diagnostics_key,
            diagnostics,
            _tokens: tokens,
            _queryable: queryable,
            state,
            sequence: 0,
            gid,
            cdr: Vec::with_capacity(4096),
            next_period: Instant::now() + period,
            daemon_health: false,
            stats: BridgeStats::default(),
            inputs: None,
            drops_reported: 0,
        })
    }

    /// Starts the `[[ros2.input]]` entries (if any): their subscribers, and their blocks to the
    /// daemon's sample service `<prefix>robodiag/samples` over iceoryx2 ([`input`]).
    ///
    /// # Errors
    ///
    /// [`BridgeError`] when an input cannot start.
    pub fn start_inputs(&mut self, prefix: Option<&str>) -> Result<(), BridgeError> {
        if self.cfg.inputs.is_empty() || self.inputs.is_some() {
            return Ok(());
        }
        let inputs = input::Inputs::start(&self.session, &self.cfg, prefix)?;
        for (topic, key) in &inputs.keys {
            tracing::info!("ROS 2 input {topic} on {key}");
        }
        self.inputs = Some(inputs);
        Ok(())
    }

    /// The inputs' counters (`null` without inputs), as on the key `robodiag/<robot>/bridge`.
    pub fn inputs_json(&self) -> serde_json::Value {
        self.inputs
            .as_ref()
            .map_or(serde_json::Value::Null, input::Inputs::stats_json)
    }

    /// The `/diagnostics` key expression.
    pub fn diagnostics_key(&self) -> &str {
        &self.diagnostics_key
    }

    /// The session (to declare more, or to read its id).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// The counters.
    pub fn stats(&self) -> BridgeStats {
        let mut s = self.stats;
        s.refused_lines = self.lock().refused;
        s
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, BridgeState> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn put(&self, key: String, payload: String, what: &'static str) -> Result<(), BridgeError> {
        self.session.put(key, payload).wait().map_err(zerr(what))
    }

    /// Takes one verdict JSON line: publishes it on the fleet verdict key, and on a level change the
    /// alarm key and `/diagnostics` at once.
    ///
    /// # Errors
    ///
    /// [`BridgeError::Line`] for a line that is not a verdict, [`BridgeError::Zenoh`].
    pub fn on_verdict_line(&mut self, line: &str) -> Result<(), BridgeError> {
        let (sensor, change) = self.lock().on_verdict_line(line)?;
        self.stats.verdicts += 1;
        let chunk = chunk_of(&sensor);
        self.put(
            format!("robodiag/{}/{chunk}/verdict", self.cfg.robot),
            line.to_owned(),
            "put a verdict",
        )?;
        if let Some(c) = change {
            let t_end = self
                .lock()
                .sensors()
                .get(&sensor)
                .and_then(|s| s.verdict["t_end_ns"].as_u64());
            self.level_changed(&[c], t_end)?;
        } else if self.cfg.diagnostics_on_verdict {
            self.publish_diagnostics()?;
        }
        Ok(())
    }

    /// Takes one health JSON line of the daemon: publishes it on the fleet health key, and takes its
    /// alarm table (a `STALE` decided by the daemon).
    ///
    /// # Errors
    ///
    /// [`BridgeError::Zenoh`]; a line that is not JSON is ignored.
    pub fn on_health_line(&mut self, line: &str) -> Result<(), BridgeError> {
        self.daemon_health = true;
        let Ok(h) = serde_json::from_str::<serde_json::Value>(line) else {
            return Ok(());
        };
        self.put(
            format!("robodiag/{}/health", self.cfg.robot),
            line.to_owned(),
            "put the health",
        )?;
        let changes = self.lock().on_health(&h);
        if !changes.is_empty() {
            self.level_changed(&changes, None)?;
        }
        Ok(())
    }

    fn level_changed(
        &mut self,
        changes: &[LevelChange],
        t_end_ns: Option<u64>,
    ) -> Result<(), BridgeError> {
        for c in changes {
            self.stats.level_changes += 1;
            let body = serde_json::json!({
                "robot": self.cfg.robot,
                "sensor": c.sensor,
                "level": c.to.name(),
                "from": c.from.map(robodiag::AlarmLevel::name),
                "t_end_ns": t_end_ns,
            });
            self.put(
                format!("robodiag/{}/{}/alarm", self.cfg.robot, chunk_of(&c.sensor)),
                body.to_string(),
                "put an alarm change",
            )?;
        }
        self.publish_diagnostics()
    }

    /// Publishes `/diagnostics` now (every sensor's status) and restarts the period.
    ///
    /// # Errors
    ///
    /// [`BridgeError::Zenoh`].
    pub fn publish_diagnostics(&mut self) -> Result<(), BridgeError> {
        self.next_period = Instant::now() + period_of(&self.cfg);
        let Some(p) = &self.diagnostics else {
            return Ok(());
        };
        let now = wall_ns();
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .diagnostic_array(&self.cfg.robot, now)
            .encode_into(&mut self.cdr);
        self.sequence += 1;
        let attachment = ros2::attachment(
            self.sequence,
            i64::try_from(now).unwrap_or(i64::MAX),
            &self.gid,
        );
        p.put(self.cdr.clone())
            .attachment(attachment.to_vec())
            .wait()
            .map_err(zerr("put /diagnostics"))?;
        self.stats.diagnostics += 1;
        Ok(())
    }

    /// Publishes what is due (the periodic `/diagnostics`, and the levels on the fleet health key when no
    /// daemon health comes in); returns the time until the next is due.
    ///
    /// # Errors
    ///
    /// [`BridgeError::Zenoh`].
    pub fn tick(&mut self) -> Result<Duration, BridgeError> {
        if let Some(i) = &self.inputs {
            i.tick();
        }
        let now = Instant::now();
        if now >= self.next_period {
            if let Some(i) = &self.inputs {
                let dropped = i.dropped();
                if dropped > self.drops_reported {
                    tracing::warn!(
                        "ROS 2 inputs: {} block(s) dropped (queue to the daemon full), {dropped} in all",
                        dropped - self.drops_reported
                    );
                    self.drops_reported = dropped;
                }
                let body = serde_json::json!({"robot": self.cfg.robot, "inputs": i.stats_json()});
                self.put(
                    format!("robodiag/{}/bridge", self.cfg.robot),
                    body.to_string(),
                    "put the bridge's input counters",
                )?;
            }
            if !self.daemon_health {
                let body = self.lock().state_json(&self.cfg.robot);
                let mut levels = serde_json::Map::new();
                if let Some(s) = body["sensors"].as_object() {
                    for (k, v) in s {
                        levels.insert(k.clone(), v["level"].clone());
                    }
                }
                self.put(
                    format!("robodiag/{}/health", self.cfg.robot),
                    serde_json::json!({"robot": self.cfg.robot, "alarms": levels}).to_string(),
                    "put the health",
                )?;
            }
            self.publish_diagnostics()?;
        }
        Ok(self.next_period.saturating_duration_since(Instant::now()))
    }

    /// Closes the session (its tokens and declarations go with it).
    ///
    /// # Errors
    ///
    /// [`BridgeError::Zenoh`].
    pub fn close(mut self) -> Result<(), BridgeError> {
        if let Some(i) = self.inputs.take() {
            let stats = i.finish(Duration::from_secs(5));
            tracing::info!("ROS 2 inputs: {stats}");
        }
        self.session
            .close()
            .wait()
            .map_err(zerr("close the session"))
    }
}

/// Feeds `bridge` from the daemon's shared memory until `stop` is set or `done` says so: verdicts (as
/// the JSON line `robodiag listen` prints, [`robodiag_edge_daemon::wire::WireVerdict::write_json`]) and
/// health reports, on the services named with `prefix`, publishing the periodic `/diagnostics` between.
///
/// # Errors
///
/// [`BridgeError::Transport`] or [`BridgeError::Zenoh`]; a verdict line the state refuses is logged.
pub fn run_shm(
    bridge: &mut Bridge,
    prefix: &str,
    stop: &std::sync::atomic::AtomicBool,
    done: &dyn Fn(&Bridge) -> bool,
) -> Result<(), BridgeError> {
    use robodiag_edge_daemon::transport::{Subscriber as _, Transport as _};
    use robodiag_edge_daemon::wire;
    let names = robodiag_edge_daemon::daemon::ServiceNames::with_prefix(prefix);
    let transport = robodiag_edge_daemon::transport::shm::ShmTransport::new("robodiag-bridge");
    let mut verdicts = transport.subscriber::<wire::WireVerdict>(&names.verdicts)?;
    let mut health = transport.subscriber::<wire::Health>(&names.health)?;
    let mut line = String::new();
    let mut lines: Vec<String> = Vec::new();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && !done(bridge) {
        let wait = bridge.tick()?;
        verdicts.wait(wait.min(Duration::from_millis(50)))?;
        lines.clear();
        while verdicts.receive(&mut |v: &wire::WireVerdict| {
            line.clear();
            v.write_json(&mut line);
            lines.push(line.clone());
        })? {}
        for l in &lines {
            match bridge.on_verdict_line(l) {
                Err(BridgeError::Line(e)) => tracing::warn!(error = %e, "skipped a verdict"),
                other => other?,
            }
        }
        lines.clear();
        while health.receive(&mut |h: &wire::Health| {
            line.clear();
            h.write_json(&mut line);
            lines.push(line.clone());
        })? {}
        for l in &lines {
            bridge.on_health_line(l)?;
        }
        verdicts.maintain();
        health.maintain();
    }
    Ok(())
}
