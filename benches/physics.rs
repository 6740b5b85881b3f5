//! Per-window cost of the physics stage (pre-whitening, kurtogram, SES, defect families).
//!
//! Run: `cargo bench --bench physics -- --warm-up-time 1 --measurement-time 3`.
//! Throughput is in samples per second of the window processed; windows per second is its inverse of
//! the time per window. The target: one core replays CWRU (12 kHz) at ≥ 1000× real time, i.e. an
//! 8192-sample window (0.68 s) in ≤ 0.68 ms.
//!
//! Measured 2026-12-20 on the shared 2-core build machine (other builds running): 8192 samples 598 µs
//! (550–650 µs; 1670 windows/s, 13.7 M samples/s, ≈ 1140× real time at 12 kHz — meets the target, with
//! little margin); 2048 samples 159 µs (6300 windows/s, 12.9 M samples/s, ≈ 1075× real time).
//!
//! Re-measured 2026-12-25 (AMD EPYC, AVX2+FMA, same shared machine, two interleaved runs each, before →
//! after the zoomed band SES, the whole range's SES from the kurtogram's level-0 envelope and the
//! vectorised per-bin loops): 8192 samples 502–536 → 282–297 µs (1.7–1.9×; ≈ 2400× real time at 12 kHz);
//! 2048 samples 108–119 → 50–52 µs (2.1–2.3×); 8192 with the speed refined 384–456 → 196–279 µs;
//! `process_8192_12k_engine` (the engine's options and its mean SES) 387–429 → 234–235 µs (1.65–1.8×).

mod common;

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::detect::Defect;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};

/// A real CWRU window (105_DE, inner race 0.007 in; robodiag-sim's inner-race signal when ../shared/data is
/// absent), as f32 (what the engine feeds the stage).
fn window(n: usize) -> Vec<f32> {
    common::vibration_windows(n, 1).1[0]
        .iter()
        .map(|&v| v as f32)
        .collect()
}

fn stage(c: &mut Criterion) {
    let mut g = c.benchmark_group("physics");
    let geom = BearingGeometry::SKF_6205;
    let fr = 1797.0 / 60.0;
    let fs = 12_000.0;
    for n in [8192usize, 2048] {
        let plan = PhysicsPlan::new(PhysicsOptions::default(), n, fs).unwrap();
        let mut scratch = plan.make_scratch();
        let mut result = plan.make_result();
        let x = window(n);
        // Correct before timed.
        plan.process(&x, fr, &geom, &mut scratch, &mut result)
            .unwrap();
        assert!(
            result.detection(Defect::InnerRace).statistic_db > 3.0,
            "the inner-race defect is found"
        );
        g.throughput(Throughput::Elements(n as u64));
        g.bench_function(format!("process_{n}_12k"), |b| {
            b.iter(|| {
                plan.process(black_box(&x), fr, &geom, &mut scratch, &mut result)
                    .unwrap()
            })
        });
    }
    // The engine's setting for a nominal (configured) speed: the shaft-speed refinement on.
    let n = 8192;
    let opts = PhysicsOptions {
        speed: robodiag_physics::speed::SpeedSearch::nominal(),
        ..PhysicsOptions::default()
    };
    let plan = PhysicsPlan::new(opts, n, fs).unwrap();
    let mut scratch = plan.make_scratch();
    let mut result = plan.make_result();
    let x = window(n);
    plan.process(&x, fr, &geom, &mut scratch, &mut result)
        .unwrap();
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function(format!("process_{n}_12k_speed_refined"), |b| {
        b.iter(|| {
            plan.process(black_box(&x), fr, &geom, &mut scratch, &mut result)
                .unwrap()
        })
    });
    // The engine's per-window work ([`PhysicsOptions::nominal_speed`]: bands from 1 kHz, the speed
    // refined) with its mean SES of every other window (8 windows).
    let plan = PhysicsPlan::new(PhysicsOptions::nominal_speed(), n, fs).unwrap();
    let mut scratch = plan.make_scratch();
    let mut result = plan.make_result();
    let mut average = plan.make_average(8).unwrap();
    plan.process(&x, fr, &geom, &mut scratch, &mut result)
        .unwrap();
    assert!(
        result.detection(Defect::InnerRace).statistic_db > 3.0,
        "the inner-race defect is found"
    );
    let mut join = false;
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function(format!("process_{n}_12k_engine"), |b| {
        b.iter(|| {
            plan.process(black_box(&x), fr, &geom, &mut scratch, &mut result)
                .unwrap();
            join = !join;
            plan.average(&mut average, join, &mut scratch, &mut result);
        })
    });
    g.finish();
}

criterion_group!(benches, stage);
criterion_main!(benches);
