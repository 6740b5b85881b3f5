//! Issue #20 through the binary: each hostile or simply wrong input ends with one clear error line (or,
//! for a closed pipe, quietly), by construction: the limits refuse before the work is done, so none of
//! these runs long (no timing is asserted).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use robodiag_io::npy::{NpyArray, NpyData};

const BIN: &str = env!("CARGO_BIN_EXE_robodiag");

fn robodiag(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

/// The single `robodiag: error:` line of a failed run (no panic, exit 1).
fn error_line(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let errors: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("robodiag: error:"))
        .collect();
    assert_eq!(errors.len(), 1, "{stderr}");
    errors[0].to_owned()
}

fn repo() -> PathBuf {
    robodiag_testkit::paths::repo_root()
}

/// `count` distinct focal sets over 64 hypotheses (deterministic, about half the frame each).
fn wide_evidence(count: usize, seed: u64) -> serde_json::Value {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut map = serde_json::Map::new();
    while map.len() < count {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let names: Vec<String> = (0..64)
            .filter(|b| x >> b & 1 == 1)
            .map(|b| format!("h{b}"))
            .collect();
        if !names.is_empty() {
            map.insert(names.join(","), serde_json::json!(1.0 / count as f64));
        }
    }
    serde_json::Value::Object(map)
}

fn fuse_file(dir: &Path, name: &str, evidences: Vec<serde_json::Value>) -> PathBuf {
    let frame: Vec<String> = (0..64).map(|b| format!("h{b}")).collect();
    let path = dir.join(name);
    std::fs::write(
        &path,
        serde_json::json!({ "frame": frame, "evidences": evidences }).to_string(),
    )
    .unwrap();
    path
}

#[test]
fn fuse_two_evidences_of_2000_focal_sets_is_refused_before_combining() {
    let dir = tempfile::tempdir().unwrap();
    let path = fuse_file(
        dir.path(),
        "wide.json",
        vec![wide_evidence(2000, 1), wide_evidence(2000, 2)],
    );
    let p = path.to_str().unwrap();
    for rule in ["dempster", "pcr5", "improved"] {
        let line = error_line(&robodiag(&["fuse", "--rule", rule, p]));
        assert!(
            line.contains("evidences[0]") || line.contains("evidence 0"),
            "{line}"
        );
        assert!(line.contains("2000 focal elements; at most 1024"), "{line}");
    }
}

#[test]
fn fuse_improved_on_a_wide_frame_stops_at_its_cost_limit() {
    let dir = tempfile::tempdir().unwrap();
    let evs = (0..10).map(|i| wide_evidence(50, 10 + i)).collect();
    let path = fuse_file(dir.path(), "improved.json", evs);
    let line = error_line(&robodiag(&[
        "fuse",
        "--rule",
        "improved",
        path.to_str().unwrap(),
    ]));
    assert!(
        line.contains("combining with improved needs more than 16777216 operations"),
        "{line}"
    );
    assert!(line.contains("max_cost"), "{line}");
}

#[test]
fn fuse_a_hundred_thousand_evidences_is_refused_by_count() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("many.json");
    let one = r#"{"A": 0.6, "B": 0.4}"#;
    let text = format!(
        r#"{{"frame": ["A", "B"], "evidences": [{}]}}"#,
        vec![one; 100_000].join(",")
    );
    std::fs::write(&path, text).unwrap();
    let line = error_line(&robodiag(&["fuse", path.to_str().unwrap()]));
    assert!(line.contains("100000 evidences; at most 10000"), "{line}");
}

#[cfg(unix)]
#[test]
fn dev_zero_as_any_input_ends_with_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.npy");
    let o = out.to_str().unwrap();
    for args in [
        vec!["fuse", "/dev/zero"],
        vec!["dsp", "envelope", "--input", "/dev/zero", "--out", o],
        vec!["dsp", "vmd", "--input", "/dev/zero", "--out", o],
        vec![
            "features",
            "--pipeline",
            "/dev/zero",
            "--input",
            "/dev/null",
            "--out",
            o,
        ],
        vec!["model", "inspect", "/dev/zero"],
        vec!["replay", "/dev/zero", "--quiet"],
    ] {
        let line = error_line(&robodiag(&args));
        assert!(line.contains("/dev/zero"), "{args:?}: {line}");
    }
    // A bundle whose bundle.json is endless.
    let bundle = dir.path().join("b");
    std::fs::create_dir(&bundle).unwrap();
    std::os::unix::fs::symlink("/dev/zero", bundle.join("bundle.json")).unwrap();
    let line = error_line(&robodiag(&["model", "inspect", bundle.to_str().unwrap()]));
    assert!(line.contains("longer than the limit"), "{line}");
}

