//! The Rust side of `bench/compare` (BENCHMARKS.md) and of `bench/icount`: every stage on one input, timed
//! call by call, its output written for the Python side to check; the same stages under callgrind; the
//! machine's peak (FMA and memory bandwidth kernels).
//!
//! ```text
//! compare list                                  stage names, one a line, with their input length
//! compare input STAGE IN.f64                    write STAGE's input (real CWRU windows, or robodiag-sim's)
//! compare run STAGE IN.f64 OUT.f64 SECONDS [X]  time STAGE on IN for SECONDS; OUT = its output;
//!                                               prints `NS batch=B t1 t2 …` (ns per call, per batch of B)
//!                                               and `HWM_KB k` (the process's peak RSS)
//! compare icount STAGE CALLS                    STAGE on robodiag-sim input, CALLS calls, no clock (callgrind)
//! compare peak                                  f64 FMA GFLOP/s (one core) and memory read/copy GB/s
//! compare [--bench]                             (cargo bench / cargo test --benches) every stage once, checked
//! ```
//!
//! `X` is the forest file for `forest_one_row` (bench/compare trains it with scikit-learn). Inputs and
//! outputs are float64 little-endian. A call that takes under 20 µs is timed in batches (the batch size is
//! printed), so the clock's own cost stays below a few per cent.

mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use common::{FS, RPM, root, sim_windows, vibration_windows};
use robodiag_dsp::denoise::DenoisePlan;
use robodiag_dsp::envelope::{Complex, EdgeBins, EnvelopePlan};
use robodiag_dsp::kalman::{KalmanOptions, KalmanPlan};
use robodiag_dsp::vmd::{VmdOptions, VmdPlan};
use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::wpt::{Mode, WptNodeEnergyPlan, WptPlan, energy};
use robodiag_features::bearing::{BearingGeometry, FaultBandOptions, FaultBandPlan};
use robodiag_features::cloud::{BackwardCloudOptions, backward_cloud};
use robodiag_features::permutation::{
    MultiscaleOptions, MultiscalePermutationEntropyPlan, PermutationEntropyOptions,
    PermutationEntropyPlan,
};
use robodiag_features::spec::{PipelineSpec, wavelet_denoise_options};
use robodiag_features::spectrum::{BandSpectrumPlan, SpectralScale};
use robodiag_features::stats::{N_TIME_STATS, time_stats_into};
use robodiag_fusion::{FusionPlan, Rule};
use robodiag_models::Bundle;
use robodiag_models::forest::{Forest, ForestFile};
use robodiag_physics::{PhysicsOptions, PhysicsPlan};

/// A stage's call: maps an input to an output (resizing it).
type StageFn = Box<dyn FnMut(&[f64], &mut Vec<f64>)>;

/// One stage, planned for its input.
struct Stage {
    run: StageFn,
}

/// Every stage: (name, input length, what the input is).
const STAGES: &[(&str, usize, &str)] = &[
    ("wpt_db4_l3_energies", 1050, "vibration"),
    ("wpt_db4_l7_energies", 1050, "vibration"),
    ("wpt_db4_l7_node_energies", 1050, "vibration"),
    ("wpt_db4_l7_node_energies_gram", 1050, "vibration"),
    ("denoise_paper", 1050, "vibration"),
    ("kalman", 2500, "vibration"),
    ("vmd_2500_k8", 2500, "vibration"),
    ("pe_m3", 2500, "vibration"),
    ("mpe_m3_s5", 2500, "vibration"),
    ("cloud", 2500, "vibration"),
    ("time_stats", 2500, "vibration"),
    ("envelope_8192", 8192, "vibration"),
    ("fault_bands_8192", 8192, "vibration"),
    ("spectral_bands_2048", 2048, "vibration"),
    ("physics_8192", 8192, "vibration"),
    ("dbn_one_row", 128, "row"),
    ("forest_one_row", 18, "row"),
    ("fusion_dempster_5", 55, "evidence"),
    ("fusion_yager_5", 55, "evidence"),
    ("fusion_murphy_5", 55, "evidence"),
    ("fusion_deng_5", 55, "evidence"),
    ("fusion_improved_5", 55, "evidence"),
    ("fusion_voting_5", 55, "evidence"),
    ("fusion_pcr5_2", 22, "evidence"),
    ("engine_default_window", 1024, "vibration"),
    ("ring_1024", 0, "none"),
    ("rtrb_1024", 0, "none"),
];

