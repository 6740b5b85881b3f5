//! ROS 2 messages of any type: bags written by the reference writer (`mcap_ros2.writer.Writer`) and
//! the values its reader decodes (`tests/data/ros2_generic/gen_ros2_generic.py` writes both), against
//! robodiag's schema parser, CDR decoder and channel naming; hostile inputs.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use robodiag_io::log::ros2::cdr::{CdrDecodeError, Decoded, decode_cdr};
use robodiag_io::log::ros2::msg::{MsgError, parse_ros2msg};
use robodiag_io::log::ros2::{Ros2MessageError, Ros2Mode};
use robodiag_io::log::{
    LogBlock, LogError, LogReader, LogWriter, LogWriterOptions, SensorEncoding, SkipReason,
    cdr_imu::Imu,
};
use serde_json::Value;

fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/ros2_generic")
}

fn expected() -> Value {
    let text = std::fs::read_to_string(data_dir().join("expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn names(v: &Value) -> Vec<String> {
    v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap().to_owned())
        .collect()
}

/// The expected rows: (message index, f32 values).
fn rows(v: &Value) -> Vec<(usize, Vec<f32>)> {
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let bits = r["bits"].as_array().unwrap();
            (
                r["index"].as_u64().unwrap() as usize,
                bits.iter()
                    .map(|b| f32::from_bits(b.as_u64().unwrap() as u32))
                    .collect(),
            )
        })
        .collect()
}

/// All frames of all blocks, in order, as rows of channel values.
fn frames(blocks: &[LogBlock]) -> Vec<Vec<f32>> {
    blocks
        .iter()
        .flat_map(|b| b.samples.chunks(b.channels.len()).map(<[f32]>::to_vec))
        .collect()
}

fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Opens one fixture and checks: one ROS 2 sensor, channels and every expected row bit for bit.
fn check_fixture(file: &str, sensor: &str) -> (LogReader, Vec<LogBlock>) {
    let e = &expected()[file];
    let r = LogReader::open(data_dir().join(file)).unwrap();
    assert!(
        r.skipped_channels().is_empty(),
        "{:?}",
        r.skipped_channels()
    );
    let s = &r.sensors()[0];
    assert_eq!(s.name, sensor);
    assert_eq!(s.encoding, SensorEncoding::Ros2);
    assert_eq!(s.channels, names(e), "{file}");
    assert_eq!(s.frames, e["messages"].as_u64().unwrap(), "{file}");
    let blocks = r.read_all_blocks().unwrap();
    let got = frames(&blocks);
    for (i, want) in rows(e) {
        assert!(
            same_bits(&got[i], &want),
            "{file} message {i}: {:?} vs {want:?}",
            got[i]
        );
    }
    (r, blocks)
}

#[test]
fn imu_12k_rate_is_12_khz_and_values_are_those_of_mcap_ros2() {
    let e = &expected()["imu_12k.mcap"];
    let (r, blocks) = check_fixture("imu_12k.mcap", "imu/data");
    let s = &r.sensors()[0];
    // Integer-ns stamps round(i * 1e9 / 12000): the median step alone gave 12000.048 Hz.
    assert!(
        (s.sample_rate_hz - 12_000.0).abs() < 1e-6,
        "{}",
        s.sample_rate_hz
    );
    assert!(blocks.iter().all(|b| b.sample_rate_hz == s.sample_rate_hz));
    assert_eq!(s.channels.len(), 37);
    assert_eq!(s.channels[27], "linear_acceleration.z");
    // 12000 frames: 46 blocks of 256 and one of 224, one run.
    assert_eq!(blocks.len(), 47);
    assert_eq!(blocks[46].frames(), 224);
    assert_eq!(blocks[0].t_first_ns, e["first_stamp"].as_u64().unwrap());
    // Every linear_acceleration.z against the reference decoding (.npy of float32).
    let az: Vec<f32> = npyz::NpyFile::new(
        std::fs::read(data_dir().join("imu_12k_az.npy"))
            .unwrap()
            .as_slice(),
    )
    .unwrap()
    .into_vec()
    .unwrap();
    let got: Vec<f32> = frames(&blocks).iter().map(|f| f[27]).collect();
    assert_eq!(az.len(), 12_000);
    assert!(same_bits(&got, &az));
}