fn small_fuse(dir: &Path) -> PathBuf {
    let path = dir.join("ok.json");
    std::fs::write(
        &path,
        r#"{"frame": ["A","B"], "evidences": [{"A": 0.6, "B": 0.4}]}"#,
    )
    .unwrap();
    path
}

/// Runs with standard output a pipe whose reader is already gone (deterministic `EPIPE`).
fn with_closed_stdout(args: &[&str]) -> Output {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Command::new(BIN)
        .args(args)
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

/// A 1-D f64 signal file.
fn signal(dir: &Path, n: usize) -> PathBuf {
    let path = dir.join("x.npy");
    let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin()).collect();
    NpyArray {
        shape: vec![n],
        data: NpyData::F64(x),
    }
    .write(&path)
    .unwrap();
    path
}

#[test]
fn a_closed_pipe_ends_a_command_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let fuse = small_fuse(dir.path());
    let x = signal(dir.path(), 512);
    let out = dir.path().join("e.npy");
    let model = repo().join("models/default");
    for args in [
        vec!["fuse", fuse.to_str().unwrap()],
        vec!["model", "inspect", model.to_str().unwrap()],
        vec![
            "dsp",
            "envelope",
            "--input",
            x.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    ] {
        let o = with_closed_stdout(&args);
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(
            !stderr.contains("Broken pipe") && !stderr.contains("panicked"),
            "{stderr}"
        );
        assert!(!stderr.contains("error"), "{args:?}: {stderr}");
    }
}

#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_gives_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let fuse = small_fuse(dir.path());
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = Command::new(BIN)
        .args(["fuse", fuse.to_str().unwrap()])
        .stdout(full)
        .output()
        .unwrap();
    let line = error_line(&o);
    assert_eq!(
        line,
        "robodiag: error: writing to standard output: No space left on device (os error 28)"
    );
    // An output file on a full disk: the OS error once, after the file's name.
    let x = signal(dir.path(), 512);
    let o = robodiag(&[
        "dsp",
        "envelope",
        "--input",
        x.to_str().unwrap(),
        "--out",
        "/dev/full",
    ]);
    let line = error_line(&o);
    assert!(
        line.contains("/dev/full") && line.contains("No space left on device"),
        "{line}"
    );
    assert_eq!(line.matches("os error 28").count(), 1, "{line}");
    // An MCAP log written to a full disk says so (it said "not a readable MCAP file").
    let o = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "inner",
        "--seconds",
        "1",
        "--out",
        "/dev/full",
    ]);
    let line = error_line(&o);
    assert!(
        line.contains("/dev/full: No space left on device (os error 28)"),
        "{line}"
    );
    assert!(!line.contains("readable"), "{line}");
}

#[test]
fn dsp_vmd_arguments_are_bounded() {
    let dir = tempfile::tempdir().unwrap();
    let x = signal(dir.path(), 256);
    let out = dir.path().join("m.npy");
    let (x, o) = (x.to_str().unwrap(), out.to_str().unwrap());
    let line = error_line(&robodiag(&[
        "dsp",
        "vmd",
        "--input",
        x,
        "--k",
        "4294967296",
        "--out",
        o,
    ]));
    assert!(line.contains("--k 4294967296: at most 64 modes"), "{line}");
    let line = error_line(&robodiag(&[
        "dsp",
        "vmd",
        "--input",
        x,
        "--max-iter",
        "1000000000",
        "--tol",
        "1e-300",
        "--out",
        o,
    ]));
    assert!(
        line.contains("--max-iter 1000000000: at most 10000 sweeps"),
        "{line}"
    );
    let line = error_line(&robodiag(&[
        "dsp", "wpt", "--input", x, "--level", "60", "--out", o,
    ]));
    assert!(line.contains("--level 60: at most 12 levels"), "{line}");
    assert!(!out.exists());
}

#[test]
fn an_output_never_replaces_an_input_or_follows_a_link() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("L.mcap");
    std::fs::copy(repo().join("demo/demo.mcap"), &log).unwrap();
    let before = std::fs::read(&log).unwrap();
    let l = log.to_str().unwrap();
    let line = error_line(&robodiag(&["replay", l, "--out", l, "--quiet"]));
    assert!(line.contains("it is also an input"), "{line}");
    assert_eq!(std::fs::read(&log).unwrap(), before, "the input is intact");

    // A bundle's directory: `bundle/bundle.npy` would replace bundle.json with its sidecar.
    let bundle = dir.path().join("bundle");
    std::fs::create_dir(&bundle).unwrap();
    std::fs::write(bundle.join("bundle.json"), "{}").unwrap();
    let target = bundle.join("bundle.npy");
    let line = error_line(&robodiag(&[
        "features",
        "--pipeline",
        "generic-vibration",
        "--input",
        l,
        "--out",
        target.to_str().unwrap(),
    ]));
    assert!(line.contains("model bundle"), "{line}");
    assert_eq!(
        std::fs::read_to_string(bundle.join("bundle.json")).unwrap(),
        "{}"
    );

    #[cfg(unix)]
    {
        let victim = dir.path().join("victim.txt");
        std::fs::write(&victim, "keep").unwrap();
        let link = dir.path().join("verdicts.jsonl");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let line = error_line(&robodiag(&[
            "replay",
            l,
            "--out",
            link.to_str().unwrap(),
            "--quiet",
        ]));
        assert!(line.contains("symbolic link"), "{line}");
        assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
    }
}

