//! Daemon bench through real shared memory (not criterion: it drives a separate daemon process for
//! seconds to minutes, so it reports its own statistics).
//!
//! It starts `robodiag daemon` (release build) on the bundled model (`models/default`) or, when there is
//! none, on the engine tests' bundle, publishes `--sensors` sensors of `--rate` Hz in 256-frame blocks,
//! paced at `--speed` × real time for `--seconds` of wall time, then stops the daemon with SIGTERM and
//! reads its final health report:
//! - **end to end at a subscriber**: from the publisher's send of the block completing a window (its
//!   `t_sent_ns`, stamped as the last write before `send`) to the moment a verdict subscriber in this
//!   process (its own thread, sleeping in the listener like `robodiag listen`) has the verdict, and the
//!   **excess over compute** (that minus the engine's compute time for the block), p50/p99/max — the
//!   issue's criterion;
//! - the daemon's own view: send → verdict about to be published, and its excess over compute, and where
//!   that goes per block: publisher's send → ingest has it (iceoryx2 event wake-up), ingest → worker pops
//!   it (hand-off), and the worker's spins before expected blocks — from the daemon's `latency
//!   breakdown` log line (log-linear histograms: quantiles within 1/16 of the true value, maxima exact);
//! - the publisher's `send` + `notify` after the stamp (inside the latency) and its whole publish call
//!   (loan, fill, send, notify: the loan and the fill are before the stamp, not in the latency);
//! - overruns (blocks dropped because the worker fell behind) — the sustained-rate criterion;
//! - RSS at the start and the end of the run.
//!
//! ```text
//! cargo bench -p robodiag-latency --bench daemon_latency                    # the short default run
//! cargo bench -p robodiag-latency --bench daemon_latency -- --sensors 64 --seconds 10
//! cargo bench -p robodiag-latency --bench daemon_latency -- --sensors 4 --speed 10 --seconds 120
//! ```
//!
//! Without options (as `cargo bench` at the repository root runs it) it is a short run: 1 sensor at
//! 12 kHz for 5 s. It needs the release binary (`target/release/robodiag`, which `cargo bench` at the root
//! builds; `cargo build --release -p robodiag-cli` otherwise, or `$ROBODIAG_BIN`) and says so if it is
//! missing. `--help` lists the options.
//!
//! `--bundle DIR` runs another model bundle. `--pin-ingest CPU`, `--pin-worker CPU` pin the daemon's threads (through a `[daemon]` config, as on a
//! controller), `--pin-publisher CPU` the bench's publishing thread and `--pin-subscriber CPU` its verdict
//! subscriber; `--spin-us N` sets the daemon's `spin_us` (0: the worker never spins);
//! `--cpu-dma-latency-us N` sets its `cpu_dma_latency_us` (0: idle CPUs poll; needs root);
//! `--daemon-set KEY=VALUE` adds any other `[daemon]` line (e.g. `cleanup_period_s=3600`). Real-time
//! scheduling: run the bench binary under `chrt -f 50` (the daemon it spawns and the subscriber thread
//! inherit the policy), e.g.
//! `chrt -f 50 target/release/deps/daemon_latency-* --sensors 1 --seconds 10 --pin-ingest 1 --pin-worker 1`.
//!
//! `--baseline` measures the transport's own floor with the same publisher and subscriber: the daemon
//! is replaced by a forwarder process (this binary re-run with `--forwarder PREFIX`) that sleeps in the same
//! iceoryx2 listener wait as the daemon's ingest and, for every `--baseline-every` th block of a sensor
//! (default 4: one per window of the bundled model), publishes a verdict from the same thread at once,
//! with no ring, no worker and no compute. Its end-to-end latency is what any daemon on this machine
//! pays for the two cross-process wake-ups (sensor → daemon, daemon → subscriber); compare it with the
//! daemon's excess over compute, run for run. `--cpu-dma-latency-us N` then holds the request from the
//! bench itself, and `--pin-ingest CPU` pins the forwarder.

use std::error::Error;
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use clap::Parser;
use robodiag_edge_daemon::daemon::{ServiceNames, wall_ns};
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Subscriber, Transport};
use robodiag_edge_daemon::wire::{self, Health, SampleBlock, WireVerdict};

const FRAMES: usize = 256;

