//! `PhysicsPlan::process`, `kurtogram_into` and `OrderResampler::process` allocate nothing per window.

use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::order::OrderResampler;
use robodiag_physics::{PhysicsOptions, PhysicsPlan, Prewhitening};
use robodiag_testkit::{CountingAllocator, count};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn processing_a_window_allocates_nothing() {
    let g = BearingGeometry::SKF_6205;
    let ar = PhysicsOptions {
        prewhiten: Prewhitening::Ar { order: 32 },
        ..PhysicsOptions::default()
    };
    let selection = PhysicsOptions {
        prewhiten: Prewhitening::SelectionOnly,
        ..PhysicsOptions::default()
    };
    for (n, fs, opts) in [
        (8192usize, 12_000.0, PhysicsOptions::default()),
        (2048, 12_000.0, PhysicsOptions::default()),
        (3000, 48_000.0, PhysicsOptions::default()),
        (4096, 12_000.0, ar),
        (4096, 12_000.0, selection),
    ] {
        let plan = PhysicsPlan::new(opts, n, fs).unwrap();
        let mut scratch = plan.make_scratch();
        let mut result = plan.make_result();
        let mut kurt = vec![0.0; plan.kurtogram_len()];
        let x: Vec<f32> = (0..n)
            .map(|i| {
                ((i * 7919) % 1013) as f32 / 1013.0 - 0.5 + if i % 97 == 0 { 3.0 } else { 0.0 }
            })
            .collect();
        // Once to warm up (FFT twiddles are planned already; nothing should be lazy).
        plan.process(&x, 29.95, &g, &mut scratch, &mut result)
            .unwrap();
        let (r, allocs) = count(|| {
            for _ in 0..3 {
                plan.process(&x, 29.95, &g, &mut scratch, &mut result)?;
                plan.kurtogram_into(&x, &mut scratch, &mut kurt)?;
            }
            Ok::<(), robodiag_physics::PhysicsError>(())
        });
        r.unwrap();
        assert_eq!(allocs, 0, "n {n}");
        // The error path allocates nothing either.
        let (r, allocs) = count(|| plan.process(&x, 0.0, &g, &mut scratch, &mut result));
        assert!(r.is_err());
        assert_eq!(allocs, 0);
    }
    let o = OrderResampler::new(4096, 12_000.0, 64).unwrap();
    let x = vec![0.5f64; 4096];
    let speed = vec![25.0; 4096];
    let mut s = vec![0.0; o.scratch_len()];
    let mut out = vec![0.0; 1024];
    let (r, allocs) = count(|| o.process(&x, &speed, &mut s, &mut out));
    assert!(r.unwrap() > 500);
    assert_eq!(allocs, 0);
}
