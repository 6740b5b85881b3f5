//! The reader against every real MCAP file in `../shared/data/mcap-conformance` and
//! `../shared/data/ros2-imu` (message counts from their READMEs), and against damaged files:
//! the broken-on-purpose `chunk_not_closed.mcap`, truncated copies and flipped bytes.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use robodiag_io::log::{
    LogCompression, LogError, LogReader, LogWriter, LogWriterOptions, RecordingLabel,
    SensorEncoding, SkipReason,
};

fn shared_data() -> Option<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = root.join("../shared/data");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: {} not found (the shared data set is not checked out here)",
            dir.display()
        );
        None
    }
}

/// (path under shared/data, messages) from the READMEs' tables.
const FILES: &[(&str, u64)] = &[
    ("mcap-conformance/mcap-crate-0.26.0/compressed.mcap", 826),
    ("mcap-conformance/mcap-crate-0.26.0/uncompressed.mcap", 826),
    (
        "mcap-conformance/mcap-crate-0.26.0/zstd_chunk_with_padding.mcap",
        12,
    ),
    (
        "mcap-conformance/rosbag2/bag_with_topics_and_service_events/bag_with_topics_and_service_events.mcap",
        10,
    ),
    (
        "mcap-conformance/rosbag2/rosbag2_cpp_bags/only_services.mcap",
        12,
    ),
    (
        "mcap-conformance/rosbag2/rosbag2_cpp_bags/only_topics.mcap",
        7,
    ),
    (
        "mcap-conformance/rosbag2/rosbag2_cpp_bags/topics_and_services.mcap",
        13,
    ),
    (
        "mcap-conformance/rosbag2/multiple_files/multiple_files_0.mcap",
        1324,
    ),
    (
        "mcap-conformance/rosbag2/multiple_files/multiple_files_1.mcap",
        1324,
    ),
    (
        "mcap-conformance/rosbag2/multiple_files/multiple_files_2.mcap",
        529,
    ),
    ("mcap-conformance/rosbag2/wbag/wbag_0.mcap", 1246),
    ("mcap-conformance/rosbag2/wbag/wbag_1.mcap", 1240),
    ("mcap-conformance/rosbag2/wbag/wbag_2.mcap", 1240),
    ("mcap-conformance/rosbag2/wbag/wbag_3.mcap", 1240),
    ("mcap-conformance/rosbag2/wbag/wbag_4.mcap", 1108),
    ("mcap-conformance/rosbag2/cdr_test/cdr_test_0.mcap", 7),
    ("mcap-conformance/rosbag2/talker/talker.mcap", 20),
    (
        "mcap-conformance/rosbag2/wrong_rmw_test/wrong_rmw_test_0.mcap",
        7,
    ),
    (
        "mcap-conformance/derived/demo-lz4-chunked-indexed.mcap",
        826,
    ),
    (
        "mcap-conformance/derived/demo-lz4-chunked-noindex-nosummary.mcap",
        826,
    ),
    (
        "mcap-conformance/derived/demo-unchunked-nosummary.mcap",
        826,
    ),
    ("mcap-conformance/derived/demo-unchunked-summary.mcap", 826),
    ("mcap-conformance/derived/demo-zstd-bigchunk-crc.mcap", 826),
    ("ros2-imu/controlled_data_0.mcap", 1356),
    ("ros2-imu/uncontrolled_data_0.mcap", 1594),
    ("ros2-imu/torque_ripple_data_0.mcap", 409_150),
];

