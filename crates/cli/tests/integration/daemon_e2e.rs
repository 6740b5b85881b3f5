//! End to end through real shared memory, separate processes: a log published at full speed into
//! `robodiag daemon` (the real engine) gives exactly the verdicts of `robodiag replay` on the same log —
//! same windows, same classes, same masses.
//!
//! Uses the bundled model (`models/default/bundle.json`) when there is one, else the engine tests'
//! deterministic test bundle (`robodiag-testkit`: pseudo-random weights, fine for an equality test).
//! [`daemon_over_shared_memory_equals_replay`] runs everywhere on simulated bearings (`robodiag simulate`:
//! four sensors, one per fault, one of them at 48 kHz so the engine decimates it);
//! [`daemon_over_shared_memory_equals_replay_real_data`] repeats it on CWRU recordings when
//! `../shared/data/cwru` (or `$ROBODIAG_SHARED_DATA/cwru`) is there and skips otherwise.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use robodiag_io::log::{LogBlock, LogReader, LogWriter, LogWriterOptions};

const BIN: &str = env!("CARGO_BIN_EXE_robodiag");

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

/// A fresh directory for one test.
fn tmp(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("robodiag-e2e-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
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

/// Four simulated bearings in one log, `sim<k>_DE` (sensors named `<recording>_<channel>` like the
/// CWRU import), their blocks interleaved in time: `robodiag simulate` writes each, this merges them.
fn simulated_log(dir: &Path) -> PathBuf {
    let mut readers = Vec::new();
    for (k, (fault, fs)) in [
        ("normal", "48000"),
        ("inner", "12000"),
        ("ball", "12000"),
        ("outer", "12000"),
    ]
    .into_iter()
    .enumerate()
    {
        let one = dir.join(format!("sim{k}.mcap"));
        run_ok(
            Command::new(BIN)
                .args(["simulate", "--kind", "bearing", "--fault", fault])
                .args(["--fs", fs, "--seconds", "3", "--seed", &k.to_string()])
                .arg("--out")
                .arg(&one),
        );
        readers.push((format!("sim{k}_DE"), LogReader::open(&one).unwrap()));
    }
    let log = dir.join("sim.mcap");
    let mut w = LogWriter::create(&log, LogWriterOptions::default()).unwrap();
    for (name, r) in &readers {
        w.set_label(name, &r.labels()["sim_DE"]).unwrap();
    }
    let mut blocks: Vec<LogBlock> = readers
        .iter()
        .flat_map(|(name, r)| {
            r.blocks().map(move |b| LogBlock {
                sensor: name.clone(),
                ..b.unwrap()
            })
        })
        .collect();
    blocks.sort_by_key(|b| b.t_first_ns);
    for b in &blocks {
        w.write_block(b).unwrap();
    }
    w.finish().unwrap();
    log
}

/// The bundled model, else the engine tests' bundle.
fn bundle() -> PathBuf {
    match robodiag_testkit::repo_root().join("models/default") {
        b if b.join("bundle.json").is_file() => b,
        _ => robodiag_testkit::test_bundle!("daemon-e2e"),
    }
}

/// Replays `log`, publishes it into a daemon, and checks the daemon's verdicts equal replay's.
fn daemon_equals_replay(tag: &str, log: &Path, dir: &Path) {
    daemon_equals_replay_with(tag, log, dir, &bundle());
}

/// [`daemon_equals_replay`] with `bundle`.
fn daemon_equals_replay_with(tag: &str, log: &Path, dir: &Path, bundle: &Path) {
    let bundle = bundle.to_owned();
    eprintln!("e2e {tag}: bundle {}", bundle.display());
    let replay = dir.join("replay.jsonl");
    let summary_path = dir.join("replay-summary.json");
    run_ok(
        Command::new(BIN)
            .arg("replay")
            .arg(log)
            .arg("--model")
            .arg(&bundle)
            .arg("--out")
            .arg(&replay)
            .arg("--summary-json")
            .arg(&summary_path)
            // The daemon sees no labels, so no labelled speed: both run the physics evidence on the
            // bundle's nominal rpm, refined per window.
            .arg("--ignore-label-rpm")
            .arg("-q"),
    );
    let expected = by_window(&std::fs::read_to_string(&replay).unwrap());
    assert!(!expected.is_empty(), "replay gave no verdicts");

    let prefix = format!("rde2e-{}-{tag}/", std::process::id());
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
            .arg(log)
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
            "alarm",
        ] {
            assert_eq!(have[field], want[field], "{key:?} field {field}");
        }
    }
    let health = err
        .lines()
        .find_map(|l| l.strip_prefix("robodiag daemon: final health "))
        .unwrap_or_else(|| panic!("no final health in the daemon's log:\n{err}"));
    let health: serde_json::Value = serde_json::from_str(health).unwrap();
    assert_eq!(health["total"]["overruns"], 0, "{health}");
    // The alarm levels: the same sequence per sensor (compared above, verdict by verdict), the same
    // final level in the daemon's health as in replay's summary, and at least one sensor raised.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary_path).unwrap()).unwrap();
    let alarms = summary["alarms"]
        .as_object()
        .expect("replay's summary has alarms");
    assert!(!alarms.is_empty());
    for (sensor, a) in alarms {
        assert_eq!(
            health["alarms"][sensor]["level"], a["level"],
            "{sensor}: daemon {health} replay {a}"
        );
        assert_eq!(
            health["alarms"][sensor]["changes"], a["changes"],
            "{sensor}"
        );
    }
    assert!(
        expected.values().any(|v| v["alarm"] != "ok"),
        "no window raised an alarm: the comparison would be vacuous"
    );
    assert_eq!(
        health["total"]["verdicts"],
        expected.len() as u64,
        "{health}"
    );
    eprintln!(
        "e2e {tag}: {} verdicts of {} sensors equal; latency p50 {} µs, p99 {} µs, max {} µs; compute p99 {} µs",
        expected.len(),
        health["n_sensors"],
        health["total"]["latency_us"]["p50"],
        health["total"]["latency_us"]["p99"],
        health["total"]["latency_us"]["max"],
        health["total"]["compute_us"]["p99"]
    );
}

