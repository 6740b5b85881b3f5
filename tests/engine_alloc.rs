//! The engine's steady state allocates nothing per window (STYLE.md §4): a counting global allocator.

use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, EngineConfig};
use robodiag_testkit::{CountingAllocator, allocations};
use robodiag_testkit::{signal, test_bundle};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn steady_state_push_allocates_nothing() {
    let mut engine = Engine::new(&EngineConfig::builtin_default(test_bundle!("alloc"))).unwrap();
    let x = signal(48_000, 11);
    let verdicts = std::cell::Cell::new(0usize);
    let feed = |engine: &mut Engine, sensor: &str, from: usize, to: usize, seq0: u64, rate: f64| {
        for (k, chunk) in x[from..to].chunks(400).enumerate() {
            let b = SampleBlockRef {
                sensor,
                n_channels: 1,
                sample_rate_hz: rate,
                t_first_ns: 0,
                sequence: seq0 + k as u64,
                channel_names: "",
                samples: chunk,
            };
            engine
                .push(&b, &mut |_| verdicts.set(verdicts.get() + 1))
                .unwrap();
        }
    };
    // Warm-up: registers the sensors and fills their histories.
    feed(&mut engine, "joint3", 0, 12_000, 0, 12_000.0);
    feed(&mut engine, "wrist", 0, 24_000, 0, 48_000.0);
    let before = allocations();
    let v0 = verdicts.get();
    // Steady state (rate changes excepted: they re-plan a filter), including a sequence gap (a reset) on each sensor and a decimated sensor.
    feed(&mut engine, "joint3", 12_000, 24_000, 30, 12_000.0);
    feed(&mut engine, "wrist", 24_000, 48_000, 200, 48_000.0);
    feed(&mut engine, "joint3", 24_000, 36_000, 100, 12_000.0);
    let after = allocations();
    let produced = verdicts.get() - v0;
    assert!(
        produced > 100,
        "the steady state produced {produced} verdicts"
    );
    assert_eq!(after - before, 0, "allocations in the steady state");
}
