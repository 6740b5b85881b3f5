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

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag_features::bearing::BearingGeometry;
use robodiag_physics::detect::Defect;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};

/// Outer-race-like impacts on noise (the stage's work does not depend much on the content).
fn window(n: usize, fs: f64, rate: f64) -> Vec<f32> {
    let mut s = 42u64;
    (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5;
            let t = i as f64 / fs;
            let since = (t + 0.0003 * noise) % (1.0 / rate);
            let ring = (-900.0 * since).exp() * (std::f64::consts::TAU * 3000.0 * since).sin();
            (ring + 0.4 * noise) as f32
        })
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
        let x = window(n, fs, geom.fault_frequencies(fr * 60.0).bpfo);
        // Correct before timed.
        plan.process(&x, fr, &geom, &mut scratch, &mut result)
            .unwrap();
        assert!(result.detection(Defect::OuterRace).statistic_db > 3.0);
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
    let x = window(n, fs, geom.fault_frequencies(fr * 60.0).bpfo);
    plan.process(&x, fr, &geom, &mut scratch, &mut result)
        .unwrap();
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function(format!("process_{n}_12k_speed_refined"), |b| {
        b.iter(|| {
            plan.process(black_box(&x), fr, &geom, &mut scratch, &mut result)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, stage);
criterion_main!(benches);
