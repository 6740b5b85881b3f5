//! The daemon as a separate process, through real shared memory, with the stand-in engine
//! (`--fake-engine N`: one verdict per N frames), so these run without a model bundle: SIGTERM gives a
//! final health and exit 0; a publisher killed with SIGKILL and restarted; NaN blocks, gaps and a rate
//! change; a stalled verdict subscriber. Every wait is bounded (watchdog); no test asserts a run time.

use std::io::Read as _;
use std::path::PathBuf;
use std::process::Stdio;
use std::time::{Duration, Instant};

use robodiag_edge_daemon::daemon::ServiceNames;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Transport};
use robodiag_edge_daemon::wire::{self, SampleBlock};

use crate::daemon_harness::{Daemon, HealthWatch, Scratch, publisher, signal, wait_bounded};

fn write_npy(path: &PathBuf, samples: &[f32]) {
    robodiag_io::npy::NpyArray {
        shape: vec![samples.len()],
        data: robodiag_io::npy::NpyData::F32(samples.to_vec()),
    }
    .write(path)
    .unwrap();
}

fn send(
    p: &mut impl Publisher<SampleBlock>,
    sensor: &str,
    seq: u64,
    rate: f64,
    value: f32,
    frames: usize,
) {
    let reached = p
        .publish(&mut |b: &mut SampleBlock| {
            b.set_header(sensor, 1, rate, seq, 0).unwrap();
            b.samples_mut(frames).unwrap().fill(value);
            b.t_sent_ns = robodiag_edge_daemon::daemon::wall_ns();
        })
        .unwrap();
    assert_eq!(reached, 1);
}

#[test]
fn sigterm_exits_zero_with_a_final_health_report() {
    let s = Scratch::new("term");
    let d = Daemon::start(&s, "daemon", &["--fake-engine", "100"]);
    let mut health = HealthWatch::new(&s);
    let mut p = publisher(&s);
    for seq in 0..10 {
        send(&mut p, "s", seq, 1000.0, 1.0, 100);
    }
    // Wait until the daemon has received them all (a stop drains what it has received, not what is
    // still in shared memory).
    health.until(60, "10 blocks received", |h| h.total.blocks >= 10);
    let (status, h) = d.stop();
    assert!(status.success(), "{status:?}");
    assert_eq!(h["final"], true);
    assert_eq!(h["total"]["blocks"], 10);
    assert_eq!(h["total"]["verdicts"], 10);
    assert_eq!(h["total"]["overruns"], 0);
}

#[test]
fn nan_blocks_gaps_and_a_rate_change_are_counted_and_survived() {
    let s = Scratch::new("faults");
    let d = Daemon::start(&s, "daemon", &["--fake-engine", "100"]);
    let mut health = HealthWatch::new(&s);
    let mut p = publisher(&s);
    let mut seq = 0;
    for _ in 0..3 {
        send(&mut p, "s", seq, 1000.0, 1.0, 100);
        seq += 1;
    }
    send(&mut p, "s", seq, 1000.0, f32::NAN, 100); // 100 bad samples
    seq += 1;
    seq += 5; // a gap
    send(&mut p, "s", seq, 1000.0, 1.0, 100);
    seq += 1;
    send(&mut p, "s", seq, 2000.0, 1.0, 100); // a rate change
    seq += 1;
    // A bad header (channels 0) is refused at ingest.
    p.publish(&mut |b: &mut SampleBlock| {
        b.set_header("s", 1, 1000.0, 99, 0).unwrap();
        b.samples_mut(10).unwrap();
        b.n_channels = 0;
    })
    .unwrap();
    for _ in 0..3 {
        send(&mut p, "s", seq, 2000.0, 1.0, 100);
        seq += 1;
    }
    // Wait until the daemon has taken all 10 blocks (9 good, 1 refused), then stop (it drains).
    health.until(60, "10 blocks taken", |h| {
        h.total.blocks + h.total.bad_blocks >= 10
    });
    let (status, h) = d.stop();
    assert!(status.success());
    let t = &h["total"];
    assert_eq!(t["bad_samples"], 100, "{h}");
    assert_eq!(t["gaps"], 1, "{h}");
    assert_eq!(t["rate_changes"], 1, "{h}");
    assert_eq!(t["bad_blocks"], 1, "{h}");
    // 3 + 1 + 1 + 3 good blocks, each completing a 100-frame window.
    assert_eq!(t["verdicts"], 8, "{h}");
}

