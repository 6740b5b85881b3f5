//! Bad input through the binary: each case exits non-zero with exactly one `robodiag: error:` line that
//! names the file and what was wrong, and no panic.

use std::path::Path;
use std::process::Output;

use robodiag_io::npy::{NpyArray, NpyData};
use sha2::{Digest, Sha256};

fn robodiag(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_robodiag"))
        .args(args)
        .output()
        .unwrap()
}

/// Asserts a clean failure whose single error line contains every needle.
fn assert_clean_failure(out: &Output, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {stderr}");
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        !stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"),
        "{stderr}"
    );
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("robodiag: error:"))
        .collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    for n in needles {
        assert!(errors[0].contains(n), "{:?} lacks {n:?}", errors[0]);
    }
}

fn sha(path: &Path) -> String {
    Sha256::digest(std::fs::read(path).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// A one-recording fake CWRU set whose manifest the test edits.
fn fake_cwru(dir: &Path, data: NpyData) {
    std::fs::create_dir_all(dir.join("npy")).unwrap();
    let path = dir.join("npy/105_DE.npy");
    let n = data.len();
    NpyArray {
        shape: vec![n],
        data,
    }
    .write(&path)
    .unwrap();
    let m = serde_json::json!({"recordings": [{
        "id": "105", "label": "inner", "fault_diameter_in": 0.007, "load_hp": 0, "rpm": 1797,
        "sample_rate": 12000, "n_samples": n,
        "channels": {"DE": {"file": "npy/105_DE.npy", "dtype": "<f4", "shape": [n], "sha256": sha(&path)}}
    }]});
    std::fs::write(dir.join("manifest.json"), serde_json::to_vec(&m).unwrap()).unwrap();
}

#[test]
fn wrong_dtype_npy() {
    let dir = tempfile::tempdir().unwrap();
    fake_cwru(dir.path(), NpyData::F64(vec![0.25; 500]));
    let out = robodiag(&[
        "import",
        "cwru",
        dir.path().to_str().unwrap(),
        "--out",
        dir.path().join("o.mcap").to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &["105_DE.npy", "wrong dtype", "<f4"]);
}

#[test]
fn manifest_naming_a_missing_file() {
    let dir = tempfile::tempdir().unwrap();
    fake_cwru(dir.path(), NpyData::F32(vec![0.25; 500]));
    std::fs::remove_file(dir.path().join("npy/105_DE.npy")).unwrap();
    let out = robodiag(&[
        "import",
        "cwru",
        dir.path().to_str().unwrap(),
        "--out",
        dir.path().join("o.mcap").to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &["105_DE.npy", "No such file"]);
}

#[test]
fn sha_mismatch_and_bad_manifest() {
    let dir = tempfile::tempdir().unwrap();
    fake_cwru(dir.path(), NpyData::F32(vec![0.25; 500]));
    // Change one sample after the manifest was written.
    NpyArray {
        shape: vec![500],
        data: NpyData::F32(vec![0.5; 500]),
    }
    .write(dir.path().join("npy/105_DE.npy"))
    .unwrap();
    let d = dir.path().to_str().unwrap();
    let o = dir.path().join("o.mcap");
    let out = robodiag(&["import", "cwru", d, "--out", o.to_str().unwrap()]);
    assert_clean_failure(&out, &["105_DE.npy", "sha256 mismatch"]);
    std::fs::write(dir.path().join("manifest.json"), b"{\"recordings\": 3}").unwrap();
    let out = robodiag(&["import", "cwru", d, "--out", o.to_str().unwrap()]);
    assert_clean_failure(&out, &["manifest.json", "bad manifest"]);
}

fn good_log(path: &Path) {
    let out = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "outer",
        "--seconds",
        "0.5",
        "--seed",
        "1",
        "--out",
        path.to_str().unwrap(),
    ]);
    assert!(out.status.success());
}

#[test]
fn truncated_and_corrupt_mcap() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.mcap");
    good_log(&good);
    let bytes = std::fs::read(&good).unwrap();
    let o = dir.path().join("o.mcap");
    let out = robodiag(&[
        "import",
        "mcap",
        good.to_str().unwrap(),
        "--out",
        o.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (name, cut_or_flip) in [
        ("trunc.mcap", 0usize),
        ("trunc2.mcap", 1),
        ("flip.mcap", 2),
        ("junk.mcap", 3),
    ] {
        let path = dir.path().join(name);
        let data = match cut_or_flip {
            0 => bytes[..bytes.len() / 2].to_vec(),
            1 => bytes[..bytes.len() - 3].to_vec(),
            2 => {
                let mut b = bytes.clone();
                b[bytes.len() / 3] ^= 0xFF;
                b
            }
            _ => b"definitely not an MCAP file".to_vec(),
        };
        std::fs::write(&path, data).unwrap();
        let out = robodiag(&[
            "import",
            "mcap",
            path.to_str().unwrap(),
            "--out",
            o.to_str().unwrap(),
        ]);
        assert_clean_failure(&out, &[name, "MCAP"]);
    }
    let out = robodiag(&[
        "import",
        "mcap",
        dir.path().join("absent.mcap").to_str().unwrap(),
        "--out",
        o.to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &["absent.mcap", "No such file"]);
    // Writing onto a directory fails cleanly and names the path.
    let out = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "outer",
        "--seconds",
        "0.1",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_clean_failure(&out, &[dir.path().to_str().unwrap()]);
}

#[test]
fn bad_options() {
    let dir = tempfile::tempdir().unwrap();
    let o = dir.path().join("o.mcap");
    let o = o.to_str().unwrap();
    let out = robodiag(&[
        "simulate", "--kind", "bearing", "--fault", "cracked", "--out", o,
    ]);
    assert_clean_failure(&out, &["--fault", "cracked"]);
    let out = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "inner",
        "--seconds",
        "-2",
        "--out",
        o,
    ]);
    // clap may reject "-2" as an unknown flag (exit 2) or we reject the value (exit 1); both are clean.
    assert!(!out.status.success());
    let out = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "inner",
        "--seconds",
        "1",
        "--fs",
        "4000",
        "--resonance",
        "2500",
        "--out",
        o,
    ]);
    assert_clean_failure(&out, &["--resonance", "fs/2"]);
    // The soft actuator has no resonance to set.
    let out = robodiag(&[
        "simulate",
        "--kind",
        "soft-actuator",
        "--fault",
        "F1",
        "--resonance",
        "100",
        "--out",
        o,
    ]);
    assert_clean_failure(&out, &["--resonance", "bearing only"]);
    let out = robodiag(&[
        "simulate",
        "--kind",
        "soft-actuator",
        "--fault",
        "F1",
        "--compression",
        "brotli",
        "--out",
        o,
    ]);
    assert_clean_failure(&out, &["brotli"]);
}
