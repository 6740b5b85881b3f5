//! The second paper's chain per window, as the engine runs it for `models/paper-vmd-borf/`: features
//! (sliding-window Kalman of both channels, VMD α 2000 K 8 of the force, MPE m 3 scales 1–5 of the three
//! lowest IMFs, backward cloud of the inductance; `models/paper-vmd-borf.toml`), then the bundle
//! (per-modality PCA, random forest and extra trees, confidence-weighted vote), then the fusion stage's
//! `voting` rule over the models' discounted evidence — for one 2500-sample window of each of the four
//! simulated conditions (robodiag-sim, seed 3).
//!
//! ```text
//! cargo bench --bench paper_vmd_borf -- --warm-up-time 1 --measurement-time 5
//! ```
//!
//! Comparison mode (what `bench/compare_paper_vmd_borf.py` runs): with `ROBODIAG_BENCH_COMPARE=PATH` the bench
//! writes its input windows to `PATH` (float64 little-endian, `windows × channels × 2500`), times the chain
//! for `ROBODIAG_BENCH_SECONDS` (default 3), and prints one line `PAPER_VMD_BORF_RUST windows=… seconds_per_window=…
//! cpu_seconds_per_window=… features_seconds_per_window=… models_seconds_per_window=…`, every timed
//! window's wall time in ns (`PAPER_VMD_BORF_RUST_NS …`), then each
//! window's features and fused probabilities (`PAPER_VMD_BORF_RUST_FEATURES …`,
//! `PAPER_VMD_BORF_RUST_FUSED …`) instead of running criterion.

mod common;

use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

use common::{bench_seconds, cpu_seconds, print_row, write_windows};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::spec::PipelineSpec;
use robodiag_fusion::{FusionPlan, FusionWorkspace, Rule};
use robodiag_models::Bundle;
use robodiag_sim::soft_actuator::{
    SoftActuatorFault, SoftActuatorSimOptions, simulate_soft_actuator,
};

const FAULTS: [SoftActuatorFault; 4] = [
    SoftActuatorFault::Normal,
    SoftActuatorFault::FrontBlockage,
    SoftActuatorFault::RootLeakage,
    SoftActuatorFault::MidRupture,
];

struct Chain {
    fx: FeatureExtractor,
    bundle: Bundle,
    plan: FusionPlan,
    ws: FusionWorkspace,
    row: Vec<f64>,
    scratch: Vec<f64>,
    per_model: Vec<f64>,
    fused: Vec<f64>,
    evidences: Vec<f64>,
    out: Vec<f64>,
}

impl Chain {
    fn new() -> Self {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let toml = std::fs::read_to_string(root.join("models/paper-vmd-borf.toml")).unwrap();
        let spec = PipelineSpec::from_toml_str(&toml).unwrap();
        let fx = FeatureExtractor::new(&spec, 512.0).unwrap();
        let bundle = Bundle::load(root.join("models/paper-vmd-borf")).unwrap();
        bundle.check_pipeline(&spec.hash()).unwrap();
        let (k, m) = (bundle.n_classes(), bundle.n_models());
        let plan = FusionPlan::singletons_and_theta(k).unwrap();
        let ws = plan.workspace(m);
        Self {
            row: vec![0.0; fx.n_features()],
            scratch: vec![0.0; bundle.predict_scratch_len()],
            per_model: vec![0.0; m * k],
            fused: vec![0.0; k],
            evidences: vec![0.0; m * plan.width()],
            out: vec![0.0; plan.width()],
            fx,
            bundle,
            plan,
            ws,
        }
    }

    fn features(&mut self, window: &[Vec<f64>]) {
        let refs: Vec<&[f64]> = window.iter().map(Vec::as_slice).collect();
        self.fx
            .process_window(&refs, &WindowContext::default(), &mut self.row)
            .unwrap();
    }

    fn models_and_fusion(&mut self) -> usize {
        self.bundle
            .predict_models_into(
                &self.row,
                &mut self.scratch,
                &mut self.per_model,
                &mut self.fused,
            )
            .unwrap();
        let k = self.bundle.n_classes();
        let w = self.plan.width();
        for (j, p) in self.per_model.chunks_exact(k).enumerate() {
            let r = self.bundle.reliabilities()[j];
            self.plan
                .evidence_from_probabilities(p, r, &mut self.evidences[j * w..(j + 1) * w])
                .unwrap();
        }
        self.plan
            .process_combine(Rule::Voting, &self.evidences, &mut self.ws, &mut self.out)
            .unwrap()
            .evidences
    }

    fn window(&mut self, window: &[Vec<f64>]) -> usize {
        self.features(window);
        self.models_and_fusion()
    }
}

/// One 2500-sample window (force, inductance) of each condition, from 10 s into a seed-3 simulation.
fn windows() -> Vec<Vec<Vec<f64>>> {
    FAULTS
        .iter()
        .map(|&fault| {
            let o = SoftActuatorSimOptions {
                fault,
                seconds: 20.0,
                seed: 3,
                ..SoftActuatorSimOptions::default()
            };
            let x = simulate_soft_actuator(&o).unwrap();
            let start = 5120;
            (0..2)
                .map(|c| {
                    (start..start + 2500)
                        .map(|i| f64::from(x[2 * i + c]))
                        .collect()
                })
                .collect()
        })
        .collect()
}

fn compare(path: &str) {
    let ws = windows();
    write_windows(path, &ws);
    let mut chain = Chain::new();
    for w in &ws {
        chain.window(w);
    }
    let budget = bench_seconds();
    let (t0, c0) = (Instant::now(), cpu_seconds());
    let (mut n, mut feat, mut models) = (0usize, Duration::ZERO, Duration::ZERO);
    let mut ns: Vec<u64> = Vec::new();
    while t0.elapsed() < budget {
        for w in &ws {
            let a = Instant::now();
            chain.features(black_box(w));
            let b = Instant::now();
            black_box(chain.models_and_fusion());
            let c = Instant::now();
            models += c - b;
            feat += b - a;
            ns.push(u64::try_from((c - a).as_nanos()).unwrap_or(u64::MAX));
            n += 1;
        }
    }
    let wall = t0.elapsed().as_secs_f64() / n as f64;
    let cpu = (cpu_seconds() - c0) / n as f64;
    println!(
        "PAPER_VMD_BORF_RUST windows={n} seconds_per_window={wall:.9e} cpu_seconds_per_window={cpu:.9e} \
         features_seconds_per_window={:.9e} models_seconds_per_window={:.9e}",
        feat.as_secs_f64() / n as f64,
        models.as_secs_f64() / n as f64
    );
    let times: Vec<String> = ns.iter().map(u64::to_string).collect();
    println!("PAPER_VMD_BORF_RUST_NS {}", times.join(" "));
    for w in &ws {
        chain.window(w);
        print_row("PAPER_VMD_BORF_RUST_FEATURES", &chain.row);
        print_row("PAPER_VMD_BORF_RUST_FUSED", &chain.fused);
    }
}

fn bench(c: &mut Criterion) {
    if let Ok(path) = std::env::var("ROBODIAG_BENCH_COMPARE") {
        compare(&path);
        return;
    }
    let ws = windows();
    let mut chain = Chain::new();
    let mut g = c.benchmark_group("paper_vmd_borf");
    g.throughput(Throughput::Elements(2500));
    g.bench_function("window(features+models+voting)", |b| {
        let mut i = 0;
        b.iter(|| {
            i = (i + 1) % ws.len();
            chain.window(black_box(&ws[i]))
        })
    });
    chain.features(&ws[0]);
    g.bench_function("models+voting", |b| b.iter(|| chain.models_and_fusion()));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
