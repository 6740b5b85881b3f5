//! The planned VMD call allocates nothing (counting global allocator).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use robodiag_dsp::vmd::{VmdOptions, VmdPlan};

struct Counting;

thread_local! {
    /// Allocations made by this thread. Per thread, because the test harness's main thread allocates
    /// when it starts waiting for a slow test (a loaded machine), which a global count would see.
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: the slot may be gone while a thread is being torn down.
    let _ = ALLOCS.try_with(|c| c.set(c.get() + 1));
}

fn allocs() -> usize {
    ALLOCS.with(Cell::get)
}

// SAFETY: forwards to the system allocator unchanged, only counting calls.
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
fn planned_calls_allocate_nothing() {
    for (n, opts) in [
        (1000, VmdOptions::reference(8, 2000.0)),
        (
            1001,
            VmdOptions {
                tau: 0.1,
                dc: true,
                record_history: true,
                ..VmdOptions::paper(5, 2000.0)
            },
        ),
    ] {
        let x: Vec<f64> = (0..n)
            .map(|i| (0.05 * i as f64).sin() + (0.3 * i as f64).cos())
            .collect();
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let plan = VmdPlan::<f64>::new(n, opts.clone()).unwrap();
        let plan32 = VmdPlan::<f32>::new(n, opts).unwrap();
        let (mut out, mut scratch) = (plan.make_output(), plan.make_scratch());
        let (mut out32, mut scratch32) = (plan32.make_output(), plan32.make_scratch());
        let before = allocs();
        plan.process(&x, &mut out, &mut scratch).unwrap();
        plan.process_warm(&x, &mut out, &mut scratch).unwrap();
        plan32.process(&x32, &mut out32, &mut scratch32).unwrap();
        let after = allocs();
        assert_eq!(after - before, 0, "N={n}: the planned calls allocated");
        assert!(out.iterations() > 0);
    }
}
