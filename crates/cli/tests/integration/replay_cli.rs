//! `robodiag replay` end to end with the bundled model and demo log: determinism, the summary, the
//! verdict outputs, and bad input (a log with no usable channel, a bundle for another pipeline, no labels).

use std::path::{Path, PathBuf};
use std::process::Command;

use robodiag_io::log::{LogWriter, LogWriterOptions};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_robodiag")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("robodiag-replay-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn replay(args: &[&str]) -> std::process::Output {
    Command::new(bin())
        .arg("replay")
        .args(args)
        .output()
        .unwrap()
}

/// Verdict lines without the measured latency.
fn without_latency(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("latency_us");
            v
        })
        .collect()
}

#[test]
fn replay_of_the_demo_log_is_deterministic_and_scored() {
    let demo = repo().join("demo/demo.mcap");
    let model = repo().join("models/default");
    let dir = tmp("det");
    let (a, b) = (dir.join("a.jsonl"), dir.join("b.jsonl"));
    for out in [&a, &b] {
        let o = replay(&[
            demo.to_str().unwrap(),
            "--model",
            model.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "-q",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let summary = String::from_utf8_lossy(&o.stdout);
        assert!(summary.contains("accuracy:"), "{summary}");
    }
    let (va, vb) = (without_latency(&a), without_latency(&b));
    assert!(va.len() > 50, "{} verdicts", va.len());
    assert_eq!(
        va, vb,
        "two replays of one log must agree apart from latency"
    );
    // DESIGN.md's fields, the label, and masses over the classes and Θ summing to 1.
    for v in &va {
        for key in [
            "sensor",
            "window",
            "t_end_ns",
            "class",
            "class_id",
            "belief",
            "plausibility",
            "uncertainty",
            "conflict",
            "rule",
            "evidences",
            "label",
        ] {
            assert!(v.get(key).is_some(), "missing {key} in {v}");
        }
        let sum: f64 = v["masses"]
            .as_object()
            .unwrap()
            .values()
            .map(|m| m.as_f64().unwrap())
            .sum();
        assert!((sum - 1.0).abs() < 1e-9);
    }
    // The normal recording is 48 kHz: the engine decimates it and says so.
    assert!(
        va.iter()
            .any(|v| v["sensor"] == "097_DE" && v["decimation"] == 4)
    );
    // Held-out windows of the bundled model's own recordings: nearly all right.
    let right = va.iter().filter(|v| v["class"] == v["label"]).count();
    assert!(
        right as f64 >= 0.9 * va.len() as f64,
        "{right} of {} right",
        va.len()
    );
}

#[test]
fn replay_writes_an_mcap_verdict_channel_and_a_summary_json() {
    let demo = repo().join("demo/demo.mcap");
    let dir = tmp("mcap");
    let (out, summary) = (dir.join("v.mcap"), dir.join("s.json"));
    let o = replay(&[
        demo.to_str().unwrap(),
        "--model",
        repo().join("models/default").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&out).unwrap();
    let n = mcap::MessageStream::new(&bytes)
        .unwrap()
        .filter(|m| {
            let m = m.as_ref().unwrap();
            // One topic per sensor, `/robodiag/verdicts/<sensor>`.
            m.channel.topic
                == format!(
                    "/robodiag/verdicts/{}",
                    m.channel.topic.rsplit('/').next().unwrap()
                )
                && m.channel.topic.ends_with("_DE")
                && m.channel.schema.as_ref().unwrap().encoding == "jsonschema"
        })
        .count();
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(n as u64, s["windows"].as_u64().unwrap());
    assert!(s["accuracy"].as_f64().unwrap() > 0.9);
}

/// A log whose only channel is ROS 1 (`std_msgs/String`), which the reader cannot use.
fn ros1_log(path: &Path) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let schema = w
        .add_schema("std_msgs/String", "ros1msg", b"string data")
        .unwrap();
    let channel = w
        .add_channel(schema, "/chatter", "ros1", &Default::default())
        .unwrap();
    for seq in 0..3u32 {
        let mut msg = 5u32.to_le_bytes().to_vec();
        msg.extend_from_slice(b"hello");
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq,
            log_time: u64::from(seq) * 1_000_000,
            publish_time: u64::from(seq) * 1_000_000,
        };
        w.write_to_known_channel(&header, &msg).unwrap();
    }
    w.finish().unwrap();
}

/// `log` has no channel replay can use: it fails with one line saying so.
fn assert_no_usable_channel(log: &Path) {
    let o = replay(&[
        log.to_str().unwrap(),
        "--model",
        repo().join("models/default").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no usable sample channel"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
}

#[test]
fn a_ros1_log_gives_one_clear_line_real_data() {
    // The ROS 1 demo file from the mcap crate's fixtures.
    let Some(ros1) =
        robodiag_testkit::shared_data("mcap-conformance/mcap-crate-0.26.0/uncompressed.mcap")
    else {
        eprintln!("SKIP a_ros1_log_gives_one_clear_line_real_data: the shared data is not here");
        return;
    };
    assert_no_usable_channel(&ros1);
}

#[test]
fn bad_input_gives_one_clear_line() {
    let dir = tmp("bad");
    // A log without a usable channel: a ROS 1 channel only.
    let ros1 = dir.join("ros1.mcap");
    ros1_log(&ros1);
    assert_no_usable_channel(&ros1);
    // A bundle whose pipeline hash does not match its spec.
    let bundle = dir.join("bundle");
    std::fs::create_dir_all(&bundle).unwrap();
    for f in std::fs::read_dir(repo().join("models/default")).unwrap() {
        let f = f.unwrap().path();
        if f.is_file() {
            std::fs::copy(&f, bundle.join(f.file_name().unwrap())).unwrap();
        }
    }
    let path = bundle.join("bundle.json");
    let mut j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    j["pipeline"]["hash"] = serde_json::json!("feedface");
    std::fs::write(&path, serde_json::to_vec(&j).unwrap()).unwrap();
    let o = replay(&[
        repo().join("demo/demo.mcap").to_str().unwrap(),
        "--model",
        bundle.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bundle") && err.contains("hash"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    // A log without labels: replayed and summarised, but not scored.
    let unlabelled = dir.join("unlabelled.mcap");
    let mut w = LogWriter::create(&unlabelled, LogWriterOptions::default()).unwrap();
    let samples: Vec<f32> = (0..12_000).map(|i| ((i as f32) * 0.37).sin()).collect();
    w.write_recording("joint3", &["z".to_owned()], 12_000.0, 0, &samples, 256)
        .unwrap();
    w.finish().unwrap();
    let o = replay(&[
        unlabelled.to_str().unwrap(),
        "--model",
        repo().join("models/default").to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("not scored (the log carries no labels)"),
        "{out}"
    );
    assert!(out.contains("1 sensors"), "{out}");
}

/// The first paper's bundle (`models/paper-dbn-ds`) loads, runs its own pipeline (`models/paper-dbn-ds.toml`,
/// the same hash) and scores the held-out last 30 % of the paper's 7 CWRU classes at least at the paper's
/// 97.96 % through replay (DBN + improved D-S over 3 windows; `reports/papers.md`).
/// The first paper's held-out CWRU windows: its 7 classes at 0 hp, drive end, from 70 % of each recording.
fn import_paper_test_windows(data: &Path, log: &Path) {
    let o = Command::new(bin())
        .args(["import", "cwru"])
        .arg(data)
        .arg("--out")
        .arg(log)
        .args([
            "--labels",
            "normal,inner,outer",
            "--loads",
            "0",
            "--channels",
            "DE",
            "--start",
            "0.7",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn paper_dbn_ds_bundle_replays_the_held_out_windows_real_data() {
    let Some(data) =
        robodiag_testkit::shared_data("cwru").filter(|d| d.join("manifest.json").is_file())
    else {
        eprintln!("SKIP paper_dbn_ds_bundle_replays_the_held_out_windows_real_data: no CWRU data");
        return;
    };
    let spec = robodiag_features::spec::PipelineSpec::from_toml_str(
        &std::fs::read_to_string(repo().join("models/paper-dbn-ds.toml")).unwrap(),
    )
    .unwrap();
    let bundle: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("models/paper-dbn-ds/bundle.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(bundle["pipeline"]["hash"].as_str().unwrap(), spec.hash());
    assert_eq!(bundle["classes"].as_array().unwrap().len(), 7);
    let dir = tmp("paper");
    let (log, summary) = (dir.join("test.mcap"), dir.join("s.json"));
    import_paper_test_windows(&data, &log);
    let o = replay(&[
        log.to_str().unwrap(),
        "--model",
        repo().join("models/paper-dbn-ds").to_str().unwrap(),
        "--summary-json",
        summary.to_str().unwrap(),
        "-q",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["windows"].as_u64().unwrap(), 221);
    let acc = s["accuracy"].as_f64().unwrap();
    assert!(acc >= 0.9796, "paper bundle replay accuracy {acc}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--print` at a terminal is a table with a ✓/✗ column against the labels; piped, or with `--json` at
/// a terminal, JSON lines. The terminal is util-linux's `script` (a pseudo-terminal); without it the
/// table half is skipped, with a note.
#[test]
fn print_is_a_table_at_a_terminal_and_json_lines_when_piped() {
    let log = repo().join("demo/demo.mcap");
    let piped = replay(&[log.to_str().unwrap(), "--print", "-q"]);
    assert!(piped.status.success());
    let first = String::from_utf8_lossy(&piped.stdout)
        .lines()
        .next()
        .unwrap()
        .to_owned();
    let v: serde_json::Value = serde_json::from_str(&first).unwrap();
    assert!(v["class"].is_string(), "{first}");
    let at_terminal = |extra: &str| {
        Command::new("script")
            .args([
                "-qec",
                &format!("{} replay {} --print -q {extra}", bin(), log.display()),
                "/dev/null",
            ])
            .output()
    };
    let Ok(table) = at_terminal("") else {
        eprintln!("skipped the terminal half: no `script` (util-linux) here");
        return;
    };
    assert!(table.status.success(), "{table:?}");
    let text = String::from_utf8_lossy(&table.stdout);
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(
        header.contains("sensor") && header.contains("belief") && header.contains("label"),
        "{header}"
    );
    // One row per verdict, each naming its sensor (the demo log's are `<recording>_DE`).
    let rows: Vec<&str> = lines.filter(|l| l.contains("_DE ")).collect();
    assert!(rows.iter().any(|r| r.contains("✓ normal")), "{text}");
    assert!(rows.iter().all(|r| !r.starts_with('{')), "{text}");
    // Rounded for a person: no 17-digit floats in the table.
    assert!(!text.contains("0.99284523"), "{text}");
    let json = at_terminal("--json").unwrap();
    let text = String::from_utf8_lossy(&json.stdout);
    assert!(text.trim_start().starts_with('{'), "{text}");
}

/// A sensor running the default bundle and the first paper's together (`bundles = [...]`): every verdict
/// says how many evidences of each bundle it fused, and the fused accuracy on the paper's held-out CWRU
/// windows (its 7 classes, 0 hp, drive end) is at least the better of the two alone.
#[test]
fn default_and_paper_bundles_fused_on_one_sensor_real_data() {
    let Some(data) =
        robodiag_testkit::shared_data("cwru").filter(|d| d.join("manifest.json").is_file())
    else {
        eprintln!("SKIP default_and_paper_bundles_fused_on_one_sensor_real_data: no CWRU data");
        return;
    };
    let dir = tmp("two-bundles");
    let log = dir.join("test.mcap");
    import_paper_test_windows(&data, &log);
    let config = dir.join("both.toml");
    std::fs::write(
        &config,
        format!(
            "[default_sensor]\nbundles = [{:?}, {:?}]\n",
            repo().join("models/default"),
            repo().join("models/paper-dbn-ds")
        ),
    )
    .unwrap();
    let accuracy = |args: &[&str], tag: &str| {
        let (summary, out) = (
            dir.join(format!("{tag}.json")),
            dir.join(format!("{tag}.jsonl")),
        );
        let mut a = vec![log.to_str().unwrap(), "-q", "--summary-json"];
        a.push(summary.to_str().unwrap());
        a.extend(["--out", out.to_str().unwrap()]);
        a.extend(args);
        let o = replay(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
        let lines: Vec<serde_json::Value> = std::fs::read_to_string(&out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        (s["accuracy"].as_f64().unwrap(), lines)
    };
    let default = repo().join("models/default");
    let paper = repo().join("models/paper-dbn-ds");
    let (a_default, _) = accuracy(&["--model", default.to_str().unwrap()], "default");
    let (a_paper, _) = accuracy(&["--model", paper.to_str().unwrap()], "paper");
    let (a_both, lines) = accuracy(&["--config", config.to_str().unwrap()], "both");
    assert!(
        a_both >= a_default.max(a_paper),
        "fused {a_both} < default {a_default} / paper {a_paper}"
    );
    // Past each recording's first window, every verdict fused both bundles' evidence.
    let both = lines
        .iter()
        .filter(|v| v["window"].as_u64() > Some(0))
        .filter(|v| {
            v["bundles"]["default"].as_u64() >= Some(2)
                && v["bundles"]["paper-dbn-ds"].as_u64() >= Some(1)
        })
        .count();
    let later = lines
        .iter()
        .filter(|v| v["window"].as_u64() > Some(0))
        .count();
    assert!(later > 100 && both == later, "{both} of {later}");
}
