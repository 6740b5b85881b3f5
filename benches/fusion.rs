//! Combining 3, 5 and 10 evidences over 10 classes + Θ with each rule: the allocating reference
//! (`combine`, sparse `MassFunction`s) and the planned allocation-free path (`FusionPlan`), on the same
//! inputs. Goal (issue 7): the improved rule on 5 evidences under 2 µs.
//!
//! Run: `cargo bench --bench fusion -- --warm-up-time 1 --measurement-time 3`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use robodiag_fusion::{AutoCombiner, FusionPlan, MassFunction, Rule, combine};

const CLASSES: usize = 10;

/// Deterministic classifier-like outputs: mostly class 2, one dissenting source.
fn probabilities(n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|i| {
            let mut p = [0.02; CLASSES];
            let winner = if i == 1 { 7 } else { 2 };
            p[winner] = 0.6;
            p[(winner + i + 1) % CLASSES] += 0.22;
            let total: f64 = p.iter().sum();
            p.iter().map(|x| x / total).collect()
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let plan = FusionPlan::singletons_and_theta(CLASSES).expect("plan");
    let w = plan.width();
    let mut group = c.benchmark_group("fusion");
    for n in [3usize, 5, 10] {
        let probs = probabilities(n);
        let evidences: Vec<MassFunction> = probs
            .iter()
            .enumerate()
            .map(|(i, p)| MassFunction::from_probabilities(p, 0.8 + 0.01 * i as f64).expect("mass"))
            .collect();
        let mut flat = vec![0.0; n * w];
        for (e, row) in evidences.iter().zip(flat.chunks_exact_mut(w)) {
            plan.to_dense(e, row).expect("dense");
        }
        let mut ws = plan.workspace(n);
        let mut out = vec![0.0; w];
        group.throughput(Throughput::Elements(n as u64));
        for rule in Rule::ALL {
            let input: &[MassFunction] = if rule == Rule::Pcr5 {
                if n != 3 {
                    continue;
                }
                &evidences[..2]
            } else {
                &evidences
            };
            let flat_in = &flat[..input.len() * w];
            // Correctness before timing: both paths agree.
            let reference = combine(rule, input).expect("combine");
            plan.process_combine(rule, flat_in, &mut ws, &mut out)
                .expect("planned");
            let planned = plan.to_mass(&out).expect("valid");
            for &(s, m) in reference.mass.focal_elements() {
                assert!((planned.mass(s) - m).abs() < 1e-9, "{rule} n={n}");
            }
            let label = if rule == Rule::Pcr5 { 2 } else { n };
            group.bench_with_input(
                BenchmarkId::new(format!("{rule}/reference"), label),
                &input,
                |b, input| b.iter(|| combine(rule, black_box(input)).expect("combine")),
            );
            group.bench_with_input(
                BenchmarkId::new(format!("{rule}/planned"), label),
                &flat_in,
                |b, flat_in| {
                    b.iter(|| {
                        plan.process_combine(rule, black_box(flat_in), &mut ws, &mut out)
                            .expect("planned")
                    })
                },
            );
        }
        let auto = AutoCombiner::new(0.5).expect("auto");
        group.bench_with_input(BenchmarkId::new("auto/planned", n), &flat, |b, flat| {
            b.iter(|| {
                plan.process_auto(&auto, black_box(flat), &mut ws, &mut out)
                    .expect("auto")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
