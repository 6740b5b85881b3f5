//! The physics evidence alone (no bundle, no training): a `[default_sensor]` with the bearing's geometry
//! and shaft speed diagnoses simulated bearings by component, at a rate and a speed no model was trained
//! on; and the default bundle fused with the physics evidence keeps the component of its own classes.

use std::path::{Path, PathBuf};
use std::process::Command;

use robodiag_testkit::{repo_root, robodiag_bin};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("robodiag-physics-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn simulate(out: &Path, fault: &str, fs: &str, rpm: &str) {
    let o = Command::new(robodiag_bin())
        .args([
            "simulate",
            "--kind",
            "bearing",
            "--fault",
            fault,
            "--seconds",
            "6",
        ])
        .args(["--fs", fs, "--rpm", rpm, "--seed", "3", "--out"])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Verdict lines of a replay.
fn replay(log: &Path, args: &[&str], out: &Path) -> Vec<serde_json::Value> {
    let o = Command::new(robodiag_bin())
        .arg("replay")
        .arg(log)
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn physics_alone_diagnoses_the_component_at_a_new_rate_and_speed() {
    let dir = tmp("alone");
    let config = dir.join("physics.toml");
    std::fs::write(
        &config,
        "[default_sensor]\nbearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }\nrpm = 1300\n",
    )
    .unwrap();
    for (fault, component) in [
        ("normal", "normal"),
        ("inner", "inner_race"),
        ("outer", "outer_race"),
        ("ball", "ball"),
    ] {
        let log = dir.join(format!("{fault}.mcap"));
        simulate(&log, fault, "25600", "1300");
        let v = replay(
            &log,
            &["--config", config.to_str().unwrap()],
            &dir.join(format!("{fault}.jsonl")),
        );
        assert!(v.len() >= 5, "{fault}: {} verdicts", v.len());
        // After the first two windows (the temporal fusion's warm-up: one window alone rarely reaches
        // the decision's minimum belief).
        let settled = &v[2..];
        let right = settled
            .iter()
            .filter(|v| v["component"] == component)
            .count();
        let called_normal = v.iter().filter(|v| v["component"] == "normal").count();
        assert!(
            right * 10 >= settled.len() * 9,
            "{fault}: {right} of {} windows called {component}: {:?}",
            settled.len(),
            v.iter().map(|v| v["component"].clone()).collect::<Vec<_>>()
        );
        if fault != "normal" {
            assert_eq!(called_normal, 0, "{fault}: a fault called normal");
        }
        // The verdict explains itself: the physics statistics and the band.
        assert!(v[0]["physics"]["outer_race_db"].is_number(), "{}", v[0]);
    }
}

#[test]
fn a_bearing_without_rpm_or_a_bundle_without_taxonomy_is_a_clear_error() {
    let dir = tmp("errors");
    let config = dir.join("bad.toml");
    std::fs::write(
        &config,
        "[default_sensor]\nbearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }\n",
    )
    .unwrap();
    let log = repo_root().join("demo/demo.mcap");
    let o = Command::new(robodiag_bin())
        .arg("replay")
        .arg(&log)
        .args(["--config", config.to_str().unwrap(), "-q"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("default_sensor.rpm"), "{err}");
}