/// Classes of the fusion stages' evidences (10 classes + Θ).
const FUSION_CLASSES: usize = 10;

fn input_len(stage: &str) -> usize {
    STAGES
        .iter()
        .find(|s| s.0 == stage)
        .unwrap_or_else(|| {
            fail(&format!(
                "unknown stage {stage:?}; `compare list` names them"
            ))
        })
        .1
}

fn fail(msg: &str) -> ! {
    eprintln!("compare: {msg}");
    std::process::exit(2)
}

/// xorshift64*: rows of uniform [0, 1).
fn uniform_rows(seed: u64, n: usize) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|_| {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect()
}

/// Dense [10 singletons, Θ] evidences, mostly for class 2 with one dissenting source (as benches/fusion.rs).
fn evidences(n: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for i in 0..n {
        let mut p = [0.02; FUSION_CLASSES];
        let winner = if i == 1 { 7 } else { 2 };
        p[winner] = 0.6;
        p[(winner + i + 1) % FUSION_CLASSES] += 0.22;
        let total: f64 = p.iter().sum();
        let r = 0.8 + 0.01 * i as f64;
        out.extend(p.iter().map(|x| r * x / total));
        out.push(1.0 - r);
    }
    out
}

/// The stage's input: a signal window (CWRU when `real`, else robodiag-sim), a feature row or evidences.
fn make_input(stage: &str, real: bool) -> (String, Vec<f64>) {
    let n = input_len(stage);
    let kind = STAGES.iter().find(|s| s.0 == stage).map_or("none", |s| s.2);
    match kind {
        "vibration" if stage == "engine_default_window" => {
            // 8 windows' worth: 8192 + 7 hops of 1024 (the default bundle's window and hop).
            let len = 8192 + 7 * 1024;
            if real {
                let (src, w) = vibration_windows(len, 1);
                (src.to_owned(), w.into_iter().next().unwrap())
            } else {
                ("sim".to_owned(), sim_windows(len, 1).remove(0))
            }
        }
        "vibration" => {
            if real {
                let (src, w) = vibration_windows(n, 1);
                (src.to_owned(), w.into_iter().next().unwrap())
            } else {
                ("sim".to_owned(), sim_windows(n, 1).remove(0))
            }
        }
        "row" => ("uniform".to_owned(), uniform_rows(0x5EED, n)),
        "evidence" => ("evidence".to_owned(), evidences(n / (FUSION_CLASSES + 1))),
        _ => ("none".to_owned(), Vec::new()),
    }
}

fn rule_of(stage: &str) -> Rule {
    let name = stage
        .strip_prefix("fusion_")
        .and_then(|s| s.rsplit_once('_'))
        .map(|(r, _)| r)
        .unwrap_or("");
    Rule::ALL
        .into_iter()
        .find(|r| r.name() == name)
        .unwrap_or_else(|| fail(&format!("no fusion rule in {stage:?}")))
}

fn wpt_plan(level: usize) -> WptPlan<f64> {
    let w = Wavelet::from_name("db4").unwrap();
    WptPlan::<f64>::new(&w, 1050, level, Mode::Symmetric).unwrap()
}

