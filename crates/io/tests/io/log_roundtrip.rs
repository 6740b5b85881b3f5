//! Round trips through the sample message, the JSON sample message and whole logs with every
//! compression variant.

use std::collections::BTreeMap;
use std::path::PathBuf;

use proptest::prelude::*;
use robodiag_io::log::json_samples::{self, JsonSamplesError};
use robodiag_io::log::sample_msg::{self, SampleMessageError};
use robodiag_io::log::{
    LogBlock, LogCompression, LogError, LogReader, LogWriter, LogWriterOptions, RecordingLabel,
    SensorEncoding, SkipReason,
};

fn tmp(name: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(name);
    (dir, path)
}

/// A tiny SplitMix64 for deterministic test data.
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn block(seed: u64, frames: usize, channels: usize) -> LogBlock {
    let mut s = seed;
    LogBlock {
        sensor: format!("s{seed}"),
        channels: (0..channels).map(|c| format!("ch{c}")).collect(),
        sample_rate_hz: 12_000.0,
        t_first_ns: splitmix(&mut s) >> 8,
        sequence: seed,
        // Raw random bits: covers NaNs with payloads, infinities, subnormals, -0.
        samples: (0..frames * channels)
            .map(|_| f32::from_bits(splitmix(&mut s) as u32))
            .collect(),
    }
}

fn same_bits(a: &LogBlock, b: &LogBlock) -> bool {
    a.sensor == b.sensor
        && a.channels == b.channels
        && a.sample_rate_hz.to_bits() == b.sample_rate_hz.to_bits()
        && a.t_first_ns == b.t_first_ns
        && a.sequence == b.sequence
        && a.samples.len() == b.samples.len()
        && a.samples
            .iter()
            .zip(&b.samples)
            .all(|(x, y)| x.to_bits() == y.to_bits())
}

proptest! {
    #[test]
    fn sample_message_round_trips(
        seed in any::<u64>(),
        frames in 0usize..600,
        channels in 1usize..9,
        rate in 1e-3f64..1e7,
        name in "[a-zA-Z0-9_é/]{0,20}",
    ) {
        let mut b = block(seed, frames, channels);
        b.sample_rate_hz = rate;
        b.sensor = name;
        let mut buf = Vec::new();
        sample_msg::encode_sample_message(&b, &mut buf).unwrap();
        prop_assert_eq!(buf.len() % 4, 0);
        prop_assert_eq!(&buf[0..4], b"RDSM");
        let back = sample_msg::decode_sample_message(&buf).unwrap();
        prop_assert!(same_bits(&b, &back));
        prop_assert_eq!(back.frames(), frames);
    }

    #[test]
    fn sample_message_truncated_is_an_error(seed in any::<u64>(), frames in 0usize..50, cut in any::<prop::sample::Index>()) {
        let b = block(seed, frames, 2);
        let mut buf = Vec::new();
        sample_msg::encode_sample_message(&b, &mut buf).unwrap();
        let cut = cut.index(buf.len());
        prop_assert!(sample_msg::decode_sample_message(&buf[..cut]).is_err());
    }

    #[test]
    fn sample_message_garbage_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        let _ = sample_msg::decode_sample_message(&bytes);
    }
}