#[test]
fn a_stalled_verdict_subscriber_loses_nothing_for_the_others() {
    let s = Scratch::new("stall");
    let prefix = s.prefix.clone();
    let names = ServiceNames::with_prefix(&prefix);
    let d = Daemon::start(&s, "daemon", &["--fake-engine", "10"]);
    let t = s.transport("rdtest-stalled");
    // Subscribes and never reads.
    let _stalled = t.subscriber::<wire::WireVerdict>(&names.verdicts).unwrap();
    let n: u64 = 600; // more than a subscriber buffer (256)
    let out = s.path("listen.jsonl");
    let mut listener = s
        .command()
        .args([
            "listen",
            "--prefix",
            &prefix,
            "--count",
            &n.to_string(),
            "--timeout",
            "20",
        ])
        .stdout(std::fs::File::create(&out).unwrap())
        .stderr(std::fs::File::create(out.with_extension("err")).unwrap())
        .spawn()
        .unwrap();
    // Wait until both subscribers are connected.
    let mut p = publisher(&s);
    let probe = t
        .publisher::<wire::WireVerdict>(&names.verdicts, OnFull::Discard)
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while probe.subscribers() < 2 {
        assert!(
            Instant::now() < deadline,
            "watchdog: the listener never subscribed"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(probe);
    let lines = || std::fs::read_to_string(&out).map_or(0, |t| t.lines().count() as u64);
    for seq in 0..n {
        send(&mut p, "s", seq, 1000.0, -1.0, 10);
        if seq % 100 == 99 {
            // Keep the live listener within its buffer (on a loaded machine it may be descheduled);
            // the stalled one falls behind for good.
            let deadline = Instant::now() + Duration::from_secs(30);
            while lines() <= seq {
                assert!(
                    Instant::now() < deadline,
                    "watchdog: the listener printed {} of {}",
                    lines(),
                    seq + 1
                );
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
    let status = wait_bounded(&mut listener, 60);
    let listen_err = std::fs::read_to_string(out.with_extension("err")).unwrap_or_default();
    assert!(
        status.success(),
        "listen failed: {listen_err}\ndaemon:\n{}",
        d.log()
    );
    let mut text = String::new();
    std::fs::File::open(&out)
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    let windows: Vec<u64> = text
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["window"]
                .as_u64()
                .unwrap()
        })
        .collect();
    assert_eq!(
        windows,
        (0..n).collect::<Vec<_>>(),
        "the live listener got every verdict in order"
    );
    let (status, h) = d.stop();
    assert!(status.success());
    assert_eq!(h["total"]["verdicts"], n);
    let undelivered = h["total"]["verdicts_undelivered"].as_u64().unwrap();
    assert!(
        undelivered >= n - 256,
        "the stalled subscriber's misses are counted: {h}"
    );
}

#[test]
fn a_publisher_killed_mid_stream_and_restarted() {
    let s = Scratch::new("kill");
    let prefix = s.prefix.clone();
    let d = Daemon::start(&s, "daemon", &["--fake-engine", "1000"]);
    let npy = s.path("wave.npy");
    let wave: Vec<f32> = (0..120_000).map(|i| ((i as f32) * 0.01).sin()).collect();
    write_npy(&npy, &wave);
    let args = [
        "publish",
        npy.to_str().unwrap(),
        "--fs",
        "12000",
        "--speed",
        "1",
        "--prefix",
        &prefix,
    ];
    let mut first = s
        .command()
        .args(args)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for some verdicts to have been computed, then SIGKILL the publisher.
    let mut health = HealthWatch::new(&s);
    let wait_verdicts = |health: &mut HealthWatch, at_least: u64| {
        health
            .until(30, &format!("{at_least} verdicts"), |h| {
                h.total.verdicts >= at_least
            })
            .total
            .verdicts
    };
    wait_verdicts(&mut health, 3);
    signal(first.id(), libc::SIGKILL);
    let _ = first.wait();
    // The daemon notices the dead peer on its cleanup tick and says so.
    d.wait_for_log("died", 20);
    // The verdicts of the first stream (a report after the death was noticed).
    let before = wait_verdicts(&mut health, 0);
    // Restart the sensor: its sequence starts again at 0, so the daemon resets that sensor. Its 100
    // blocks of 256 frames give 25 windows of 1000 frames.
    let mut second = s
        .command()
        .args(args)
        .args(["--max-blocks", "100"])
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    assert!(wait_bounded(&mut second, 60).success());
    wait_verdicts(&mut health, before + 20);
    let (status, h) = d.stop();
    assert!(status.success());
    let tot = &h["total"];
    assert!(tot["publishers_gone"].as_u64().unwrap() >= 1, "{h}");
    assert!(
        tot["gaps"].as_u64().unwrap() >= 1,
        "the restart's sequence jump resets the sensor: {h}"
    );
    assert_eq!(tot["overruns"], 0, "{h}");
}
