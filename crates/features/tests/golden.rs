//! Golden tests against the reference Python libraries (vectors and their scripts in `tests/data/`).

use robodiag_features::permutation::{
    MultiscaleOptions, MultiscalePermutationEntropyPlan, PermutationEntropyOptions,
    PermutationEntropyPlan,
};
use robodiag_features::stats::{N_TIME_STATS, time_stats_into};
use serde_json::Value;

fn load(rel: &str) -> Value {
    let path = format!("{}/tests/data/{rel}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}")))
        .unwrap()
}

fn vec_f64(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn permutation_entropy_matches_antropy() {
    let g = load("permutation/pe_golden.json");
    let cases = g["pe"].as_array().unwrap();
    assert!(cases.len() > 20);
    for c in cases {
        let plan = PermutationEntropyPlan::new(PermutationEntropyOptions {
            order: c["order"].as_u64().unwrap() as usize,
            delay: c["delay"].as_u64().unwrap() as usize,
            normalize: c["normalize"].as_bool().unwrap(),
            weighted: false,
        })
        .unwrap();
        let x = vec_f64(&c["x"]);
        let mut scratch = vec![f64::NAN; plan.scratch_len()];
        let got = plan.process(&x, &mut scratch).unwrap();
        let want = c["pe"].as_f64().unwrap();
        assert!(
            (got - want).abs() < 1e-12,
            "{}: {got} vs antropy {want}",
            c["name"]
        );
    }
}

#[test]
fn multiscale_permutation_entropy_matches_antropy_per_scale() {
    let g = load("permutation/pe_golden.json");
    for c in g["mpe"].as_array().unwrap() {
        let x = vec_f64(&c["x"]);
        let opts = MultiscaleOptions {
            pe: PermutationEntropyOptions::default(),
            scales: c["scales"].as_u64().unwrap() as usize,
        };
        let plan = MultiscalePermutationEntropyPlan::new(opts, x.len()).unwrap();
        let mut scratch = vec![-7.0; plan.scratch_len()];
        let mut out = vec![0.0; plan.n_outputs()];
        plan.process(&x, &mut scratch, &mut out).unwrap();
        let want = vec_f64(&c["mpe"]);
        for (g, w) in out.iter().zip(&want) {
            assert!((g - w).abs() < 1e-12, "{out:?} vs {want:?}");
        }
    }
}

#[test]
fn time_statistics_match_scipy() {
    let g = load("stats/stats_golden.json");
    for c in g["cases"].as_array().unwrap() {
        let x = vec_f64(&c["x"]);
        let mut out = [0.0; N_TIME_STATS];
        time_stats_into(&x, &mut out).unwrap();
        for (i, (got, want)) in out.iter().zip(vec_f64(&c["stats"])).enumerate() {
            assert!(
                (got - want).abs() <= 1e-10 * want.abs().max(1.0),
                "{} stat {i}: {got} vs {want}",
                c["name"]
            );
        }
    }
}

/// The first paper's energy entropy on PyWavelets nodes, through the extractor (both energy sources, both
/// node orders, both modes, levels 3/4/7).
#[test]
fn energy_entropy_matches_pywavelets_nodes() {
    use robodiag_features::extractor::{FeatureExtractor, WindowContext};
    use robodiag_features::spec::PipelineSpec;
    let g = load("energy/energy_golden.json");
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 6);
    for c in cases {
        let x = vec_f64(&c["x"]);
        for (energy, src) in [("reconstructed", "rec"), ("coefficients", "coef")] {
            for (order, key) in [("frequency", "freq"), ("natural", "natural")] {
                for (norm, suffix) in [("none", ""), ("window-min-max", "minmax_")] {
                    let toml = format!(
                        "name = \"g\"\nwindow = {n}\nhop = {n}\nchannels = [\"x\"]\n[[blocks]]\n\
                         kind = \"wpt-energy-entropy\"\nchannel = \"x\"\nwavelet = \"{w}\"\nlevel = {l}\n\
                         mode = \"{m}\"\nenergy = \"{energy}\"\norder = \"{order}\"\n\
                         normalization = {{ method = \"{norm}\" }}\n",
                        n = x.len(),
                        w = c["wavelet"].as_str().unwrap(),
                        l = c["level"],
                        m = c["mode"].as_str().unwrap(),
                    );
                    let spec = PipelineSpec::from_toml_str(&toml).unwrap();
                    let mut fx = FeatureExtractor::new(&spec, 12_000.0).unwrap();
                    let mut row = vec![0.0; fx.n_features()];
                    fx.process_window(&[&x], &WindowContext::default(), &mut row)
                        .unwrap();
                    let want = vec_f64(&c[format!("{src}_entropy_{suffix}{key}")]);
                    assert_eq!(row.len(), want.len());
                    for (j, (g, w)) in row.iter().zip(&want).enumerate() {
                        assert!(
                            (g - w).abs() < 1e-9,
                            "{} {} L{} {energy} {order} {norm} node {j}: {g} vs {w}",
                            c["n"],
                            c["mode"],
                            c["level"]
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn spectral_bands_match_numpy() {
    use robodiag_features::spectrum::{BandSpectrumPlan, SpectralScale};
    let g = load("spectrum/spectrum_golden.json");
    let cases = g["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for c in cases {
        let x = vec_f64(&c["x"]);
        let range = vec_f64(&c["range_hz"]);
        let scale = match c["scale"].as_str().unwrap() {
            "relative" => SpectralScale::Relative,
            _ => SpectralScale::LogRelative,
        };
        let bands = c["bands"].as_u64().unwrap() as usize;
        let mut plan = BandSpectrumPlan::new(
            x.len(),
            c["fs"].as_f64().unwrap(),
            bands,
            [range[0], range[1]],
            scale,
        )
        .unwrap();
        let mut out = vec![f64::NAN; bands];
        plan.process(&x, &mut out).unwrap();
        for (i, (got, want)) in out.iter().zip(vec_f64(&c["out"])).enumerate() {
            assert!(
                (got - want).abs() <= 1e-10 * want.abs().max(1.0),
                "{} band {i}: {got} vs numpy {want}",
                c["name"]
            );
        }
    }
}

/// The serialized forms of the built-in pipelines and of `specs/every-field.toml` (every block kind, both
/// denoisers, most fields away from their defaults): hash, canonical JSON, JSON and TOML, one spec after the
/// other.
fn spec_forms() -> String {
    use robodiag_features::spec::{BUILTIN_NAMES, PipelineSpec};
    let mut specs: Vec<PipelineSpec> = BUILTIN_NAMES
        .iter()
        .map(|n| PipelineSpec::builtin(n).unwrap())
        .collect();
    let path = format!(
        "{}/tests/data/specs/every-field.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    specs.push(PipelineSpec::from_toml_str(&std::fs::read_to_string(path).unwrap()).unwrap());
    // Added after the blessing above: the wavelet denoiser's basis, rule and noise fields (absent from the
    // other specs' forms when they are the defaults).
    let path = format!(
        "{}/tests/data/specs/denoise-fields.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    specs.push(PipelineSpec::from_toml_str(&std::fs::read_to_string(path).unwrap()).unwrap());
    let mut out = String::new();
    for s in &specs {
        let toml = s.to_toml_string().unwrap();
        out += &format!(
            "== {}\nhash {}\ncanonical {}\njson {}\ntoml:\n{toml}\n",
            s.name,
            s.hash(),
            s.canonical_json(),
            s.to_json()
        );
        assert_eq!(&PipelineSpec::from_toml_str(&toml).unwrap(), s);
        assert_eq!(
            &PipelineSpec::from_json_str(&s.to_json().to_string()).unwrap(),
            s
        );
    }
    out
}

/// Bundles and feature sidecars carry the pipeline hash, so the serialized form of a spec must not change
/// when its Rust types do. `specs/forms.txt` was written by this test (`ROBODIAG_BLESS_SPEC_FORMS=1 cargo
/// test -p robodiag-features --test golden spec_forms`) before the block kinds' common fields moved into
/// `BlockCommon`; re-bless only for a deliberate format change (and a new spec `version`).
#[test]
fn spec_forms_and_hashes_are_pinned() {
    let path = format!("{}/tests/data/specs/forms.txt", env!("CARGO_MANIFEST_DIR"));
    let got = spec_forms();
    if std::env::var_os("ROBODIAG_BLESS_SPEC_FORMS").is_some() {
        std::fs::write(&path, &got).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    for (i, (g, w)) in got.lines().zip(want.lines()).enumerate() {
        assert_eq!(g, w, "{path} line {}", i + 1);
    }
    assert_eq!(got.lines().count(), want.lines().count(), "{path}");
}
