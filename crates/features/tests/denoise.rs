//! The pipeline spec's wavelet denoiser: golden against PyWavelets (`tests/data/denoise/gen_denoise.py`), the
//! extractor applies exactly it, and why a universal threshold from one σ hurts the energy entropy.

use robodiag_dsp::denoise::DenoisePlan;
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::spec::{PipelineSpec, wavelet_denoise_options};
use serde_json::Value;

/// The generator's `signal(n)`: an integer LCG, a sine and decaying bursts every 97 samples.
fn signal(n: usize) -> Vec<f64> {
    let mut state: u64 = 1;
    (0..n)
        .map(|i| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            let k = (i % 97) as f64;
            let burst = 2.0 * (-k / 6.0).exp() * (1.3 * k).sin();
            0.6 * u + 0.5 * (0.05 * i as f64).sin() + burst
        })
        .collect()
}

/// The case's denoise table as the TOML inline table of a spec.
fn denoise_toml(case: &Value) -> String {
    let mut fields = vec![r#"method = "wavelet""#.to_owned()];
    for (k, v) in case.as_object().unwrap() {
        fields.push(format!("{k} = {v}"));
    }
    format!("{{ {} }}", fields.join(", "))
}

fn spec_with(denoise: &str, n: usize, kind: &str) -> PipelineSpec {
    let denoise = if denoise.is_empty() {
        String::new()
    } else {
        format!("denoise = {denoise}\n")
    };
    PipelineSpec::from_toml_str(&format!(
        "name = \"t\"\nwindow = {n}\nhop = {n}\nchannels = [\"x\"]\n\n[[blocks]]\nkind = \"{kind}\"\nchannel = \"x\"\n{denoise}"
    ))
    .unwrap()
}

fn denoised(spec: &PipelineSpec, x: &[f64]) -> Vec<f64> {
    let opts = wavelet_denoise_options(spec.blocks[0].denoise().unwrap()).unwrap();
    let mut plan = DenoisePlan::<f64>::new(x.len(), &opts).unwrap();
    let mut out = vec![0.0; x.len()];
    let mut scratch = vec![0.0; plan.scratch_len()];
    plan.process_denoise(x, &mut out, &mut scratch).unwrap();
    out
}

#[test]
fn spec_denoiser_matches_pywavelets_for_every_basis_rule_and_noise() {
    let path = format!(
        "{}/tests/data/denoise/denoise_golden.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let g: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let n = g["n"].as_u64().unwrap() as usize;
    let x = signal(n);
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 8);
    for c in cases {
        let table = denoise_toml(&c["denoise"]);
        let spec = spec_with(&table, n, "statistics");
        let y = denoised(&spec, &x);
        let energy: f64 = y.iter().map(|v| v * v).sum();
        let sum: f64 = y.iter().sum();
        let wsum: f64 = y
            .iter()
            .enumerate()
            .map(|(k, v)| v * (0.7 * k as f64 + 0.3).cos())
            .sum();
        let close = |got: f64, want: &Value, what: &str| {
            let want = want.as_f64().unwrap();
            assert!(
                (got - want).abs() <= 1e-9 * (1.0 + want.abs()),
                "{table}: {what} {got} vs PyWavelets {want}"
            );
        };
        close(energy, &c["energy"], "energy");
        close(sum, &c["sum"], "sum");
        close(wsum, &c["wsum"], "weighted sum");
        for (k, w) in c["head"].as_array().unwrap().iter().enumerate() {
            close(y[k], w, &format!("y[{k}]"));
        }
        // The denoiser changed the signal (a case that thresholds nothing would pass vacuously).
        let moved: f64 = y.iter().zip(&x).map(|(a, b)| (a - b).abs()).sum();
        assert!(moved > 1.0, "{table}: output equals the input");
    }
}

#[test]
fn extractor_applies_the_spec_denoiser_before_the_block() {
    let n = 1050;
    let x = signal(n);
    let table =
        r#"{ method = "wavelet", basis = "best-shannon", noise = "per-node", rule = "sure" }"#;
    let with = spec_with(table, n, "statistics");
    let without = spec_with("", n, "statistics");
    let y = denoised(&with, &x);
    let run = |spec: &PipelineSpec, input: &[f64]| {
        let mut fx = FeatureExtractor::new(spec, 12_000.0).unwrap();
        let mut row = vec![0.0; fx.n_features()];
        fx.process_window(&[input], &WindowContext::default(), &mut row)
            .unwrap();
        row
    };
    let a = run(&with, &x);
    assert_eq!(a, run(&without, &y));
    assert_ne!(a, run(&without, &x));
}

#[test]
fn unknown_denoise_values_are_refused_and_named() {
    for (table, word) in [
        (r#"{ method = "wavelet", basis = "best" }"#, "best"),
        (r#"{ method = "wavelet", rule = "visu" }"#, "visu"),
        (r#"{ method = "wavelet", noise = "global" }"#, "global"),
    ] {
        let toml = format!(
            "name = \"t\"\nwindow = 1050\nhop = 1050\nchannels = [\"x\"]\n\n[[blocks]]\nkind = \"statistics\"\nchannel = \"x\"\ndenoise = {table}\n"
        );
        let e = PipelineSpec::from_toml_str(&toml).unwrap_err().to_string();
        assert!(e.contains(word), "{table}: {e}");
    }
}

/// Gaussian noise from an integer LCG (Box–Muller).
fn gauss(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    let mut uniform = move || {
        s = s
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            let (u, v) = (uniform(), uniform());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        })
        .collect()
}

const FS: f64 = 12_000.0;

/// A healthy bearing window at 12 kHz: a 30 Hz shaft tone and broadband vibration (σ 0.1).
fn healthy(seed: u64) -> Vec<f64> {
    let g = gauss(1050, seed);
    (0..1050)
        .map(|i| 0.3 * (2.0 * std::f64::consts::PI * 30.0 * i as f64 / FS).sin() + 0.1 * g[i])
        .collect()
}

/// The same with an outer-race-like fault: impacts at 107 Hz, each ringing a 3 kHz resonance (decay 25
/// samples) of peak `amp`, i.e. of the order of the broadband vibration, as in an early fault.
fn faulty(seed: u64, amp: f64) -> Vec<f64> {
    let mut x = healthy(seed);
    let period = (FS / 107.0) as usize;
    for start in (5..x.len()).step_by(period) {
        for (k, v) in x[start..].iter_mut().enumerate() {
            let k = k as f64;
            *v += amp * (-k / 25.0).exp() * (2.0 * std::f64::consts::PI * 3000.0 / FS * k).sin();
        }
    }
    x
}

/// The energy entropy (bits, no normalization) summed over the level-7 nodes of the 2.25–3.75 kHz
/// resonance band, for a denoise table (empty: none).
fn resonance_entropy(denoise: &str, x: &[f64]) -> f64 {
    let denoise = if denoise.is_empty() {
        String::new()
    } else {
        format!("denoise = {denoise}\n")
    };
    let spec = PipelineSpec::from_toml_str(&format!(
        "name = \"t\"\nwindow = 1050\nhop = 1050\nchannels = [\"x\"]\n\n[[blocks]]\nkind = \"wpt-energy-entropy\"\nchannel = \"x\"\n{denoise}level = 7\nnormalization = {{ method = \"none\" }}\n"
    ))
    .unwrap();
    let mut fx = FeatureExtractor::new(&spec, FS).unwrap();
    let mut row = vec![0.0; fx.n_features()];
    fx.process_window(&[x], &WindowContext::default(), &mut row)
        .unwrap();
    // Frequency order: node j covers [j, j + 1) × 6000 / 128 Hz.
    row[48..80].iter().sum()
}

/// Why the paper's denoising cost 15 points on CWRU with the spec's old default (`reports/papers.md`): the
/// universal threshold σ √(2 ln n) ≈ 3.7 σ is made to remove *every* Gaussian coefficient, and a bearing's
/// broadband vibration and an early fault's ringing are both of the order of σ, so it empties the
/// resonance band of healthy and faulty windows alike: the energy-entropy contrast the DBN needs is gone
/// (on CWRU the healthy recording keeps 0.6 % of its energy above 750 Hz and looks like outer 0.014, which
/// it is then called). SURE thresholds per node, on the best basis (the paper's §3.1 steps 2–3, the
/// bundle's setting), keep the impulses.
#[test]
fn universal_threshold_flattens_an_early_fault_and_the_papers_setting_keeps_it() {
    let universal = r#"{ method = "wavelet" }"#;
    let paper = r#"{ method = "wavelet", basis = "best-shannon", rule = "sure" }"#;
    let contrast = |d: &str| -> f64 {
        (1..=4)
            .map(|s| {
                resonance_entropy(d, &faulty(100 + s, 0.3)) - resonance_entropy(d, &healthy(s))
            })
            .sum::<f64>()
            / 4.0
    };
    let (none, uni, pap) = (contrast(""), contrast(universal), contrast(paper));
    eprintln!(
        "resonance-band entropy contrast: none {none:.4}, universal {uni:.4}, paper {pap:.4}"
    );
    assert!(none > 0.3, "the fault must show without denoising: {none}");
    assert!(uni < 0.02 * none, "universal keeps {uni} of {none}");
    assert!(
        pap > 0.25 * none,
        "the paper's setting keeps only {pap} of {none}"
    );
    assert!(pap > 20.0 * uni, "paper {pap} vs universal {uni}");
    // And the band itself: universal leaves the faulty window's resonance band (nearly) empty.
    let e_uni = resonance_entropy(universal, &faulty(101, 0.3));
    let e_pap = resonance_entropy(paper, &faulty(101, 0.3));
    assert!(e_uni < 0.1 * e_pap, "universal {e_uni} vs paper {e_pap}");
}
