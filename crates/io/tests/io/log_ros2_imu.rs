//! ROS 2 `sensor_msgs/msg/Imu` CDR: the hand-written encoder against the reference `mcap_ros2` writer
//! (fixture made by `tests/data/ros2_imu/gen_imu_fixture.py`), and write/read round trips.

use std::path::{Path, PathBuf};

use robodiag_io::log::cdr_imu::{self, CdrError, Imu};
use robodiag_io::log::{LogCompression, LogReader, LogWriter, LogWriterOptions, SensorEncoding};

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ros2_imu")
}

fn arr<const N: usize>(v: &serde_json::Value) -> [f64; N] {
    let a = v.as_array().unwrap();
    assert_eq!(a.len(), N);
    std::array::from_fn(|i| f64::from_bits(a[i].as_u64().unwrap()))
}

fn fixture_values() -> (f64, Vec<Imu>) {
    let text = std::fs::read_to_string(data_dir().join("imu_values.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let msgs = v["messages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| Imu {
            stamp_sec: m["stamp_sec"].as_i64().unwrap() as i32,
            stamp_nanosec: m["stamp_nanosec"].as_u64().unwrap() as u32,
            frame_id: m["frame_id"].as_str().unwrap().to_owned(),
            orientation: arr(&m["orientation"]),
            orientation_covariance: arr(&m["orientation_covariance"]),
            angular_velocity: arr(&m["angular_velocity"]),
            angular_velocity_covariance: arr(&m["angular_velocity_covariance"]),
            linear_acceleration: arr(&m["linear_acceleration"]),
            linear_acceleration_covariance: arr(&m["linear_acceleration_covariance"]),
        })
        .collect();
    (v["rate_hz"].as_f64().unwrap(), msgs)
}

/// The raw message bytes of the fixture, in file order, via the mcap crate's own reader.
fn fixture_raw_messages() -> Vec<Vec<u8>> {
    let bytes = std::fs::read(data_dir().join("imu_mcap_ros2.mcap")).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            assert_eq!(m.channel.message_encoding, "cdr");
            assert_eq!(
                m.channel.schema.as_ref().unwrap().name,
                "sensor_msgs/msg/Imu"
            );
            m.data.into_owned()
        })
        .collect()
}

#[test]
fn encoder_matches_mcap_ros2_byte_for_byte() {
    let (_, values) = fixture_values();
    let raw = fixture_raw_messages();
    assert_eq!(raw.len(), values.len());
    let mut buf = Vec::new();
    for (i, (imu, bytes)) in values.iter().zip(&raw).enumerate() {
        cdr_imu::encode_imu(imu, &mut buf);
        assert_eq!(&buf, bytes, "message {i} (frame_id {:?})", imu.frame_id);
        assert_eq!(&cdr_imu::decode_imu(bytes).unwrap(), imu, "message {i}");
    }
}

#[test]
fn reader_turns_the_python_bag_into_blocks() {
    let (rate, values) = fixture_values();
    let r = LogReader::open(data_dir().join("imu_mcap_ros2.mcap")).unwrap();
    let sensors = r.sensors();
    assert_eq!(sensors.len(), 1);
    let s = &sensors[0];
    assert_eq!(s.name, "imu/data");
    assert_eq!(s.topic, "/imu/data");
    assert_eq!(s.encoding, SensorEncoding::Ros2);
    assert_eq!(s.channels, imu_channel_names());
    assert_eq!(s.frames, values.len() as u64);
    // Stamps are 5 ms apart up to ns rounding: the least-squares rate is within 1 ppm.
    assert!(
        (s.sample_rate_hz - rate).abs() / rate < 1e-6,
        "{}",
        s.sample_rate_hz
    );
    let blocks = r.read_all_blocks().unwrap();
    let samples: Vec<f32> = blocks
        .iter()
        .flat_map(|b| b.samples.iter().copied())
        .collect();
    let expected: Vec<f32> = values.iter().flat_map(imu_frame).collect();
    assert_eq!(samples, expected);
    assert_eq!(blocks[0].t_first_ns, values[0].stamp_ns().unwrap());
}

/// Every numeric field of an `Imu` in wire order (the header left out), as `f32`.
fn imu_frame(m: &Imu) -> Vec<f32> {
    m.orientation
        .iter()
        .chain(&m.orientation_covariance)
        .chain(&m.angular_velocity)
        .chain(&m.angular_velocity_covariance)
        .chain(&m.linear_acceleration)
        .chain(&m.linear_acceleration_covariance)
        .map(|&v| v as f32)
        .collect()
}

