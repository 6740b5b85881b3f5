//! `robodiag dsp wpt|denoise|envelope` through the binary: shapes, dtypes, and clear errors on bad input.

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

fn error_line(out: &Output) -> String {
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

#[test]
fn wpt_writes_one_row_per_node_and_keeps_the_dtype() {
    let dir = tempfile::tempdir().unwrap();
    let x: Vec<f64> = (0..1050).map(|i| (i as f64 * 0.37).sin()).collect();
    let input = write(dir.path(), "x.npy", NpyData::F64(x.clone()), vec![1050]);
    let out = dir.path().join("y.npy").display().to_string();
    let o = robodiag(&[
        "dsp",
        "wpt",
        "--input",
        &input,
        "--wavelet",
        "db4",
        "--level",
        "3",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let y = NpyArray::read(&out).unwrap();
    assert_eq!(y.shape, vec![8, 137]); // 1050 -> 528 -> 267 -> 137
    assert!(y.data.is_f64());
    // Reconstructed nodes, frequency order: rows sum to the signal.
    let o = robodiag(&[
        "dsp",
        "wpt",
        "--input",
        &input,
        "--level",
        "2",
        "--order",
        "freq",
        "--reconstruct",
        "--out",
        &out,
    ]);
    assert!(o.status.success());
    let y = NpyArray::read(&out).unwrap();
    assert_eq!(y.shape, vec![4, 1050]);
    let v = y.data.to_f64();
    for t in (0..1050).step_by(50) {
        let s: f64 = (0..4).map(|r| v[r * 1050 + t]).sum();
        assert!((s - x[t]).abs() < 1e-9);
    }
    // f32 in, f32 out.
    let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
    let input32 = write(dir.path(), "x32.npy", NpyData::F32(x32), vec![1050]);
    let o = robodiag(&["dsp", "wpt", "--input", &input32, "--out", &out]);
    assert!(o.status.success());
    assert!(!NpyArray::read(&out).unwrap().data.is_f64());
}

#[test]
fn bad_input_gives_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("y.npy").display().to_string();
    let short = write(
        dir.path(),
        "short.npy",
        NpyData::F64(vec![0.5; 20]),
        vec![20],
    );
    let e = error_line(&robodiag(&[
        "dsp", "wpt", "--input", &short, "--level", "3", "--out", &out,
    ]));
    assert!(e.contains("short.npy") && e.contains("at least 56"), "{e}");
    let e = error_line(&robodiag(&[
        "dsp",
        "wpt",
        "--input",
        &short,
        "--wavelet",
        "db42",
        "--out",
        &out,
    ]));
    assert!(e.contains("db42") && e.contains("coif5"), "{e}");
    let e = error_line(&robodiag(&[
        "dsp", "wpt", "--input", &short, "--level", "9", "--out", &out,
    ]));
    assert!(e.contains("1..=8"), "{e}");
    let mut bad = vec![0.0; 100];
    bad[7] = f64::NAN;
    let nan = write(dir.path(), "nan.npy", NpyData::F64(bad), vec![100]);
    let e = error_line(&robodiag(&[
        "dsp", "wpt", "--input", &nan, "--level", "1", "--out", &out,
    ]));
    assert!(e.contains("nan.npy") && e.contains("sample 7"), "{e}");
    let empty = write(dir.path(), "empty.npy", NpyData::F64(vec![]), vec![0]);
    let e = error_line(&robodiag(&[
        "dsp", "denoise", "--input", &empty, "--out", &out,
    ]));
    assert!(e.contains("empty"), "{e}");
    let e = error_line(&robodiag(&[
        "dsp", "wpt", "--input", &short, "--mode", "wrap", "--out", &out,
    ]));
    assert!(e.contains("wrap") && e.contains("periodization"), "{e}");
}

#[test]
fn denoise_reports_snr_and_envelope_writes_a_spectrum() {
    let dir = tempfile::tempdir().unwrap();
    let n = 2048;
    let clean: Vec<f64> = (0..n).map(|i| (i as f64 * 0.05).sin()).collect();
    let noisy: Vec<f64> = clean
        .iter()
        .enumerate()
        .map(|(i, c)| c + 0.3 * (((i as f64 * 12.9898).sin() * 43758.5453).fract()))
        .collect();
    let input = write(dir.path(), "x.npy", NpyData::F64(noisy), vec![n]);
    let reference = write(dir.path(), "c.npy", NpyData::F64(clean), vec![n]);
    let out = dir.path().join("y.npy").display().to_string();
    let o = robodiag(&[
        "dsp", "denoise", "--input", &input, "--clean", &reference, "--level", "4", "--out", &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("SNR") && stdout.contains("RMSE"),
        "{stdout}"
    );
    assert_eq!(NpyArray::read(&out).unwrap().shape, vec![n]);
    let o = robodiag(&[
        "dsp",
        "envelope",
        "--input",
        &input,
        "--sample-rate",
        "12000",
        "--band",
        "1000:5000",
        "--out",
        &out,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(NpyArray::read(&out).unwrap().shape, vec![n / 2 + 1]);
    let e = error_line(&robodiag(&[
        "dsp", "envelope", "--input", &input, "--band", "5", "--out", &out,
    ]));
    assert!(e.contains("LO:HI"), "{e}");
}
