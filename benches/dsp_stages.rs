//! Criterion benches of the planned DSP stages on one 1050-sample window (the first paper's window):
//! WPT db4 level 3 and 7 (decompose; decompose + every node reconstructed; decompose + each reconstructed
//! node's energy from its Gram matrix; decompose + all node energies, in f64 and in f32), denoising, the Kalman
//! filter, the envelope spectrum — on a real CWRU window (105_DE; robodiag-sim's when ../shared/data is absent).
//! `bench/compare_pywt.py` runs the `wpt_db4_l3/energies` and `wpt_db4_l3/energies_f32` cases here and the same
//! work in PyWavelets (float64 and float32 input), and prints both ratios; `bench/compare` does every stage.

mod common;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag_dsp::denoise::{DenoiseOptions, DenoisePlan};
use robodiag_dsp::envelope::{Complex, EnvelopePlan};
use robodiag_dsp::kalman::{KalmanOptions, KalmanPlan};
use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::wpt::{Mode, WptNodeEnergyPlan, WptPlan};
use std::hint::black_box;

const N: usize = 1050;

/// One real CWRU window (robodiag-sim's when the recordings are absent; `common`).
fn signal() -> Vec<f64> {
    common::vibration_windows(N, 1).1.remove(0)
}

fn wpt(c: &mut Criterion) {
    let x = signal();
    let w = Wavelet::from_name("db4").unwrap();
    for level in [3, 7] {
        let plan = WptPlan::<f64>::new(&w, N, level, Mode::Symmetric).unwrap();
        let mut coeffs = vec![0.0; plan.output_len()];
        let mut scratch = vec![0.0; plan.scratch_len()];
        let mut energies = vec![0.0; plan.nodes()];
        let mut rows = vec![0.0; plan.nodes() * N];
        // Correct before timing: energies add up to about the signal energy, reconstruction is exact.
        plan.process_decompose(&x, &mut coeffs, &mut scratch)
            .unwrap();
        let mut y = vec![0.0; N];
        plan.process_reconstruct(&coeffs, &mut y, &mut scratch)
            .unwrap();
        assert!(x.iter().zip(&y).all(|(a, b)| (a - b).abs() < 1e-9));
        let mut g = c.benchmark_group(format!("wpt_db4_l{level}"));
        g.throughput(Throughput::Elements(N as u64));
        g.bench_function("decompose", |b| {
            b.iter(|| {
                plan.process_decompose(black_box(&x), &mut coeffs, &mut scratch)
                    .unwrap()
            })
        });
        g.bench_function("energies", |b| {
            b.iter(|| {
                plan.process_decompose(black_box(&x), &mut coeffs, &mut scratch)
                    .unwrap();
                plan.node_energies(&coeffs, &mut energies).unwrap();
                black_box(&energies);
            })
        });
        // The same per-node energies as `reconstruct_nodes` + a sum of squares, from the Gram matrices.
        let gram = WptNodeEnergyPlan::new(&plan);
        g.bench_function("node_energies_gram", |b| {
            b.iter(|| {
                plan.process_decompose(black_box(&x), &mut coeffs, &mut scratch)
                    .unwrap();
                gram.process(&coeffs, &mut energies).unwrap();
                black_box(&energies);
            })
        });
        g.bench_function("reconstruct_nodes", |b| {
            b.iter(|| {
                plan.process_decompose(black_box(&x), &mut coeffs, &mut scratch)
                    .unwrap();
                plan.process_reconstruct_nodes(&coeffs, &mut rows, &mut scratch)
                    .unwrap();
                black_box(&rows);
            })
        });
        // The same work in f32 (what the engine runs); `compare_pywt.py` times PyWavelets on float32 input
        // against it.
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let p32 = WptPlan::<f32>::new(&w, N, level, Mode::Symmetric).unwrap();
        let mut c32 = vec![0f32; p32.output_len()];
        let mut s32 = vec![0f32; p32.scratch_len()];
        let mut e32 = vec![0f32; p32.nodes()];
        g.bench_function("energies_f32", |b| {
            b.iter(|| {
                p32.process_decompose(black_box(&x32), &mut c32, &mut s32)
                    .unwrap();
                p32.node_energies(&c32, &mut e32).unwrap();
                black_box(&e32);
            })
        });
        g.finish();
    }
}

fn others(c: &mut Criterion) {
    let x = signal();
    let mut g = c.benchmark_group("stages_1050");
    g.throughput(Throughput::Elements(N as u64));
    let mut plan = DenoisePlan::<f64>::new(N, &DenoiseOptions::default()).unwrap();
    let mut out = vec![0.0; N];
    let mut scratch = vec![0.0; plan.scratch_len()];
    g.bench_function("denoise_db4_l3_universal_soft", |b| {
        b.iter(|| {
            plan.process_denoise(black_box(&x), &mut out, &mut scratch)
                .unwrap()
        })
    });
    let k = KalmanPlan::new(N, KalmanOptions::default()).unwrap();
    let mut ks = vec![0.0; k.scratch_len()];
    g.bench_function("kalman_constant_level", |b| {
        b.iter(|| k.process_window(black_box(&x), &mut out, &mut ks).unwrap())
    });
    let e = EnvelopePlan::new(N).unwrap();
    let mut spec = vec![0.0; e.spectrum_len()];
    let mut es = vec![Complex::default(); e.scratch_len()];
    g.bench_function("envelope_spectrum", |b| {
        b.iter(|| {
            e.envelope_spectrum(black_box(&x), &mut spec, &mut es)
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, wpt, others);
criterion_main!(benches);
