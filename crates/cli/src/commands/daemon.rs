//! `robodiag daemon`: the main job — samples in from iceoryx2 shared memory, verdicts and health out,
//! until SIGINT/SIGTERM.
//!
//! Config: `--config FILE` (the engine's TOML plus an optional `[daemon]` section, see
//! [`robodiag_edge_daemon::daemon::DaemonSection`]); without one, the built-in default
//! ([`robodiag::EngineConfig::builtin_default`]) on the bundle given by `--bundle DIR`, else the bundled
//! model, looked up in order at `$ROBODIAG_MODEL`, `./models/default` (the current directory is a
//! checkout) and `models/default` of the checkout the binary was built in (`target/<profile>/robodiag` →
//! three levels up). `--bundle` with `--config` replaces the config's `[default_sensor]` bundle.
//!
//! At start it checks robodiag's runtime directory (this user's, not writable by others; see
//! [`robodiag_edge_daemon::runtime`]), takes the one-daemon lock of its sample service (a second daemon
//! on the same services refuses to start, naming the first one's pid) and removes iceoryx2 resources left
//! by crashed processes (each logged). On SIGINT, SIGTERM, SIGQUIT or SIGUSR1 it drains what is queued,
//! publishes a final health report, logs it (`robodiag daemon: final health {json}`, at `info` under
//! [`daemon::REPORT_TARGET`], which the binary never filters out), removes its resources and exits 0.
//! SIGHUP reloads the model bundle(s) from disk; a bundle that does not load is refused (logged, counted
//! in health as `reload_failures`) and the running one kept. A worker that fails (panics) ends the
//! process with exit 1 and `robodiag: error: the worker thread "robodiag-worker" failed: <cause>`.
//! Under systemd (`NOTIFY_SOCKET` set) it sends `READY=1` once listening, `WATCHDOG=1` from the worker
//! at half `WatchdogSec=` and `STOPPING=1` on a stop signal.
//!
//! `--demo [LOG]` also starts `robodiag publish LOG` (the bundled demo log by default) as a child process
//! and stops by itself when it has published everything and the verdicts are out: the README's one-line
//! demonstration through real shared memory.

use crate::defaults::{NO_DEFAULT_BUNDLE_DAEMON, default_bundle_dir, default_demo_log};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, bail};
use clap::Args;
use robodiag::{Engine, EngineConfig};
use tracing::{info, warn};

use robodiag_edge_daemon::daemon::{self, DaemonOptions, Diagnoser, FakeDiagnoser, ServiceNames};
use robodiag_edge_daemon::runtime::InstanceLock;
use robodiag_edge_daemon::transport::Transport;
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::wire;
use signal_hook::consts::{SIGHUP, SIGINT, SIGQUIT, SIGTERM, SIGUSR1};

/// Arguments of `robodiag daemon`.
#[derive(Debug, Clone, Args)]
pub struct DaemonArgs {
    /// Config file (TOML): the engine's sections plus `[daemon]`.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Model bundle directory (default: the bundled model).
    #[arg(long)]
    pub bundle: Option<PathBuf>,
    /// Prepended to every service name (e.g. `test-1234/`), overriding `daemon.service_prefix`.
    #[arg(long)]
    pub prefix: Option<String>,
    /// Print every verdict on stdout: a table at a terminal, JSON lines when piped or with `--json`.
    #[arg(long)]
    pub print: bool,
    /// With `--print`: JSON lines even at a terminal.
    #[arg(long)]
    pub json: bool,
    /// Health period in seconds, overriding `daemon.health_period_s`.
    #[arg(long)]
    pub health_period: Option<f64>,
    /// Also publish this log (the bundled demo log without a value) from a child `robodiag publish`,
    /// and stop when it is done.
    #[arg(long, num_args = 0..=1, default_missing_value = BUNDLED_DEMO)]
    pub demo: Option<PathBuf>,
    /// Speed of the `--demo` publisher (multiple of real time; 0 = as fast as possible).
    #[arg(long, default_value_t = 10.0)]
    pub demo_speed: f64,
    /// Testing aid: a stand-in engine emitting one verdict per N frames (no bundle needed).
    #[arg(long, hide = true)]
    pub fake_engine: Option<usize>,
    /// Testing aid: the worker panics after N blocks (to show that a failed worker ends the daemon).
    #[arg(long, hide = true)]
    pub fail_worker_after: Option<u64>,
}

/// `--demo` without a value: the bundled demo log.
const BUNDLED_DEMO: &str = "@bundled";

