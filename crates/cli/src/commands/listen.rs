//! `robodiag listen`: print verdicts (or, with `--health`, health reports) from shared memory as JSON
//! lines — the same line as [`robodiag::Verdict::write_json`] (with the daemon's `latency_us`), or
//! [`wire::Health::write_json`].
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
    if args.health {
        let service = args.service.clone().unwrap_or(names.health);
        listen::<wire::Health>(&transport, &service, &args, timeout, |h, line| {
            h.write_json(line);
            args.until_final && h.is_final != 0
        })
    } else {
        let service = args.service.clone().unwrap_or(names.verdicts);
        listen::<wire::WireVerdict>(&transport, &service, &args, timeout, |v, line| {
            v.write_json(line);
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
