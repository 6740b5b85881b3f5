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
    simulate_with(out, fault, &["--fs", fs, "--rpm", rpm, "--seconds", "6"]);
}

/// `robodiag simulate --kind bearing --fault FAULT --seed 3 ARGS --out OUT`, which must succeed.
fn simulate_with(out: &Path, fault: &str, args: &[&str]) {
    let o = Command::new(robodiag_bin())
        .args([
            "simulate", "--kind", "bearing", "--fault", fault, "--seed", "3",
        ])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// `robodiag replay LOG ARGS -q`, which must fail: its stdout (where the summary tallies refusals) and
/// stderr, joined.
fn replay_fails(log: &Path, args: &[&str]) -> String {
    let o = Command::new(robodiag_bin())
        .arg("replay")
        .arg(log)
        .args(args)
        .arg("-q")
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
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

/// At least 5 verdicts, and at least `share` of those after the first two (the temporal fusion's warm-up:
/// one window alone rarely reaches the decision's minimum belief) name `component`.
fn assert_settled(v: &[serde_json::Value], component: &str, share: f64, what: &str) {
    assert!(v.len() >= 5, "{what}: {} verdicts", v.len());
    let settled = &v[2..];
    let right = settled
        .iter()
        .filter(|v| v["component"] == component)
        .count();
    assert!(
        right as f64 >= share * settled.len() as f64,
        "{what}: {right} of {} windows called {component}: {:?}",
        settled.len(),
        v.iter().map(|v| v["component"].clone()).collect::<Vec<_>>()
    );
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
    // No baseline, no health: with the white-noise thresholds a window without defect lines is
    // undecided, never `normal` (README, "A new machine, no training"); the faults are found.
    for (fault, component) in [
        ("normal", "undecided"),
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
        assert_settled(&v, component, 0.9, fault);
        let called_normal = v.iter().filter(|v| v["component"] == "normal").count();
        assert_eq!(
            called_normal, 0,
            "{fault}: called normal without a baseline"
        );
        // The verdict explains itself: the physics statistics and the band.
        assert!(v[0]["physics"]["outer_race_db"].is_number(), "{}", v[0]);
    }
    // Asked to, the physics alone calls the line-free windows healthy.
    let lenient = dir.join("lenient.toml");
    std::fs::write(
        &lenient,
        format!(
            "[default_sensor]\n{BEARING_6205}\nrpm = 1300\nphysics_normal_without_baseline = true\n"
        ),
    )
    .unwrap();
    let v = replay(
        &dir.join("normal.mcap"),
        &["--config", lenient.to_str().unwrap()],
        &dir.join("normal-lenient.jsonl"),
    );
    let normal = v[2..].iter().filter(|v| v["component"] == "normal").count();
    assert!(
        normal * 10 >= (v.len() - 2) * 9,
        "{normal} of {}",
        v.len() - 2
    );
}

/// A robot joint's accelerometer sampled at 4 kHz or 2 kHz: the demodulation bands start lower (a quarter
/// of Nyquist, not 1 kHz, which is Nyquist itself at 2 kHz) and the simulator rings a lower resonance
/// (`fs / 4`); the physics alone still names the component.
#[test]
fn physics_alone_works_on_a_low_rate_sensor() {
    let dir = tmp("low-rate");
    let config = dir.join("physics.toml");
    std::fs::write(
        &config,
        format!("[default_sensor]\n{BEARING_6205}\nrpm = 1500\n"),
    )
    .unwrap();
    for fs in ["4000", "2000"] {
        for (fault, component) in [("outer", "outer_race"), ("inner", "inner_race")] {
            let log = dir.join(format!("{fault}-{fs}.mcap"));
            simulate_with(
                &log,
                fault,
                &["--fs", fs, "--rpm", "1500", "--seconds", "12"],
            );
            let v = replay(
                &log,
                &["--config", config.to_str().unwrap()],
                &dir.join(format!("{fault}-{fs}.jsonl")),
            );
            assert_settled(&v, component, 0.8, &format!("{fault} at {fs} Hz"));
            // The band the verdict names lies below Nyquist.
            let band = &v[v.len() - 1]["physics"]["band_hz"];
            let nyquist: f64 = fs.parse::<f64>().unwrap() / 2.0;
            assert!(band[1].as_f64().unwrap() <= nyquist + 1.0, "{band}");
        }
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
    let err = replay_fails(&log, &["--config", config.to_str().unwrap()]);
    assert!(err.contains("default_sensor.rpm"), "{err}");
}

const BEARING_6205: &str = "bearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }";

#[test]
fn the_default_bundle_fuses_the_physics_stage_of_its_own_front() {
    // The demo log: one second of each CWRU class at 12 kHz. The physics stage has its own 8192-sample
    // window (0.68 s), so a recording's first model windows come before any physics evidence.
    let dir = tmp("bundle");
    let config = dir.join("both.toml");
    std::fs::write(
        &config,
        format!(
            "[default_sensor]\nbundle = {:?}\n{BEARING_6205}\nrpm = 1797\n",
            repo_root().join("models/default")
        ),
    )
    .unwrap();
    let v = replay(
        &repo_root().join("demo/demo.mcap"),
        &["--config", config.to_str().unwrap()],
        &dir.join("both.jsonl"),
    );
    let with = v.iter().filter(|v| v["physics"].is_object()).count();
    assert!(
        with > 0 && with < v.len(),
        "{with} of {} with physics",
        v.len()
    );
    // A verdict with physics evidence fuses one more evidence than the models give alone.
    let n = |v: &serde_json::Value| v["evidences"].as_u64().unwrap();
    let first = v.iter().position(|v| v["physics"].is_object()).unwrap();
    assert!(
        first > 0,
        "physics evidence before the first physics window"
    );
    assert!(
        n(&v[first]) > n(&v[first - 1]),
        "{} / {}",
        v[first - 1],
        v[first]
    );
    // The bundle's component stays right on its own classes.
    let right = v
        .iter()
        .filter(|v| {
            let label = v["label"].as_str().unwrap();
            let want = match label.split('_').next().unwrap() {
                "inner" => "inner_race",
                "outer" => "outer_race",
                other => other,
            };
            v["component"] == want
        })
        .count();
    assert!(right * 100 >= v.len() * 95, "{right} of {} right", v.len());
}

#[test]
fn calibrate_physics_fits_thresholds_on_healthy_windows_that_the_config_takes() {
    let dir = tmp("calibrate");
    let healthy = dir.join("normal.mcap");
    simulate(&healthy, "normal", "25600", "1300");
    let config = dir.join("physics.toml");
    std::fs::write(
        &config,
        format!("[default_sensor]\n{BEARING_6205}\nrpm = 1300\n"),
    )
    .unwrap();
    let o = Command::new(robodiag_bin())
        .arg("replay")
        .arg(&healthy)
        .args([
            "--config",
            config.to_str().unwrap(),
            "--calibrate-physics",
            "-q",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let line = out
        .lines()
        .find(|l| l.starts_with("physics_thresholds_db = ["))
        .unwrap_or_else(|| panic!("no thresholds line in {out}"));
    let t: Vec<f64> =
        serde_json::from_str(line.trim_start_matches("physics_thresholds_db = ")).unwrap();
    assert_eq!(t.len(), 4);
    assert!(t.iter().all(|v| v.is_finite() && *v >= 1.0), "{t:?}");
    // The fitted thresholds go into the config; the faults are still found.
    let calibrated = dir.join("calibrated.toml");
    std::fs::write(
        &calibrated,
        format!("[default_sensor]\n{BEARING_6205}\nrpm = 1300\n{line}\n"),
    )
    .unwrap();
    let inner = dir.join("inner.mcap");
    simulate(&inner, "inner", "25600", "1300");
    let v = replay(
        &inner,
        &["--config", calibrated.to_str().unwrap()],
        &dir.join("inner.jsonl"),
    );
    let right = v[2..]
        .iter()
        .filter(|v| v["component"] == "inner_race")
        .count();
    assert!(
        right * 10 >= (v.len() - 2) * 9,
        "{right} of {}",
        v.len() - 2
    );
    // With the fitted baseline, healthy windows the calibration never saw are healthy.
    let later = dir.join("normal-later.mcap");
    simulate_with(
        &later,
        "normal",
        &["--fs", "25600", "--rpm", "1300", "--seconds", "12"],
    );
    let v = replay(
        &later,
        &["--config", calibrated.to_str().unwrap()],
        &dir.join("normal-later.jsonl"),
    );
    // (Evidence of health is weaker than a defect's lines: the windows just under the fitted
    // thresholds stay undecided, none is called faulty.)
    let unseen = &v[v.len() / 2..];
    let normal = unseen.iter().filter(|v| v["component"] == "normal").count();
    let faulty = unseen
        .iter()
        .filter(|v| !matches!(v["component"].as_str(), Some("normal" | "undecided")))
        .count();
    assert!(
        normal * 10 >= unseen.len() * 6 && faulty == 0,
        "{normal} of {} unseen healthy windows called normal, {faulty} faulty",
        unseen.len()
    );
    // A log with no healthy window has nothing to calibrate on: an error, not thresholds.
    let err = replay_fails(
        &inner,
        &["--config", config.to_str().unwrap(), "--calibrate-physics"],
    );
    assert!(err.contains("nothing to calibrate on"), "{err}");
    // Thresholds out of range are refused, naming the field.
    std::fs::write(
        &calibrated,
        format!(
            "[default_sensor]\n{BEARING_6205}\nrpm = 1300\nphysics_thresholds_db = [1, 2, -3, 4]\n"
        ),
    )
    .unwrap();
    let err = replay_fails(&inner, &["--config", calibrated.to_str().unwrap()]);
    assert!(err.contains("physics_thresholds_db"), "{err}");
}

#[test]
fn a_speed_channel_order_tracks_a_ramp_the_nominal_speed_misses() {
    // An outer-race fault while the shaft ramps from 1200 to 1800 rpm in 6 s, the speed in a second
    // channel (`simulate --rpm-end`).
    let dir = tmp("ramp");
    let log = dir.join("ramp.mcap");
    simulate_with(
        &log,
        "outer",
        &["--rpm", "1200", "--rpm-end", "1800", "--seconds", "6"],
    );
    let base = format!(
        "[default_sensor]\n{BEARING_6205}\nrpm = 1500\nchannels = {{ vibration = \"DE\" }}\n"
    );
    let outer = |config: &str, name: &str| {
        let path = dir.join(format!("{name}.toml"));
        std::fs::write(&path, config).unwrap();
        let v = replay(
            &log,
            &["--config", path.to_str().unwrap()],
            &dir.join(format!("{name}.jsonl")),
        );
        let n = v.iter().filter(|v| v["component"] == "outer_race").count();
        (n, v.len())
    };
    let (tracked, total) = outer(&format!("{base}speed_channel = \"speed_rpm\"\n"), "speed");
    let (nominal, _) = outer(&base, "nominal");
    assert!(total >= 10, "{total} verdicts");
    assert!(
        tracked * 10 >= total * 9,
        "order-tracked: {tracked} of {total} outer race"
    );
    assert!(
        nominal < tracked,
        "at the nominal speed: {nominal} of {total}"
    );
    // A speed channel the sensor does not have is refused, naming it and what the sensor has.
    let path = dir.join("missing.toml");
    std::fs::write(&path, format!("{base}speed_channel = \"tacho\"\n")).unwrap();
    // The refusals are tallied in the summary (stdout); the exit names the log.
    let err = replay_fails(&log, &["--config", path.to_str().unwrap()]);
    assert!(
        err.contains("\"tacho\"") && err.contains("speed_rpm"),
        "{err}"
    );
}

#[test]
fn a_tachometer_pulse_train_gives_the_speed_too() {
    // The same ramp with a one-pulse-per-revolution tachometer (`simulate --tacho 1`) instead of a speed.
    let dir = tmp("tacho");
    let log = dir.join("tacho.mcap");
    let ramp = [
        "--rpm",
        "1200",
        "--rpm-end",
        "1800",
        "--tacho",
        "1",
        "--seconds",
        "6",
    ];
    simulate_with(&log, "outer", &ramp);
    let config = dir.join("tacho.toml");
    std::fs::write(
        &config,
        format!(
            "[default_sensor]\n{BEARING_6205}\nrpm = 1500\nchannels = {{ vibration = \"DE\" }}\nspeed_channel = \"tacho\"\nspeed_unit = \"pulses\"\nspeed_pulses_per_rev = 1\n"
        ),
    )
    .unwrap();
    let v = replay(
        &log,
        &["--config", config.to_str().unwrap()],
        &dir.join("tacho.jsonl"),
    );
    let outer = v.iter().filter(|v| v["component"] == "outer_race").count();
    assert!(
        v.len() >= 10 && outer * 10 >= v.len() * 9,
        "{outer} of {}",
        v.len()
    );
}

#[test]
fn a_nominal_rpm_three_percent_off_is_refined_to_the_shaft_harmonics() {
    // The machine runs at 1746 rpm; the config says 1800 (a nameplate figure) and the replay ignores the
    // labels' speed, as the daemon has none. The defect lines are searched within ±2 % of where the speed
    // puts them, so the nominal speed misses them; the refinement finds the shaft's harmonics.
    let dir = tmp("rpm-search");
    let component_right = |fault: &str, search: &str| {
        let log = dir.join(format!("{fault}.mcap"));
        if !log.exists() {
            simulate_with(&log, fault, &["--rpm", "1746", "--seconds", "6"]);
        }
        let config = dir.join(format!("{fault}-{search}.toml"));
        std::fs::write(
            &config,
            // Each window alone (no mean SES): a mean's steadier skirts can reach a line 3 % off
            // through the ±2 % window's edge, which is not what this measures.
            format!(
                "[default_sensor]\n{BEARING_6205}\nrpm = 1800\nrpm_search = {search}\nphysics_average_windows = 1\n"
            ),
        )
        .unwrap();
        let v = replay(
            &log,
            &["--config", config.to_str().unwrap(), "--ignore-label-rpm"],
            &dir.join(format!("{fault}-{search}.jsonl")),
        );
        assert!(!v.is_empty());
        let want = format!("{fault}_race");
        let right = v.iter().filter(|v| v["component"] == want.as_str()).count();
        // Each window's speed is in its verdict: the nominal one, or the refined one.
        let rpm: Vec<f64> = v
            .iter()
            .map(|v| v["physics"]["rpm"].as_f64().unwrap())
            .collect();
        (right as f64 / v.len() as f64, rpm)
    };
    for fault in ["inner", "outer"] {
        let (refined, rpm) = component_right(fault, "0.04");
        assert!(refined >= 0.9, "{fault}: {refined}");
        assert!(
            rpm.iter().all(|r| (r - 1746.0).abs() < 0.01 * 1746.0),
            "{fault}: {rpm:?}"
        );
        let (as_given, rpm) = component_right(fault, "0");
        assert!(as_given <= 0.5, "{fault}: {as_given}");
        assert!(rpm.iter().all(|&r| r == 1800.0), "{fault}: {rpm:?}");
    }
    // Out of range: a clear error.
    let config = dir.join("bad.toml");
    std::fs::write(
        &config,
        format!("[default_sensor]\n{BEARING_6205}\nrpm = 1800\nrpm_search = 0.5\n"),
    )
    .unwrap();
    let err = replay_fails(
        &dir.join("inner.mcap"),
        &["--config", config.to_str().unwrap()],
    );
    assert!(err.contains("default_sensor.rpm_search"), "{err}");
}

#[test]
fn the_default_bundle_brings_its_own_bearing() {
    // No config: the bundled model's pipeline has a fault-bands block (the SKF 6205 at 1772 rpm), so the
    // physics evidence runs beside the models; `physics = false` turns it off.
    let dir = tmp("bundle-bearing");
    let log = repo_root().join("demo/demo.mcap");
    let v = replay(&log, &[], &dir.join("default.jsonl"));
    assert!(
        v.iter().any(|v| v["physics"].is_object()),
        "no physics evidence"
    );
    let config = dir.join("off.toml");
    std::fs::write(
        &config,
        format!(
            "[default_sensor]\nbundle = {:?}\nphysics = false\n",
            repo_root().join("models/default")
        ),
    )
    .unwrap();
    let off = replay(
        &log,
        &["--config", config.to_str().unwrap()],
        &dir.join("off.jsonl"),
    );
    assert_eq!(off.len(), v.len());
    assert!(off.iter().all(|v| v.get("physics").is_none()));
    // The section's physics settings tune the bundle's own bearing: thresholds 2 dB over the white-noise
    // default lower every reported exceedance by 2 dB.
    let raised = dir.join("raised.toml");
    std::fs::write(
        &raised,
        format!(
            "[default_sensor]\nbundle = {:?}\nphysics_thresholds_db = [6.0, 8.0, 6.5, 8.0]\n",
            repo_root().join("models/default")
        ),
    )
    .unwrap();
    let r = replay(
        &log,
        &["--config", raised.to_str().unwrap()],
        &dir.join("raised.jsonl"),
    );
    let mut compared = 0;
    for (a, b) in v.iter().zip(&r) {
        if let (Some(pa), Some(pb)) = (a["physics"].as_object(), b["physics"].as_object()) {
            let (ea, eb) = (pa["outer_race_db"].as_f64(), pb["outer_race_db"].as_f64());
            assert!(
                (ea.unwrap() - eb.unwrap() - 2.0).abs() < 0.011,
                "{ea:?} {eb:?}"
            );
            compared += 1;
        }
    }
    assert!(compared > 0);
    // And the bundle's bearing can be calibrated: no config, the default bundle.
    let o = Command::new(robodiag_bin())
        .args(["replay", log.to_str().unwrap(), "--calibrate-physics", "-q"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("physics_thresholds_db = ["),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}