#[test]
fn float32_multiarray_is_one_frame_a_message_at_the_log_time_rate() {
    let (r, blocks) = check_fixture("float32_multiarray.mcap", "joints/effort");
    let s = &r.sensors()[0];
    assert_eq!(
        &s.channels[..3],
        [
            "layout.dim[0].size",
            "layout.dim[0].stride",
            "layout.data_offset"
        ]
    );
    assert_eq!(s.channels[3], "data[0]");
    // No header: log times 10 ms apart with < 1 us of jitter.
    assert!(
        (s.sample_rate_hz - 100.0).abs() < 1e-3,
        "{}",
        s.sample_rate_hz
    );
    assert_eq!(blocks.len(), 1);
}

#[test]
fn wrench_stamped_channels_are_field_paths() {
    let (r, _) = check_fixture("wrench.mcap", "ft_sensor/wrench");
    let s = &r.sensors()[0];
    assert_eq!(
        s.channels,
        [
            "wrench.force.x",
            "wrench.force.y",
            "wrench.force.z",
            "wrench.torque.x",
            "wrench.torque.y",
            "wrench.torque.z"
        ]
    );
    assert!(
        (s.sample_rate_hz - 500.0).abs() < 1e-3,
        "{}",
        s.sample_rate_hz
    );
}

#[test]
fn custom_type_little_and_big_endian_decode_alike() {
    let (_, le) = check_fixture("custom_le.mcap", "custom");
    let (r, be) = check_fixture("custom_be.mcap", "custom");
    // The big-endian bag really is big-endian.
    let bytes = std::fs::read(data_dir().join("custom_be.mcap")).unwrap();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        assert_eq!(&m.unwrap().data[..2], &[0, 0]);
    }
    assert!(same_bits(&le[0].samples, &be[0].samples));
    let ch = &r.sensors()[0].channels;
    for want in [
        "flag",
        "u64",
        "inner.raw[1]",
        "inner.when.nanosec",
        "pair[1].x",
        "fixed[2]",
        "seq[3]",
        "bounded[2]",
        "inners[0].when.sec",
        "took.sec",
    ] {
        assert!(ch.iter().any(|c| c == want), "{want} not in {ch:?}");
    }
    assert!(
        !ch.iter()
            .any(|c| c.starts_with("header") || c.contains("label") || c.contains("names"))
    );
}

#[test]
fn a_block_of_samples_with_its_rate_is_one_block_a_message() {
    let e = &expected()["block.mcap"];
    let r = LogReader::open(data_dir().join("block.mcap")).unwrap();
    let s = &r.sensors()[0];
    assert_eq!(s.name, "daq/block");
    assert_eq!(s.channels, ["samples[0]", "samples[1]", "samples[2]"]);
    assert_eq!(s.sample_rate_hz, 3000.0);
    assert_eq!((s.blocks, s.frames), (10, 1000));
    let blocks = r.read_all_blocks().unwrap();
    let all = names(e);
    let first_sample = all.iter().position(|c| c == "samples[0]").unwrap();
    for ((i, want), b) in rows(e).into_iter().zip(&blocks) {
        assert_eq!(b.sequence, i as u64);
        assert_eq!(b.frames(), 100);
        assert!(same_bits(&b.samples, &want[first_sample..]), "message {i}");
    }
    let stamps: Vec<u64> = e["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["stamp"].as_u64().unwrap())
        .collect();
    assert_eq!(
        blocks.iter().map(|b| b.t_first_ns).collect::<Vec<_>>(),
        stamps
    );
}

// ---------------------------------------------------------------------------------------------
// Logs written here with the mcap crate: schemas and messages chosen to be hostile.

fn write_bag(schema_name: &str, schema_text: &str, messages: &[(u64, Vec<u8>)]) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new()
            .profile("ros2")
            .create(&mut out)
            .unwrap();
        let schema = w
            .add_schema(schema_name, "ros2msg", schema_text.as_bytes())
            .unwrap();
        let ch = w
            .add_channel(schema, "/t", "cdr", &BTreeMap::new())
            .unwrap();
        for (i, (t, data)) in messages.iter().enumerate() {
            let header = mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: *t,
                publish_time: *t,
            };
            w.write_to_known_channel(&header, data).unwrap();
        }
        w.finish().unwrap();
    }
    out.into_inner()
}

const F32MA: &str = "std_msgs/MultiArrayLayout layout\nfloat32[] data\n\
================================================================================\n\
MSG: std_msgs/MultiArrayLayout\nMultiArrayDimension[] dim\nuint32 data_offset\n\
================================================================================\n\
MSG: std_msgs/MultiArrayDimension\nstring label\nuint32 size\nuint32 stride\n";