#[test]
fn sample_message_layout_is_as_documented() {
    let b = LogBlock {
        sensor: "ab".into(),
        channels: vec!["x".into(), "yz".into()],
        sample_rate_hz: 512.0,
        t_first_ns: 7,
        sequence: 3,
        samples: vec![1.0, 2.0, 3.0, 4.0],
    };
    let mut buf = Vec::new();
    sample_msg::encode_sample_message(&b, &mut buf).unwrap();
    let mut expected = Vec::new();
    expected.extend_from_slice(b"RDSM");
    expected.extend_from_slice(&1u16.to_le_bytes());
    expected.extend_from_slice(&0u16.to_le_bytes());
    expected.extend_from_slice(&512.0f64.to_le_bytes());
    expected.extend_from_slice(&7u64.to_le_bytes());
    expected.extend_from_slice(&3u64.to_le_bytes());
    expected.extend_from_slice(&2u32.to_le_bytes());
    expected.extend_from_slice(&2u16.to_le_bytes());
    expected.extend_from_slice(&2u16.to_le_bytes());
    expected.extend_from_slice(b"ab");
    expected.extend_from_slice(&1u16.to_le_bytes());
    expected.extend_from_slice(b"x");
    expected.extend_from_slice(&2u16.to_le_bytes());
    expected.extend_from_slice(b"yz");
    // 40 + 2 + 3 + 4 = 49 -> pad to 52
    expected.extend_from_slice(&[0, 0, 0]);
    for v in [1.0f32, 2.0, 3.0, 4.0] {
        expected.extend_from_slice(&v.to_le_bytes());
    }
    assert_eq!(buf, expected);
}

#[test]
fn sample_message_errors_say_what_is_wrong() {
    let b = block(1, 4, 1);
    let mut buf = Vec::new();
    sample_msg::encode_sample_message(&b, &mut buf).unwrap();
    let mut bad = buf.clone();
    bad[0] = b'X';
    assert!(matches!(
        sample_msg::decode_sample_message(&bad),
        Err(SampleMessageError::BadMagic { .. })
    ));
    let mut bad = buf.clone();
    bad[4] = 9;
    assert_eq!(
        sample_msg::decode_sample_message(&bad),
        Err(SampleMessageError::UnsupportedVersion { found: 9 })
    );
    let mut bad = buf.clone();
    bad.extend_from_slice(&[0; 4]);
    assert!(matches!(
        sample_msg::decode_sample_message(&bad),
        Err(SampleMessageError::LengthMismatch { .. })
    ));
    // A frame count of u32::MAX must not allocate: it is a length mismatch.
    let mut bad = buf.clone();
    bad[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        sample_msg::decode_sample_message(&bad),
        Err(SampleMessageError::LengthMismatch { .. })
    ));
    let mut bad = buf.clone();
    bad[8..16].copy_from_slice(&f64::NAN.to_le_bytes());
    assert!(matches!(
        sample_msg::decode_sample_message(&bad),
        Err(SampleMessageError::BadRate { .. })
    ));
    let mut partial = b.clone();
    partial.channels.push("extra".into());
    partial.samples.push(1.0);
    assert!(matches!(
        sample_msg::encode_sample_message(&partial, &mut buf),
        Err(SampleMessageError::PartialFrame {
            samples: 5,
            channels: 2
        })
    ));
}

fn label(class: &str) -> RecordingLabel {
    RecordingLabel {
        class: class.into(),
        fault: class.split('_').next().unwrap().into(),
        diameter_in: Some(0.007),
        load_hp: Some(2),
        rpm: Some(1750.5),
        source: "test:1".into(),
        extra: BTreeMap::from([("k".to_owned(), "v".to_owned())]),
        group: None,
    }
}

