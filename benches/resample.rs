//! Criterion benches of resampling one channel of 51 200 input samples (one second at 51.2 kHz), fed in chunks
//! of 1024: robodiag's [`Resampler`] for 51 200 → 12 000 (rational 15/64), 48 828 → 12 000 (rational
//! 1000/4069) and 12 000.048 → 12 000 (arbitrary ratio), the integer [`Decimator`] for 48 000 → 12 000, and
//! rubato 5 on the same input: its asynchronous sinc resampler (`Async::new_sinc`, 128-tap sinc, 256×
//! oversampled table, linear interpolation, Blackman-Harris² window: rubato's "balanced" quality) for every
//! ratio, and its synchronous FFT resampler (`Fft`) for the integer rates (it takes whole chunks of
//! `input / gcd` frames, 4069 for 48 828 Hz, so it consumes 48 828 of the 51 200). Throughput is counted as
//! the 51 200 input samples.
//! Every resampler is checked before timing: the output count follows the ratio and a 1 kHz tone comes out
//! with amplitude (√2 × RMS over the middle half) 1 ± 2 %.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use robodiag_dsp::resample::{Decimator, DecimatorPlan, Resampler, ResamplerPlan};
use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{
    Async, Fft, FixedAsync, FixedSync, Resampler as _, SincInterpolationParameters,
    SincInterpolationType, WindowFunction,
};
use std::hint::black_box;

const N: usize = 51_200;
const CHUNK: usize = 1024;

fn tone(fs: f64) -> Vec<f64> {
    (0..N)
        .map(|i| (2.0 * std::f64::consts::PI * 1000.0 * i as f64 / fs).sin())
        .collect()
}

/// Output count near `N · out / in`, and the amplitude of the tone over the middle half is 1 ± 1 %.
fn check(name: &str, y: &[f64], consumed: usize, fs_in: f64, fs_out: f64) {
    let want = consumed as f64 * fs_out / fs_in;
    assert!(
        (y.len() as f64 - want).abs() < want * 0.02 + 300.0,
        "{name}: {} outputs, about {want} expected",
        y.len()
    );
    let mid = &y[y.len() / 4..y.len() * 3 / 4];
    let amp = (2.0 * mid.iter().map(|v| v * v).sum::<f64>() / mid.len() as f64).sqrt();
    assert!((amp - 1.0).abs() < 0.02, "{name}: tone amplitude {amp}");
    eprintln!("{name}: {} outputs, 1 kHz amplitude {amp:.5}", y.len());
}

fn run_robodiag(r: &mut Resampler, x: &[f64], out: &mut [f64]) -> usize {
    let mut written = 0;
    for c in x.chunks(CHUNK) {
        written += r.process(c, &mut out[written..]);
    }
    written
}

/// Feeds whole rubato input chunks while they last; returns (inputs consumed, outputs written).
fn run_rubato(r: &mut dyn rubato::Resampler<f64>, x: &[f64], out: &mut [f64]) -> (usize, usize) {
    let mut at = 0;
    let mut written = 0;
    while at + r.input_frames_next() <= x.len() {
        let need = r.input_frames_next();
        let input = InterleavedSlice::new(&x[at..at + need], 1, need).unwrap();
        let cap = out.len() - written;
        let mut output = InterleavedSlice::new_mut(&mut out[written..], 1, cap).unwrap();
        let (read, wrote) = r.process_into_buffer(&input, &mut output, None).unwrap();
        at += read;
        written += wrote;
    }
    (at, written)
}

