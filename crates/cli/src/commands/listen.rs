//! `robodiag listen`: print verdicts (or, with `--health`, health reports) from shared memory — at a
//! terminal as a table (one row per verdict: time, sensor, class, component, belief, conflict, alarm) or
//! one summary line per health report; when piped or with `--json` as JSON lines, the same line as
//! [`robodiag::Verdict::write_json`] (with the daemon's `latency_us`), or [`wire::Health::write_json`].
//!
//! It stops after `--count N` messages, after `--timeout S` seconds without one (an error when fewer than
//! `--count` arrived), or when killed. With `--health --until-final` it stops after the daemon's final
//! report.

use std::io::Write as _;
use std::time::{Duration, Instant};

use anyhow::bail;
use clap::Args;

use robodiag_edge_daemon::daemon::ServiceNames;
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{Subscriber, Transport, WireType};
use robodiag_edge_daemon::wire;

use crate::output::{VerdictFormat, verdict_header, verdict_row};

/// Arguments of `robodiag listen`.
#[derive(Debug, Clone, Args)]
pub struct ListenArgs {
    /// Stop after this many messages.
    #[arg(long)]
    pub count: Option<u64>,
    /// Print health reports instead of verdicts.
    #[arg(long)]
    pub health: bool,
    /// With `--health`: stop after the daemon's final report.
    #[arg(long)]
    pub until_final: bool,
    /// Stop after this many seconds without a message.
    #[arg(long)]
    pub timeout: Option<f64>,
    /// Prepended to the default service names.
    #[arg(long)]
    pub prefix: Option<String>,
    /// The service to listen to (default `<prefix>robodiag/verdicts`, or `…/health` with `--health`).
    #[arg(long)]
    pub service: Option<String>,
    /// JSON lines even at a terminal (they are the default when stdout is not one).
    #[arg(long)]
    pub json: bool,
}

/// One line for a person: the report's number, uptime, sensors, verdicts (undecided), the stream's
/// troubles, memory.
pub fn health_line(h: &wire::Health, out: &mut String) {
    use std::fmt::Write as _;
    let t = &h.total;
    let _ = write!(
        out,
        "health #{}{}: up {:.1} s, {} sensors, {} verdicts ({} undecided), {} gaps, {} overruns, {} bad samples, {} refused blocks, RSS {:.1} MiB",
        h.sequence,
        if h.is_final != 0 { " (final)" } else { "" },
        h.uptime_ns as f64 / 1e9,
        h.n_sensors,
        t.verdicts,
        t.undecided,
        t.gaps,
        t.overruns,
        t.bad_samples,
        t.bad_blocks,
        h.rss_bytes as f64 / (1024.0 * 1024.0)
    );
}

/// Runs `robodiag listen`.
///
/// # Errors
///
/// A bad `--timeout`, a transport failure, or `--timeout` passing before `--count` messages arrived.
pub fn run(args: ListenArgs) -> anyhow::Result<()> {
    let timeout = match args.timeout {
        None => None,
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s.min(1e6))),
        Some(s) => bail!("--timeout must be seconds > 0, got {s}"),
    };
    let names = ServiceNames::with_prefix(args.prefix.as_deref().unwrap_or(""));
    let transport = ShmTransport::new("robodiag-listen");
    let table = VerdictFormat::for_stdout(args.json) == VerdictFormat::Table;
    if args.health {
        let service = args.service.clone().unwrap_or(names.health);
        listen::<wire::Health>(&transport, &service, &args, timeout, |h, line| {
            if table {
                health_line(h, line);
            } else {
                h.write_json(line);
            }
            args.until_final && h.is_final != 0
        })
    } else {
        let service = args.service.clone().unwrap_or(names.verdicts);
        let mut header = table;
        listen::<wire::WireVerdict>(&transport, &service, &args, timeout, |v, line| {
            if table {
                if header {
                    header = false;
                    line.push_str(&verdict_header(false));
                    line.push('\n');
                }
                let sensor = wire::decode_name(&v.sensor).unwrap_or("?");
                line.push_str(&verdict_row(
                    &v.to_engine(),
                    sensor,
                    &v.class_name_list(),
                    None,
                ));
            } else {
                v.write_json(line);
            }
            false
        })
    }
}

fn listen<T: WireType>(
    transport: &ShmTransport,
    service: &str,
    args: &ListenArgs,
    timeout: Option<Duration>,
    mut format: impl FnMut(&T, &mut String) -> bool,
) -> anyhow::Result<()> {
    let mut sub = transport.subscriber::<T>(service)?;
    let mut got = 0u64;
    let mut last = Instant::now();
    let mut line = String::new();
    let stdout = std::io::stdout();
    let mut done = false;
    while !done {
        if args.count.is_some_and(|n| got >= n) {
            break;
        }
        let wait = match timeout {
            Some(t) => {
                let left = t.saturating_sub(last.elapsed());
                if left.is_zero() {
                    if let Some(n) = args.count {
                        bail!(
                            "timed out after {:.1} s without a message on {service:?}: {got} of {n} received",
                            t.as_secs_f64()
                        );
                    }
                    break;
                }
                left.min(Duration::from_millis(500))
            }
            None => Duration::from_millis(500),
        };
        sub.wait(wait)?;
        let mut out = stdout.lock();
        let mut io_err = None;
        while !done && args.count.is_none_or(|n| got < n) {
            let received = sub.receive(&mut |x: &T| {
                line.clear();
                done = format(x, &mut line);
                if let Err(e) = writeln!(out, "{line}") {
                    io_err = Some(e);
                }
                got += 1;
            })?;
            if !received {
                break;
            }
            last = Instant::now();
        }
        out.flush()?;
        if let Some(e) = io_err {
            return Err(e.into());
        }
        sub.maintain();
    }
    Ok(())
}
