//! End to end through real shared memory, separate processes: a CWRU-derived log published at full
//! speed into `robodiag daemon` (the real engine on the bundled model) gives exactly the verdicts of
//! `robodiag replay` on the same log — same windows, same classes, same masses.
//!
//! Uses the bundled model (`models/default/bundle.json`) when there is one, else the engine tests'
//! deterministic test bundle (`robodiag-testkit`: pseudo-random weights, fine for an equality test). Needs the
//! CWRU data (`../shared/data/cwru` beside the repository); skips with a message when it is absent.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_robodiag");

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

fn run_ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{cmd:?} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// (sensor, window) → the verdict's JSON.
fn by_window(jsonl: &str) -> BTreeMap<(String, u64), serde_json::Value> {
    jsonl
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            (
                (
                    v["sensor"].as_str().unwrap().to_owned(),
                    v["window"].as_u64().unwrap(),
                ),
                v,
            )
        })
        .collect()
}

#[test]
fn daemon_over_shared_memory_equals_replay() {
    let root = repo_root();
    let data = root.join("../shared/data/cwru");
    if !data.join("manifest.json").is_file() {
        eprintln!(
            "SKIP daemon_over_shared_memory_equals_replay: no CWRU data at {}",
            data.display()
        );
        return;
    }
    let bundle = match root.join("models/default") {
        b if b.join("bundle.json").is_file() => b,
        _ => robodiag_testkit::test_bundle!("daemon-e2e"),
    };
    eprintln!("e2e: bundle {}", bundle.display());
    let dir = std::env::temp_dir().join(format!("robodiag-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let log = dir.join("cwru.mcap");
    run_ok(
        Command::new(BIN)
            .args(["import", "cwru"])
            .arg(&data)
            .arg("--out")
            .arg(&log)
            .args([
                "--ids",
                "097,105,118,130",
                "--channels",
                "DE",
                "--duration",
                "3",
            ]),
    );
    let replay = dir.join("replay.jsonl");
    run_ok(
        Command::new(BIN)
            .arg("replay")
            .arg(&log)
            .arg("--model")
            .arg(&bundle)
            .arg("--out")
            .arg(&replay)
            .arg("-q"),
    );
    let expected = by_window(&std::fs::read_to_string(&replay).unwrap());
    assert!(!expected.is_empty(), "replay gave no verdicts");

    let prefix = format!("rde2e-{}/", std::process::id());
    let daemon_out = dir.join("daemon.jsonl");
    let daemon_err = dir.join("daemon.err");
    let mut daemon = Command::new(BIN)
        .args([
            "daemon",
            "--print",
            "--prefix",
            &prefix,
            "--health-period",
            "0.2",
            "--bundle",
        ])
        .arg(&bundle)
        .stdout(std::fs::File::create(&daemon_out).unwrap())
        .stderr(std::fs::File::create(&daemon_err).unwrap())
        .spawn()
        .unwrap();
    run_ok(
        Command::new(BIN)
            .arg("publish")
            .arg(&log)
            .args(["--speed", "0", "--prefix", &prefix])
            .stderr(Stdio::null()),
    );
    // Wait (bounded) until the daemon has printed every verdict replay computed.
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let n = std::fs::read_to_string(&daemon_out).map_or(0, |t| t.lines().count());
        if n >= expected.len() {
            break;
        }
        if Instant::now() > deadline {
            let _ = daemon.kill();
            panic!(
                "watchdog: the daemon printed {n} of {} verdicts:\n{}",
                expected.len(),
                std::fs::read_to_string(&daemon_err).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: kill(2) on the child we spawned.
    assert_eq!(unsafe { libc::kill(daemon.id() as i32, libc::SIGTERM) }, 0);
    let status = daemon.wait().unwrap();
    let err = std::fs::read_to_string(&daemon_err).unwrap_or_default();
    assert!(status.success(), "{status:?}\n{err}");
    let got = by_window(&std::fs::read_to_string(&daemon_out).unwrap());
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        expected.keys().collect::<Vec<_>>(),
        "same sensors and windows"
    );
    for (key, want) in &expected {
        let have = &got[key];
        for field in [
            "t_end_ns",
            "class",
            "class_id",
            "belief",
            "plausibility",
            "uncertainty",
            "conflict",
            "rule",
            "evidences",
            "masses",
        ] {
            assert_eq!(have[field], want[field], "{key:?} field {field}");
        }
    }
    let health = err
        .lines()
        .find_map(|l| l.strip_prefix("robodiag daemon: final health "))
        .unwrap();
    let health: serde_json::Value = serde_json::from_str(health).unwrap();
    assert_eq!(health["total"]["overruns"], 0, "{health}");
    assert_eq!(
        health["total"]["verdicts"],
        expected.len() as u64,
        "{health}"
    );
    eprintln!(
        "e2e: {} verdicts equal; latency p50 {} µs, p99 {} µs, max {} µs; compute p99 {} µs",
        expected.len(),
        health["total"]["latency_us"]["p50"],
        health["total"]["latency_us"]["p99"],
        health["total"]["latency_us"]["max"],
        health["total"]["compute_us"]["p99"]
    );
}
