//! The transport contract, written once and run on both backends (STYLE.md §8): in-process and iceoryx2
//! shared memory. Every test that could hang runs under a watchdog.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use robodiag_edge_daemon::daemon::{self, DaemonOptions, FakeDiagnoser, ServiceNames};
use robodiag_edge_daemon::transport::inproc::InProcTransport;
use robodiag_edge_daemon::transport::shm::ShmTransport;
use robodiag_edge_daemon::transport::{OnFull, Publisher, Subscriber, Transport, WireType};
use robodiag_edge_daemon::wire::{self, SampleBlock};

/// Runs `f` on a thread and fails the test if it does not finish within `secs`.
fn watchdog<R: Send + 'static>(secs: u64, f: impl FnOnce() -> R + Send + 'static) -> R {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(Duration::from_secs(secs)) {
        Ok(r) => r,
        Err(mpsc::RecvTimeoutError::Disconnected) => panic!("the test panicked (see above)"),
        Err(mpsc::RecvTimeoutError::Timeout) => {
            panic!("watchdog: the test did not finish within {secs} s")
        }
    }
}

fn unique(tag: &str) -> String {
    use std::sync::atomic::AtomicU64;
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "rdtest-{}-{}-{tag}/",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

fn block(b: &mut SampleBlock, sensor: &str, seq: u64, frames: usize) {
    b.set_header(sensor, 1, 12_000.0, seq, seq * frames as u64)
        .unwrap();
    for (i, x) in b.samples_mut(frames).unwrap().iter_mut().enumerate() {
        *x = (seq as f32) + i as f32 * 1e-3;
    }
}

/// Drains everything that arrives within `idle` of the last sample.
fn drain<T: WireType, S: Subscriber<T>>(sub: &mut S, idle: Duration, mut f: impl FnMut(&T)) {
    loop {
        let w = sub.wait(idle).unwrap();
        let mut got = false;
        while sub.receive(&mut |x: &T| f(x)).unwrap() {
            got = true;
        }
        if !got && w.notifications == 0 {
            return;
        }
    }
}

fn in_order_exactly_once<T: Transport>(t: T) {
    let name = unique("order") + "samples";
    let mut sub = t.subscriber::<SampleBlock>(&name).unwrap();
    let mut publ = t.publisher::<SampleBlock>(&name, OnFull::Discard).unwrap();
    assert_eq!(publ.subscribers(), 1);
    for seq in 0..40 {
        assert_eq!(publ.publish(&mut |b| block(b, "s", seq, 100)).unwrap(), 1);
    }
    let mut seen = Vec::new();
    drain(&mut sub, Duration::from_millis(200), |b: &SampleBlock| {
        b.validate().unwrap();
        assert_eq!(b.samples().unwrap()[1], b.sequence as f32 + 1e-3);
        seen.push(b.sequence);
    });
    assert_eq!(seen, (0..40).collect::<Vec<_>>());
    assert_eq!(publ.undelivered(), 0);
}

fn full_buffer_discards_and_counts<T: Transport>(t: T) {
    let name = unique("full") + "verdicts";
    let mut sub = t.subscriber::<wire::WireVerdict>(&name).unwrap();
    let mut publ = t
        .publisher::<wire::WireVerdict>(&name, OnFull::Discard)
        .unwrap();
    let cap = wire::WireVerdict::QOS.buffer as u64;
    for i in 0..cap + 10 {
        publ.publish(&mut |v| v.window = i).unwrap();
    }
    assert_eq!(
        publ.undelivered(),
        10,
        "each delivery that did not fit is counted"
    );
    let mut seen = Vec::new();
    drain(
        &mut sub,
        Duration::from_millis(200),
        |v: &wire::WireVerdict| seen.push(v.window),
    );
    assert_eq!(
        seen,
        (0..cap).collect::<Vec<_>>(),
        "the oldest are kept, nothing is overwritten"
    );
}

fn backpressure_waits_for_a_slow_subscriber<T: Transport>(t: T) {
    let name = unique("bp") + "samples";
    let mut sub = t.subscriber::<SampleBlock>(&name).unwrap();
    let t2 = t.clone();
    let name2 = name.clone();
    let n = (SampleBlock::QOS.buffer * 3) as u64;
    let (done_tx, done_rx) = std::sync::mpsc::channel::<()>();
    let producer = std::thread::spawn(move || {
        let mut publ = t2
            .publisher::<SampleBlock>(&name2, OnFull::Wait(Duration::from_secs(10)))
            .unwrap();
        for seq in 0..n {
            publ.publish(&mut |b| block(b, "s", seq, 16)).unwrap();
        }
        // Stay until the subscriber has everything (dropping the publisher may take its samples along);
        // bounded by the subscriber's watchdog below.
        let _ = done_rx.recv_timeout(Duration::from_secs(120));
        publ.undelivered()
    });
    let mut seen = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while seen.len() < n as usize {
        assert!(
            Instant::now() < deadline,
            "watchdog: {} of {n} blocks received",
            seen.len()
        );
        sub.wait(Duration::from_millis(100)).unwrap();
        std::thread::sleep(Duration::from_millis(2)); // slow consumer
        while sub
            .receive(&mut |b: &SampleBlock| seen.push(b.sequence))
            .unwrap()
        {}
    }
    done_tx.send(()).unwrap();
    assert_eq!(producer.join().unwrap(), 0);
    assert_eq!(seen, (0..n).collect::<Vec<_>>());
}

fn wake_interrupts_a_wait<T: Transport>(t: T) {
    let name = unique("wake") + "samples";
    let mut sub = t.subscriber::<SampleBlock>(&name).unwrap();
    let t2 = t.clone();
    let n2 = name.clone();
    let waker = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(100));
        t2.wake(&n2).unwrap();
    });
    let report = sub.wait(Duration::from_secs(20)).unwrap();
    assert!(report.woken, "{report:?}");
    waker.join().unwrap();
}

