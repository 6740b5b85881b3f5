//! Ring throughput, ours vs `rtrb`, on the same workload (`common/ring.rs`): a producer thread pushes f32 slices
//! of 64 or 1024 samples through a 16384-slot ring, the consumer pops them in the same slice size (1 Mi samples
//! per iteration).

mod common;

use common::ring::{TOTAL, ours, theirs};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ring_f32");
    g.throughput(Throughput::Elements(TOTAL as u64));
    g.sample_size(20);
    for chunk in [64usize, 1024] {
        g.bench_with_input(BenchmarkId::new("robodiag", chunk), &chunk, |b, &k| {
            b.iter(|| ours(k))
        });
        g.bench_with_input(BenchmarkId::new("rtrb", chunk), &chunk, |b, &k| {
            b.iter(|| theirs(k))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