/// The channels of a `sensor_msgs/msg/Imu` sensor.
fn imu_channel_names() -> Vec<String> {
    let mut names = Vec::new();
    for (vec, parts) in [
        ("orientation", &["x", "y", "z", "w"][..]),
        ("orientation_covariance", &[][..]),
        ("angular_velocity", &["x", "y", "z"][..]),
        ("angular_velocity_covariance", &[][..]),
        ("linear_acceleration", &["x", "y", "z"][..]),
        ("linear_acceleration_covariance", &[][..]),
    ] {
        if parts.is_empty() {
            names.extend((0..9).map(|i| format!("{vec}[{i}]")));
        } else {
            names.extend(parts.iter().map(|p| format!("{vec}.{p}")));
        }
    }
    names
}

fn imu(i: u64, t_ns: u64) -> Imu {
    Imu {
        stamp_sec: (t_ns / 1_000_000_000) as i32,
        stamp_nanosec: (t_ns % 1_000_000_000) as u32,
        frame_id: "base".repeat((i % 3) as usize),
        orientation: [0.0, 0.0, 0.0, 1.0],
        linear_acceleration: [i as f64 * 0.5, -(i as f64), 9.81],
        angular_velocity: [1.0, 2.0, 3.0],
        ..Imu::default()
    }
}

#[test]
fn imu_write_read_round_trip_with_grouping_and_gaps() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("imu.mcap");
    let mut w = LogWriter::create(
        &path,
        LogWriterOptions {
            compression: LogCompression::Zstd,
            chunk_size: 2048,
        },
    )
    .unwrap();
    // 600 messages at 1 kHz, a 50 ms gap after message 400; a few ns of jitter.
    let mut times = Vec::new();
    for i in 0..600u64 {
        let t = 1_000_000_000 + i * 1_000_000 + (i % 7) * 3 + if i >= 400 { 50_000_000 } else { 0 };
        times.push(t);
        w.write_imu("/robot/imu", &imu(i, t), t + 123).unwrap();
    }
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let s = &r.sensors()[0];
    assert_eq!(s.name, "robot/imu");
    assert_eq!(s.frames, 600);
    assert!(
        (s.sample_rate_hz - 1000.0).abs() < 0.1,
        "{}",
        s.sample_rate_hz
    );
    let blocks = r.read_all_blocks().unwrap();
    // 256 + 144 before the gap, 200 after.
    assert_eq!(
        blocks.iter().map(|b| b.frames()).collect::<Vec<_>>(),
        vec![256, 144, 200]
    );
    assert_eq!(
        blocks.iter().map(|b| b.sequence).collect::<Vec<_>>(),
        vec![0, 1, 2]
    );
    assert_eq!(blocks[2].t_first_ns, times[400]);
    assert!(blocks.iter().all(|b| b.channels == imu_channel_names()));
    for (k, f) in blocks.iter().flat_map(|b| b.samples.chunks(37)).enumerate() {
        // linear_acceleration.x, .y, .z are channels 25, 26, 27.
        assert_eq!(&f[25..28], &[k as f32 * 0.5, -(k as f32), 9.81f64 as f32]);
        assert_eq!(f, imu_frame(&imu(k as u64, 0)).as_slice());
    }
}

#[test]
fn imu_with_zero_stamps_uses_log_times() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("imu0.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    for i in 0..50u64 {
        w.write_imu("/imu", &imu(i, 0), 5_000_000 * i).unwrap();
    }
    // One lone message on another topic: no rate, skipped.
    w.write_imu("/lonely", &imu(0, 7), 7).unwrap();
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let s = &r.sensors()[0];
    assert!((s.sample_rate_hz - 200.0).abs() < 1e-9);
    assert_eq!(r.read_all_blocks().unwrap()[0].t_first_ns, 0);
    assert_eq!(r.skipped_channels().len(), 1);
    assert_eq!(r.skipped_channels()[0].topic, "/lonely");
}

#[test]
fn big_endian_and_bad_cdr() {
    let m = imu(2, 1_500_000_123);
    let mut le = Vec::new();
    cdr_imu::encode_imu(&m, &mut le);
    // Build the big-endian twin by hand: swap every field.
    let mut be = vec![0, 0, 0, 0];
    be.extend_from_slice(&m.stamp_sec.to_be_bytes());
    be.extend_from_slice(&m.stamp_nanosec.to_be_bytes());
    be.extend_from_slice(&(m.frame_id.len() as u32 + 1).to_be_bytes());
    be.extend_from_slice(m.frame_id.as_bytes());
    be.push(0);
    while (be.len() - 4) % 8 != 0 {
        be.push(0);
    }
    for chunk in le[le.len() - 37 * 8..].chunks(8) {
        be.extend(chunk.iter().rev());
    }
    assert_eq!(cdr_imu::decode_imu(&be).unwrap(), m);
    for cut in 0..le.len() {
        assert!(cdr_imu::decode_imu(&le[..cut]).is_err(), "cut {cut}");
    }
    let mut bad = le.clone();
    bad[1] = 2;
    assert_eq!(
        cdr_imu::decode_imu(&bad),
        Err(CdrError::Encapsulation { found: 2 })
    );
    let mut huge = le.clone();
    huge[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(cdr_imu::decode_imu(&huge).is_err());
}