/// The daemon's latency through real shared memory (see the bench's docs).
#[derive(Debug, Clone, Parser)]
#[command(name = "daemon_latency", about, long_about = None)]
struct Opts {
    /// Sensors publishing at once.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..=4096))]
    sensors: u64,
    /// Each sensor's sample rate, Hz (256-frame blocks).
    #[arg(long, default_value_t = 12_000.0, value_parser = positive)]
    rate: f64,
    /// Multiple of real time at which the blocks are paced.
    #[arg(long, default_value_t = 1.0, value_parser = positive)]
    speed: f64,
    /// Wall time of the run, s.
    #[arg(long, default_value_t = 5.0, value_parser = positive)]
    seconds: f64,
    /// Pin the daemon's ingest thread (or, with `--baseline`, the forwarder) to this CPU.
    #[arg(long, value_name = "CPU")]
    pin_ingest: Option<usize>,
    /// Pin the daemon's worker thread to this CPU.
    #[arg(long, value_name = "CPU")]
    pin_worker: Option<usize>,
    /// Pin the bench's publishing thread to this CPU.
    #[arg(long, value_name = "CPU")]
    pin_publisher: Option<usize>,
    /// Pin the bench's verdict subscriber thread to this CPU.
    #[arg(long, value_name = "CPU")]
    pin_subscriber: Option<usize>,
    /// Model bundle directory (default: `models/default`, else the engine tests' bundle).
    #[arg(long, value_name = "DIR")]
    bundle: Option<PathBuf>,
    /// The daemon's `spin_us` (0: the worker never spins).
    #[arg(long, value_name = "N")]
    spin_us: Option<f64>,
    /// The daemon's `cpu_dma_latency_us` (0: idle CPUs poll; needs write access to
    /// /dev/cpu_dma_latency); with `--baseline` the bench holds the request itself.
    #[arg(long, value_name = "N")]
    cpu_dma_latency_us: Option<u32>,
    /// Any other `[daemon]` line, e.g. `cleanup_period_s=3600` (repeatable).
    #[arg(long = "daemon-set", value_name = "KEY=VALUE", value_parser = daemon_line)]
    daemon_set: Vec<String>,
    /// A bare forwarder instead of the daemon: the transport's floor.
    #[arg(long)]
    baseline: bool,
    /// With `--baseline`: the forwarder's blocks per verdict.
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..))]
    baseline_every: u64,
    /// Passed by `cargo bench` to every `harness = false` bench; ignored.
    #[arg(long, hide = true)]
    bench: bool,
    /// Internal: run as the `--baseline` forwarder on the services of this prefix (with
    /// `--baseline-every` and `--pin-ingest`).
    #[arg(long, hide = true, value_name = "PREFIX")]
    forwarder: Option<String>,
}

/// A finite number > 0.
fn positive(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a number > 0, got {s:?}")),
    }
}

/// `KEY=VALUE` as a TOML line `KEY = VALUE`.
fn daemon_line(s: &str) -> Result<String, String> {
    match s.split_once('=') {
        Some((k, v)) if !k.trim().is_empty() && !v.trim().is_empty() => {
            Ok(format!("{} = {}", k.trim(), v.trim()))
        }
        _ => Err(format!("expected KEY=VALUE, got {s:?}")),
    }
}

impl Opts {
    /// The `[daemon]` lines: `--spin-us`, `--cpu-dma-latency-us`, then every `--daemon-set`.
    fn daemon_lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        if let Some(v) = self.spin_us {
            lines.push(format!("spin_us = {v:?}"));
        }
        if let Some(v) = self.cpu_dma_latency_us {
            lines.push(format!("cpu_dma_latency_us = {v}"));
        }
        lines.extend(self.daemon_set.iter().cloned());
        lines
    }
}