/// Builds `stage` (plans, scratch) for input `x`; `extra` is the forest file of `forest_one_row`.
fn make_stage(stage: &str, x: &[f64], extra: Option<&str>) -> Stage {
    let n = x.len();
    let run: StageFn = match stage {
        "wpt_db4_l3_energies" | "wpt_db4_l7_energies" => {
            let plan = wpt_plan(if stage.contains("l3") { 3 } else { 7 });
            let mut coeffs = vec![0.0; plan.output_len()];
            let mut scratch = vec![0.0; plan.scratch_len()];
            Box::new(move |x, out| {
                out.resize(plan.nodes(), 0.0);
                plan.process_decompose(x, &mut coeffs, &mut scratch)
                    .unwrap();
                plan.node_energies(&coeffs, out).unwrap();
            })
        }
        "wpt_db4_l7_node_energies" => {
            // The first paper's energies: each level-7 node reconstructed alone, its energy.
            let plan = wpt_plan(7);
            let mut coeffs = vec![0.0; plan.output_len()];
            let mut scratch = vec![0.0; plan.scratch_len()];
            let mut rows = vec![0.0; plan.nodes() * n];
            Box::new(move |x, out| {
                plan.process_decompose(x, &mut coeffs, &mut scratch)
                    .unwrap();
                plan.process_reconstruct_nodes(&coeffs, &mut rows, &mut scratch)
                    .unwrap();
                out.clear();
                out.extend(rows.chunks_exact(n).map(energy));
            })
        }
        "wpt_db4_l7_node_energies_gram" => {
            // The same energies from the coefficients through each node's Gram matrix (no reconstruction).
            let plan = wpt_plan(7);
            let gram = WptNodeEnergyPlan::new(&plan);
            let mut coeffs = vec![0.0; plan.output_len()];
            let mut scratch = vec![0.0; plan.scratch_len()];
            Box::new(move |x, out| {
                out.resize(plan.nodes(), 0.0);
                plan.process_decompose(x, &mut coeffs, &mut scratch)
                    .unwrap();
                gram.process(&coeffs, out).unwrap();
            })
        }
        "denoise_paper" => {
            let toml = std::fs::read_to_string(root().join("models/paper-dbn-ds.toml")).unwrap();
            let spec = PipelineSpec::from_toml_str(&toml).unwrap();
            let opts = wavelet_denoise_options(spec.blocks[0].denoise().unwrap()).unwrap();
            let mut plan = DenoisePlan::<f64>::new(n, &opts).unwrap();
            let mut scratch = vec![0.0; plan.scratch_len()];
            Box::new(move |x, out| {
                out.resize(n, 0.0);
                plan.process_denoise(x, out, &mut scratch).unwrap();
            })
        }
        "kalman" => {
            let plan = KalmanPlan::new(n, KalmanOptions::default()).unwrap();
            let mut scratch = vec![0.0; plan.scratch_len()];
            Box::new(move |x, out| {
                out.resize(n, 0.0);
                plan.process_window(x, out, &mut scratch).unwrap();
            })
        }
        "vmd_2500_k8" => {
            let plan = VmdPlan::<f64>::new(n, VmdOptions::reference(8, 2000.0)).unwrap();
            let mut o = plan.make_output();
            let mut scratch = plan.make_scratch();
            Box::new(move |x, out| {
                plan.process(x, &mut o, &mut scratch).unwrap();
                out.clear();
                out.push(o.iterations() as f64);
                let mut w = o.center_frequencies().to_vec();
                w.sort_by(f64::total_cmp);
                out.extend(w);
            })
        }
        "pe_m3" => {
            let plan = PermutationEntropyPlan::new(PermutationEntropyOptions::default()).unwrap();
            let mut scratch = vec![0.0; plan.scratch_len()];
            Box::new(move |x, out| {
                out.clear();
                out.push(plan.process(x, &mut scratch).unwrap());
            })
        }
        "mpe_m3_s5" => {
            let plan = MultiscalePermutationEntropyPlan::new(
                MultiscaleOptions {
                    pe: PermutationEntropyOptions::default(),
                    scales: 5,
                },
                n,
            )
            .unwrap();
            let mut scratch = vec![0.0; plan.scratch_len()];
            Box::new(move |x, out| {
                out.resize(5, 0.0);
                plan.process(x, &mut scratch, out).unwrap();
            })
        }
        "cloud" => Box::new(move |x, out| {
            // The second paper's settings: sample variance, a negative S² − En² clamped to 0.
            let toml = BackwardCloudOptions {
                variance: robodiag_features::cloud::CloudVariance::Sample,
                negative: robodiag_features::cloud::HyperEntropyPolicy::Clamp,
            };
            let c = backward_cloud(x, toml).unwrap();
            out.clear();
            out.extend([c.ex, c.en, c.he]);
        }),
        "time_stats" => Box::new(move |x, out| {
            out.resize(N_TIME_STATS, 0.0);
            time_stats_into(x, out).unwrap();
        }),
        "envelope_8192" | "fault_bands_8192" => {
            // The default bundle's envelope: 2–5.5 kHz band, edge bins dropped; then SKF 6205 fault bands.
            let env = EnvelopePlan::new(n)
                .unwrap()
                .with_edge_bins(EdgeBins::Drop)
                .with_band(FS, 2000.0, 5500.0)
                .unwrap();
            let mut power = vec![0.0; env.spectrum_len()];
            let mut es = vec![Complex::default(); env.scratch_len()];
            let fb = FaultBandPlan::new(
                BearingGeometry::SKF_6205,
                FaultBandOptions::default(),
                env.spectrum_len(),
                env.bin_frequency(1, FS),
            )
            .unwrap();
            let mut fs = vec![0.0; fb.scratch_len()];
            let bands = stage == "fault_bands_8192";
            Box::new(move |x, out| {
                env.envelope_power_spectrum(x, &mut power, &mut es).unwrap();
                if bands {
                    out.resize(fb.n_outputs(), 0.0);
                    fb.process(&power, RPM / 60.0, &mut fs, out).unwrap();
                } else {
                    out.clear();
                    out.extend_from_slice(&power);
                }
            })
        }
        "spectral_bands_2048" => {
            // The default bundle's block: 64 log-relative bands over 0–4.8 kHz of a 2048-sample window.
            let mut plan =
                BandSpectrumPlan::new(n, FS, 64, [0.0, 4800.0], SpectralScale::LogRelative)
                    .unwrap();
            Box::new(move |x, out| {
                out.resize(64, 0.0);
                plan.process(x, out).unwrap();
            })
        }
        "physics_8192" => {
            let plan = PhysicsPlan::new(PhysicsOptions::default(), n, FS).unwrap();
            let mut scratch = plan.make_scratch();
            let mut result = plan.make_result();
            let geom = BearingGeometry::SKF_6205;
            let mut x32 = vec![0f32; n];
            Box::new(move |x, out| {
                for (d, s) in x32.iter_mut().zip(x) {
                    *d = *s as f32;
                }
                plan.process(&x32, RPM / 60.0, &geom, &mut scratch, &mut result)
                    .unwrap();
                out.clear();
                out.extend(
                    robodiag_physics::detect::Defect::ALL
                        .iter()
                        .map(|&d| result.detection(d).statistic_db),
                );
            })
        }
        "dbn_one_row" => {
            let bundle = Bundle::load(root().join("models/paper-dbn-ds")).unwrap();
            let (k, m) = (bundle.n_classes(), bundle.n_models());
            let mut scratch = vec![0.0; bundle.predict_scratch_len()];
            let mut per_model = vec![0.0; m * k];
            Box::new(move |x, out| {
                out.resize(k, 0.0);
                bundle
                    .predict_models_into(x, &mut scratch, &mut per_model, out)
                    .unwrap();
            })
        }
        "forest_one_row" => {
            let forest = match extra {
                Some(path) => {
                    let text = std::fs::read_to_string(path)
                        .unwrap_or_else(|e| fail(&format!("{path}: {e}")));
                    let file: ForestFile = serde_json::from_str(&text)
                        .unwrap_or_else(|e| fail(&format!("{path}: {e}")));
                    Forest::from_file(file).unwrap_or_else(|e| fail(&format!("{path}: {e}")))
                }
                None => synthetic_forest(),
            };
            let k = forest.n_classes();
            Box::new(move |x, out| {
                out.resize(k, 0.0);
                forest.predict_into(x, out).unwrap();
            })
        }
        s if s.starts_with("fusion_") => {
            let rule = rule_of(s);
            let plan = FusionPlan::singletons_and_theta(FUSION_CLASSES).unwrap();
            let mut ws = plan.workspace(n / plan.width());
            Box::new(move |x, out| {
                out.resize(plan.width(), 0.0);
                plan.process_combine(rule, x, &mut ws, out).unwrap();
            })
        }
        "engine_default_window" => {
            // The whole engine, default bundle: each call pushes one hop (1024 samples), i.e. one window
            // out; the first call of a run fills the 8192-sample window first.
            use robodiag::stream::SampleBlockRef;
            use robodiag::{Engine, EngineConfig};
            let config = EngineConfig::builtin_default(root().join("models/default"));
            let mut engine = Engine::new(&config).expect("the bundled model loads");
            let signal: Vec<f32> = x.iter().map(|&v| v as f32).collect();
            let mut at = 0usize;
            let mut seq = 0u64;
            let mut push = move |engine: &mut Engine, samples: &[f32], verdicts: &mut Vec<f64>| {
                let blk = SampleBlockRef {
                    sensor: "105_DE",
                    n_channels: 1,
                    sample_rate_hz: FS,
                    t_first_ns: 0,
                    sequence: seq,
                    channel_names: "",
                    samples,
                };
                seq += 1;
                engine
                    .push(&blk, &mut |v| {
                        verdicts.push(v.class_id.map_or(-1.0, |c| c as f64))
                    })
                    .unwrap();
            };
            let mut sink = Vec::new();
            push(&mut engine, &signal[..8192 - 1024], &mut sink);
            Box::new(move |_x, out| {
                out.clear();
                if at + 1024 > 7 * 1024 {
                    at = 0;
                }
                push(&mut engine, &signal[8192 - 1024 + at..8192 + at], out);
                at += 1024;
            })
        }
        "ring_1024" => Box::new(|_, out| {
            common::ring::ours(1024);
            out.clear();
        }),
        "rtrb_1024" => Box::new(|_, out| {
            common::ring::theirs(1024);
            out.clear();
        }),
        other => fail(&format!("unknown stage {other:?}")),
    };
    Stage { run }
}