fn publisher_leaving_is_reported<T: Transport>(t: T) {
    let name = unique("leave") + "samples";
    let mut sub = t.subscriber::<SampleBlock>(&name).unwrap();
    {
        let mut publ = t.publisher::<SampleBlock>(&name, OnFull::Discard).unwrap();
        publ.publish(&mut |b| block(b, "s", 0, 8)).unwrap();
    }
    let mut left = 0;
    for _ in 0..20 {
        left += sub
            .wait(Duration::from_millis(100))
            .unwrap()
            .publishers_left;
        if left > 0 {
            break;
        }
    }
    assert_eq!(left, 1);
}

/// The daemon's ingest → worker → verdict path over the transport, with the stand-in engine.
fn daemon_ingests_and_publishes<T: Transport>(t: T) {
    let prefix = unique("daemon");
    let opts = DaemonOptions {
        services: ServiceNames::with_prefix(&prefix),
        health_period: Duration::from_millis(100),
        ..DaemonOptions::default()
    };
    let stop = Arc::new(AtomicBool::new(false));
    let mut vsub = t
        .subscriber::<wire::WireVerdict>(&opts.services.verdicts)
        .unwrap();
    let (tt, oo, ss) = (t.clone(), opts.clone(), stop.clone());
    let d = std::thread::spawn(move || {
        daemon::run(&tt, &oo, FakeDiagnoser::new(100, 8), &ss, None).unwrap()
    });
    let mut publ = t
        .publisher::<SampleBlock>(&opts.services.samples, OnFull::Wait(Duration::from_secs(5)))
        .unwrap();
    robodiag_testkit::wait_for("the daemon subscribes", Duration::from_secs(60), || {
        publ.subscribers() > 0
    });
    // 50 blocks of 40 frames = 2000 frames = 20 verdicts per sensor, 2 sensors interleaved.
    for seq in 0..50 {
        for s in ["a", "b"] {
            publ.publish(&mut |b| block(b, s, seq, 40)).unwrap();
        }
    }
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while got.len() < 40 {
        assert!(
            Instant::now() < deadline,
            "watchdog: {} of 40 verdicts",
            got.len()
        );
        vsub.wait(Duration::from_millis(200)).unwrap();
        while vsub
            .receive(&mut |v: &wire::WireVerdict| got.push(*v))
            .unwrap()
        {}
    }
    stop.store(true, Ordering::Release);
    t.wake(&opts.services.samples).unwrap();
    let health = d.join().unwrap();
    for s in ["a", "b"] {
        let windows: Vec<u64> = got
            .iter()
            .filter(|v| wire::decode_name(&v.sensor) == Ok(s))
            .map(|v| v.window)
            .collect();
        assert_eq!(windows, (0..20).collect::<Vec<_>>(), "sensor {s}");
    }
    assert!(
        got.iter()
            .all(|v| v.class_name_list() == ["negative", "positive"])
    );
    assert_eq!(health.is_final, 1);
    assert_eq!(health.total.blocks, 100);
    assert_eq!(health.total.verdicts, 40);
    assert_eq!(health.total.windows, 40);
    assert_eq!(health.total.overruns, 0);
    assert_eq!(health.total.gaps, 0);
    assert_eq!(health.total.per_class[1], 40);
}

macro_rules! conformance {
    ($module:ident, $make:expr) => {
        mod $module {
            use super::*;

            #[test]
            fn in_order_exactly_once() {
                watchdog(30, || super::in_order_exactly_once($make));
            }
            #[test]
            fn full_buffer_discards_and_counts() {
                watchdog(30, || super::full_buffer_discards_and_counts($make));
            }
            #[test]
            fn backpressure_waits_for_a_slow_subscriber() {
                watchdog(60, || {
                    super::backpressure_waits_for_a_slow_subscriber($make)
                });
            }
            #[test]
            fn wake_interrupts_a_wait() {
                watchdog(30, || super::wake_interrupts_a_wait($make));
            }
            #[test]
            fn publisher_leaving_is_reported() {
                watchdog(30, || super::publisher_leaving_is_reported($make));
            }
            #[test]
            fn daemon_ingests_and_publishes() {
                watchdog(60, || super::daemon_ingests_and_publishes($make));
            }
        }
    };
}

conformance!(inproc, InProcTransport::new());
conformance!(shm, ShmTransport::new("robodiag-test"));
