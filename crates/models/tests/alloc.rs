//! `predict_*` allocate nothing: a counting global allocator around the hot calls.

mod common;

use robodiag_models::Bundle;
use robodiag_testkit::{CountingAllocator, allocations};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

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
    let before = allocations();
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
    let after = allocations();
    assert_eq!(
        after - before,
        0,
        "predict calls allocated {} times",
        after - before
    );
    assert!(checksum.is_finite() && checksum > 0.0);
}