/// A little-endian `Float32MultiArray` with no dimensions.
fn f32ma(data: &[f32]) -> Vec<u8> {
    let mut m = vec![0, 1, 0, 0];
    m.extend_from_slice(&0u32.to_le_bytes());
    m.extend_from_slice(&0u32.to_le_bytes());
    m.extend_from_slice(&(data.len() as u32).to_le_bytes());
    for v in data {
        m.extend_from_slice(&v.to_le_bytes());
    }
    m
}

#[test]
fn a_sequence_whose_length_changes_skips_the_topic_naming_the_message() {
    let msgs: Vec<(u64, Vec<u8>)> = (0..10u64)
        .map(|i| {
            (
                i * 1_000_000,
                f32ma(&vec![i as f32; if i == 6 { 3 } else { 2 }]),
            )
        })
        .collect();
    let r = LogReader::from_bytes(
        write_bag("std_msgs/msg/Float32MultiArray", F32MA, &msgs),
        "x.mcap",
    )
    .unwrap();
    assert!(r.sensors().is_empty());
    let k = &r.skipped_channels()[0];
    assert_eq!(k.reason, SkipReason::LayoutChanged);
    assert_eq!(k.detail, "message 6 has 4 values, the first has 3");
    assert!(k.to_string().contains("message 6"), "{k}");
    // The same lengths throughout: a sensor of 3 channels (data_offset, data[0], data[1]).
    let msgs: Vec<(u64, Vec<u8>)> = (0..10u64)
        .map(|i| (i * 1_000_000, f32ma(&[i as f32, -(i as f32)])))
        .collect();
    let r = LogReader::from_bytes(
        write_bag("std_msgs/msg/Float32MultiArray", F32MA, &msgs),
        "x.mcap",
    )
    .unwrap();
    assert_eq!(
        r.sensors()[0].channels,
        ["layout.data_offset", "data[0]", "data[1]"]
    );
    assert_eq!(
        r.read_all_blocks().unwrap()[0].samples[3..6],
        [0.0, 1.0, -1.0]
    );
}

