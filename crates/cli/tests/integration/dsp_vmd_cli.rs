//! `robodiag dsp vmd` through the binary: recovered centre frequencies, shape, dtype, sidecar, and one
//! clear error line for bad options and bad input.

use std::process::Output;

use robodiag_io::npy::{NpyArray, NpyData};

fn robodiag(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_robodiag"))
        .args(args)
        .output()
        .unwrap()
}

fn write(dir: &std::path::Path, name: &str, data: NpyData, shape: Vec<usize>) -> String {
    let p = dir.join(name);
    NpyArray { shape, data }.write(&p).unwrap();
    p.display().to_string()
}

fn error_text(out: &Output) -> String {
    assert!(!out.status.success(), "expected failure");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.starts_with("robodiag: error:") || stderr.contains("error:"),
        "{stderr}"
    );
    stderr
}

/// 2, 24 and 288 cycles per 1000 samples (the three-tone signal).
fn three_tones(n: usize) -> Vec<f64> {
    let tau = std::f64::consts::TAU;
    (0..n)
        .map(|i| {
            let t = i as f64 / 1000.0;
            (tau * 2.0 * t).cos() + 0.25 * (tau * 24.0 * t).cos() + (tau * 288.0 * t).cos() / 16.0
        })
        .collect()
}

fn sidecar(out: &str) -> serde_json::Value {
    let p = std::path::Path::new(out).with_extension("json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn three_tones_give_their_centre_frequencies_in_hz_and_f64_modes() {
    let dir = tempfile::tempdir().unwrap();
    let x = three_tones(1000);
    let input = write(dir.path(), "x.npy", NpyData::F64(x.clone()), vec![1000]);
    let out = dir.path().join("modes.npy").display().to_string();
    let o = robodiag(&[
        "dsp", "vmd", "--input", &input, "--k", "3", "--alpha", "2000", "--fs", "1000", "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = NpyArray::read(&out).unwrap();
    assert_eq!(m.shape, vec![3, 1000]);
    let modes = match m.data {
        NpyData::F64(v) => v,
        NpyData::F32(_) => panic!("f64 input must give f64 modes"),
    };
    let j = sidecar(&out);
    assert_eq!(j["unit"], "Hz");
    let f: Vec<f64> = j["center_frequencies"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    for (got, want) in f.iter().zip([2.0, 24.0, 288.0]) {
        assert!((got - want).abs() <= 1e-3 * want, "{f:?}");
    }
    assert!(j["iterations"].as_u64().unwrap() >= 1);
    assert!(j["converged"].is_boolean());
    assert_eq!(j["options"]["k"], 3);
    assert_eq!(j["options"]["variant"], "reference");
    assert_eq!(j["options"]["max_iterations"], 499);
    // The modes add up to (roughly) the signal: tau = 0 does not enforce it exactly.
    let err = (0..1000)
        .map(|i| (modes[i] + modes[1000 + i] + modes[2000 + i] - x[i]).powi(2))
        .sum::<f64>()
        / 1000.0;
    assert!(err.sqrt() < 0.05, "reconstruction rms {}", err.sqrt());
}

#[test]
fn f32_input_gives_f32_modes_in_cycles_per_sample_and_options_are_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let x: Vec<f32> = three_tones(1001).iter().map(|&v| v as f32).collect();
    let input = write(dir.path(), "x.npy", NpyData::F32(x), vec![1001]);
    let out = dir.path().join("m.npy").display().to_string();
    let o = robodiag(&[
        "dsp",
        "vmd",
        "--input",
        &input,
        "--k",
        "3",
        "--alpha",
        "2000",
        "--init",
        "0.001,0.03,0.3",
        "--tau",
        "0.1",
        "--tol",
        "1e-6",
        "--max-iter",
        "300",
        "--paper",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = NpyArray::read(&out).unwrap();
    assert_eq!(m.shape, vec![3, 1001]); // odd length keeps every sample
    assert!(matches!(m.data, NpyData::F32(_)));
    let j = sidecar(&out);
    assert_eq!(j["unit"], "cycles/sample");
    assert_eq!(j["options"]["variant"], "paper");
    assert_eq!(j["options"]["max_iterations"], 300);
    assert_eq!(j["options"]["tau"], 0.1);
    assert!(j["iterations"].as_u64().unwrap() <= 300);
    let f = j["center_frequencies"].as_array().unwrap();
    assert_eq!(f.len(), 3);
    let top = f[2].as_f64().unwrap();
    assert!((top - 0.288).abs() < 0.005, "{f:?}");
}

#[test]
fn bad_options_and_bad_input_give_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(
        dir.path(),
        "x.npy",
        NpyData::F64(three_tones(256)),
        vec![256],
    );
    let out = dir.path().join("m.npy").display().to_string();
    let run = |input: &str, extra: &[&str]| {
        let mut a = vec!["dsp", "vmd", "--input", input, "--out", &out];
        a.extend_from_slice(extra);
        robodiag(&a)
    };
    let e = error_text(&run(&good, &["--k", "0"]));
    assert!(e.contains("K = 0"), "{e}");
    let e = error_text(&run(&good, &["--alpha", "0"]));
    assert!(e.contains("alpha"), "{e}");
    let e = error_text(&run(&good, &["--alpha", "-5"]));
    assert!(e.contains("alpha"), "{e}");
    let e = error_text(&run(&good, &["--k", "3", "--init", "0.1,0.2"]));
    assert!(e.contains("expected 3"), "{e}");
    let e = error_text(&run(&good, &["--init", "sideways"]));
    assert!(e.contains("--init"), "{e}");
    let e = error_text(&run(&good, &["--fs", "-1"]));
    assert!(e.contains("--fs"), "{e}");

    let mut x = three_tones(256);
    x[17] = f64::NAN;
    let nan = write(dir.path(), "nan.npy", NpyData::F64(x), vec![256]);
    let e = error_text(&run(&nan, &[]));
    assert!(
        e.contains("nan.npy") && e.to_lowercase().contains("nan"),
        "{e}"
    );

    let short = write(
        dir.path(),
        "short.npy",
        NpyData::F64(vec![1.0, 2.0, 3.0]),
        vec![3],
    );
    let e = error_text(&run(&short, &[]));
    assert!(e.contains("short.npy") && e.contains("at least 4"), "{e}");

    let two_d = write(
        dir.path(),
        "two.npy",
        NpyData::F64(vec![0.5; 512]),
        vec![2, 256],
    );
    let e = error_text(&run(&two_d, &[]));
    assert!(e.contains("two.npy") && e.contains("1-D"), "{e}");
    assert!(!std::path::Path::new(&out).exists(), "no output on error");
}
