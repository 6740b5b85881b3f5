//! `predict_*` allocate nothing: a counting global allocator around the hot calls.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use robodiag_models::Bundle;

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

// SAFETY: forwards to the system allocator, only counting calls.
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
fn predict_calls_do_not_allocate() {
    let bundle = Bundle::load(common::data_dir().join("bundle")).unwrap();
    let exp = common::expected();
    let rows = common::matrix(&exp, "raw_rows");
    let flat: Vec<f64> = rows.iter().flatten().copied().collect();
    let (k, m) = (bundle.n_classes(), bundle.n_models());
    let mut scratch = vec![0.0; bundle.predict_into_scratch_len()];
    let mut per_model = vec![0.0; m * k];
    let mut fused = vec![0.0; k];
    let mut batch_pm = vec![0.0; rows.len() * m * k];
    let mut batch = vec![0.0; rows.len() * k];
    let mut pre = vec![0.0; bundle.preprocessing().n_out()];
    let mut model_out = vec![0.0; k];
    let mut checksum = 0.0;
    let before = allocs();
    for row in &rows {
        bundle
            .predict_models_into(row, &mut scratch, &mut per_model, &mut fused)
            .unwrap();
        checksum += fused[0];
        bundle.predict_into(row, &mut scratch, &mut fused).unwrap();
        checksum += fused[1];
        bundle.preprocess_into(row, &mut pre).unwrap();
        for bm in bundle.models() {
            bm.model
                .predict_into(&pre, &mut scratch, &mut model_out)
                .unwrap();
            checksum += model_out[0];
        }
        bundle
            .voting()
            .process_into(&per_model, &mut fused)
            .unwrap();
    }
    bundle
        .predict_models_batch_into(&flat, &mut scratch, &mut batch_pm, &mut batch)
        .unwrap();
    bundle
        .predict_batch_into(&flat, &mut scratch, &mut batch)
        .unwrap();
    // Refusals do not allocate either.
    assert!(
        bundle
            .predict_into(&flat[..3], &mut scratch, &mut fused)
            .is_err()
    );
    let after = allocs();
    assert_eq!(
        after - before,
        0,
        "predict calls allocated {} times",
        after - before
    );
    assert!(checksum.is_finite() && checksum > 0.0);
}