#[test]
fn hostile_messages_are_errors_never_panics() {
    let schema = parse_ros2msg("std_msgs/msg/Float32MultiArray", F32MA).unwrap();
    let good = f32ma(&[1.0, 2.0, 3.0]);
    let mut out = Decoded::default();
    decode_cdr(&schema, &good, &mut out).unwrap();
    assert_eq!(out.values, [0.0, 1.0, 2.0, 3.0]);
    for cut in 0..good.len() {
        assert!(
            decode_cdr(&schema, &good[..cut], &mut out).is_err(),
            "cut {cut}"
        );
    }
    // A sequence count of 2^31: refused before anything is visited or allocated.
    let mut huge = good.clone();
    huge[12..16].copy_from_slice(&(1u32 << 31).to_le_bytes());
    let err = decode_cdr(&schema, &huge, &mut out).unwrap_err();
    assert!(
        matches!(
            err,
            CdrDecodeError::CountTooLarge {
                count: 0x8000_0000,
                remaining: 12,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("data"), "{err}");
    assert!(out.values.capacity() < 1024);
    // Also as dimensions (a nested type) and through the reader: one error naming the topic.
    let mut dims = good.clone();
    dims[4..8].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(matches!(
        decode_cdr(&schema, &dims, &mut out),
        Err(CdrDecodeError::CountTooLarge { .. })
    ));
    let msgs = vec![
        (0, good.clone()),
        (1_000_000, good.clone()),
        (2_000_000, huge),
    ];
    let err = LogReader::from_bytes(
        write_bag("std_msgs/msg/Float32MultiArray", F32MA, &msgs),
        "h.mcap",
    )
    .unwrap_err();
    match &err {
        LogError::BadRosMessage {
            topic,
            index,
            problem,
            ..
        } => {
            assert_eq!((topic.as_str(), *index), ("/t", 2));
            assert!(matches!(**problem, Ros2MessageError::Cdr { .. }));
        }
        other => panic!("{other}"),
    }
    assert!(
        err.to_string().starts_with(
            "h.mcap: topic /t, message 2: bad std_msgs/msg/Float32MultiArray CDR message"
        ),
        "{err}"
    );
    // A first message that does not decode: the schema does not describe the bytes, the topic is
    // skipped saying why (the rest of the log still reads).
    let msgs = vec![(0, good[..10].to_vec()), (1_000_000, good.clone())];
    let r = LogReader::from_bytes(
        write_bag("std_msgs/msg/Float32MultiArray", F32MA, &msgs),
        "f.mcap",
    )
    .unwrap();
    let k = &r.skipped_channels()[0];
    assert_eq!(k.reason, SkipReason::UndecodableMessage);
    assert!(
        k.detail.starts_with("message 0: CDR message truncated"),
        "{}",
        k.detail
    );
    // Bad encapsulation, no header.
    let mut bad = good.clone();
    bad[1] = 9;
    assert_eq!(
        decode_cdr(&schema, &bad, &mut out),
        Err(CdrDecodeError::Encapsulation { found: 9 })
    );
    assert_eq!(
        decode_cdr(&schema, &[0, 1], &mut out),
        Err(CdrDecodeError::NoHeader { len: 2 })
    );
    // A bounded sequence over its bound.
    let b = parse_ros2msg("t/msg/B", "uint8[<=2] v\n").unwrap();
    let err = decode_cdr(&b, &[0, 1, 0, 0, 3, 0, 0, 0, 1, 2, 3], &mut out).unwrap_err();
    assert!(
        matches!(
            err,
            CdrDecodeError::OverBound {
                count: 3,
                bound: 2,
                ..
            }
        ),
        "{err:?}"
    );
    // A fixed array far larger than the message.
    let f = parse_ros2msg("t/msg/F", "float64[1000000000] v\n").unwrap();
    assert!(matches!(
        decode_cdr(&f, &[0, 1, 0, 0, 0, 0, 0, 0], &mut out),
        Err(CdrDecodeError::CountTooLarge { .. })
    ));
}

#[test]
fn hostile_schemas_are_errors_naming_type_and_line() {
    let err = parse_ros2msg("a/msg/R", "float32 x\nR next\n").unwrap_err();
    assert!(
        matches!(err, MsgError::Recursive { line: 2, .. }),
        "{err:?}"
    );
    let err = parse_ros2msg("a/msg/P", "Q q\n=====\nMSG: a/Q\nfloat32 v\na/P back\n").unwrap_err();
    assert_eq!(
        err.to_string(),
        "ros2msg schema a/Q, line 5: type a/P contains itself"
    );
    let err = parse_ros2msg("a/msg/U", "float32 x\nother_pkg/Missing m\n").unwrap_err();
    assert!(
        matches!(&err, MsgError::UnknownType { line: 2, resolved, .. } if resolved == "other_pkg/Missing"),
        "{err:?}"
    );
    for (text, line) in [
        ("float32\n", 1),
        ("float32 x\nfloat32 y z w q!\n", 2),
        ("float32 x\nint32[abc] y\n", 2),
        ("float32[<=] y\n", 1),
        ("uint8<=3 y\n", 1),
        ("float32 x\nfloat32 x\n", 2),
        ("float32 9x\n", 1),
        ("float32 x-1\n", 1),
    ] {
        let err = parse_ros2msg("a/msg/S", text).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("a/S, line {line}:")),
            "{text:?}: {msg}"
        );
    }
    let err = parse_ros2msg("a/msg/S", "float32 x\n=====\nnot a msg line\n").unwrap_err();
    assert!(
        matches!(err, MsgError::BadSection { line: 3, .. }),
        "{err:?}"
    );
    // Deep nesting over the limit.
    let mut text = String::from("T0 t\n");
    for i in 0..40 {
        text.push_str(&format!("=====\nMSG: a/T{i}\nT{} t\n", i + 1));
    }
    text.push_str("=====\nMSG: a/T40\nfloat32 v\n");
    assert!(matches!(
        parse_ros2msg("a/msg/Deep", &text),
        Err(MsgError::TooLarge {
            what: "nesting depth",
            ..
        })
    ));
    // Through the reader: the channel is skipped with the parse error as its detail.
    let bytes = write_bag(
        "a/msg/S",
        "float32 x\nfloat33 y\n",
        &[(0, vec![0, 1, 0, 0])],
    );
    let r = LogReader::from_bytes(bytes, "s.mcap").unwrap();
    let k = &r.skipped_channels()[0];
    assert_eq!(k.reason, SkipReason::BadSchema);
    assert!(
        k.detail.contains("line 2: unknown type float33"),
        "{}",
        k.detail
    );
}

