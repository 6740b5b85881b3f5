//! The daemon as a separate process, through real shared memory, with the stand-in engine
//! (`--fake-engine N`: one verdict per N frames), so these run without a model bundle: SIGTERM gives a
//! final health and exit 0; a publisher killed with SIGKILL and restarted; NaN blocks, gaps and a rate
//! change; a stalled verdict subscriber. Every wait is bounded (watchdog); no test asserts a run time.

use std::io::Read as _;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use robodiag_edge_daemon::daemon::ServiceNames;
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Subscriber, Transport};
use robodiag_edge_daemon::wire::{self, SampleBlock};

const BIN: &str = env!("CARGO_BIN_EXE_robodiag");

fn unique(tag: &str) -> String {
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "rdproc-{}-{}-{tag}/",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("robodiag-daemon-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A running daemon; killed on drop if the test did not stop it.
struct Daemon {
    child: Option<Child>,
    stderr: PathBuf,
}

impl Daemon {
    fn start(prefix: &str, fake_window: usize, extra: &[&str]) -> Self {
        let stderr = tmp(&format!("{}.err", prefix.replace('/', "_")));
        let child = Command::new(BIN)
            .args([
                "daemon",
                "--fake-engine",
                &fake_window.to_string(),
                "--prefix",
                prefix,
            ])
            .args(["--health-period", "0.2"])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .unwrap();
        let d = Daemon {
            child: Some(child),
            stderr,
        };
        d.wait_for_log("listening on", 20);
        d
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    fn wait_for_log(&self, needle: &str, secs: u64) {
        let deadline = Instant::now() + Duration::from_secs(secs);
        while !self.log().contains(needle) {
            assert!(
                Instant::now() < deadline,
                "watchdog: no {needle:?} in the daemon's log:\n{}",
                self.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn pid(&self) -> i32 {
        self.child.as_ref().unwrap().id() as i32
    }

    /// SIGTERM, wait (bounded) for the exit; returns the exit status and the final health JSON.
    fn stop(mut self) -> (std::process::ExitStatus, serde_json::Value) {
        signal(self.pid(), libc::SIGTERM);
        let mut child = self.child.take().unwrap();
        let status = wait_bounded(&mut child, 30);
        let log = self.log();
        let line = log
            .lines()
            .find_map(|l| l.strip_prefix("robodiag daemon: final health "))
            .unwrap_or_else(|| panic!("no final health in the daemon's log:\n{log}"));
        (status, serde_json::from_str(line).unwrap())
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn signal(pid: i32, sig: i32) {
    // SAFETY: kill(2) with a pid this test spawned and a valid signal number; no memory is involved.
    let rc = unsafe { libc::kill(pid, sig) };
    assert_eq!(rc, 0, "kill({pid}, {sig})");
}

fn wait_bounded(child: &mut Child, secs: u64) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!(
                "watchdog: process {} did not exit within {secs} s",
                child.id()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn write_npy(path: &PathBuf, samples: &[f32]) {
    robodiag_io::npy::NpyArray {
        shape: vec![samples.len()],
        data: robodiag_io::npy::NpyData::F32(samples.to_vec()),
    }
    .write(path)
    .unwrap();
}

fn publisher(prefix: &str) -> <ShmTransport as Transport>::Publisher<SampleBlock> {
    let t = ShmTransport::new("robodiag-test-pub");
    let p = t
        .publisher::<SampleBlock>(
            &ServiceNames::with_prefix(prefix).samples,
            OnFull::Wait(Duration::from_secs(5)),
        )
        .unwrap();
    robodiag_testkit::wait_for("the daemon subscribes", Duration::from_secs(20), || {
        p.subscribers() > 0
    });
    p
}

/// The daemon's health reports, read until one satisfies `done` (returned) or the watchdog fires
/// (`secs`, generous: a loaded machine may deschedule the daemon for a while).
struct HealthWatch(<ShmTransport as Transport>::Subscriber<wire::Health>);

impl HealthWatch {
    fn new(prefix: &str) -> Self {
        let t = ShmTransport::new("robodiag-test-health");
        HealthWatch(
            t.subscriber::<wire::Health>(&ServiceNames::with_prefix(prefix).health)
                .unwrap(),
        )
    }

    fn until(
        &mut self,
        secs: u64,
        what: &str,
        done: impl Fn(&wire::Health) -> bool,
    ) -> wire::Health {
        let deadline = Instant::now() + Duration::from_secs(secs);
        let mut last: Option<wire::Health> = None;
        loop {
            if let Some(h) = last.filter(|h| done(h)) {
                return h;
            }
            assert!(
                Instant::now() < deadline,
                "watchdog: no health report with {what} within {secs} s; the last: {}",
                last.map_or_else(
                    || "none".to_owned(),
                    |h| {
                        let mut s = String::new();
                        h.write_json(&mut s);
                        s
                    }
                )
            );
            self.0.wait(Duration::from_millis(200)).unwrap();
            while self
                .0
                .receive(&mut |h: &wire::Health| last = Some(*h))
                .unwrap()
            {}
        }
    }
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
    let prefix = unique("term");
    let d = Daemon::start(&prefix, 100, &[]);
    let mut health = HealthWatch::new(&prefix);
    let mut p = publisher(&prefix);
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
    let prefix = unique("faults");
    let d = Daemon::start(&prefix, 100, &[]);
    let mut health = HealthWatch::new(&prefix);
    let mut p = publisher(&prefix);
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
    let prefix = unique("stall");
    let names = ServiceNames::with_prefix(&prefix);
    let d = Daemon::start(&prefix, 10, &[]);
    let t = ShmTransport::new("robodiag-test-stalled");
    // Subscribes and never reads.
    let _stalled = t.subscriber::<wire::WireVerdict>(&names.verdicts).unwrap();
    let n: u64 = 600; // more than a subscriber buffer (256)
    let out = tmp(&format!("{}.jsonl", prefix.replace('/', "_")));
    let mut listener = Command::new(BIN)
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
    let mut p = publisher(&prefix);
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
    let prefix = unique("kill");
    let d = Daemon::start(&prefix, 1000, &[]);
    let npy = tmp(&format!("{}.npy", prefix.replace('/', "_")));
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
    let mut first = Command::new(BIN)
        .args(args)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for some verdicts to have been computed, then SIGKILL the publisher.
    let mut health = HealthWatch::new(&prefix);
    let wait_verdicts = |health: &mut HealthWatch, at_least: u64| {
        health
            .until(30, &format!("{at_least} verdicts"), |h| {
                h.total.verdicts >= at_least
            })
            .total
            .verdicts
    };
    wait_verdicts(&mut health, 3);
    signal(first.id() as i32, libc::SIGKILL);
    let _ = first.wait();
    // The daemon notices the dead peer on its cleanup tick and says so.
    d.wait_for_log("died", 20);
    // The verdicts of the first stream (a report after the death was noticed).
    let before = wait_verdicts(&mut health, 0);
    // Restart the sensor: its sequence starts again at 0, so the daemon resets that sensor. Its 100
    // blocks of 256 frames give 25 windows of 1000 frames.
    let mut second = Command::new(BIN)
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