#[test]
fn every_real_file_reads_with_the_readme_message_count() {
    let Some(data) = shared_data() else { return };
    for &(file, count) in FILES {
        let path = data.join(file);
        let r = LogReader::open(&path).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert_eq!(r.message_count(), count, "{file}");
        // ROS 2 topics of numeric types are sensors now (one frame a message); the rest is skipped
        // and reported. Every message is used or skipped.
        let used: u64 = r
            .sensors()
            .iter()
            .filter(|s| s.encoding == SensorEncoding::Ros2)
            .map(|s| s.frames)
            .sum();
        assert_eq!(
            r.skipped_channels().iter().map(|s| s.messages).sum::<u64>() + used,
            count,
            "{file}"
        );
        // The blocks stream whole: as many as the reader counted, every frame of every sensor.
        let mut blocks = 0u64;
        let mut frames: HashMap<String, u64> = HashMap::new();
        for b in r.blocks() {
            let b = b.unwrap_or_else(|e| panic!("{file}: {e}"));
            assert_eq!(b.samples.len(), b.frames() * b.channels.len(), "{file}");
            blocks += 1;
            *frames.entry(b.sensor.clone()).or_default() += b.frames() as u64;
        }
        assert_eq!(blocks, r.block_count(), "{file}");
        for s in r.sensors() {
            assert_eq!(
                frames.get(&s.name).copied().unwrap_or(0),
                s.frames,
                "{file} {}",
                s.name
            );
        }
    }
}

#[test]
fn skip_reasons_are_reported() {
    let Some(data) = shared_data() else { return };
    let r =
        LogReader::open(data.join("mcap-conformance/rosbag2/wrong_rmw_test/wrong_rmw_test_0.mcap"))
            .unwrap();
    assert!(
        r.skipped_channels().iter().all(
            |s| s.message_encoding == "wrong_format" && s.reason == SkipReason::UnknownEncoding
        )
    );
    // A custom ROS 2 type is a sensor: capstan/msg/Quaternions, its header zero (log times).
    let r = LogReader::open(data.join("ros2-imu/controlled_data_0.mcap")).unwrap();
    let quat = r
        .sensors()
        .iter()
        .find(|s| s.topic == "/BNO055_imu/quaternion")
        .unwrap();
    assert_eq!(quat.encoding, SensorEncoding::Ros2);
    assert_eq!(quat.frames, 250);
    // Its header is capstan/OccamHeader, not std_msgs/Header: a channel like any other field. The
    // strings `name` are not channels; `is_calibrated` (bool[]) is empty throughout.
    assert_eq!(
        quat.channels,
        [
            "header.seq",
            "header.stamp.sec",
            "header.stamp.nanosec",
            "quat[0].x",
            "quat[0].y",
            "quat[0].z",
            "quat[0].w",
            "quat[1].x",
            "quat[1].y",
            "quat[1].z",
            "quat[1].w",
        ]
    );
    // README: median spacing about 45 ms.
    assert!(
        (15.0..30.0).contains(&quat.sample_rate_hz),
        "{}",
        quat.sample_rate_hz
    );
    let blocks = r
        .blocks_of(&["BNO055_imu/quaternion"])
        .collect::<Result<Vec<_>, _>>()
        .unwrap();
    // The first message as mcap_ros2 decodes it: x=0.5974, y=-0.376, z=0.6027, w=0.3723, then
    // x=-0.2375, y=0.6668, z=-0.6978, w=0.1101.
    let want = [
        0.5974, -0.376, 0.6027, 0.3723, -0.2375, 0.6668, -0.6978, 0.1101,
    ];
    let q = &blocks[0].samples[3..11];
    assert!(
        q.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-6),
        "{q:?}"
    );
    // A type without numbers is skipped and says why.
    let r = LogReader::open(data.join("mcap-conformance/rosbag2/talker/talker.mcap")).unwrap();
    let topic = r
        .skipped_channels()
        .iter()
        .find(|s| s.topic == "/topic")
        .unwrap();
    assert_eq!(topic.reason, SkipReason::NoNumericFields);
    assert_eq!(topic.schema_name, "std_msgs/msg/String");
    let text = topic.to_string();
    assert!(
        text.contains("/topic (std_msgs/msg/String, cdr)") && text.contains("10 messages"),
        "{text}"
    );
    let r =
        LogReader::open(data.join("mcap-conformance/mcap-crate-0.26.0/compressed.mcap")).unwrap();
    assert!(
        r.skipped_channels()
            .iter()
            .all(|s| s.message_encoding == "ros1")
    );
}