fn configure(args: &DaemonArgs) -> anyhow::Result<(DaemonOptions, Option<EngineConfig>)> {
    let (mut opts, engine) = match &args.config {
        Some(path) => {
            let (o, mut e) = daemon::load_config(path)?;
            if let Some(b) = &args.bundle {
                match e.default_sensor.as_mut() {
                    Some(d) => d.bundle = Some(b.clone()),
                    None => bail!(
                        "--bundle given, but {} has no [default_sensor] to apply it to",
                        path.display()
                    ),
                }
            }
            (o, Some(e))
        }
        None if args.fake_engine.is_some() => (DaemonOptions::default(), None),
        None => {
            let bundle = match &args.bundle {
                Some(b) => b.clone(),
                None => default_bundle_dir().context(NO_DEFAULT_BUNDLE_DAEMON)?,
            };
            (
                DaemonOptions::default(),
                Some(EngineConfig::builtin_default(bundle)),
            )
        }
    };
    if let Some(p) = &args.prefix {
        opts.services = ServiceNames::with_prefix(p);
    }
    if let Some(s) = args.health_period {
        if !(s.is_finite() && (0.01..=3600.0).contains(&s)) {
            bail!("--health-period must be seconds in 0.01..=3600, got {s}");
        }
        opts.health_period = Duration::from_secs_f64(s);
    }
    if let Some(e) = &engine {
        opts.max_sensors = e.max_sensors;
    }
    Ok((opts, engine))
}

/// Runs `robodiag daemon`.
///
/// # Errors
///
/// An invalid config (naming the field), a bundle that does not load, a transport failure.
pub fn run(args: DaemonArgs) -> anyhow::Result<()> {
    let (opts, engine_config) = configure(&args)?;
    let demo_log = match &args.demo {
        None => None,
        Some(p) if p.as_os_str() == BUNDLED_DEMO => Some(default_demo_log().context(
            "--demo without a log: no bundled demo log found (looked at $ROBODIAG_DEMO_LOG, ./demo/demo.mcap and \
             demo/demo.mcap beside the binary's checkout)",
        )?),
        Some(p) => Some(p.clone()),
    };
    let transport = ShmTransport::new("robodiag-daemon");
    transport.prepare()?;
    // One daemon per service set: a second one stops here, naming the first.
    let _lock = InstanceLock::acquire(transport.runtime_dir(), &opts.services.samples)?;
    let stale = transport.cleanup_stale()?;
    for who in &stale.dead {
        info!("found stale iceoryx2 resources of dead {who}");
    }
    if !stale.dead.is_empty() {
        info!(
            "removed the resources of {} of {} dead node(s)",
            stale.removed,
            stale.dead.len()
        );
    }
    if stale.inaccessible > 0 {
        warn!(
            "{} iceoryx2 node(s) belong to another user and cannot be checked (run every robodiag process as \
             one user)",
            stale.inaccessible
        );
    }

    let stop = Arc::new(AtomicBool::new(false));
    let signals =
        signal_hook::iterator::Signals::new(STOP_SIGNALS.iter().map(|&(s, _)| s).chain([SIGHUP]))
            .context(
            "cannot install the signal handlers (SIGINT, SIGTERM, SIGQUIT, SIGUSR1, SIGHUP)",
        )?;
    let demo_thread = match demo_log {
        None => None,
        Some(log) => {
            let exe =
                std::env::current_exe().context("cannot find the robodiag binary for --demo")?;
            let prefix = args.prefix.clone().unwrap_or_default();
            let mut cmd = std::process::Command::new(exe);
            cmd.arg("publish")
                .arg(&log)
                .arg("--speed")
                .arg(args.demo_speed.to_string());
            if !prefix.is_empty() {
                cmd.arg("--prefix").arg(&prefix);
            }
            cmd.arg("--service").arg(&opts.services.samples);
            let mut child = cmd
                .spawn()
                .with_context(|| format!("cannot start `robodiag publish {}`", log.display()))?;
            let stop = stop.clone();
            let transport = transport.clone();
            let service = opts.services.samples.clone();
            Some(std::thread::spawn(move || {
                match child.wait() {
                    Ok(status) if status.success() => {}
                    Ok(status) => warn!("the demo publisher exited with {status}"),
                    Err(e) => warn!(error = %e, "waiting for the demo publisher failed"),
                }
                // Let the last notifications arrive, then stop like on SIGTERM.
                std::thread::sleep(Duration::from_millis(200));
                stop.store(true, Ordering::Release);
                let _ = transport.wake(&service);
            }))
        }
    };

    info!(
        "listening on {:?}, publishing {:?} and {:?} (health every {:.3} s; runtime directory {})",
        opts.services.samples,
        opts.services.verdicts,
        opts.services.health,
        opts.health_period.as_secs_f64(),
        transport.runtime_dir().display()
    );
    let mut line = String::new();
    let format = crate::output::VerdictFormat::for_stdout(args.json);
    let mut header_done = false;
    let mut printer = |v: &wire::WireVerdict| {
        use std::io::Write as _;
        line.clear();
        let mut out = std::io::stdout().lock();
        if format == crate::output::VerdictFormat::Json {
            v.write_json(&mut line);
        } else {
            if !header_done {
                header_done = true;
                let _ = writeln!(out, "{}", crate::output::verdict_header(false));
            }
            let sensor = wire::decode_name(&v.sensor).unwrap_or("?");
            line = crate::output::verdict_row(&v.to_engine(), sensor, &v.class_name_list(), None);
        }
        let _ = writeln!(out, "{line}");
    };
    let print: Option<&mut (dyn FnMut(&wire::WireVerdict) + Send)> =
        if args.print { Some(&mut printer) } else { None };
    let ctx = Serve {
        transport: &transport,
        opts: &opts,
        stop: &stop,
        fail_worker_after: args.fail_worker_after,
        signals,
    };
    let result = match (engine_config, args.fake_engine) {
        (_, Some(n)) => {
            let max = opts.max_sensors;
            ctx.serve(FakeDiagnoser::new(n, max), print, move || {
                Ok(FakeDiagnoser::new(n, max))
            })
        }
        (Some(cfg), None) => {
            let engine = Engine::new(&cfg)?;
            ctx.serve(engine, print, move || {
                Engine::new(&cfg).map_err(anyhow::Error::from)
            })
        }
        (None, None) => unreachable!("configure gives an engine config unless --fake-engine"),
    };
    if let Some(t) = demo_thread {
        let _ = t.join();
    }
    let health = result?;
    let mut json = String::new();
    health.write_json(&mut json);
    info!(target: daemon::REPORT_TARGET, "final health {json}");
    Ok(())
}

