//! Shared helpers of the VMD integration tests: the golden file, its signals, its `.npy` arrays.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use serde_json::Value;

/// `crates/dsp/tests/data/vmd`.
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/vmd")
}

/// `x[i] = Σ_j a_j cos(2π f_j i / N + φ_j)`, NumPy's operation order (see `gen_vmd.py`).
pub fn tone_signal(n: usize, tones: &[[f64; 3]]) -> Vec<f64> {
    let mut x = vec![0.0; n];
    for &[a, f, phi] in tones {
        for (i, v) in x.iter_mut().enumerate() {
            let arg = 2.0 * std::f64::consts::PI * f * i as f64 / n as f64 + phi;
            *v += a * arg.cos();
        }
    }
    x
}

/// One golden case.
#[derive(Debug, Clone)]
pub struct Case {
    pub id: u64,
    pub n: usize,
    pub k: usize,
    pub alpha: f64,
    pub tau: f64,
    pub dc: bool,
    pub init: String,
    pub init_omega: Option<Vec<f64>>,
    pub tol: f64,
    pub tones: Vec<[f64; 3]>,
    pub iterations: usize,
    pub omega: Vec<f64>,
    pub modes_file: Option<String>,
    pub history_file: Option<String>,
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

/// Reads `vmd_golden.json`.
pub fn golden_cases() -> Vec<Case> {
    let text =
        std::fs::read_to_string(data_dir().join("vmd_golden.json")).expect("vmd_golden.json");
    let doc: Value = serde_json::from_str(&text).expect("valid JSON");
    doc["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .map(|c| Case {
            id: c["id"].as_u64().unwrap(),
            n: c["n"].as_u64().unwrap() as usize,
            k: c["k"].as_u64().unwrap() as usize,
            alpha: c["alpha"].as_f64().unwrap(),
            tau: c["tau"].as_f64().unwrap(),
            dc: c["dc"].as_bool().unwrap(),
            init: c["init"].as_str().unwrap().to_owned(),
            init_omega: c.get("init_omega").map(floats),
            tol: c["tol"].as_f64().unwrap(),
            tones: c["tones"]
                .as_array()
                .unwrap()
                .iter()
                .map(|t| {
                    let v = floats(t);
                    [v[0], v[1], v[2]]
                })
                .collect(),
            iterations: c["iterations"].as_u64().unwrap() as usize,
            omega: floats(&c["omega"]),
            modes_file: c.get("modes_file").map(|v| v.as_str().unwrap().to_owned()),
            history_file: c
                .get("history_file")
                .map(|v| v.as_str().unwrap().to_owned()),
        })
        .collect()
}

/// Reads a float64 `.npy` file through `robodiag_io::npy`: `(shape, values)`.
pub fn read_npy_f64(path: &Path) -> (Vec<usize>, Vec<f64>) {
    let a = robodiag_io::npy::NpyArray::read(path).unwrap_or_else(|e| panic!("{e}"));
    match a.data {
        robodiag_io::npy::NpyData::F64(v) => (a.shape, v),
        robodiag_io::npy::NpyData::F32(_) => panic!("{}: expected float64 '<f8'", path.display()),
    }
}