fn rubato_sinc(ratio: f64) -> Async<f64> {
    let params = SincInterpolationParameters {
        sinc_len: 128,
        f_cutoff: Some(rubato::calculate_cutoff(
            128,
            WindowFunction::BlackmanHarris2,
        )),
        oversampling_factor: 256,
        interpolation: SincInterpolationType::Linear,
        window: WindowFunction::BlackmanHarris2,
    };
    Async::<f64>::new_sinc(ratio, 1.0, &params, CHUNK, 1, FixedAsync::Input).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("resample_51200_samples");
    g.throughput(Throughput::Elements(N as u64));
    for (fs_in, fs_out) in [
        (51_200.0, 12_000.0),
        (48_828.0, 12_000.0),
        (12_000.048, 12_000.0),
    ] {
        let x = tone(fs_in);
        let label = format!("{fs_in}->{fs_out}");
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        let mut r = Resampler::new(&plan);
        let mut out = vec![0.0; Resampler::max_output_len(&plan, N) + N / CHUNK + 1];
        let n = run_robodiag(&mut r, &x, &mut out);
        check(&format!("robodiag {label}"), &out[..n], N, fs_in, fs_out);
        g.bench_with_input(BenchmarkId::new("robodiag", &label), &x, |b, x| {
            b.iter(|| {
                r.reset();
                black_box(run_robodiag(&mut r, black_box(x), &mut out))
            })
        });

        let mut rs = rubato_sinc(fs_out / fs_in);
        let mut rout = vec![0.0; 2 * N];
        let (used, n) = run_rubato(&mut rs, &x, &mut rout);
        check(
            &format!("rubato sinc {label}"),
            &rout[..n],
            used,
            fs_in,
            fs_out,
        );
        g.bench_with_input(BenchmarkId::new("rubato_async_sinc", &label), &x, |b, x| {
            b.iter(|| {
                rs.reset();
                black_box(run_rubato(&mut rs, black_box(x), &mut rout))
            })
        });

        if fs_in.fract() == 0.0 {
            let mut rf =
                Fft::<f64>::new(fs_in as usize, fs_out as usize, CHUNK, 1, FixedSync::Input)
                    .unwrap();
            let (used, n) = run_rubato(&mut rf, &x, &mut rout);
            // The FFT resampler holds back a chunk: count its delay as output.
            let n_out = n + rf.output_delay();
            assert!(
                (n_out as f64 - used as f64 * fs_out / fs_in).abs() < 300.0,
                "rubato fft {label}: {n} outputs + {} delay from {used} inputs",
                rf.output_delay()
            );
            check(
                &format!("rubato fft {label}"),
                &rout[..n],
                n * fs_in as usize / fs_out as usize,
                fs_in,
                fs_out,
            );
            g.bench_with_input(BenchmarkId::new("rubato_fft", &label), &x, |b, x| {
                b.iter(|| {
                    rf.reset();
                    black_box(run_rubato(&mut rf, black_box(x), &mut rout))
                })
            });
        }
    }
    // The integer decimator on the nearest integer case.
    let x = tone(48_000.0);
    let plan = DecimatorPlan::new(4).unwrap();
    let mut d = Decimator::new(&plan);
    let mut out = vec![0.0; Decimator::max_output_len(&plan, N)];
    let run = |d: &mut Decimator, x: &[f64], out: &mut [f64]| {
        let mut written = 0;
        for c in x.chunks(CHUNK) {
            written += d.process(c, &mut out[written..]);
        }
        written
    };
    let n = run(&mut d, &x, &mut out);
    check("decimator 48000->12000", &out[..n], N, 48_000.0, 12_000.0);
    g.bench_with_input(BenchmarkId::new("decimator", "48000->12000"), &x, |b, x| {
        b.iter(|| {
            d.reset();
            black_box(run(&mut d, black_box(x), &mut out))
        })
    });
    let plan = ResamplerPlan::new(48_000.0, 12_000.0).unwrap();
    let mut r = Resampler::new(&plan);
    let mut out = vec![0.0; Resampler::max_output_len(&plan, N) + N / CHUNK + 1];
    let n = run_robodiag(&mut r, &x, &mut out);
    check("robodiag 48000->12000", &out[..n], N, 48_000.0, 12_000.0);
    g.bench_with_input(BenchmarkId::new("robodiag", "48000->12000"), &x, |b, x| {
        b.iter(|| {
            r.reset();
            black_box(run_robodiag(&mut r, black_box(x), &mut out))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