/// A deterministic forest of the second paper's shape (62 trees, 18 features, 4 classes), for the self
/// check and the instruction count (bench/compare times scikit-learn's).
fn synthetic_forest() -> Forest {
    use robodiag_models::forest::{ForestKind, TreeFile};
    let mut r = uniform_rows(7, 1 << 20).into_iter();
    let mut next = move || r.next().unwrap_or(0.5);
    let trees = (0..62)
        .map(|_| {
            let mut t = TreeFile {
                children_left: vec![],
                children_right: vec![],
                feature: vec![],
                threshold: vec![],
                value: vec![],
            };
            // A complete tree of depth 10 on random features and thresholds.
            let depth = 10;
            let internal = (1usize << depth) - 1;
            for id in 0..(2 * internal + 1) {
                let leaf = id >= internal;
                t.children_left
                    .push(if leaf { -1 } else { (2 * id + 1) as i64 });
                t.children_right
                    .push(if leaf { -1 } else { (2 * id + 2) as i64 });
                t.feature
                    .push(if leaf { -2 } else { (next() * 18.0) as i64 });
                t.threshold.push(if leaf { -2.0 } else { next() });
                let v: Vec<f64> = (0..4).map(|_| next() + 1e-3).collect();
                let s: f64 = v.iter().sum();
                t.value.extend(v.iter().map(|x| x / s));
            }
            t
        })
        .collect();
    // A complete tree in breadth-first numbering is a valid sklearn-like layout (children after parents).
    Forest::from_file(ForestFile {
        format: "robodiag-forest".into(),
        version: 1,
        kind: ForestKind::RandomForest,
        n_features: 18,
        n_classes: 4,
        trees,
        feature_importances: None,
    })
    .expect("a valid synthetic forest")
}