#[test]
fn a_spec_or_bundle_asking_for_gigabytes_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("p.toml");
    std::fs::write(
        &spec,
        "name = \"big\"\nwindow = 4611686018427387904\nhop = 1\nchannels = [\"x\"]\n\
         [[blocks]]\nkind = \"statistics\"\nchannel = \"x\"\n",
    )
    .unwrap();
    let out = dir.path().join("f.npy");
    let line = error_line(&robodiag(&[
        "features",
        "--pipeline",
        spec.to_str().unwrap(),
        "--input",
        repo().join("demo/demo.mcap").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(line.contains("`window`: must be at most 1048576"), "{line}");

    // `model inspect` refuses a bundle whose fusion window asks for 352 GiB.
    let bundle = dir.path().join("b");
    std::fs::create_dir(&bundle).unwrap();
    let src = repo().join("models/default");
    for f in ["bundle.json", "dbn.json", "random_forest.json"] {
        std::fs::copy(src.join(f), bundle.join(f)).unwrap();
    }
    let path = bundle.join("bundle.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["fusion"]["temporal_window"] = serde_json::json!(1u64 << 31);
    std::fs::write(&path, v.to_string()).unwrap();
    let line = error_line(&robodiag(&["model", "inspect", bundle.to_str().unwrap()]));
    assert!(
        line.contains("fusion.temporal_window") && line.contains("more than the limit of 1024"),
        "{line}"
    );

    // …and one whose pipeline's window is 2^62 (the worker used to panic at the first sample); the
    // engine (replay) refuses it when it loads the bundle.
    v["fusion"]["temporal_window"] = serde_json::json!(3);
    v["pipeline"]["spec"]["window"] = serde_json::json!(1u64 << 62);
    std::fs::write(&path, v.to_string()).unwrap();
    let b = bundle.to_str().unwrap();
    let line = error_line(&robodiag(&["model", "inspect", b]));
    assert!(
        line.contains("`pipeline.spec`") && line.contains("`window`: must be at most 1048576"),
        "{line}"
    );
    let demo = repo().join("demo/demo.mcap");
    let line = error_line(&robodiag(&[
        "replay",
        demo.to_str().unwrap(),
        "--model",
        b,
        "--quiet",
    ]));
    assert!(line.contains("`window`: must be at most 1048576"), "{line}");
}

#[test]
fn model_predict_on_a_3d_file_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let model = repo().join("models/default");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("bundle.json")).unwrap()).unwrap();
    let hash = v["pipeline"]["hash"].as_str().unwrap();
    let features = dir.path().join("f.npy");
    NpyArray {
        shape: vec![2, 2, 2],
        data: NpyData::F64(vec![0.0; 8]),
    }
    .write(&features)
    .unwrap();
    std::fs::write(
        dir.path().join("f.json"),
        serde_json::json!({ "pipeline": { "hash": hash } }).to_string(),
    )
    .unwrap();
    let out = dir.path().join("p.npy");
    let line = error_line(&robodiag(&[
        "model",
        "predict",
        model.to_str().unwrap(),
        "--features",
        features.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(line.contains(features.to_str().unwrap()), "{line}");
}

#[test]
fn no_window_says_why_per_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("short.mcap");
    let l = log.to_str().unwrap();
    let o = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "inner",
        "--seconds",
        "0.1",
        "--out",
        l,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("f.npy");
    let line = error_line(&robodiag(&[
        "features",
        "--pipeline",
        "generic-vibration",
        "--input",
        l,
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(line.contains("no sensor gave a window"), "{line}");
    assert!(
        line.contains("sensor \"sim_DE\" has 1200 frames at 12000 Hz")
            && line.contains("fewer than one window of 4096"),
        "{line}"
    );
}

#[test]
fn a_sensor_pattern_of_80_stars_ends_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f.npy");
    let pattern = format!("{}X", "*".repeat(80));
    let line = error_line(&robodiag(&[
        "features",
        "--pipeline",
        "bearing-physics",
        "--input",
        repo().join("demo/demo.mcap").to_str().unwrap(),
        "--sensors",
        &pattern,
        "--out",
        out.to_str().unwrap(),
    ]));
    assert!(line.contains("no sensor of the input(s) matches"), "{line}");
}