#[test]
fn schema_forms_constants_defaults_and_builtin_times() {
    let text = "# comment\n\
        int32 A = 5   # constant with spaces\n\
        string S=\"x # y\"\n\
        Header header\n\
        a/msg/V v\n\
        V[<=3] vs\n\
        string<=10 name \"default\"\n\
        float64[2] two [1.0, 2.0]\n\
        builtin_interfaces/Time t\n\
        Empty e\n\
        =====\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
        =====\nMSG: a/msg/V\nuint8 x 3\n\
        =====\nMSG: a/Empty\n# nothing\n";
    let s = parse_ros2msg("a/msg/All", text).unwrap();
    let root = s.root();
    let fields: Vec<&str> = root.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(fields, ["header", "v", "vs", "name", "two", "t", "e"]);
    // header (4+4, then frame_id ""), v.x, vs count 1 + x, name "", two, t, e's placeholder byte.
    let mut m = vec![0, 1, 0, 0];
    m.extend_from_slice(&7i32.to_le_bytes()); // stamp.sec
    m.extend_from_slice(&9u32.to_le_bytes()); // stamp.nanosec
    m.extend_from_slice(&1u32.to_le_bytes()); // frame_id length (NUL)
    m.push(0);
    m.push(42); // v.x at offset 13
    m.extend_from_slice(&[0, 0]); // pad to 16
    m.extend_from_slice(&1u32.to_le_bytes()); // vs count
    m.push(43); // vs[0].x at 20
    m.extend_from_slice(&[0, 0, 0]); // pad to 24
    m.extend_from_slice(&1u32.to_le_bytes()); // name length
    m.push(0); // at 28
    m.extend_from_slice(&[0, 0, 0]); // pad to 32
    m.extend_from_slice(&1.5f64.to_le_bytes());
    m.extend_from_slice(&(-2.5f64).to_le_bytes());
    m.extend_from_slice(&(-3i32).to_le_bytes());
    m.extend_from_slice(&4u32.to_le_bytes());
    m.push(0); // e
    let mut out = Decoded::default();
    decode_cdr(&s, &m, &mut out).unwrap();
    assert_eq!(out.values, [7.0, 9.0, 42.0, 43.0, 1.5, -2.5, -3.0, 4.0]);
    let plan = robodiag_io::log::ros2::Ros2ChannelPlan::new("a/msg/All", text).unwrap();
    assert_eq!(plan.mode, Ros2Mode::Frames);
    assert_eq!(plan.header, Some(0));
    // Plain XCDR2 (0x0007 little-endian, 0x0006 big-endian) aligns a float64 to 4, not 8.
    let s = parse_ros2msg("a/msg/X", "uint8 a\nfloat64 b\n").unwrap();
    let mut le = vec![0, 7, 0, 0, 1, 0, 0, 0];
    le.extend_from_slice(&2.5f64.to_le_bytes());
    decode_cdr(&s, &le, &mut out).unwrap();
    assert_eq!(out.values, [1.0, 2.5]);
    let mut be = vec![0, 6, 0, 0, 1, 0, 0, 0];
    be.extend_from_slice(&2.5f64.to_be_bytes());
    decode_cdr(&s, &be, &mut out).unwrap();
    assert_eq!(out.values, [1.0, 2.5]);
    // XCDR1 puts it at 8.
    let mut x1 = vec![0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0];
    x1.extend_from_slice(&2.5f64.to_le_bytes());
    decode_cdr(&s, &x1, &mut out).unwrap();
    assert_eq!(out.values, [1.0, 2.5]);
}

// ---------------------------------------------------------------------------------------------
// Rates through the reader.

fn imu(i: u64, t_ns: u64) -> Imu {
    Imu {
        stamp_sec: (t_ns / 1_000_000_000) as i32,
        stamp_nanosec: (t_ns % 1_000_000_000) as u32,
        linear_acceleration: [0.0, 0.0, i as f64],
        ..Imu::default()
    }
}

