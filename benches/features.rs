//! Per-window cost of each feature stage and each built-in pipeline.
//!
//! Run: `cargo bench --bench features -- --warm-up-time 1 --measurement-time 3`.
//! Throughput is in samples per second of the window processed. The stages and the 12 kHz pipelines run on a
//! real CWRU window (105_DE; robodiag-sim's when ../shared/data is absent).

mod common;

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag_dsp::envelope::{Complex, EdgeBins, EnvelopePlan};
use robodiag_features::bearing::{BearingGeometry, FaultBandOptions, FaultBandPlan};
use robodiag_features::cloud::{BackwardCloudOptions, backward_cloud};
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::permutation::{
    MultiscaleOptions, MultiscalePermutationEntropyPlan, PermutationEntropyOptions,
    PermutationEntropyPlan,
};
use robodiag_features::spec::{BlockSpec, PipelineSpec};
use robodiag_features::spectrum::{BandSpectrumPlan, SpectralScale};
use robodiag_features::stats::{N_TIME_STATS, time_stats_into};

fn signal(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5;
            (i as f64 * 0.05).sin() + 0.3 * (i as f64 * 1.3).sin() + noise
        })
        .collect()
}

/// One real CWRU window of `n` samples (`common`: 105_DE, or robodiag-sim's when ../shared/data is absent).
fn cwru(n: usize) -> Vec<f64> {
    common::vibration_windows(n, 1).1.remove(0)
}

fn stages(c: &mut Criterion) {
    let mut g = c.benchmark_group("stage");
    let x = cwru(2500);
    g.throughput(Throughput::Elements(x.len() as u64));
    let pe = PermutationEntropyPlan::new(PermutationEntropyOptions::default()).unwrap();
    let mut s = vec![0.0; pe.scratch_len()];
    g.bench_function("pe_m3_2500", |b| {
        b.iter(|| pe.process(black_box(&x), &mut s).unwrap())
    });
    let mpe = MultiscalePermutationEntropyPlan::new(
        MultiscaleOptions {
            pe: PermutationEntropyOptions::default(),
            scales: 5,
        },
        x.len(),
    )
    .unwrap();
    let mut s = vec![0.0; mpe.scratch_len()];
    let mut o = vec![0.0; 5];
    g.bench_function("mpe_m3_s5_2500", |b| {
        b.iter(|| mpe.process(black_box(&x), &mut s, &mut o).unwrap())
    });
    g.bench_function("cloud_2500", |b| {
        b.iter(|| backward_cloud(black_box(&x), BackwardCloudOptions::default()).unwrap())
    });
    let mut o = [0.0; N_TIME_STATS];
    g.bench_function("stats_2500", |b| {
        b.iter(|| time_stats_into(black_box(&x), &mut o).unwrap())
    });
    let y = cwru(8192);
    g.throughput(Throughput::Elements(y.len() as u64));
    let env = EnvelopePlan::new(8192)
        .unwrap()
        .with_edge_bins(EdgeBins::Drop)
        .with_band(12_000.0, 2000.0, 5500.0)
        .unwrap();
    let mut power = vec![0.0; env.spectrum_len()];
    let mut env_scratch = vec![Complex::default(); env.scratch_len()];
    g.bench_function("envelope_spectrum_8192", |b| {
        b.iter(|| {
            env.envelope_power_spectrum(black_box(&y), &mut power, &mut env_scratch)
                .unwrap()
        })
    });
    let fb = FaultBandPlan::new(
        BearingGeometry::SKF_6205,
        FaultBandOptions::default(),
        env.spectrum_len(),
        env.bin_frequency(1, 12_000.0),
    )
    .unwrap();
    let mut s = vec![0.0; fb.scratch_len()];
    let mut o = vec![0.0; fb.n_outputs()];
    g.bench_function("fault_bands_8192", |b| {
        b.iter(|| {
            fb.process(black_box(&power), 29.95, &mut s, &mut o)
                .unwrap()
        })
    });
    // The default bundle's spectral bands: 64 log-relative bands over 0–4.8 kHz of a 2048-sample window.
    let z = cwru(2048);
    g.throughput(Throughput::Elements(z.len() as u64));
    let mut sb = BandSpectrumPlan::new(
        2048,
        12_000.0,
        64,
        [0.0, 4800.0],
        SpectralScale::LogRelative,
    )
    .unwrap();
    let mut o = vec![0.0; 64];
    g.bench_function("spectral_bands_64_2048", |b| {
        b.iter(|| sb.process(black_box(&z), &mut o).unwrap())
    });
    g.finish();
}

fn run_spec(c: &mut Criterion, label: &str, spec: &PipelineSpec, fs: f64) {
    let mut fx = match FeatureExtractor::new(spec, fs) {
        Ok(fx) => fx,
        Err(e) => {
            eprintln!("skipping {label}: {e}");
            return;
        }
    };
    // The vibration pipelines take a real CWRU window; the soft-actuator one (2 channels at 512 Hz) a
    // synthetic signal per channel.
    let chans: Vec<Vec<f64>> = if spec.channels.len() == 1 && fs == 12_000.0 {
        vec![cwru(fx.window_len())]
    } else {
        (0..spec.channels.len())
            .map(|c| signal(fx.window_len(), c as u64 + 3))
            .collect()
    };
    let refs: Vec<&[f64]> = chans.iter().map(Vec::as_slice).collect();
    let ctx = WindowContext { rpm: Some(1797.0) };
    let mut row = vec![0.0; fx.n_features()];
    let mut g = c.benchmark_group("pipeline");
    g.throughput(Throughput::Elements(fx.window_len() as u64));
    g.bench_function(label, |b| {
        b.iter(|| fx.process_window(black_box(&refs), &ctx, &mut row).unwrap())
    });
    g.finish();
}

fn pipelines(c: &mut Criterion) {
    let wpt = PipelineSpec::builtin("wpt-energy-entropy").unwrap();
    run_spec(c, "wpt-energy-entropy", &wpt, 12_000.0);
    let mut wpt_coef = wpt.clone();
    if let BlockSpec::WptEnergyEntropy(b) = &mut wpt_coef.blocks[0] {
        b.energy = robodiag_features::energy::EnergySource::Coefficients;
    }
    run_spec(c, "wpt-energy-entropy(coefficients)", &wpt_coef, 12_000.0);
    run_spec(
        c,
        "bearing-physics",
        &PipelineSpec::builtin("bearing-physics").unwrap(),
        12_000.0,
    );
    let vmd = PipelineSpec::builtin("vmd-mpe-cloud").unwrap();
    run_spec(c, "vmd-mpe-cloud", &vmd, 512.0);
    // Without the Kalman stage (for builds where it has not landed): VMD + MPE + cloud only.
    let mut vmd_raw = vmd.clone();
    for b in &mut vmd_raw.blocks {
        b.common_mut().denoise = None;
    }
    run_spec(c, "vmd-mpe-cloud(no-kalman)", &vmd_raw, 512.0);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = stages, pipelines
}
criterion_main!(benches);
