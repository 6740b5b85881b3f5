//! Ring throughput, ours vs `rtrb`, on the same workload: a producer thread pushes f32 slices of 64 or 1024
//! samples through a 16384-slot ring, the consumer pops them in the same slice size (1 Mi samples per iteration).

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use rtrb::chunks::ChunkError;

const TOTAL: usize = 1 << 20;
const CAP: usize = 16384;

fn ours(chunk: usize) {
    let (mut tx, mut rx) = robodiag_ring::ring::<f32>(CAP).unwrap();
    let t = std::thread::spawn(move || {
        let src = vec![1.0f32; chunk];
        let mut sent = 0;
        while sent < TOTAL {
            let mut off = 0;
            while off < chunk {
                let k = tx.push_slice(&src[off..]);
                if k == 0 {
                    std::hint::spin_loop();
                }
                off += k;
            }
            sent += chunk;
        }
    });
    let mut dst = vec![0f32; chunk];
    let mut got = 0;
    while got < TOTAL {
        let k = rx.pop_slice(&mut dst);
        if k == 0 {
            std::hint::spin_loop();
        }
        got += k;
    }
    t.join().unwrap();
    assert_eq!(got, TOTAL);
}

fn theirs(chunk: usize) {
    let (mut tx, mut rx) = rtrb::RingBuffer::<f32>::new(CAP);
    let t = std::thread::spawn(move || {
        let src = vec![1.0f32; chunk];
        let mut sent = 0;
        while sent < TOTAL {
            let mut off = 0;
            while off < chunk {
                let want = (chunk - off).min(tx.slots());
                if want == 0 {
                    std::hint::spin_loop();
                    continue;
                }
                let mut w = tx.write_chunk_uninit(want).unwrap();
                let (a, b) = w.as_mut_slices();
                let (sa, sb) = src[off..off + want].split_at(a.len());
                for (d, s) in a.iter_mut().zip(sa) {
                    d.write(*s);
                }
                for (d, s) in b.iter_mut().zip(sb) {
                    d.write(*s);
                }
                // SAFETY: all `want` slots were written just above.
                unsafe { w.commit_all() };
                off += want;
            }
            sent += chunk;
        }
    });
    let mut dst = vec![0f32; chunk];
    let mut got = 0;
    while got < TOTAL {
        let k = rx.slots().min(chunk);
        if k == 0 {
            std::hint::spin_loop();
            continue;
        }
        match rx.read_chunk(k) {
            Ok(r) => {
                let (a, b) = r.as_slices();
                dst[..a.len()].copy_from_slice(a);
                dst[a.len()..a.len() + b.len()].copy_from_slice(b);
                r.commit_all();
                got += k;
            }
            Err(ChunkError::TooFewSlots(_)) => std::hint::spin_loop(),
        }
    }
    t.join().unwrap();
    assert_eq!(got, TOTAL);
}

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
