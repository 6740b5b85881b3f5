//! A user's own ROS 2 data through the default bundle: a 12 kHz `sensor_msgs/msg/Imu` bag written by the
//! official `mcap_ros2` writer (integer-ns stamps; fixture and its script in
//! `crates/io/tests/data/ros2_generic/`) replays with `--channel-map vibration=linear_acceleration.z`
//! and gives the classes the same samples give in robodiag's own log format; without the map, the error
//! names the sensor, the channel and the channels the bag has.

use std::path::{Path, PathBuf};
use std::process::Command;

use robodiag_io::log::{LogWriter, LogWriterOptions};
use robodiag_io::npy::NpyArray;
use robodiag_testkit::{repo_root, robodiag_bin};

fn imu_bag() -> PathBuf {
    repo_root().join("crates/io/tests/data/ros2_generic/imu_12k.mcap")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("robodiag-own-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn replay(log: &Path, extra: &[&str], out: &Path) -> std::process::Output {
    Command::new(robodiag_bin())
        .arg("replay")
        .arg(log)
        .args(["--model"])
        .arg(repo_root().join("models/default"))
        .arg("--out")
        .arg(out)
        .arg("-q")
        .args(extra)
        .output()
        .unwrap()
}

/// The class (or `undecided`) of every verdict line, in order.
fn classes(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["class"].as_str().unwrap_or("undecided").to_owned()
        })
        .collect()
}

#[test]
fn a_ros2_imu_bag_replays_like_the_same_samples_in_robodiags_format() {
    let dir = tmp("imu");
    let bag_out = dir.join("bag.jsonl");
    let o = replay(
        &imu_bag(),
        &["--channel-map", "vibration=linear_acceleration.z"],
        &bag_out,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let from_bag = classes(&bag_out);
    assert!(from_bag.len() >= 5, "{} verdicts", from_bag.len());

    // The same samples (the z acceleration mcap_ros2 decodes) as a robodiag log at 12 kHz.
    let az = NpyArray::read_1d_or_2d(
        repo_root().join("crates/io/tests/data/ros2_generic/imu_12k_az.npy"),
    )
    .unwrap()
    .data
    .to_f32();
    let own = dir.join("own.mcap");
    let mut w = LogWriter::create(&own, LogWriterOptions::default()).unwrap();
    w.write_recording("imu", &["vibration".into()], 12_000.0, 0, &az, 256)
        .unwrap();
    w.finish().unwrap();
    let own_out = dir.join("own.jsonl");
    let o = replay(&own, &[], &own_out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(from_bag, classes(&own_out));
}

#[test]
fn without_a_channel_map_the_error_names_what_the_bag_has() {
    let dir = tmp("nomap");
    let o = replay(&imu_bag(), &[], &dir.join("v.jsonl"));
    assert!(
        !o.status.success(),
        "a replay that scores nothing must fail"
    );
    let err = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        err.contains("\"vibration\"")
            && err.contains("linear_acceleration.z")
            && err.contains("--channel-map"),
        "{err}"
    );
}
