//! The whole worker per window: stream front, features, scaler, DBN + forest, discounted evidence,
//! improved D-S over 3 windows, decision — with the bundled model on a real CWRU recording (inner race
//! 0.007 in, drive end; robodiag-sim's inner-race signal when `../shared/data` is absent).
//!
//! `cargo bench --bench worker` reports samples per second; divided by 12 000 it is the real-time factor
//! of one sensor on one core.

mod common;

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, EngineConfig};

/// 10 s of the recording (`common`: CWRU 105_DE, or robodiag-sim's when ../shared/data is absent).
fn signal() -> Vec<f32> {
    common::vibration_windows(120_000, 1).1[0]
        .iter()
        .map(|&v| v as f32)
        .collect()
}

fn bench_worker(c: &mut Criterion) {
    let bundle = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default");
    let config = EngineConfig::builtin_default(bundle);
    let x = signal();
    let mut group = c.benchmark_group("worker");
    group.throughput(Throughput::Elements(x.len() as u64));
    group.sample_size(10);
    group.bench_function("default_bundle_10s_of_12kHz", |b| {
        let mut engine = Engine::new(&config).expect("the bundled model loads");
        let mut seq = 0u64;
        // Check before timing: the windows come out and are decided.
        let mut n = 0usize;
        for chunk in x.chunks(256) {
            let blk = SampleBlockRef {
                sensor: "105_DE",
                n_channels: 1,
                sample_rate_hz: 12_000.0,
                t_first_ns: 0,
                sequence: seq,
                channel_names: "",
                samples: chunk,
            };
            engine.push(&blk, &mut |_| n += 1).unwrap();
            seq += 1;
        }
        assert!(n > 100, "{n} verdicts");
        b.iter(|| {
            let mut verdicts = 0usize;
            for chunk in x.chunks(256) {
                let blk = SampleBlockRef {
                    sensor: "105_DE",
                    n_channels: 1,
                    sample_rate_hz: 12_000.0,
                    t_first_ns: 0,
                    sequence: seq,
                    channel_names: "",
                    samples: chunk,
                };
                engine
                    .push(black_box(&blk), &mut |v| {
                        verdicts += usize::from(v.class_id.is_some())
                    })
                    .unwrap();
                seq += 1;
            }
            black_box(verdicts)
        });
    });
    group.finish();
}

criterion_group!(benches, bench_worker);
criterion_main!(benches);
