//! The daemon's steady state allocates nothing per block or per window (STYLE.md §4): the real engine on
//! the engine tests' bundle, the ingest and worker threads, the rings, verdict and health publishing —
//! over the in-process transport, counted by a global allocator once every sensor has been seen.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use robodiag::{Engine, EngineConfig};
use robodiag_edge_daemon::daemon::{self, DaemonOptions};
use robodiag_edge_daemon::transport::inproc::InProcTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Subscriber, Transport};
use robodiag_edge_daemon::wire::{self, SampleBlock};
use robodiag_testkit::{CountingAllocator, all_thread_allocations, count_all_threads};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn steady_state_allocates_nothing() {
    let bundle = robodiag_testkit::test_bundle!("daemon-alloc");
    let engine = Engine::new(&EngineConfig::builtin_default(&bundle)).unwrap();
    let t = InProcTransport::new();
    let opts = DaemonOptions {
        health_period: Duration::from_millis(20),
        ..DaemonOptions::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let mut verdicts = t
        .subscriber::<wire::WireVerdict>(&opts.services.verdicts)
        .unwrap();
    let mut health = t.subscriber::<wire::Health>(&opts.services.health).unwrap();
    let (tt, oo, ss) = (t.clone(), opts.clone(), stop.clone());
    let d = std::thread::spawn(move || daemon::run(&tt, &oo, engine, &ss, None).unwrap());
    let mut publ = t
        .publisher::<SampleBlock>(
            &opts.services.samples,
            OnFull::Wait(Duration::from_secs(10)),
        )
        .unwrap();
    robodiag_testkit::wait_for("the daemon subscribes", Duration::from_secs(60), || {
        publ.subscribers() > 0
    });
    let signals: Vec<Vec<f32>> = (0..3)
        .map(|s| robodiag_testkit::signal(256 * 400, 7 + s))
        .collect();
    let names = ["j1", "j2", "j3"];
    let mut got = 0u64;
    let mut seq = 0u64;
    // Verdicts the daemon could not deliver (this subscriber's buffer was full: under load this thread
    // can be descheduled while the worker goes on), from the health reports. Counted as arrived, or the
    // watchdog would wait for verdicts that will never come; allocations are what this test checks.
    let mut lost = 0u64;
    type HealthSub = <InProcTransport as Transport>::Subscriber<wire::Health>;
    let mut run =
        |blocks: u64, got: &mut u64, seq: &mut u64, lost: &mut u64, health: &mut HealthSub| {
            // Two windows (hop 128) per 256-frame block per sensor, after the first window fills.
            let want = *got + blocks * 2 * names.len() as u64;
            for _ in 0..blocks {
                for (name, sig) in names.iter().zip(&signals) {
                    let start = (*seq as usize * 256) % (sig.len() - 256);
                    let s = *seq;
                    publ.publish(&mut |b: &mut SampleBlock| {
                        b.set_header(name, 1, 12_000.0, s, s * 21_333_333).unwrap();
                        b.samples_mut(256)
                            .unwrap()
                            .copy_from_slice(&sig[start..start + 256]);
                    })
                    .unwrap();
                }
                *seq += 1;
                // Read as we go: a subscriber that only reads at the end would overflow its buffer when the
                // daemon is faster than this loop, and the verdicts it missed would never come.
                while verdicts
                    .receive(&mut |_: &wire::WireVerdict| *got += 1)
                    .unwrap()
                {}
            }
            let deadline = Instant::now() + Duration::from_secs(60);
            while *got + *lost < want.saturating_sub(names.len() as u64 * 2) {
                assert!(
                    Instant::now() < deadline,
                    "watchdog: {got} of {want} verdicts ({lost} undelivered)"
                );
                verdicts.wait(Duration::from_millis(50)).unwrap();
                while verdicts
                    .receive(&mut |_: &wire::WireVerdict| *got += 1)
                    .unwrap()
                {}
                while health
                    .receive(&mut |h: &wire::Health| *lost = h.total.verdicts_undelivered)
                    .unwrap()
                {}
            }
        };
    run(20, &mut got, &mut seq, &mut lost, &mut health); // warm-up: sensors registered, tables built
    std::thread::sleep(Duration::from_millis(100));
    count_all_threads(true);
    // Reports published before the window are taken here, so the one awaited below is from inside it.
    while health
        .receive(&mut |h: &wire::Health| lost = h.total.verdicts_undelivered)
        .unwrap()
    {}
    let (before, lost_before) = (got, lost);
    run(100, &mut got, &mut seq, &mut lost, &mut health);
    // At least one health report published inside the window (the health path is part of the steady
    // state): wait for one, bounded.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut reports = 0u64;
    while reports == 0 {
        assert!(
            Instant::now() < deadline,
            "watchdog: no health report in the counted window"
        );
        health.wait(Duration::from_millis(50)).unwrap();
        while health
            .receive(&mut |h: &wire::Health| {
                reports += 1;
                lost = h.total.verdicts_undelivered;
            })
            .unwrap()
        {}
    }
    count_all_threads(false);
    let allocs = all_thread_allocations();
    stop.store(true, Ordering::Release);
    t.wake(&opts.services.samples).unwrap();
    let h = d.join().unwrap();
    assert!(
        got - before + (lost - lost_before) >= 500,
        "{} verdicts in the counted phase ({} undelivered)",
        got - before,
        lost - lost_before
    );
    assert_eq!(h.total.overruns, 0);
    assert_eq!(
        allocs,
        0,
        "allocations in the steady state ({} verdicts)",
        got - before
    );
}
