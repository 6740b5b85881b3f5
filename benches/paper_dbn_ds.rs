//! The first paper's chain per window, as the engine runs it for `models/paper-dbn-ds/`: features
//! (wavelet-packet denoising — db4 level 3, best Shannon basis, SURE, soft — then the db4 level-7
//! energy-entropy vector of 128 nodes; `models/paper-dbn-ds.toml`, the bundle's own spec), the bundle's
//! min–max scaler and DBN 128-100-36-7, the DBN's evidence Shafer-discounted by its reliability, the improved
//! D-S rule over the sensor's last 3 windows (`temporal_window` of `bundle.json`, the oldest first, as the
//! engine batches them) and the decision — for 3 consecutive 1050-sample windows of each of the bundle's 7
//! CWRU 12 kHz drive-end recordings (097 decimated to 12 kHz, 105, 169, 209, 130, 197, 234; from 70 % of
//! each recording, in the held-out part), one evidence history per recording. Without
//! `../shared/data/cwru` (or with `ROBODIAG_BENCH_SIM` set) it says so and runs on robodiag-sim bearing
//! windows of the same 7 classes (seed 3, 1 s each, from the third window on).
//!
//! ```text
//! cargo bench --bench paper_dbn_ds -- --warm-up-time 1 --measurement-time 5
//! ```
//!
//! Comparison mode (what `bench/compare_paper_dbn_ds.py` runs): with `ROBODIAG_BENCH_COMPARE=PATH` the bench
//! writes its input windows to `PATH` (float64 little-endian, `windows × 1050`, recording-major), times the
//! chain for `ROBODIAG_BENCH_SECONDS` (default 3) and prints `PAPER_DBN_DS_RUST windows=… source=…
//! seconds_per_window=… cpu_seconds_per_window=… features=… denoise=… models=… fusion=…` (seconds per
//! window; `denoise` is the denoiser alone, timed apart, a part of `features`), `PAPER_DBN_DS_RUST_NS …`
//! (every timed window's wall time in ns), then each window's features and fused mass (`[singletons…, Θ]`)
//! from a fresh start (`PAPER_DBN_DS_RUST_FEATURES …`, `PAPER_DBN_DS_RUST_FUSED …`) instead of running
//! criterion.

mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use common::{bench_seconds, cpu_seconds, print_row, root, write_windows};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag_dsp::denoise::DenoisePlan;
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::spec::{PipelineSpec, wavelet_denoise_options};
use robodiag_fusion::{
    DecisionOptions, EvidenceHistory, FusionPlan, FusionWorkspace, Rule, RuleChoice,
};
use robodiag_models::Bundle;
use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};

/// Windows per recording, fused together (the bundle's `temporal_window`).
const PER_RECORDING: usize = 3;

/// The bundle's classes' CWRU recordings (TRAINED_WITH.md), with the simulator's stand-in for each.
const RECORDINGS: [(&str, BearingFault, f64); 7] = [
    ("097_DE_12k", BearingFault::Normal, 0.0),
    ("105_DE", BearingFault::Inner, 0.007),
    ("169_DE", BearingFault::Inner, 0.014),
    ("209_DE", BearingFault::Inner, 0.021),
    ("130_DE", BearingFault::Outer, 0.007),
    ("197_DE", BearingFault::Outer, 0.014),
    ("234_DE", BearingFault::Outer, 0.021),
];

struct Chain {
    fx: FeatureExtractor,
    bundle: Bundle,
    plan: FusionPlan,
    ws: FusionWorkspace,
    rule: Rule,
    decision: DecisionOptions,
    row: Vec<f64>,
    scratch: Vec<f64>,
    per_model: Vec<f64>,
    voted: Vec<f64>,
    evidence: Vec<f64>,
    /// One evidence history per recording (a sensor each).
    histories: Vec<EvidenceHistory>,
    batch: EvidenceHistory,
    fused: Vec<f64>,
    /// The pipeline's denoiser alone, for the per-stage split.
    denoise: DenoisePlan<f64>,
    denoised: Vec<f64>,
    denoise_scratch: Vec<f64>,
}

