//! `robodiag-bridge`: verdicts from the daemon's shared memory (as `robodiag listen` reads them),
//! verdict JSON lines on stdin (`robodiag replay LOG --print | robodiag-bridge --stdin`), or a log
//! replayed by `robodiag replay` (`robodiag-bridge --replay LOG --config C`), onto Zenoh as ROS 2
//! `/diagnostics` and fleet keys; and the `[[ros2.input]]` topics into the daemon (see the library's
//! docs).

use std::io::{BufRead as _, Read as _};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use clap::Parser;

use robodiag_bridge::config::BridgeConfig;
use robodiag_bridge::state::MAX_LINE_BYTES;
use robodiag_bridge::{Bridge, BridgeError};

/// Publish robodiag's verdicts and alarm levels as ROS 2 /diagnostics and fleet keys over Zenoh.
#[derive(Debug, Parser)]
#[command(name = "robodiag-bridge", version)]
struct Args {
    /// TOML file with `[zenoh]` and `[ros2]` sections (the daemon's config can hold them).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Read verdict JSON lines from stdin (e.g. `robodiag replay LOG --print`) instead of shared memory;
    /// lines that are not verdicts (replay's summary) are skipped.
    #[arg(long)]
    stdin: bool,
    /// Prepended to the daemon's service names (shared-memory input).
    #[arg(long)]
    prefix: Option<String>,
    /// The fleet name (overrides `[zenoh] robot`).
    #[arg(long)]
    robot: Option<String>,
    /// Endpoints to connect to (overrides `[zenoh] connect`; repeatable).
    #[arg(long)]
    connect: Vec<String>,
    /// Endpoints to listen on (overrides `[zenoh] listen`; repeatable).
    #[arg(long)]
    listen: Vec<String>,
    /// With `--stdin`: after the input ends, keep publishing the periodic /diagnostics this many seconds.
    #[arg(long, default_value_t = 0.0)]
    linger: f64,
    /// Stop after this many verdicts.
    #[arg(long)]
    count: Option<u64>,
    /// Replay this log onto the network: runs `robodiag replay LOG --print -q` (with `--config` and the
    /// arguments after `--`) and publishes its verdicts, so a log is replayed with the same `[zenoh]`
    /// and `[ros2]` sections as the daemon's.
    #[arg(long, value_name = "LOG", conflicts_with = "stdin")]
    replay: Option<PathBuf>,
    /// The robodiag binary `--replay` runs (default: `$ROBODIAG_BIN`, beside this binary, or `robodiag`
    /// on the PATH).
    #[arg(long)]
    robodiag: Option<PathBuf>,
    /// Arguments after `--` go to `robodiag replay` (e.g. `-- --speed 1 --sensors joint3`).
    #[arg(last = true)]
    replay_args: Vec<String>,
}

enum Input {
    Line(String),
    TooLong(usize),
    End,
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()),
        )
        .init();
    match run(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("robodiag-bridge: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn config(args: &Args) -> anyhow::Result<BridgeConfig> {
    let toml = match &args.config {
        Some(p) => {
            BridgeConfig::from_toml_file(p)?;
            std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?
        }
        None => String::new(),
    };
    // Command-line overrides go through the same checks as the file.
    let mut table: toml::Table = toml.parse().context("config")?;
    let zenoh = table
        .entry("zenoh")
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    let Some(z) = zenoh.as_table_mut() else {
        bail!("config: [zenoh] is not a table");
    };
    if let Some(r) = &args.robot {
        z.insert("robot".into(), r.clone().into());
    }
    if !args.connect.is_empty() {
        z.insert("connect".into(), args.connect.clone().into());
    }
    if !args.listen.is_empty() {
        z.insert("listen".into(), args.listen.clone().into());
    }
    Ok(BridgeConfig::from_toml_str(&table.to_string())?)
}

fn run(args: Args) -> anyhow::Result<()> {
    if !(args.linger.is_finite() && (0.0..=86_400.0).contains(&args.linger)) {
        bail!("--linger must be seconds in 0..=86400, got {}", args.linger);
    }
    let cfg = config(&args)?;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("signal handler")?;
    }
    let mut bridge = Bridge::open(cfg)?;
    bridge.start_inputs(args.prefix.as_deref())?;
    let result = if let Some(log) = &args.replay {
        from_replay(&mut bridge, &args, &stop, log)
    } else if args.stdin {
        from_lines(
            &mut bridge,
            &args,
            &stop,
            Box::new(std::io::BufReader::new(std::io::stdin())),
        )
    } else {
        from_shm(&mut bridge, &args, &stop)
    };
    // A last /diagnostics with the final levels.
    let last = bridge.publish_diagnostics();
    let stats = bridge.stats();
    eprintln!(
        "robodiag-bridge: {} verdicts, {} level changes, {} /diagnostics, {} lines skipped",
        stats.verdicts, stats.level_changes, stats.diagnostics, stats.refused_lines
    );
    let inputs = bridge.inputs_json();
    if !inputs.is_null() {
        eprintln!("robodiag-bridge: ROS 2 inputs {inputs}");
    }
    bridge.close()?;
    result?;
    last?;
    Ok(())
}