fn read_f64(path: &str) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| fail(&format!("{path}: {e}")));
    if !bytes.len().is_multiple_of(8) {
        fail(&format!(
            "{path}: {} bytes, not a whole number of float64",
            bytes.len()
        ));
    }
    bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

fn write_f64(path: &str, v: &[f64]) {
    let bytes: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap_or_else(|e| fail(&format!("{path}: {e}")));
}

/// Times `stage` on `x` for `seconds`: per-call nanoseconds, batched so one timed batch is ≥ 20 µs.
fn time_stage(stage: &mut Stage, x: &[f64], seconds: f64) -> (usize, Vec<f64>, Vec<f64>) {
    let mut out = Vec::new();
    (stage.run)(x, &mut out);
    let t = Instant::now();
    (stage.run)(black_box(x), &mut out);
    let one = t.elapsed().as_secs_f64();
    let batch = ((20e-6 / one.max(1e-9)).ceil() as usize).clamp(1, 10_000);
    let budget = Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut ns = Vec::new();
    while ns.len() < 3 || start.elapsed() < budget {
        let t = Instant::now();
        for _ in 0..batch {
            (stage.run)(black_box(x), &mut out);
        }
        ns.push(t.elapsed().as_nanos() as f64 / batch as f64);
    }
    (batch, ns, out)
}