impl Chain {
    fn new(n_histories: usize) -> Self {
        let bundle = Bundle::load(root().join("models/paper-dbn-ds")).unwrap();
        // The spec the bundle was trained with (the same as models/paper-dbn-ds.toml).
        let toml = std::fs::read_to_string(root().join("models/paper-dbn-ds.toml")).unwrap();
        let spec = PipelineSpec::from_toml_str(&toml).unwrap();
        bundle.check_pipeline(&spec.hash()).unwrap();
        let fx = FeatureExtractor::new(&spec, spec.sample_rate_hz.unwrap_or(12_000.0)).unwrap();
        let fs = *bundle.fusion();
        let rule = match fs.rule {
            RuleChoice::Fixed(r) => r,
            RuleChoice::Auto => panic!("paper-dbn-ds fuses with a fixed rule"),
        };
        let decision = DecisionOptions {
            min_belief: fs.min_belief,
            max_uncertainty: fs.max_uncertainty,
            min_margin: fs.min_margin,
            ..DecisionOptions::default()
        };
        let (k, m) = (bundle.n_classes(), bundle.n_models());
        let plan = FusionPlan::singletons_and_theta(k).unwrap();
        let cap = fs.temporal_window * m;
        let opts = wavelet_denoise_options(spec.blocks[0].denoise().unwrap()).unwrap();
        let denoise = DenoisePlan::new(fx.window_len(), &opts).unwrap();
        Self {
            row: vec![0.0; fx.n_features()],
            scratch: vec![0.0; bundle.predict_scratch_len()],
            per_model: vec![0.0; m * k],
            voted: vec![0.0; k],
            evidence: vec![0.0; plan.width()],
            histories: (0..n_histories)
                .map(|_| plan.history(cap).unwrap())
                .collect(),
            batch: plan.history(cap).unwrap(),
            ws: plan.workspace(cap),
            fused: vec![0.0; plan.width()],
            denoised: vec![0.0; fx.window_len()],
            denoise_scratch: vec![0.0; denoise.scratch_len()],
            denoise,
            fx,
            bundle,
            plan,
            rule,
            decision,
        }
    }

    fn features(&mut self, window: &[f64]) {
        self.fx
            .process_window(&[window], &WindowContext::default(), &mut self.row)
            .unwrap();
    }

    /// Scaler + DBN, then this window's evidence into the recording's history.
    fn models(&mut self, recording: usize) {
        self.bundle
            .predict_models_into(
                &self.row,
                &mut self.scratch,
                &mut self.per_model,
                &mut self.voted,
            )
            .unwrap();
        let k = self.bundle.n_classes();
        for (p, &r) in self
            .per_model
            .chunks_exact(k)
            .zip(self.bundle.reliabilities())
        {
            self.plan
                .evidence_from_probabilities(p, r, &mut self.evidence)
                .unwrap();
            self.histories[recording].push(&self.evidence).unwrap();
        }
    }

    /// The improved D-S rule over the recording's last windows (oldest first) and the decision.
    fn fusion(&mut self, recording: usize) -> bool {
        self.batch.clear();
        for row in self.histories[recording].iter_oldest_first() {
            self.batch.push(row).unwrap();
        }
        if self.batch.len() == 1 {
            self.fused.copy_from_slice(self.batch.evidences());
        } else {
            self.plan
                .process_combine(
                    self.rule,
                    self.batch.evidences(),
                    &mut self.ws,
                    &mut self.fused,
                )
                .unwrap();
        }
        matches!(
            self.plan.decide(&self.fused, &self.decision),
            robodiag_fusion::Decision::Class { .. }
        )
    }

    fn window(&mut self, window: &[f64], recording: usize) -> bool {
        self.features(window);
        self.models(recording);
        self.fusion(recording)
    }

    fn denoise_only(&mut self, window: &[f64]) {
        self.denoise
            .process_denoise(window, &mut self.denoised, &mut self.denoise_scratch)
            .unwrap();
    }
}

/// `PER_RECORDING` consecutive windows of each recording: CWRU's, or the simulator's when absent.
fn recordings(n: usize) -> (String, Vec<Vec<Vec<f64>>>) {
    let dir = root().join("../shared/data/cwru");
    let forced = std::env::var_os("ROBODIAG_BENCH_SIM").is_some();
    let cwru: Result<Vec<Vec<Vec<f64>>>, String> = if forced {
        Err("ROBODIAG_BENCH_SIM is set".to_owned())
    } else if dir.join("manifest.json").exists() {
        RECORDINGS
            .iter()
            .map(|(id, _, _)| {
                let x = common::read_f32_npy(&dir.join(format!("npy/{id}.npy")))?;
                let start = (x.len() * 7 / 10) / n * n;
                if start + PER_RECORDING * n > x.len() {
                    return Err(format!("{id}: too short"));
                }
                Ok((0..PER_RECORDING)
                    .map(|w| x[start + w * n..start + (w + 1) * n].to_vec())
                    .collect())
            })
            .collect()
    } else {
        Err(format!("{} not found", dir.display()))
    };
    match cwru {
        Ok(r) => ("cwru".to_owned(), r),
        Err(why) => {
            println!("SKIP CWRU windows ({why}); running on robodiag-sim bearing windows instead");
            let sim = RECORDINGS
                .iter()
                .map(|&(_, fault, diameter_in)| {
                    let o = BearingSimOptions {
                        fault,
                        diameter_in: if diameter_in > 0.0 {
                            diameter_in
                        } else {
                            0.007
                        },
                        seconds: 1.0,
                        seed: 3,
                        ..BearingSimOptions::default()
                    };
                    let x = simulate_bearing(&o).unwrap();
                    (0..PER_RECORDING)
                        .map(|w| {
                            x[(w + 2) * n..(w + 3) * n]
                                .iter()
                                .map(|&v| f64::from(v))
                                .collect()
                        })
                        .collect()
                })
                .collect();
            ("sim".to_owned(), sim)
        }
    }
}