#[test]
fn daemon_over_shared_memory_equals_replay() {
    let dir = tmp("sim");
    let log = simulated_log(&dir);
    let reader = LogReader::open(&log).unwrap();
    let sensors = reader.sensors();
    assert_eq!(sensors.len(), 4, "{sensors:?}");
    daemon_equals_replay("sim", &log, &dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn daemon_over_shared_memory_equals_replay_real_data() {
    let Some(data) =
        robodiag_testkit::shared_data("cwru").filter(|d| d.join("manifest.json").is_file())
    else {
        eprintln!("SKIP daemon_over_shared_memory_equals_replay_real_data: no CWRU data");
        return;
    };
    let dir = tmp("cwru");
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
    daemon_equals_replay("cwru", &log, &dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Both papers' bundles load in the daemon and give replay's verdicts: the first paper's on a simulated
/// inner-race bearing at 12 kHz, the second paper's on a simulated soft actuator (F2, root leakage).
#[test]
fn both_papers_bundles_run_in_the_daemon_as_in_replay() {
    let root = robodiag_testkit::repo_root();
    for (tag, bundle, sim) in [
        (
            "paper-dbn-ds",
            root.join("models/paper-dbn-ds"),
            [
                "--kind",
                "bearing",
                "--fault",
                "inner",
                "--fs",
                "12000",
                "--seconds",
                "3",
            ],
        ),
        (
            "paper-vmd-borf",
            root.join("models/paper-vmd-borf"),
            [
                "--kind",
                "soft-actuator",
                "--fault",
                "F2",
                "--seconds",
                "10",
                "--seed",
                "1",
            ],
        ),
    ] {
        let dir = tmp(tag);
        let log = dir.join("sim.mcap");
        run_ok(
            Command::new(BIN)
                .arg("simulate")
                .args(sim)
                .arg("--out")
                .arg(&log),
        );
        daemon_equals_replay_with(tag, &log, &dir, &bundle);
    }
}
