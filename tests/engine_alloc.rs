//! The engine's steady state allocates nothing per window (STYLE.md §4): a counting global allocator.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use common::{signal, write_test_bundle};
use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, EngineConfig};

struct Counting;

thread_local! {
    /// Allocations made by this thread. Per thread, because the test harness's main thread allocates
    /// when it starts waiting for a slow test (a loaded machine), which a global count would see.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the slot may be gone while a thread is being torn down.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

fn allocs() -> usize {
    ALLOCATIONS.with(Cell::get)
}

// SAFETY: every call is forwarded unchanged to the system allocator; the counter has no effect on memory.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn steady_state_push_allocates_nothing() {
    let mut engine =
        Engine::new(&EngineConfig::builtin_default(write_test_bundle("alloc"))).unwrap();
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
    let before = allocs();
    let v0 = verdicts.get();
    // Steady state (rate changes excepted: they re-plan a filter), including a sequence gap (a reset) on each sensor and a decimated sensor.
    feed(&mut engine, "joint3", 12_000, 24_000, 30, 12_000.0);
    feed(&mut engine, "wrist", 24_000, 48_000, 200, 48_000.0);
    feed(&mut engine, "joint3", 24_000, 36_000, 100, 12_000.0);
    let after = allocs();
    let produced = verdicts.get() - v0;
    assert!(
        produced > 100,
        "the steady state produced {produced} verdicts"
    );
    assert_eq!(after - before, 0, "allocations in the steady state");
}
