//! `robodiag_dsp::resample` against scipy (vectors made by `tests/data/resample/gen_resample.py`).

use robodiag_dsp::resample::{Decimator, DecimatorPlan};

#[test]
fn matches_scipy_decimation_fir_in_any_chunking() {
    let text = include_str!("data/resample/resample_golden.json");
    let golden: serde_json::Value = serde_json::from_str(text).unwrap();
    for case in golden["cases"].as_array().unwrap() {
        let q = case["factor"].as_u64().unwrap() as usize;
        let vec = |k: &str| -> Vec<f64> {
            case[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let (taps, x, y) = (vec("taps"), vec("x"), vec("y"));
        let plan = DecimatorPlan::new(q).unwrap();
        for (a, b) in plan.taps().iter().zip(&taps) {
            assert!((a - b).abs() < 1e-15, "q={q}: tap {a} vs scipy {b}");
        }
        for chunk in [1, 7, 64, x.len()] {
            let mut d = Decimator::new(&plan);
            let mut out = Vec::new();
            let mut buf = vec![0.0; chunk];
            for part in x.chunks(chunk) {
                let n = d.process(part, &mut buf);
                out.extend_from_slice(&buf[..n]);
            }
            assert_eq!(out.len(), y.len(), "q={q} chunk={chunk}");
            for (i, (a, b)) in out.iter().zip(&y).enumerate() {
                assert!(
                    (a - b).abs() < 1e-12,
                    "q={q} chunk={chunk} [{i}]: {a} vs scipy {b}"
                );
            }
        }
    }
}

#[test]
fn lowpass_matches_scipy_firwin_and_lfilter() {
    let text = include_str!("data/resample/lowpass_golden.json");
    let golden: serde_json::Value = serde_json::from_str(text).unwrap();
    for case in golden["cases"].as_array().unwrap() {
        let vec = |k: &str| -> Vec<f64> {
            case[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let cutoff = case["cutoff"].as_f64().unwrap();
        let n = case["numtaps"].as_u64().unwrap() as usize;
        let plan = DecimatorPlan::lowpass(cutoff, n).unwrap();
        for (a, b) in plan.taps().iter().zip(vec("taps")) {
            assert!((a - b).abs() < 1e-15, "tap {a} vs scipy {b}");
        }
        let mut d = Decimator::new(&plan);
        let y: Vec<f64> = vec("x")
            .iter()
            .map(|&x| d.process_one(x).unwrap())
            .collect();
        for (a, b) in y.iter().zip(vec("y")) {
            assert!((a - b).abs() < 1e-12, "{a} vs scipy {b}");
        }
    }
}