#[test]
fn chunk_not_closed_is_one_clear_error() {
    let Some(data) = shared_data() else { return };
    let path = data.join("mcap-conformance/mcap-crate-0.26.0/chunk_not_closed.mcap");
    let err = LogReader::open(&path).unwrap_err();
    assert!(matches!(err, LogError::Mcap { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("chunk_not_closed.mcap"), "{text}");
    assert!(!text.contains('\n'));
}

fn damaged_copies_fail_cleanly(name: &str, bytes: &[u8]) {
    // Truncations at many offsets, including inside the header, a chunk and the footer.
    let mut cuts: Vec<usize> = (0..16).map(|k| k * bytes.len() / 16).collect();
    cuts.extend([
        1,
        7,
        8,
        9,
        bytes.len() - 1,
        bytes.len() - 8,
        bytes.len() - 9,
    ]);
    for cut in cuts {
        match LogReader::from_bytes(&bytes[..cut], name) {
            Err(e) => {
                let text = e.to_string();
                assert!(text.starts_with(name), "cut {cut}: {text}");
            }
            Ok(_) => panic!("{name} cut at {cut} of {} read without error", bytes.len()),
        }
    }
}

#[test]
fn truncated_real_files_fail_cleanly() {
    let Some(data) = shared_data() else { return };
    for file in [
        "mcap-conformance/mcap-crate-0.26.0/compressed.mcap",
        "mcap-conformance/derived/demo-lz4-chunked-noindex-nosummary.mcap",
        "mcap-conformance/derived/demo-unchunked-nosummary.mcap",
        "mcap-conformance/rosbag2/talker/talker.mcap",
    ] {
        let bytes = std::fs::read(data.join(file)).unwrap();
        damaged_copies_fail_cleanly(file, &bytes);
    }
}

fn robodiag_log(compression: LogCompression) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    let mut w = LogWriter::create(
        &path,
        LogWriterOptions {
            compression,
            chunk_size: 8192,
        },
    )
    .unwrap();
    let samples: Vec<f32> = (0..6000).map(|i| (i as f32 * 0.013).sin()).collect();
    w.write_recording("105_DE", &["DE".into()], 12_000.0, 0, &samples, 256)
        .unwrap();
    w.set_label("105_DE", &RecordingLabel::normal("t")).unwrap();
    w.finish().unwrap();
    std::fs::read(&path).unwrap()
}

#[test]
fn truncated_robodiag_logs_fail_cleanly() {
    for c in [
        LogCompression::Zstd,
        LogCompression::Lz4,
        LogCompression::None,
    ] {
        let bytes = robodiag_log(c);
        assert!(LogReader::from_bytes(&bytes, "ok.mcap").is_ok());
        damaged_copies_fail_cleanly("trunc.mcap", &bytes);
    }
}

#[test]
fn flipped_bytes_give_an_error_naming_the_file_never_a_panic() {
    for c in [
        LogCompression::Zstd,
        LogCompression::Lz4,
        LogCompression::None,
    ] {
        let bytes = robodiag_log(c);
        let mut failures = 0;
        let step = (bytes.len() / 97).max(1);
        for pos in (8..bytes.len() - 8).step_by(step) {
            let mut bad = bytes.clone();
            bad[pos] ^= 0x5A;
            match LogReader::from_bytes(&bad, "flip.mcap") {
                Err(e) => {
                    assert!(e.to_string().starts_with("flip.mcap"), "{e}");
                    failures += 1;
                }
                // Flips in bytes no reader checks (e.g. the summary offsets' padding) may pass; the
                // samples must then be intact.
                Ok(r) => {
                    let good = LogReader::from_bytes(&bytes, "ok.mcap").unwrap();
                    assert_eq!(
                        r.read_all_blocks().unwrap(),
                        good.read_all_blocks().unwrap(),
                        "{c} flip at {pos} changed samples silently"
                    );
                }
            }
        }
        assert!(failures > 50, "{c}: only {failures} flips detected");
    }
}

#[test]
fn not_mcap_and_empty_files() {
    for bytes in [&b""[..], b"\x89MCAP0\r\n", b"hello world, not mcap at all"] {
        let err = LogReader::from_bytes(bytes, "junk.mcap").unwrap_err();
        assert!(err.to_string().starts_with("junk.mcap: "), "{err}");
    }
    let err = LogReader::open("/nonexistent/dir/x.mcap").unwrap_err();
    assert!(matches!(err, LogError::Io { .. }));
    assert!(err.to_string().contains("/nonexistent/dir/x.mcap"));
}