#[test]
fn every_compression_and_chunk_size_round_trips() {
    for compression in [
        LogCompression::Zstd,
        LogCompression::Lz4,
        LogCompression::None,
    ] {
        for chunk_size in [1u64, 4096, 1 << 20] {
            let (_dir, path) = tmp("rt.mcap");
            let mut w = LogWriter::create(
                &path,
                LogWriterOptions {
                    compression,
                    chunk_size,
                },
            )
            .unwrap();
            let a: Vec<LogBlock> = (0..5)
                .map(|k| block(k, 256, 1))
                .map(|mut b| {
                    b.sensor = "a".into();
                    b.t_first_ns = b.sequence * 1000;
                    b
                })
                .collect();
            let bb: Vec<LogBlock> = (0..3)
                .map(|k| block(100 + k, 100 + k as usize, 3))
                .map(|mut b| {
                    b.sensor = "b".into();
                    b.sequence -= 100;
                    b.t_first_ns = b.sequence * 1000 + 500;
                    b
                })
                .collect();
            for b in a.iter().chain(&bb) {
                w.write_block(b).unwrap();
            }
            w.set_label("a", &label("inner_0.007")).unwrap();
            w.set_label("b", &RecordingLabel::normal("test:2")).unwrap();
            w.finish().unwrap();

            let r = LogReader::open(&path).unwrap();
            let back: Vec<LogBlock> = r.blocks().collect::<Result<_, _>>().unwrap();
            // Log-time order interleaves the sensors.
            let mut expected: Vec<LogBlock> = a.iter().chain(&bb).cloned().collect();
            expected.sort_by_key(|b| b.t_first_ns);
            assert_eq!(back.len(), expected.len(), "{compression} {chunk_size}");
            for (x, y) in back.iter().zip(&expected) {
                assert!(same_bits(x, y), "{compression} {chunk_size}");
            }
            assert_eq!(r.labels()["a"], label("inner_0.007"));
            assert_eq!(r.labels()["b"], RecordingLabel::normal("test:2"));
            let sensors = r.sensors();
            assert_eq!(sensors.len(), 2);
            assert_eq!(sensors[0].name, "a");
            assert_eq!(sensors[0].frames, 5 * 256);
            assert_eq!(sensors[0].blocks, 5);
            assert_eq!(sensors[0].topic, "/robodiag/samples/a");
            assert_eq!(sensors[0].encoding, SensorEncoding::Robodiag);
            assert_eq!(sensors[1].channels, vec!["ch0", "ch1", "ch2"]);
            assert_eq!(sensors[1].frames, 100 + 101 + 102);
            assert!(r.skipped_channels().is_empty());
            assert_eq!(r.message_count(), 8);
        }
    }
}

#[test]
fn same_input_gives_identical_bytes() {
    let write = |path: &PathBuf| {
        let mut w = LogWriter::create(path, LogWriterOptions::default()).unwrap();
        let samples: Vec<f32> = (0..10_000).map(|i| (i as f32 * 0.01).sin()).collect();
        w.write_recording("x", &["DE".into()], 12_000.0, 0, &samples, 256)
            .unwrap();
        w.set_label("x", &label("outer_0.021")).unwrap();
        w.finish().unwrap();
        std::fs::read(path).unwrap()
    };
    let (_d1, p1) = tmp("a.mcap");
    let (_d2, p2) = tmp("b.mcap");
    assert_eq!(write(&p1), write(&p2));
}