/// The machine's peak on one core: f64 FMA throughput (8 independent 4-wide chains, AVX2 + FMA when the
/// CPU has them) and memory bandwidth (a sum over, and a copy of, 256 MiB).
mod peak {
    use std::hint::black_box;
    use std::time::Instant;

    #[multiversion::multiversion(targets("x86_64+avx2+fma", "aarch64+neon"))]
    fn fma_chains(acc: &mut [f64; 32], m: f64, a: f64, iters: usize) {
        for _ in 0..iters {
            for v in acc.iter_mut() {
                *v = v.mul_add(m, a);
            }
        }
    }

    /// A sum in 16 independent lanes (a plain `iter().sum()` is one dependent chain, bound by add latency).
    #[multiversion::multiversion(targets("x86_64+avx2+fma", "aarch64+neon"))]
    fn sum_wide(a: &[f64]) -> f64 {
        let mut acc = [0.0f64; 16];
        for c in a.chunks_exact(16) {
            for (s, v) in acc.iter_mut().zip(c) {
                *s += v;
            }
        }
        acc.iter().sum()
    }

    /// GFLOP/s (an FMA counts 2), best of 7 runs (the machine may be shared).
    pub fn fma_gflops() -> f64 {
        let mut acc = [1.0f64; 32];
        let iters = 10_000_000;
        fma_chains(&mut acc, 0.999_999, 1e-9, 1000);
        let mut best = 0.0f64;
        for _ in 0..7 {
            let t = Instant::now();
            fma_chains(&mut acc, black_box(0.999_999), black_box(1e-9), iters);
            let s = t.elapsed().as_secs_f64();
            best = best.max((32 * 2 * iters) as f64 / s / 1e9);
        }
        black_box(&acc);
        best
    }