fn main() -> ExitCode {
    let o = Opts::parse();
    let result = match &o.forwarder {
        Some(prefix) => forwarder(prefix, o.baseline_every, o.pin_ingest),
        None => run(&o),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("daemon_latency: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(o: &Opts) -> Result<(), Box<dyn Error>> {
    let sensors = usize::try_from(o.sensors)?;
    let daemon_set = o.daemon_lines();
    let n_blocks = (o.seconds * o.speed * o.rate / FRAMES as f64) as u64;
    if n_blocks == 0 {
        return Err(format!(
            "--seconds {} × --speed {} × --rate {} Hz is less than one block of {FRAMES} frames",
            o.seconds, o.speed, o.rate
        )
        .into());
    }
    let root = robodiag_testkit::repo_root();
    let (bundle, which): (PathBuf, &str) =
        match o.bundle.clone().unwrap_or(root.join("models/default")) {
            b if o.bundle.is_some() => (b, "from --bundle"),
            b if b.join("bundle.json").is_file() => (b, "models/default"),
            _ => (
                robodiag_testkit::test_bundle!("daemon-bench"),
                "engine test bundle (statistics, 256/128)",
            ),
        };
    let prefix = format!("rdbench-{}/", std::process::id());
    let err_path = std::env::temp_dir().join(format!("robodiag-bench-{}.err", std::process::id()));
    let config_path =
        std::env::temp_dir().join(format!("robodiag-bench-{}.toml", std::process::id()));
    // With `--baseline`: the forwarder instead of the daemon, and the bench holds the PM QoS request.
    let _latency_request = match (o.baseline, o.cpu_dma_latency_us) {
        (true, Some(us)) => Some(robodiag_edge_daemon::daemon::CpuLatencyRequest::new(us)?),
        _ => None,
    };
    let mut cmd;
    if o.baseline {
        cmd = Command::new(std::env::current_exe()?);
        cmd.args([
            "--forwarder",
            &prefix,
            "--baseline-every",
            &o.baseline_every.to_string(),
        ]);
        if let Some(cpu) = o.pin_ingest {
            cmd.args(["--pin-ingest", &cpu.to_string()]);
        }
    } else {
        let bin = robodiag_testkit::robodiag_bin();
        if !bin.is_file() {
            return Err(format!(
                "{} is not built: run `cargo build --release -p robodiag-cli` first (or set ROBODIAG_BIN)",
                bin.display()
            )
            .into());
        }
        cmd = Command::new(bin);
        cmd.args([
            "daemon",
            "--prefix",
            &prefix,
            "--health-period",
            "1",
            "--bundle",
        ])
        .arg(&bundle);
        if o.pin_ingest.is_some() || o.pin_worker.is_some() || !daemon_set.is_empty() {
            let mut text = String::from("[default_sensor]\nbundle = \".\"\n[daemon]\n");
            for (key, cpu) in [("cpu_ingest", o.pin_ingest), ("cpu_worker", o.pin_worker)] {
                if let Some(c) = cpu {
                    text.push_str(&format!("{key} = {c}\n"));
                }
            }
            for line in &daemon_set {
                text.push_str(line);
                text.push('\n');
            }
            std::fs::write(&config_path, text)
                .map_err(|e| format!("{}: {e}", config_path.display()))?;
            cmd.arg("--config").arg(&config_path);
        }
    }
    if let Some(cpu) = o.pin_publisher {
        robodiag_edge_daemon::daemon::pin_current_thread(cpu)
            .map_err(|e| format!("--pin-publisher {cpu}: {e}"))?;
    }
    let mut daemon = cmd
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err_path)?)
        .spawn()
        .map_err(|e| format!("cannot start {cmd:?}: {e}"))?;
    let t = ShmTransport::new("robodiag-bench");
    let mut publ =
        t.publisher::<SampleBlock>(&ServiceNames::with_prefix(&prefix).samples, OnFull::Discard)?;
    let deadline = Instant::now() + Duration::from_secs(30);
    while publ.subscribers() == 0 {
        let exited = daemon.try_wait()?;
        if exited.is_some() || Instant::now() > deadline {
            let _ = daemon.kill();
            let status = daemon.wait()?;
            let log = std::fs::read_to_string(&err_path).unwrap_or_default();
            return Err(format!(
                "the daemon never subscribed ({status}); its stderr:\n{}",
                log.trim()
            )
            .into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // The subscriber is registered; give iceoryx2 a moment to connect our publisher to it, or the first
    // round of blocks reaches nobody (counted as undelivered).
    std::thread::sleep(Duration::from_millis(200));
    let mut health = (!o.baseline).then(|| {
        t.subscriber::<Health>(&ServiceNames::with_prefix(&prefix).health)
            .unwrap()
    });
    // RSS from the health reports (read every 32 blocks, so a short run sees some): the first one after
    // 10 % of the run (warm-up: sensors registered, ring and shared-memory pages touched once) and the
    // last one.
    let mut rss_warm: Option<(f64, u64)> = None;
    // The daemon's RSS split (anonymous = heap and stacks; shmem = the iceoryx2 segments it maps).
    let rss_split = |pid: u32| {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let kb = |key: &str| {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        format!(
            "anon {:.1} MiB, file {:.1} MiB, shmem {:.1} MiB",
            kb("RssAnon:") / 1024.0,
            kb("RssFile:") / 1024.0,
            kb("RssShmem:") / 1024.0
        )
    };
    let mut split_warm = String::new();
    let mut rss_last = 0u64;
    let signal = robodiag_testkit::signal(FRAMES * 4096, 11);
    let names: Vec<String> = (0..sensors).map(|i| format!("bench{i:03}")).collect();
    let block_ns = FRAMES as f64 * 1e9 / o.rate;
    // Each block's send stamp, by sensor and sequence number, for the verdict subscriber.
    let sent: Arc<Vec<AtomicU64>> = Arc::new(
        (0..sensors * n_blocks as usize)
            .map(|_| AtomicU64::new(0))
            .collect(),
    );
    let rx_stop = Arc::new(AtomicBool::new(false));
    let (rx_ready_tx, rx_ready) = std::sync::mpsc::channel::<()>();
    let rx = {
        let (sent, stop) = (sent.clone(), rx_stop.clone());
        let service = ServiceNames::with_prefix(&prefix).verdicts;
        let pin = o.pin_subscriber;
        std::thread::spawn(move || {
            receive_verdicts(&service, pin, &sent, n_blocks, block_ns, &stop, rx_ready_tx)
        })
    };
    rx_ready
        .recv()
        .expect("the verdict subscriber failed to start");
    let start = Instant::now();
    let mut seq = 0u64;
    // The bench's own publish call (loan, fill, send, notify), per block, and the part of it after the
    // stamp (`send` + `notify`: inside the latency).
    let mut publish_ns: Vec<u64> = Vec::with_capacity((n_blocks as usize) * sensors);
    let mut send_ns: Vec<u64> = Vec::with_capacity((n_blocks as usize) * sensors);
    while seq < n_blocks {
        let due = start + Duration::from_secs_f64(seq as f64 * block_ns / 1e9 / o.speed);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let off = (seq as usize * FRAMES) % (signal.len() - FRAMES);
        for (k, name) in names.iter().enumerate() {
            let off = (off + k * 97) % (signal.len() - FRAMES);
            let t_publish = Instant::now();
            let slot = &sent[k * n_blocks as usize + seq as usize];
            let mut stamp = 0;
            publ.publish(&mut |b: &mut SampleBlock| {
                b.set_header(name, 1, o.rate, seq, (seq as f64 * block_ns) as u64)
                    .unwrap();
                b.samples_mut(FRAMES)
                    .unwrap()
                    .copy_from_slice(&signal[off..off + FRAMES]);
                stamp = wall_ns();
                slot.store(stamp, Ordering::Release);
                b.t_sent_ns = stamp;
            })
            .unwrap();
            send_ns.push(wall_ns().saturating_sub(stamp));
            publish_ns.push(t_publish.elapsed().as_nanos() as u64);
        }
        seq += 1;
        if let Some(health) = health.as_mut().filter(|_| seq.is_multiple_of(32)) {
            let _ = health.wait(Duration::ZERO);
            let elapsed = start.elapsed().as_secs_f64();
            while health
                .receive(&mut |h: &Health| {
                    rss_last = h.rss_bytes;
                    if rss_warm.is_none() && elapsed > 0.1 * o.seconds {
                        rss_warm = Some((elapsed, h.rss_bytes));
                        split_warm = rss_split(daemon.id());
                    }
                })
                .unwrap()
            {}
        }
    }
    let publish_s = start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(500));
    rx_stop.store(true, Ordering::Release);
    let mut r = rx.join().expect("the verdict subscriber panicked");
    let mut hop = r.hop();
    if o.baseline {
        // The forwarder leaves when our sample publisher does.
        drop(publ);
        let deadline = Instant::now() + Duration::from_secs(5);
        let status = loop {
            match daemon.try_wait().unwrap() {
                Some(s) => break s,
                None if Instant::now() > deadline => {
                    let _ = daemon.kill();
                    break daemon.wait().unwrap();
                }
                None => std::thread::sleep(Duration::from_millis(20)),
            }
        };
        let log = std::fs::read_to_string(&err_path).unwrap_or_default();
        let _ = std::fs::remove_file(&err_path);
        println!(
            "daemon_latency --baseline: a bare forwarder (one verdict per {} blocks, no ring, no worker, no compute); \
             {} sensors × {} Hz × speed {} for {:.1} s; {} blocks sent; forwarder exit {status}{}",
            o.baseline_every,
            o.sensors,
            o.rate,
            o.speed,
            publish_s,
            seq * o.sensors,
            if log.trim().is_empty() {
                String::new()
            } else {
                format!("; its stderr: {}", log.trim())
            }
        );
        println!(
            "  END TO END at the subscriber (send → verdict received) µs: {} (n {}, {} verdicts not matched to a block)",
            quantiles(&mut r.e2e),
            r.e2e.len(),
            r.unmatched
        );
        println!(
            "    the forwarder's view (send → verdict about to be published: sensor → forwarder wake-up) µs: {}",
            quantiles(&mut r.view)
        );
        println!(
            "    the forwarder → subscriber hop (verdict publish + the subscriber's wake-up) µs: {}",
            quantiles(&mut hop)
        );
        println!(
            "  the bench's send + notify after the stamp µs: {}; scheduling {}; pinning: forwarder {:?} publisher {:?} \
             subscriber {:?}; cpu_dma_latency_us {:?}; load average at the end {}",
            quantiles(&mut send_ns),
            policy_name(),
            o.pin_ingest,
            o.pin_publisher,
            o.pin_subscriber,
            o.cpu_dma_latency_us,
            load_average()
        );
        return Ok(());
    }
    let (mut e2e, mut e2e_excess, unmatched) = (r.e2e, r.excess, r.unmatched);
    let split_end = rss_split(daemon.id());
    // SAFETY: kill(2) on the child we spawned.
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    let status = daemon.wait().unwrap();
    let log = std::fs::read_to_string(&err_path).unwrap_or_default();
    let _ = std::fs::remove_file(&err_path);
    let _ = std::fs::remove_file(&config_path);
    let line = log
        .lines()
        .find_map(|l| l.strip_prefix("robodiag daemon: final health "))
        .unwrap_or_else(|| panic!("no final health ({status:?}):\n{log}"));
    let h: serde_json::Value = serde_json::from_str(line).unwrap();
    let tot = &h["total"];
    let offered = o.sensors as f64 * o.rate * o.speed;
    println!(
        "daemon_latency: bundle {which}; {} sensors × {} Hz × speed {} = {:.0} samples/s offered for {:.1} s \
         ({} blocks sent, {} undelivered at the shm level)",
        o.sensors,
        o.rate,
        o.speed,
        offered,
        publish_s,
        seq * o.sensors,
        publ.undelivered()
    );
    println!(
        "  received {} blocks, {} windows, {} verdicts; sequence gaps {}; overruns {} ({} frames dropped); ring max fill {} of {}",
        tot["blocks"],
        tot["windows"],
        tot["verdicts"],
        tot["gaps"],
        tot["overruns"],
        tot["dropped_frames"],
        h["ring_max_fill"],
        h["ring_capacity"]
    );
    println!(
        "  END TO END at the subscriber (send → verdict received) µs: latency {}; excess over compute {} \
         (n {}, {} verdicts not matched to a block)",
        quantiles(&mut e2e),
        quantiles(&mut e2e_excess),
        e2e.len(),
        unmatched
    );
    println!(
        "    of it the daemon → subscriber hop (verdict publish + the subscriber's wake-up) µs: {}",
        quantiles(&mut hop)
    );
    println!(
        "  the daemon's view (send → verdict about to be published): latency µs p50 {} p99 {} max {}; compute per verdict-producing block µs p50 {} p99 {} max {}",
        tot["latency_us"]["p50"],
        tot["latency_us"]["p99"],
        tot["latency_us"]["max"],
        tot["compute_us"]["p50"],
        tot["compute_us"]["p99"],
        tot["compute_us"]["max"]
    );
    match log
        .lines()
        .find_map(|l| l.strip_prefix("robodiag daemon: latency breakdown "))
        .and_then(|l| serde_json::from_str::<serde_json::Value>(l).ok())
    {
        Some(b) => {
            let q = |k: &str| {
                let v = &b[k];
                format!(
                    "p50 {} p99 {} max {} (n {})",
                    v["p50"], v["p99"], v["max"], v["n"]
                )
            };
            println!("  excess over compute per verdict µs {}", q("excess_us"));
            println!(
                "    of it, for the block that completed the window: send → ingest {}; hand-off {}",
                q("verdict_wake_us"),
                q("verdict_handoff_us")
            );
            println!(
                "  per block µs: send → ingest (event wake-up) {}, of it the ingest's wait returned → has the block {}; \
                 ingest → worker (hand-off) {}",
                q("wake_us"),
                q("ingest_us"),
                q("handoff_us")
            );
            println!(
                "  per verdict µs: the daemon's fill + publish call {}",
                q("publish_us")
            );
            let sp = &b["spin"];
            println!(
                "  worker spins before expected blocks: {} ({} ended with the block), {} ms in all",
                sp["spins"], sp["hits"], sp["spent_ms"]
            );
        }
        None => println!("  (no latency breakdown in the daemon's log)"),
    }
    publish_ns.sort_unstable();
    let pq = |q: f64| {
        publish_ns
            .get(((q * publish_ns.len() as f64).ceil() as usize).saturating_sub(1))
            .map_or(0.0, |&v| v as f64 / 1e3)
    };
    println!(
        "  the bench's publish call per block µs p50 {:.1} p99 {:.1} max {:.1}; of it send + notify after the stamp {}",
        pq(0.5),
        pq(0.99),
        pq(1.0),
        quantiles(&mut send_ns)
    );
    println!(
        "  scheduling (bench and daemon) {}; pinning: ingest {:?} worker {:?} publisher {:?} subscriber {:?}; \
         [daemon] {:?}; load average at the end {}",
        policy_name(),
        o.pin_ingest,
        o.pin_worker,
        o.pin_publisher,
        o.pin_subscriber,
        daemon_set,
        load_average()
    );
    println!("  RSS split after warm-up: {split_warm}; at the end: {split_end}");
    let (warm_s, warm) = rss_warm.unwrap_or((0.0, 0));
    println!(
        "  RSS at start {:.1} MiB, after warm-up ({warm_s:.0} s) {:.1} MiB, last report during the run {:.1} MiB, \
         at exit {:.1} MiB; daemon exit {status}",
        h["rss_start_bytes"].as_f64().unwrap_or(0.0) / 1048576.0,
        warm as f64 / 1048576.0,
        rss_last as f64 / 1048576.0,
        h["rss_bytes"].as_f64().unwrap_or(0.0) / 1048576.0
    );
    Ok(())
}

/// This thread's scheduling policy and priority, e.g. `SCHED_FIFO 50`.
fn policy_name() -> String {
    // SAFETY: plain queries of this thread's scheduling policy and priority into a zeroed sched_param.
    let (policy, prio) = unsafe {
        let mut p: libc::sched_param = std::mem::zeroed();
        libc::sched_getparam(0, &mut p);
        (libc::sched_getscheduler(0), p.sched_priority)
    };
    match policy {
        libc::SCHED_FIFO => format!("SCHED_FIFO {prio}"),
        libc::SCHED_RR => format!("SCHED_RR {prio}"),
        _ => "SCHED_OTHER".to_owned(),
    }
}

/// The 1, 5 and 15 minute load averages.
fn load_average() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    load.split_whitespace()
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The `--baseline` forwarder (a child process): sleeps in the sample listener like the daemon's ingest
/// and, for every `every` th block of a sensor, publishes a verdict at once from the same thread
/// (`latency_ns` stamped just before the publish, as the daemon does; `compute_ns` 0). Leaves when the
/// bench's sample publisher does.
fn forwarder(prefix: &str, every: u64, pin: Option<usize>) -> Result<(), Box<dyn Error>> {
    if let Some(cpu) = pin {
        robodiag_edge_daemon::daemon::pin_current_thread(cpu)
            .map_err(|e| format!("forwarder pinning to CPU {cpu}: {e}"))?;
    }
    let names = ServiceNames::with_prefix(prefix);
    let t = ShmTransport::new("robodiag-bench-forwarder");
    let mut sub = t.subscriber::<SampleBlock>(&names.samples)?;
    let mut vpub = t.publisher::<WireVerdict>(&names.verdicts, OnFull::Discard)?;
    let mut count = 0u64;
    let mut seen_publisher = false;
    loop {
        let woke = sub.wait(Duration::from_millis(100))?;
        if seen_publisher && (woke.publishers_left > 0 || woke.publishers_died > 0) {
            return Ok(());
        }
        while sub.receive(&mut |b: &SampleBlock| {
            seen_publisher = true;
            if !(b.sequence + 1).is_multiple_of(every) {
                return;
            }
            let t_end =
                b.t_first_ns + ((b.n_frames.max(1) - 1) as f64 * 1e9 / b.sample_rate_hz) as u64;
            let latency = wall_ns().saturating_sub(b.t_sent_ns);
            count += 1;
            let sent = vpub.publish(&mut |v: &mut WireVerdict| {
                v.sensor = b.sensor;
                v.t_end_ns = t_end;
                v.window = b.sequence / every;
                v.sequence = count;
                v.latency_ns = latency;
                v.compute_ns = 0;
            });
            if let Err(e) = sent {
                eprintln!("daemon_latency forwarder: publishing a verdict: {e}");
            }
        })? {}
    }
}

/// `p50 … p99 … max …` in µs of nanosecond values (sorts them).
fn quantiles(v: &mut [u64]) -> String {
    v.sort_unstable();
    let q = |q: f64| {
        v.get(((q * v.len() as f64).ceil() as usize).saturating_sub(1))
            .map_or(0.0, |&x| x as f64 / 1e3)
    };
    format!("p50 {:.1} p99 {:.1} max {:.1}", q(0.5), q(0.99), q(1.0))
}

/// What the verdict subscriber measured, ns per verdict (see [`receive_verdicts`]).
struct Received {
    /// End to end: the block's send → this subscriber has the verdict.
    e2e: Vec<u64>,
    /// `e2e` − the engine's compute time for the block.
    excess: Vec<u64>,
    /// The publisher's own latency (send → verdict about to be published).
    view: Vec<u64>,
    /// Verdicts that could not be paired with a block.
    unmatched: u64,
}

impl Received {
    /// `e2e` − `view` per verdict: the verdict's publish and the subscriber's wake-up.
    fn hop(&self) -> Vec<u64> {
        self.e2e
            .iter()
            .zip(&self.view)
            .map(|(e, v)| e - v)
            .collect()
    }
}

/// The verdict subscriber: sleeps in the listener until the daemon notifies, takes every verdict as it
/// comes and pairs it with the send stamp of the block that completed its window (the block holding
/// `t_end_ns`). A verdict whose pairing disagrees with the publisher's own latency counts as unmatched.
fn receive_verdicts(
    service: &str,
    pin: Option<usize>,
    sent: &[AtomicU64],
    n_blocks: u64,
    block_ns: f64,
    stop: &AtomicBool,
    ready: std::sync::mpsc::Sender<()>,
) -> Received {
    if let Some(cpu) = pin {
        robodiag_edge_daemon::daemon::pin_current_thread(cpu).expect("--pin-subscriber");
    }
    let t = ShmTransport::new("robodiag-bench");
    let mut sub = t.subscriber::<WireVerdict>(service).unwrap();
    let _ = ready.send(());
    let t_first = |seq: u64| (seq as f64 * block_ns) as u64;
    let mut r = Received {
        e2e: Vec::with_capacity(sent.len()),
        excess: Vec::with_capacity(sent.len()),
        view: Vec::with_capacity(sent.len()),
        unmatched: 0,
    };
    loop {
        let stopping = stop.load(Ordering::Acquire);
        sub.wait(Duration::from_millis(20)).unwrap();
        while sub
            .receive(&mut |v: &WireVerdict| {
                let now = wall_ns();
                let sensor = wire::decode_name(&v.sensor)
                    .ok()
                    .and_then(|n| n.strip_prefix("bench")?.parse::<u64>().ok());
                let mut seq = (v.t_end_ns as f64 / block_ns) as u64;
                while seq > 0 && t_first(seq) > v.t_end_ns {
                    seq -= 1;
                }
                while t_first(seq + 1) <= v.t_end_ns {
                    seq += 1;
                }
                let stamp = match sensor {
                    Some(k) if seq < n_blocks => sent
                        .get((k * n_blocks + seq) as usize)
                        .map_or(0, |s| s.load(Ordering::Acquire)),
                    _ => 0,
                };
                // The pairing must agree with the daemon's own latency (it stops just before publishing).
                let lat = now.saturating_sub(stamp);
                if stamp == 0 || lat < v.latency_ns || lat > v.latency_ns + 10_000_000 {
                    r.unmatched += 1;
                    return;
                }
                r.e2e.push(lat);
                r.excess.push(lat.saturating_sub(v.compute_ns));
                r.view.push(v.latency_ns);
            })
            .unwrap()
        {}
        if stopping {
            return r;
        }
    }
}