fn compare(path: &str) {
    let mut chain = Chain::new(RECORDINGS.len());
    let n = chain.fx.window_len();
    let (source, recs) = recordings(n);
    let flat: Vec<Vec<Vec<f64>>> = recs.iter().flatten().map(|w| vec![w.clone()]).collect();
    write_windows(path, &flat);
    // Warm up: every history full.
    for (r, rec) in recs.iter().enumerate() {
        for w in rec {
            chain.window(w, r);
        }
    }
    let budget = bench_seconds();
    let (t0, c0) = (Instant::now(), cpu_seconds());
    let (mut feat, mut models, mut fusion) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
    let mut ns: Vec<u64> = Vec::with_capacity(1 << 16);
    while t0.elapsed() < budget {
        for (r, rec) in recs.iter().enumerate() {
            for w in rec {
                let a = Instant::now();
                chain.features(black_box(w));
                let b = Instant::now();
                chain.models(r);
                let c = Instant::now();
                black_box(chain.fusion(r));
                let d = Instant::now();
                feat += b - a;
                models += c - b;
                fusion += d - c;
                ns.push(u64::try_from((d - a).as_nanos()).unwrap_or(u64::MAX));
            }
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    let cpu = cpu_seconds() - c0;
    let count = ns.len();
    // The denoiser alone, on the same windows (a part of `features`).
    let (t1, mut dn) = (Instant::now(), 0usize);
    while t1.elapsed() < budget / 4 {
        for w in recs.iter().flatten() {
            chain.denoise_only(black_box(w));
            dn += 1;
        }
    }
    let per = |d: Duration| d.as_secs_f64() / count as f64;
    println!(
        "PAPER_DBN_DS_RUST windows={count} source={source} seconds_per_window={:.9e} \
         cpu_seconds_per_window={:.9e} features={:.9e} denoise={:.9e} models={:.9e} fusion={:.9e}",
        wall / count as f64,
        cpu / count as f64,
        per(feat),
        t1.elapsed().as_secs_f64() / dn as f64,
        per(models),
        per(fusion),
    );
    let times: Vec<String> = ns.iter().map(u64::to_string).collect();
    println!("PAPER_DBN_DS_RUST_NS {}", times.join(" "));
    let mut fresh = Chain::new(RECORDINGS.len());
    for (r, rec) in recs.iter().enumerate() {
        for w in rec {
            fresh.window(w, r);
            print_row("PAPER_DBN_DS_RUST_FEATURES", &fresh.row);
            print_row("PAPER_DBN_DS_RUST_FUSED", &fresh.fused);
        }
    }
}

fn bench(c: &mut Criterion) {
    if let Ok(path) = std::env::var("ROBODIAG_BENCH_COMPARE") {
        compare(&path);
        return;
    }
    let mut chain = Chain::new(RECORDINGS.len());
    let n = chain.fx.window_len();
    let (source, recs) = recordings(n);
    let windows: Vec<(usize, &[f64])> = recs
        .iter()
        .enumerate()
        .flat_map(|(r, rec)| rec.iter().map(move |w| (r, w.as_slice())))
        .collect();
    for &(r, w) in &windows {
        chain.window(w, r);
    }
    let mut g = c.benchmark_group(format!("paper_dbn_ds/{source}"));
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("window(features+dbn+improved D-S over 3)", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % windows.len();
            let (r, w) = windows[i];
            chain.window(black_box(w), r)
        })
    });
    g.bench_function("features", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % windows.len();
            chain.features(black_box(windows[i].1));
        })
    });
    g.bench_function("denoise", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % windows.len();
            chain.denoise_only(black_box(windows[i].1));
        })
    });
    chain.features(windows[0].1);
    g.bench_function("dbn+improved D-S over 3", |b| {
        b.iter(|| {
            chain.models(0);
            chain.fusion(0)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