fn done(args: &Args, bridge: &Bridge) -> bool {
    args.count.is_some_and(|n| bridge.stats().verdicts >= n)
}

fn from_lines(
    bridge: &mut Bridge,
    args: &Args,
    stop: &AtomicBool,
    reader: Box<dyn std::io::BufRead + Send>,
) -> anyhow::Result<()> {
    let (tx, rx) = std::sync::mpsc::sync_channel::<Input>(1024);
    std::thread::spawn(move || {
        let mut lock = reader;
        let mut buf = Vec::new();
        loop {
            buf.clear();
            // At most MAX_LINE_BYTES + 1 bytes a line: a line without end ends here.
            let n = match (&mut lock)
                .take(MAX_LINE_BYTES as u64 + 1)
                .read_until(b'\n', &mut buf)
            {
                Ok(0) | Err(_) => break,
                Ok(n) => n,
            };
            let msg = if buf.last() != Some(&b'\n') && n > MAX_LINE_BYTES {
                // Skip the rest of the overlong line.
                let mut rest = Vec::new();
                while let Ok(k) = (&mut lock).take(1 << 16).read_until(b'\n', &mut rest) {
                    if k == 0 || rest.last() == Some(&b'\n') {
                        break;
                    }
                    rest.clear();
                }
                Input::TooLong(n)
            } else {
                Input::Line(String::from_utf8_lossy(&buf).trim_end().to_owned())
            };
            if tx.send(msg).is_err() {
                return;
            }
        }
        let _ = tx.send(Input::End);
    });
    let mut ended: Option<Instant> = None;
    while !stop.load(Ordering::Relaxed) && !done(args, bridge) {
        let wait = bridge.tick()?;
        if let Some(t) = ended {
            if t.elapsed().as_secs_f64() >= args.linger {
                break;
            }
            std::thread::sleep(wait.min(Duration::from_millis(50)));
            continue;
        }
        match rx.recv_timeout(wait.min(Duration::from_millis(100))) {
            Ok(Input::Line(line)) => {
                if !line.starts_with('{') {
                    continue; // replay's summary, a blank line
                }
                match bridge.on_verdict_line(&line) {
                    Ok(()) => {}
                    Err(BridgeError::Line(e)) => tracing::warn!(error = %e, "skipped a line"),
                    Err(e) => return Err(e.into()),
                }
            }
            Ok(Input::TooLong(n)) => tracing::warn!(bytes = n, "skipped an overlong line"),
            Ok(Input::End) | Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                ended = Some(Instant::now());
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
    }
    Ok(())
}

/// The `robodiag` binary: `--robodiag`, `$ROBODIAG_BIN`, beside this binary, else on the `PATH`.
fn robodiag_binary(args: &Args) -> PathBuf {
    if let Some(p) = &args.robodiag {
        return p.clone();
    }
    if let Some(p) = std::env::var_os("ROBODIAG_BIN") {
        return PathBuf::from(p);
    }
    if let Ok(me) = std::env::current_exe() {
        let beside = me.with_file_name("robodiag");
        if beside.is_file() {
            return beside;
        }
    }
    PathBuf::from("robodiag")
}

/// `--replay LOG`: runs `robodiag replay LOG --print -q [--config C] [ARGS after --]` (the engine's own
/// replay, so the network sees exactly replay's verdicts and alarms) and publishes its verdicts as
/// they come.
fn from_replay(
    bridge: &mut Bridge,
    args: &Args,
    stop: &AtomicBool,
    log: &std::path::Path,
) -> anyhow::Result<()> {
    let bin = robodiag_binary(args);
    let mut cmd = std::process::Command::new(&bin);
    cmd.arg("replay").arg(log).args(["--print", "--json", "-q"]);
    if let Some(c) = &args.config {
        cmd.arg("--config").arg(c);
    }
    cmd.args(&args.replay_args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped());
    let mut child = cmd.spawn().with_context(|| {
        format!(
            "--replay runs `{} replay`; it could not be started (set --robodiag or ROBODIAG_BIN to the robodiag binary)",
            bin.display()
        )
    })?;
    let Some(out) = child.stdout.take() else {
        bail!("robodiag replay: no stdout");
    };
    let r = from_lines(bridge, args, stop, Box::new(std::io::BufReader::new(out)));
    if r.is_err() || stop.load(Ordering::Relaxed) {
        let _ = child.kill();
    }
    let status = child.wait().context("robodiag replay")?;
    r?;
    if !status.success() && !stop.load(Ordering::Relaxed) {
        bail!("robodiag replay failed ({status}); its message is above");
    }
    Ok(())
}

fn from_shm(bridge: &mut Bridge, args: &Args, stop: &AtomicBool) -> anyhow::Result<()> {
    let count = args.count;
    robodiag_bridge::run_shm(bridge, args.prefix.as_deref().unwrap_or(""), stop, &|b| {
        count.is_some_and(|n| b.stats().verdicts >= n)
    })?;
    Ok(())
}
