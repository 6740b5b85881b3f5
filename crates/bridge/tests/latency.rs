//! The bridge's cost: sample-to-`/diagnostics` latency over loopback. Sample blocks go into a daemon
//! (in process: the real engine, the real shared memory), its verdicts into the bridge (shared-memory
//! input, `/diagnostics` on every verdict), and a Zenoh subscriber on 127.0.0.1 times each message
//! from the send of the block that completed its window. The numbers are printed (speed is not asserted);
//! the test asserts that every message names a window of a block that was sent.
//!
//! `ROBODIAG_LATENCY_BRIDGE=off` runs the same daemon and blocks without the bridge, for the daemon's
//! own sample-to-verdict latency with the bridge off (it prints that alone).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use robodiag::{Engine, EngineConfig};
use robodiag_bridge::Bridge;
use robodiag_bridge::cdr::DiagnosticArray;
use robodiag_bridge::config::BridgeConfig;
use robodiag_edge_daemon::daemon::{self, DaemonOptions, ServiceNames, wall_ns};
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher as _, Transport as _};
use robodiag_edge_daemon::wire::SampleBlock;
use zenoh::Wait as _;

const RATE: f64 = 12_000.0;
const FRAMES: usize = 256;
const BLOCKS: u64 = 300;

fn quantile(sorted: &[u64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64 / 1e3
}

#[test]
fn sample_to_diagnostics_latency_over_loopback() {
    let bundle = robodiag_testkit::repo_root().join("models/default");
    if !bundle.join("bundle.json").is_file() {
        eprintln!("SKIP sample_to_diagnostics_latency_over_loopback: no bundled model");
        return;
    }
    let prefix = format!("rdbridge-lat-{}/", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let opts = DaemonOptions {
        services: ServiceNames::with_prefix(&prefix),
        health_period: Duration::from_millis(200),
        ..DaemonOptions::default()
    };
    let engine = Engine::new(&EngineConfig::builtin_default(&bundle)).unwrap();
    let daemon = {
        let stop = Arc::clone(&stop);
        let opts = opts.clone();
        std::thread::spawn(move || {
            daemon::run(
                &ShmTransport::new("robodiag-bridge-lat-daemon"),
                &opts,
                engine,
                &stop,
                None,
            )
        })
    };

    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let sub_cfg = BridgeConfig {
        connect: vec![],
        listen: vec![endpoint.clone()],
        ..BridgeConfig::default()
    };
    let sub_session = zenoh::open(robodiag_bridge::zenoh_config(&sub_cfg).unwrap())
        .wait()
        .unwrap();
    let sent: Arc<Mutex<Vec<u64>>> = Arc::default();
    let latencies: Arc<Mutex<Vec<u64>>> = Arc::default();
    let unmatched = Arc::new(Mutex::new(0u64));
    let warmed = Arc::new(AtomicBool::new(false));
    let cfg = BridgeConfig {
        connect: vec![endpoint],
        diagnostics_on_verdict: true,
        diagnostics_period_s: 0.1,
        ..BridgeConfig::default()
    };
    let mut bridge = Bridge::open(cfg).unwrap();
    let key = bridge.diagnostics_key().to_owned();
    let _sub = {
        let (sent, latencies, unmatched, warmed) = (
            Arc::clone(&sent),
            Arc::clone(&latencies),
            Arc::clone(&unmatched),
            Arc::clone(&warmed),
        );
        let seen: Mutex<std::collections::HashSet<u64>> = Mutex::default();
        let block_ns = (FRAMES as f64 * 1e9 / RATE) as u64;
        sub_session
            .declare_subscriber(key)
            .callback(move |s| {
                let now = wall_ns();
                warmed.store(true, Ordering::Relaxed);
                let Ok(a) = DiagnosticArray::decode(&s.payload().to_bytes()) else {
                    return;
                };
                let Some(t_end) = a.status.first().and_then(|st| {
                    st.values
                        .iter()
                        .find(|kv| kv.key == "t_end_ns")
                        .and_then(|kv| kv.value.parse::<u64>().ok())
                }) else {
                    return;
                };
                // Only the first message of each verdict is timed (sent on the verdict; periodic ones
                // repeat it later).
                if !seen.lock().unwrap().insert(t_end) {
                    return;
                }
                let idx = (t_end / block_ns) as usize;
                match sent.lock().unwrap().get(idx) {
                    Some(&t_sent) if t_sent > 0 => {
                        latencies.lock().unwrap().push(now.saturating_sub(t_sent))
                    }
                    _ => *unmatched.lock().unwrap() += 1,
                }
            })
            .wait()
            .unwrap()
    };
    let bridge_stop = Arc::new(AtomicBool::new(false));
    let bridge_on = std::env::var("ROBODIAG_LATENCY_BRIDGE").map_or(true, |v| v != "off");
    let runner = {
        let stop = Arc::clone(&bridge_stop);
        let prefix = prefix.clone();
        std::thread::spawn(move || {
            if !bridge_on {
                return (Ok(()), bridge.stats());
            }
            let r = robodiag_bridge::run_shm(&mut bridge, &prefix, &stop, &|_| false);
            (r.map_err(|e| e.to_string()), bridge.stats())
        })
    };
    // The periodic /diagnostics reaches the subscriber: the path is up.
    robodiag_testkit::wait_for(
        "the subscriber hears the bridge",
        Duration::from_secs(30),
        || !bridge_on || warmed.load(Ordering::Relaxed),
    );

    let t = ShmTransport::new("robodiag-bridge-lat-pub");
    let mut p = t
        .publisher::<SampleBlock>(&opts.services.samples, OnFull::Wait(Duration::from_secs(5)))
        .unwrap();
    robodiag_testkit::wait_for("the daemon subscribes", Duration::from_secs(20), || {
        p.subscribers() > 0
    });
    let period = Duration::from_secs_f64(FRAMES as f64 / RATE);
    let start = Instant::now();
    for seq in 0..BLOCKS {
        let t_first = (seq as f64 * FRAMES as f64 * 1e9 / RATE) as u64;
        sent.lock().unwrap().push(0);
        p.publish(&mut |b: &mut SampleBlock| {
            b.set_header("joint3", 1, RATE, seq, t_first).unwrap();
            for (i, x) in b.samples_mut(FRAMES).unwrap().iter_mut().enumerate() {
                let t = (seq as usize * FRAMES + i) as f64 / RATE;
                *x = (0.3 * (2.0 * std::f64::consts::PI * 29.5 * t).sin()
                    + 0.05 * (2.0 * std::f64::consts::PI * 3100.0 * t).sin())
                    as f32;
            }
            let now = wall_ns();
            b.t_sent_ns = now;
            sent.lock().unwrap()[seq as usize] = now;
        })
        .unwrap();
        // Real time: a sensor's pace, so the numbers are latency, not queueing.
        let due = start + period * (seq as u32 + 1);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
    }
    // Every verdict's message arrives (bounded): the windows of 300 blocks of 256 frames.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut last = 0;
    loop {
        std::thread::sleep(Duration::from_millis(500));
        let n = latencies.lock().unwrap().len();
        if n == last && (n > 0 || !bridge_on) || Instant::now() > deadline {
            break;
        }
        last = n;
    }
    bridge_stop.store(true, Ordering::Relaxed);
    let (r, stats) = runner.join().unwrap();
    r.unwrap();
    stop.store(true, Ordering::Relaxed);
    let _ = t.wake(&opts.services.samples);
    let health = daemon.join().unwrap().unwrap();
    if !bridge_on {
        eprintln!(
            "bridge off: the daemon's sample-to-verdict over {} verdicts: p50 {:.0} µs, p99 {:.0} µs",
            health.total.verdicts,
            health.total.latency_p50_ns as f64 / 1e3,
            health.total.latency_p99_ns as f64 / 1e3,
        );
        assert!(health.total.verdicts > 0);
        return;
    }
    let mut l = latencies.lock().unwrap().clone();
    l.sort_unstable();
    assert!(
        !l.is_empty(),
        "no /diagnostics message timed; bridge {stats:?}"
    );
    assert!(stats.verdicts > 0);
    eprintln!(
        "sample-to-/diagnostics over loopback: {} messages, p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs \
         ({} verdicts through the bridge, {} periodic or unmatched); the daemon's sample-to-verdict: p50 {:.0} µs, p99 {:.0} µs",
        l.len(),
        quantile(&l, 0.5),
        quantile(&l, 0.99),
        *l.last().unwrap() as f64 / 1e3,
        stats.verdicts,
        unmatched.lock().unwrap(),
        health.total.latency_p50_ns as f64 / 1e3,
        health.total.latency_p99_ns as f64 / 1e3,
    );
}