#[test]
fn write_recording_splits_into_blocks_with_times() {
    let (_dir, path) = tmp("rec.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    let samples: Vec<f32> = (0..2 * 1000).map(|i| i as f32).collect();
    let n = w
        .write_recording("s", &["l".into(), "r".into()], 300.0, 5_000, &samples, 256)
        .unwrap();
    assert_eq!(n, 4);
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let blocks = r.read_all_blocks().unwrap();
    assert_eq!(
        blocks.iter().map(|b| b.frames()).collect::<Vec<_>>(),
        vec![256, 256, 256, 232]
    );
    assert_eq!(
        blocks.iter().map(|b| b.sequence).collect::<Vec<_>>(),
        vec![0, 1, 2, 3]
    );
    let t: Vec<u64> = blocks.iter().map(|b| b.t_first_ns).collect();
    let expected: Vec<u64> = (0..4)
        .map(|k| 5_000 + (k as f64 * 256.0 * 1e9 / 300.0).round() as u64)
        .collect();
    assert_eq!(t, expected);
    let all: Vec<f32> = blocks
        .iter()
        .flat_map(|b| b.samples.iter().copied())
        .collect();
    assert_eq!(all, samples);
}

#[test]
fn writer_rejects_inconsistent_sensors_and_bad_blocks() {
    let (_dir, path) = tmp("bad.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    w.write_block(&block(1, 4, 2)).unwrap();
    let mut other = block(1, 4, 2);
    other.sample_rate_hz = 100.0;
    let err = w.write_block(&other).unwrap_err();
    assert!(matches!(err, LogError::SensorMismatch { .. }), "{err}");
    assert!(err.to_string().contains("bad.mcap"));
    let mut bad = block(2, 4, 2);
    bad.sample_rate_hz = -1.0;
    assert!(matches!(
        w.write_block(&bad),
        Err(LogError::BadBlock { .. })
    ));
    assert!(matches!(
        LogWriter::create(
            &path,
            LogWriterOptions {
                chunk_size: 0,
                ..Default::default()
            }
        ),
        Err(LogError::BadOptions { .. })
    ));
    assert!("brotli".parse::<LogCompression>().is_err());
    assert_eq!(
        "lz4".parse::<LogCompression>().unwrap(),
        LogCompression::Lz4
    );
}

#[test]
fn json_samples_round_trip_and_shapes() {
    let (_dir, path) = tmp("json.mcap");
    let mut w = LogWriter::create(
        &path,
        LogWriterOptions {
            compression: LogCompression::Lz4,
            chunk_size: 4096,
        },
    )
    .unwrap();
    let mut b = block(3, 50, 2);
    // JSON cannot hold NaN/inf payloads: use finite values, and one NaN that comes back as a NaN.
    for (i, v) in b.samples.iter_mut().enumerate() {
        *v = (i as f32 * 0.37).sin() * 1e-3 + 1.0 / 3.0;
    }
    b.samples[7] = f32::NAN;
    b.sensor = "wrist".into();
    w.write_json_block("/wrist/samples", &b, b.t_first_ns)
        .unwrap();
    // Flat form with defaults: sensor from the topic, t_first from the log time, sequence from position.
    w.write_json_raw("/wrist/samples", br#"{"sensor":"wrist","sample_rate_hz":12000,"channels":["ch0","ch1"],"samples":[1,2,null,4]}"#, b.t_first_ns + 10)
        .unwrap();
    w.write_json_raw(
        "/other",
        br#"{"sample_rate_hz":10,"channels":["v"],"samples":[[1],[2]]}"#,
        3,
    )
    .unwrap();
    // A foreign JSON channel: skipped, not fatal.
    w.write_json_raw("/foreign", br#"{"hello":"world"}"#, 4)
        .unwrap();
    w.finish().unwrap();

    let r = LogReader::open(&path).unwrap();
    let blocks = r.read_all_blocks().unwrap();
    let wrist: Vec<&LogBlock> = blocks.iter().filter(|x| x.sensor == "wrist").collect();
    assert_eq!(wrist.len(), 2);
    assert_eq!(wrist[0].samples.len(), b.samples.len());
    for (i, (x, y)) in wrist[0].samples.iter().zip(&b.samples).enumerate() {
        if i == 7 {
            assert!(x.is_nan());
        } else {
            assert_eq!(x.to_bits(), y.to_bits(), "sample {i}");
        }
    }
    assert_eq!(wrist[0].t_first_ns, b.t_first_ns);
    assert_eq!(wrist[1].t_first_ns, b.t_first_ns + 10);
    assert_eq!(wrist[1].sequence, 1);
    assert!(wrist[1].samples[2].is_nan());
    let other = blocks.iter().find(|x| x.sensor == "other").unwrap();
    assert_eq!(other.samples, vec![1.0, 2.0]);
    assert_eq!(other.t_first_ns, 3);
    let skipped = r.skipped_channels();
    assert_eq!(skipped.len(), 1);
    assert_eq!(skipped[0].topic, "/foreign");
    assert_eq!(skipped[0].reason, SkipReason::NotJsonSamples);
    // The reason the first message was refused is kept (issue #20: it was dropped).
    assert!(
        skipped[0].detail.starts_with("message 0: "),
        "{:?}",
        skipped[0].detail
    );
    assert!(
        skipped[0].to_string().contains("message 0: "),
        "{}",
        skipped[0]
    );
    assert_eq!(
        r.sensors()
            .iter()
            .find(|s| s.name == "other")
            .unwrap()
            .encoding,
        SensorEncoding::Json
    );
}

#[test]
fn json_sample_errors() {
    let ragged = br#"{"sample_rate_hz":10,"channels":["a","b"],"samples":[[1,2],[3]]}"#;
    assert!(matches!(
        json_samples::decode_json_samples(ragged, "s", 0, 0),
        Err(JsonSamplesError::FrameWidth {
            frame: 1,
            found: 1,
            expected: 2
        })
    ));
    let flat = br#"{"sample_rate_hz":10,"channels":["a","b"],"samples":[1,2,3]}"#;
    assert!(matches!(
        json_samples::decode_json_samples(flat, "s", 0, 0),
        Err(JsonSamplesError::FrameWidth { .. })
    ));
    let rate = br#"{"sample_rate_hz":0,"channels":["a"],"samples":[]}"#;
    assert!(matches!(
        json_samples::decode_json_samples(rate, "s", 0, 0),
        Err(JsonSamplesError::BadRate { .. })
    ));
    let none = br#"{"sample_rate_hz":1,"channels":[],"samples":[]}"#;
    assert!(matches!(
        json_samples::decode_json_samples(none, "s", 0, 0),
        Err(JsonSamplesError::NoChannels)
    ));
    assert!(json_samples::decode_json_samples(b"[1,2", "s", 0, 0).is_err());
}

#[test]
fn a_bad_json_message_after_a_good_one_is_an_error() {
    let (_dir, path) = tmp("json-bad.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    w.write_json_raw(
        "/j",
        br#"{"sample_rate_hz":10,"channels":["v"],"samples":[1]}"#,
        0,
    )
    .unwrap();
    w.write_json_raw(
        "/j",
        br#"{"sample_rate_hz":10,"channels":["v"],"samples":[[1,2]]}"#,
        1,
    )
    .unwrap();
    w.finish().unwrap();
    let err = LogReader::open(&path).unwrap_err();
    assert!(
        matches!(err, LogError::BadJsonMessage { index: 1, .. }),
        "{err}"
    );
    let text = err.to_string();
    assert!(
        text.contains("json-bad.mcap") && text.contains("/j") && text.contains("frame 0"),
        "{text}"
    );
}

/// Issue #20: a log with more sensors than `max_sensors` is refused naming the limit (replay no longer
/// sizes its engine to whatever count a log holds).
#[test]
fn a_log_with_too_many_sensors_is_refused() {
    use robodiag_io::log::{LogError, LogReaderOptions, LogWriterOptions};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("many.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    for i in 0..5 {
        w.write_recording(&format!("s{i}"), &["x".into()], 100.0, 0, &[0.5; 10], 10)
            .unwrap();
    }
    w.finish().unwrap();
    let options = LogReaderOptions {
        max_sensors: 4,
        ..LogReaderOptions::default()
    };
    let err = LogReader::open_with_options(&path, options).unwrap_err();
    assert!(
        matches!(
            err,
            LogError::TooMany {
                what: "sensors",
                max: 4,
                ..
            }
        ),
        "{err}"
    );
    assert!(
        err.to_string().contains("more than 4 sensors in the log"),
        "{err}"
    );
    let options = LogReaderOptions {
        max_channels: 2,
        ..LogReaderOptions::default()
    };
    let err = LogReader::open_with_options(&path, options).unwrap_err();
    assert!(
        matches!(
            err,
            LogError::TooMany {
                what: "channels",
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(LogReader::open(&path).unwrap().sensors().len(), 5);

    // One more sensor than the default limit (the issue's log had 5,000).
    use robodiag_io::log::DEFAULT_MAX_LOG_SENSORS;
    let path = dir.path().join("too-many.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    for i in 0..=DEFAULT_MAX_LOG_SENSORS {
        w.write_recording(&format!("s{i}"), &["x".into()], 100.0, 0, &[0.5; 2], 2)
            .unwrap();
    }
    w.finish().unwrap();
    let err = LogReader::open(&path).unwrap_err();
    assert!(
        err.to_string()
            .contains("more than 1024 sensors in the log"),
        "{err}"
    );
}
