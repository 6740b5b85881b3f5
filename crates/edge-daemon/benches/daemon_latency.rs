//! Daemon bench through real shared memory (not criterion: it drives a separate daemon process for
//! seconds to minutes, so it reports its own statistics).
//!
//! It starts `robodiag daemon` (release build) on the bundled model (`models/default`) or, when there is
//! none, on the engine tests' bundle, publishes `--sensors` sensors of `--rate` Hz in 256-frame blocks,
//! paced at `--speed` × real time for `--seconds` of wall time, then stops the daemon with SIGTERM and
//! reads its final health report:
//! - sample-to-verdict latency (publisher's send of the block completing a window → verdict published)
//!   p50/p99/max, beside the engine's compute time for that block;
//! - overruns (blocks dropped because the worker fell behind) — the sustained-rate criterion;
//! - RSS at the start and the end of the run.
//!
//! ```text
//! cargo bench -p robodiag-edge-daemon --bench daemon_latency -- --sensors 1 --seconds 10
//! cargo bench -p robodiag-edge-daemon --bench daemon_latency -- --sensors 64 --seconds 10
//! cargo bench -p robodiag-edge-daemon --bench daemon_latency -- --sensors 4 --speed 10 --seconds 120
//! ```

#[path = "../../../tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use robodiag_edge_daemon::daemon::{ServiceNames, wall_ns};
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Subscriber, Transport};
use robodiag_edge_daemon::wire::{Health, SampleBlock};

const BIN: &str = env!("CARGO_BIN_EXE_robodiag");
const FRAMES: usize = 256;

struct Opts {
    sensors: usize,
    rate: f64,
    speed: f64,
    seconds: f64,
}

fn parse() -> Opts {
    let mut o = Opts {
        sensors: 1,
        rate: 12_000.0,
        speed: 1.0,
        seconds: 10.0,
    };
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        let v = args.get(i + 1).and_then(|s| s.parse::<f64>().ok());
        match (args[i].as_str(), v) {
            ("--sensors", Some(v)) => o.sensors = v as usize,
            ("--rate", Some(v)) => o.rate = v,
            ("--speed", Some(v)) => o.speed = v,
            ("--seconds", Some(v)) => o.seconds = v,
            _ => {
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    o
}

fn main() {
    let o = parse();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (bundle, which): (PathBuf, &str) = match root.join("models/default") {
        b if b.join("bundle.json").is_file() => (b, "models/default"),
        _ => (
            common::write_test_bundle("daemon-bench"),
            "engine test bundle (statistics, 256/128)",
        ),
    };
    let prefix = format!("rdbench-{}/", std::process::id());
    let err_path = std::env::temp_dir().join(format!("robodiag-bench-{}.err", std::process::id()));
    let mut daemon = Command::new(BIN)
        .args([
            "daemon",
            "--prefix",
            &prefix,
            "--health-period",
            "1",
            "--bundle",
        ])
        .arg(&bundle)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&err_path).unwrap())
        .spawn()
        .unwrap();
    let t = ShmTransport::new("robodiag-bench");
    let mut publ = t
        .publisher::<SampleBlock>(&ServiceNames::with_prefix(&prefix).samples, OnFull::Discard)
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(30);
    while publ.subscribers() == 0 {
        assert!(Instant::now() < deadline, "the daemon never subscribed");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut health = t
        .subscriber::<Health>(&ServiceNames::with_prefix(&prefix).health)
        .unwrap();
    // RSS from the health reports: the first one after 10 % of the run (warm-up: sensors registered,
    // ring and shared-memory pages touched once) and the last one.
    let mut rss_warm: Option<(f64, u64)> = None;
    let mut rss_last = 0u64;
    let signal = common::signal(FRAMES * 4096, 11);
    let names: Vec<String> = (0..o.sensors).map(|i| format!("bench{i:03}")).collect();
    let block_ns = FRAMES as f64 * 1e9 / o.rate;
    let start = Instant::now();
    let mut seq = 0u64;
    let n_blocks = (o.seconds * o.speed * o.rate / FRAMES as f64) as u64;
    while seq < n_blocks {
        let due = start + Duration::from_secs_f64(seq as f64 * block_ns / 1e9 / o.speed);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let off = (seq as usize * FRAMES) % (signal.len() - FRAMES);
        for (k, name) in names.iter().enumerate() {
            let off = (off + k * 97) % (signal.len() - FRAMES);
            publ.publish(&mut |b: &mut SampleBlock| {
                b.set_header(name, 1, o.rate, seq, (seq as f64 * block_ns) as u64)
                    .unwrap();
                b.samples_mut(FRAMES)
                    .unwrap()
                    .copy_from_slice(&signal[off..off + FRAMES]);
                b.t_sent_ns = wall_ns();
            })
            .unwrap();
        }
        seq += 1;
        if seq.is_multiple_of(256) {
            let _ = health.wait(Duration::ZERO);
            let elapsed = start.elapsed().as_secs_f64();
            while health
                .receive(&mut |h: &Health| {
                    rss_last = h.rss_bytes;
                    if rss_warm.is_none() && elapsed > 0.1 * o.seconds {
                        rss_warm = Some((elapsed, h.rss_bytes));
                    }
                })
                .unwrap()
            {}
        }
    }
    let publish_s = start.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_millis(500));
    // SAFETY: kill(2) on the child we spawned.
    unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) };
    let status = daemon.wait().unwrap();
    let log = std::fs::read_to_string(&err_path).unwrap_or_default();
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
        seq * o.sensors as u64,
        publ.undelivered()
    );
    println!(
        "  received {} blocks, {} windows, {} verdicts; overruns {} ({} frames dropped); ring max fill {} of {}",
        tot["blocks"],
        tot["windows"],
        tot["verdicts"],
        tot["overruns"],
        tot["dropped_frames"],
        h["ring_max_fill"],
        h["ring_capacity"]
    );
    println!(
        "  latency µs p50 {} p99 {} max {}; compute per verdict-producing block µs p50 {} p99 {} max {}",
        tot["latency_us"]["p50"],
        tot["latency_us"]["p99"],
        tot["latency_us"]["max"],
        tot["compute_us"]["p50"],
        tot["compute_us"]["p99"],
        tot["compute_us"]["max"]
    );
    let (warm_s, warm) = rss_warm.unwrap_or((0.0, 0));
    println!(
        "  RSS at start {:.1} MiB, after warm-up ({warm_s:.0} s) {:.1} MiB, last report during the run {:.1} MiB, \
         at exit {:.1} MiB; daemon exit {status}",
        h["rss_start_bytes"].as_f64().unwrap_or(0.0) / 1048576.0,
        warm as f64 / 1048576.0,
        rss_last as f64 / 1048576.0,
        h["rss_bytes"].as_f64().unwrap_or(0.0) / 1048576.0
    );
}