#[test]
fn a_real_rate_change_starts_blocks_at_the_new_rate() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("change.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    let t0 = 1_000_000_000u64;
    let mut t = Vec::new();
    for i in 0..3000u64 {
        t.push(t0 + (i as f64 * 1e9 / 12_000.0).round() as u64);
    }
    let t1 = t[2999];
    for i in 1..=3000u64 {
        t.push(t1 + (i as f64 * 1e9 / 24_000.0).round() as u64);
    }
    for (i, &ts) in t.iter().enumerate() {
        w.write_imu("/imu", &imu(i as u64, ts), ts).unwrap();
    }
    w.finish().unwrap();
    let r = LogReader::open(&path).unwrap();
    let s = &r.sensors()[0];
    assert!(
        (s.sample_rate_hz - 12_000.0).abs() < 1e-3,
        "{}",
        s.sample_rate_hz
    );
    let blocks = r.read_all_blocks().unwrap();
    let rates: Vec<f64> = blocks.iter().map(|b| b.sample_rate_hz).collect();
    assert!((rates[0] - 12_000.0).abs() < 1e-3);
    assert!(
        (rates[rates.len() - 1] - 24_000.0).abs() < 1e-2,
        "{rates:?}"
    );
    // Every frame is there once, in order.
    let az: Vec<f32> = frames(&blocks).iter().map(|f| f[27]).collect();
    assert_eq!(az, (0..6000).map(|i| i as f32).collect::<Vec<_>>());
    // The change is found at frame 3000 (blocks restart there).
    let mut at = 0u64;
    let mut change = None;
    for b in &blocks {
        if change.is_none() && (b.sample_rate_hz - 24_000.0).abs() < 1.0 {
            change = Some(at);
        }
        at += b.frames() as u64;
    }
    let change = change.unwrap();
    assert!((2998..=3002).contains(&change), "{change}");
}

#[test]
fn channels_that_cannot_be_sensors_are_skipped_with_a_reason() {
    let cases: [(&str, &str, &[u8], SkipReason); 3] = [
        (
            "a/msg/Big",
            "float32[2000] v\n",
            &[0, 1, 0, 0],
            SkipReason::TooManyChannels,
        ),
        (
            "a/msg/Text",
            "string s\nstring[] more\n",
            &[0, 1, 0, 0],
            SkipReason::NoNumericFields,
        ),
        (
            "a/msg/One",
            "float32 v\n",
            &[0, 1, 0, 0, 0, 0, 0, 0],
            SkipReason::TooFewMessages,
        ),
    ];
    for (name, text, head, reason) in cases {
        let mut m = head.to_vec();
        m.resize(head.len().max(8 + 2000 * 4), 0);
        if reason == SkipReason::NoNumericFields {
            // s = "" (length 1, the NUL), more = [] .
            m = vec![0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        }
        let msgs: Vec<(u64, Vec<u8>)> = if reason == SkipReason::TooFewMessages {
            vec![(0, m)]
        } else {
            vec![(0, m.clone()), (1000, m)]
        };
        let r = LogReader::from_bytes(write_bag(name, text, &msgs), "k.mcap").unwrap();
        assert!(r.sensors().is_empty(), "{name}");
        assert_eq!(r.skipped_channels()[0].reason, reason, "{name}");
    }
    // An IDL schema is not parsed: skipped, saying so.
    let mut out = Cursor::new(Vec::new());
    {
        let mut w = mcap::WriteOptions::new().create(&mut out).unwrap();
        let s = w
            .add_schema(
                "a/msg/I",
                "ros2idl",
                b"module a { module msg { struct I { float x; }; }; };",
            )
            .unwrap();
        let ch = w.add_channel(s, "/idl", "cdr", &BTreeMap::new()).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        };
        w.write_to_known_channel(&header, &[0, 1, 0, 0, 0, 0, 0, 0])
            .unwrap();
        w.finish().unwrap();
    }
    let r = LogReader::from_bytes(out.into_inner(), "idl.mcap").unwrap();
    let k = &r.skipped_channels()[0];
    assert_eq!((k.reason, k.messages), (SkipReason::Ros2IdlSchema, 1));
    assert!(
        k.to_string().contains("ros2idl schemas are not supported"),
        "{k}"
    );
}

#[test]
fn open_and_stream_of_the_12k_bag_stay_bounded() {
    use crate::peak_alloc::peak_during;
    let path = data_dir().join("imu_12k.mcap");
    let (r, open_peak) = peak_during(|| LogReader::open(&path).unwrap());
    let (frames, stream_peak) =
        peak_during(|| r.blocks().map(|b| b.unwrap().frames() as u64).sum::<u64>());
    assert_eq!(frames, 12_000);
    eprintln!(
        "imu_12k: open peak {open_peak} B, stream peak {stream_peak} B, rate {}",
        r.sensors()[0].sample_rate_hz
    );
    // 12 000 stamps of 24 bytes (a Vec grown by doubling: at most twice that, 576 KB), the median's
    // 8 bytes a step, the decompressor's buffers (measured: 638 KB). Streaming holds one block of 256
    // frames of 37 channels (38 KB) and the chunk buffers (measured: 146 KB).
    assert!(open_peak < 1 << 20, "{open_peak}");
    assert!(stream_peak < 512 << 10, "{stream_peak}");
}