/// What [`Serve::serve`] needs besides the diagnoser.
struct Serve<'a> {
    transport: &'a ShmTransport,
    opts: &'a DaemonOptions,
    stop: &'a Arc<AtomicBool>,
    fail_worker_after: Option<u64>,
    /// Installed before the daemon says it listens, so no signal finds the default action.
    signals: signal_hook::iterator::Signals,
}

/// The signals that end the daemon cleanly (drain, final health, resources removed, exit 0).
const STOP_SIGNALS: [(i32, &str); 4] = [
    (SIGINT, "SIGINT"),
    (SIGTERM, "SIGTERM"),
    (SIGQUIT, "SIGQUIT"),
    (SIGUSR1, "SIGUSR1"),
];

impl Serve<'_> {
    /// Runs the daemon on `diag` with the signal thread (stop signals; SIGHUP calls `reload`) and the
    /// systemd notifications (`READY=1` when listening, `WATCHDOG=1` from the worker, `STOPPING=1`).
    fn serve<D: Diagnoser>(
        self,
        diag: D,
        print: Option<&mut (dyn FnMut(&wire::WireVerdict) + Send)>,
        reload: impl Fn() -> anyhow::Result<D> + Send + Sync,
    ) -> anyhow::Result<wire::Health> {
        let mut signals = self.signals;
        let signal_handle = signals.handle();
        let slot = daemon::Reload::<D>::default();
        let watchdog = sd_notify::watchdog_enabled();
        let ready = || {
            if let Err(e) = sd_notify::notify(&[sd_notify::NotifyState::Ready]) {
                warn!(error = %e, "cannot notify the service manager (READY=1)");
            }
        };
        let tick = || {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        };
        let hooks = daemon::RunHooks {
            reload: Some(&slot),
            on_ready: Some(&ready),
            on_tick: watchdog.is_some().then_some(&tick as &(dyn Fn() + Sync)),
            // Half the watchdog period, as sd_watchdog_enabled(3) advises; else how often a reload is
            // looked for while idle.
            tick_period: watchdog.map_or(Duration::from_millis(500), |w| {
                (w / 2).clamp(Duration::from_millis(10), Duration::from_secs(60))
            }),
            fail_worker_after_blocks: self.fail_worker_after,
        };
        std::thread::scope(|scope| {
            let slot = &slot;
            let reload = &reload;
            let sig_thread = scope.spawn(move || {
                for sig in signals.forever() {
                    if sig == SIGHUP {
                        info!("SIGHUP: reloading the model bundle(s) from disk");
                        match reload() {
                            Ok(d) => {
                                slot.offer(d);
                                info!("SIGHUP: the bundle(s) loaded; the worker swaps them in");
                            }
                            Err(e) => {
                                slot.refused();
                                warn!(
                                    "SIGHUP: the reloaded bundle(s) did not load, keeping the running ones: {e:#}"
                                );
                            }
                        }
                        continue;
                    }
                    let name = STOP_SIGNALS
                        .iter()
                        .find(|&&(s, _)| s == sig)
                        .map_or("a signal", |&(_, n)| n);
                    info!("{name}: draining and stopping");
                    let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
                    self.stop.store(true, Ordering::Release);
                    if let Err(e) = self.transport.wake(&self.opts.services.samples) {
                        warn!(error = %e, "cannot wake the ingest thread");
                    }
                    break;
                }
            });
            let result = daemon::run_with(self.transport, self.opts, diag, self.stop, print, hooks);
            signal_handle.close();
            let _ = sig_thread.join();
            Ok(result?)
        })
    }
}