    /// (read GB/s, copy GB/s counting read + write) over 256 MiB, best of 3.
    pub fn bandwidth_gbs() -> (f64, f64) {
        let n = (256usize << 20) / 8;
        let a = vec![1.0f64; n];
        let mut b = vec![0.0f64; n];
        let (mut read, mut copy) = (0.0f64, 0.0f64);
        for _ in 0..3 {
            let t = Instant::now();
            let s = sum_wide(black_box(&a));
            black_box(s);
            read = read.max((n * 8) as f64 / t.elapsed().as_secs_f64() / 1e9);
            let t = Instant::now();
            b.copy_from_slice(black_box(&a));
            black_box(&b);
            copy = copy.max((2 * n * 8) as f64 / t.elapsed().as_secs_f64() / 1e9);
        }
        (read, copy)
    }

    /// Read GB/s of an L2-resident array (256 KiB summed 4000 times), best of 7.
    pub fn l2_read_gbs() -> f64 {
        let a = vec![1.0f64; (256 << 10) / 8];
        let mut best = 0.0f64;
        for _ in 0..7 {
            let t = Instant::now();
            for _ in 0..4000 {
                let s = sum_wide(black_box(&a));
                black_box(s);
            }
            best = best.max((4000 * a.len() * 8) as f64 / t.elapsed().as_secs_f64() / 1e9);
        }
        best
    }
}

fn self_check() {
    // Every stage once on robodiag-sim input: it runs, and its output is finite.
    for &(name, _, _) in STAGES {
        let (_, x) = make_input(name, false);
        let mut stage = make_stage(name, &x, None);
        let mut out = Vec::new();
        (stage.run)(&x, &mut out);
        (stage.run)(&x, &mut out);
        assert!(
            out.iter().all(|v| v.is_finite()),
            "{name}: non-finite output"
        );
        if name == "engine_default_window" {
            assert_eq!(out.len(), 1, "{name}: one verdict per hop");
        }
        eprintln!("compare: {name} ok ({} outputs)", out.len());
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    match a.as_slice() {
        ["list"] => {
            for &(name, n, kind) in STAGES {
                println!("{name} {n} {kind}");
            }
        }
        ["input", stage, path] => {
            let (source, x) = make_input(stage, true);
            write_f64(path, &x);
            println!("SOURCE {source}");
        }
        ["run", stage, input, output, seconds, rest @ ..] => {
            let x = read_f64(input);
            let seconds: f64 = seconds
                .parse()
                .ok()
                .filter(|s: &f64| s.is_finite() && *s > 0.0 && *s < 3600.0)
                .unwrap_or_else(|| fail("SECONDS: a number in (0, 3600)"));
            let mut stage = make_stage(stage, &x, rest.first().copied());
            let (batch, ns, out) = time_stage(&mut stage, &x, seconds);
            write_f64(output, &out);
            let row: Vec<String> = ns.iter().map(|v| format!("{v:.1}")).collect();
            println!("NS batch={batch} {}", row.join(" "));
            // The peak resident set of this process (its own; a parent's is not inherited across exec).
            if let Some(kb) = std::fs::read_to_string("/proc/self/status")
                .ok()
                .and_then(|s| {
                    s.lines()
                        .find_map(|l| l.strip_prefix("VmHWM:"))
                        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
                })
            {
                println!("HWM_KB {kb}");
            }
        }
        ["icount", stage, calls] => {
            let calls: usize = calls
                .parse()
                .unwrap_or_else(|_| fail("CALLS: a whole number"));
            let (_, x) = make_input(stage, false);
            let mut st = make_stage(stage, &x, None);
            let mut out = Vec::new();
            for _ in 0..calls {
                (st.run)(black_box(&x), &mut out);
            }
            black_box(&out);
        }
        ["peak"] => {
            let g = peak::fma_gflops();
            let (r, c) = peak::bandwidth_gbs();
            let l2 = peak::l2_read_gbs();
            println!("PEAK fma_gflops={g:.2} read_gbs={r:.2} copy_gbs={c:.2} l2_read_gbs={l2:.2}");
        }
        [] | ["--bench"] => self_check(),
        _ => fail(&format!(
            "unknown arguments {a:?}; see the header of benches/compare.rs"
        )),
    }
}
