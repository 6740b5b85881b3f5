//! The planned VMD call allocates nothing (counting global allocator).

use robodiag_dsp::vmd::{VmdOptions, VmdPlan};
use robodiag_testkit::{CountingAllocator, allocations};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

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
        let before = allocations();
        plan.process(&x, &mut out, &mut scratch).unwrap();
        plan.process_warm(&x, &mut out, &mut scratch).unwrap();
        plan32.process(&x32, &mut out32, &mut scratch32).unwrap();
        let after = allocations();
        assert_eq!(after - before, 0, "N={n}: the planned calls allocated");
        assert!(out.iterations() > 0);
    }
}
