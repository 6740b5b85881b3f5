//! Writes the generated seed inputs of every fuzz target into `fuzz/seeds/<target>/` (the directory
//! given as the first argument, default `fuzz/seeds`): small, valid inputs of every format each target
//! reads, for the fuzzer to start from. The committed `fuzz/corpus/` is what the fuzzer kept after
//! starting from these (minimized with `-merge=1`).
//!
//! `cargo run -p robodiag-fuzz-entry --example seeds -- fuzz/seeds`

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use robodiag_features::spec::{BUILTIN_NAMES, PipelineSpec};
use robodiag_fuzz_entry::join_files;
use robodiag_io::log::cdr_imu::encode_imu;
use robodiag_io::log::json_samples::encode_json_samples;
use robodiag_io::log::sample_msg::encode_sample_message;
use robodiag_io::log::{
    Imu, LogBlock, LogCompression, LogWriter, LogWriterOptions, RecordingLabel, SegmentLabel,
};
use robodiag_io::npy::{NpyArray, NpyData};

fn put(dir: &Path, target: &str, name: &str, bytes: &[u8]) {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).unwrap();
    assert!(
        bytes.len() < 64 * 1024,
        "{target}/{name} is {} bytes",
        bytes.len()
    );
    std::fs::write(d.join(name), bytes).unwrap();
}

fn block(sensor: &str, channels: usize, frames: usize, t: u64, seq: u64) -> LogBlock {
    LogBlock {
        sensor: sensor.into(),
        channels: (0..channels).map(|c| format!("c{c}")).collect(),
        sample_rate_hz: 1000.0,
        t_first_ns: t,
        sequence: seq,
        samples: (0..channels * frames)
            .map(|i| (i as f32 * 0.1).sin())
            .collect(),
    }
}

fn imu(i: u64) -> Imu {
    Imu {
        stamp_sec: (i / 100) as i32,
        stamp_nanosec: ((i % 100) * 10_000_000) as u32,
        linear_acceleration: [0.1 * i as f64, 0.0, 9.81],
        ..Imu::default()
    }
}

fn robodiag_logs(dir: &Path) {
    let tmp = std::env::temp_dir().join(format!("robodiag-seeds-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    for (name, compression, chunk) in [
        ("robodiag-zstd.mcap", LogCompression::Zstd, 1024 * 1024),
        ("robodiag-lz4.mcap", LogCompression::Lz4, 1024 * 1024),
        ("robodiag-none.mcap", LogCompression::None, 1024 * 1024),
        ("robodiag-small-chunks.mcap", LogCompression::None, 256),
    ] {
        let path = tmp.join(name);
        let mut w = LogWriter::create(
            &path,
            LogWriterOptions {
                compression,
                chunk_size: chunk,
            },
        )
        .unwrap();
        w.set_label("arm", &RecordingLabel::normal("seed")).unwrap();
        w.add_segment(&SegmentLabel {
            sensor: "arm".into(),
            t_start_ns: 0,
            t_end_ns: 1_000_000_000,
            label: RecordingLabel::normal("seed"),
        })
        .unwrap();
        // Two sensors written one after the other (out of log-time order), one of two channels.
        for s in 0..4 {
            w.write_block(&block("arm", 1, 16, s * 16_000_000, s))
                .unwrap();
        }
        for s in 0..2 {
            w.write_block(&block("leg", 2, 8, s * 8_000_000, s))
                .unwrap();
        }
        w.write_json_block("/json", &block("js", 1, 4, 0, 0), 0)
            .unwrap();
        for i in 0..6 {
            w.write_imu("/imu/data", &imu(i), i * 10_000_000).unwrap();
        }
        w.finish().unwrap();
        put(dir, "log", name, &std::fs::read(&path).unwrap());
    }
    std::fs::remove_dir_all(&tmp).ok();
}

/// Logs written with the mcap crate directly: no chunks and no CRCs (so the fuzzer's mutations reach
/// the records instead of failing a checksum), and a chunked one without CRCs.
fn raw_logs(dir: &Path) {
    for (name, chunked) in [
        ("raw-unchunked.mcap", false),
        ("raw-chunked-nocrc.mcap", true),
    ] {
        let mut buf = std::io::Cursor::new(Vec::new());
        {
            let mut w = mcap::WriteOptions::new()
                .use_chunks(chunked)
                .compression(None)
                .calculate_chunk_crcs(false)
                .calculate_data_section_crc(false)
                .calculate_summary_section_crc(false)
                .create(&mut buf)
                .unwrap();
            let samples = Arc::new(mcap::Channel {
                id: 0,
                topic: "/robodiag/samples/arm".into(),
                schema: None,
                message_encoding: "robodiag.samples.v1".into(),
                metadata: BTreeMap::new(),
            });
            let json = Arc::new(mcap::Channel {
                id: 1,
                topic: "/json".into(),
                schema: None,
                message_encoding: "json".into(),
                metadata: BTreeMap::new(),
            });
            let mut msg = Vec::new();
            for s in 0..3u64 {
                encode_sample_message(&block("arm", 1, 8, s * 8_000_000, s), &mut msg).unwrap();
                w.write(&mcap::Message {
                    channel: samples.clone(),
                    sequence: s as u32,
                    log_time: s * 8_000_000,
                    publish_time: s * 8_000_000,
                    data: msg.clone().into(),
                })
                .unwrap();
                let j = encode_json_samples(&block("js", 2, 2, s * 2_000_000, s));
                w.write(&mcap::Message {
                    channel: json.clone(),
                    sequence: s as u32,
                    log_time: s * 2_000_000,
                    publish_time: s * 2_000_000,
                    data: j.into(),
                })
                .unwrap();
            }
            w.finish().unwrap();
        }
        put(dir, "log", name, &buf.into_inner());
    }
}

fn kept_files(dir: &Path, repo: &Path) {
    let io_data = repo.join("crates/io/tests/data");
    for f in [
        "ros2_generic/block.mcap",
        "ros2_generic/custom_be.mcap",
        "ros2_generic/custom_le.mcap",
        "ros2_generic/float32_multiarray.mcap",
        "ros2_generic/wrench.mcap",
        "ros2_imu/imu_mcap_ros2.mcap",
    ] {
        let bytes = std::fs::read(io_data.join(f)).unwrap();
        put(dir, "log", &f.replace('/', "-"), &bytes);
    }
    // The MCAP conformance files of ../shared/data, when there, that are small enough.
    let conf = repo.join("../shared/data/mcap-conformance");
    let mut stack = vec![conf.clone()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "mcap")
                && e.metadata().is_ok_and(|m| m.len() < 32 * 1024)
            {
                let name = p
                    .strip_prefix(&conf)
                    .unwrap()
                    .to_string_lossy()
                    .replace('/', "-");
                put(
                    dir,
                    "log",
                    &format!("conformance-{name}"),
                    &std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    put(
        dir,
        "engine_config",
        "daemon.toml",
        &std::fs::read(repo.join("deploy/daemon.toml")).unwrap(),
    );
    for f in [
        "crates/features/tests/data/specs/every-field.toml",
        "crates/features/tests/data/specs/denoise-fields.toml",
        "models/cwru-bearing.toml",
        "models/paper-dbn-ds.toml",
        "models/paper-vmd-borf.toml",
    ] {
        let name = Path::new(f)
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        put(
            dir,
            "pipeline_spec",
            &name,
            &std::fs::read(repo.join(f)).unwrap(),
        );
    }
}

fn messages(dir: &Path) {
    let mut msg = vec![0u8];
    let mut body = Vec::new();
    encode_sample_message(&block("arm", 3, 4, 5, 6), &mut body).unwrap();
    msg.extend_from_slice(&body);
    put(dir, "log_message", "sample", &msg);
    let mut msg = vec![1u8];
    msg.extend_from_slice(&encode_json_samples(&block("js", 2, 3, 0, 1)));
    put(dir, "log_message", "json-flat", &msg);
    let mut msg = vec![1u8];
    msg.extend_from_slice(
        br#"{"sensor":"s","sample_rate_hz":100.0,"channels":["a","b"],"samples":[[1.0,2.0],[3.0,null]]}"#,
    );
    put(dir, "log_message", "json-rows", &msg);
    let mut msg = vec![2u8];
    let mut body = Vec::new();
    encode_imu(&imu(7), &mut body);
    msg.extend_from_slice(&body);
    put(dir, "log_message", "imu", &msg);
    // Generic ROS 2: a custom type with a header, a nested type, arrays, a string.
    let schema = "std_msgs/Header header\nfloat64[3] xyz\nint16 count\nstring note\n\
                  ================================================================================\n\
                  MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
                  ================================================================================\n\
                  MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
    let mut payload = vec![0u8, 1, 0, 0]; // CDR little-endian encapsulation
    payload.extend_from_slice(&5i32.to_le_bytes());
    payload.extend_from_slice(&7u32.to_le_bytes());
    payload.extend_from_slice(&2u32.to_le_bytes());
    payload.extend_from_slice(b"f\0");
    payload.extend_from_slice(&[0, 0]); // align to 8
    for v in [1.0f64, 2.0, 3.0] {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    payload.extend_from_slice(&9i16.to_le_bytes());
    payload.extend_from_slice(&[0, 0]);
    payload.extend_from_slice(&3u32.to_le_bytes());
    payload.extend_from_slice(b"hi\0");
    let mut msg = vec![3u8];
    msg.extend_from_slice(b"my_pkg/msg/Custom\n");
    msg.extend_from_slice(schema.as_bytes());
    msg.push(0);
    msg.extend_from_slice(&payload);
    put(dir, "log_message", "ros2-custom", &msg);
    // Block mode: a sequence of samples with a rate field.
    let schema = "float64 sample_rate_hz\nuint32 channel_count\nfloat32[] samples\n";
    let mut payload = vec![0u8, 1, 0, 0];
    payload.extend_from_slice(&1000.0f64.to_le_bytes());
    payload.extend_from_slice(&2u32.to_le_bytes());
    payload.extend_from_slice(&4u32.to_le_bytes());
    for v in [1.0f32, 2.0, 3.0, 4.0] {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    let mut msg = vec![3u8];
    msg.extend_from_slice(b"my_pkg/msg/Block\n");
    msg.extend_from_slice(schema.as_bytes());
    msg.push(0);
    msg.extend_from_slice(&payload);
    put(dir, "log_message", "ros2-block", &msg);
}

fn arrays(dir: &Path) {
    let cases: [(&str, Vec<usize>, NpyData); 4] = [
        (
            "f64-1d.npy",
            vec![5],
            NpyData::F64(vec![1.0, 2.0, 3.0, 4.0, 5.0]),
        ),
        (
            "f32-2d.npy",
            vec![2, 3],
            NpyData::F32(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        ),
        ("f64-3d.npy", vec![2, 1, 2], NpyData::F64(vec![0.5; 4])),
        ("f32-empty.npy", vec![0], NpyData::F32(vec![])),
    ];
    for (name, shape, data) in cases {
        put(dir, "npy", name, &NpyArray { shape, data }.to_bytes());
    }
}

fn bundles(dir: &Path) {
    let spec = PipelineSpec::from_toml_str(robodiag_testkit::TEST_SPEC).unwrap();
    let pipeline = robodiag_testkit::TestPipeline::new(
        &spec.name,
        spec.hash(),
        spec.to_json(),
        spec.n_features(),
    );
    let b = robodiag_testkit::write_test_bundle("fuzz-seeds", &pipeline);
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&b)
        .unwrap()
        .flatten()
        .map(|e| {
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    files.sort_by_key(|(n, _)| (n != "bundle.json", n.clone()));
    let refs: Vec<(&str, &[u8])> = files
        .iter()
        .map(|(n, c)| (n.as_str(), c.as_slice()))
        .collect();
    put(dir, "bundle", "test-dbn", &join_files(&refs));
    std::fs::remove_dir_all(&b).ok();
}

fn specs(dir: &Path) {
    for name in BUILTIN_NAMES {
        let spec = PipelineSpec::builtin(name).unwrap();
        put(
            dir,
            "pipeline_spec",
            &format!("builtin-{name}.toml"),
            spec.to_toml_string().unwrap().as_bytes(),
        );
    }
    put(
        dir,
        "pipeline_spec",
        "test.toml",
        robodiag_testkit::TEST_SPEC.as_bytes(),
    );
    put(
        dir,
        "pipeline_spec",
        "test-xy.toml",
        robodiag_testkit::TEST_SPEC_XY.as_bytes(),
    );
}

fn configs(dir: &Path) {
    let text = r#"
[engine]
max_sensors = 8

[default_sensor]
bundle = "models/default"
rpm = 1797
bearing = { balls = 9, ball_diameter = 7.94, pitch_diameter = 39.04, contact_angle_deg = 0.0 }

[[sensor]]
name = "joint3_DE"
group = "joint3"

[fusion]
rule = "improved"
temporal_window = 3
"#;
    put(dir, "engine_config", "sensors.toml", text.as_bytes());
}

fn fuse(dir: &Path) {
    put(
        dir,
        "fuse",
        "three.json",
        br#"{"frame": ["A", "B", "C"], "evidences": [{"A": 0.5, "B": 0.2, "C": 0.3}, {"B": 0.9, "C": 0.1}, {"A": 0.55, "A,C": 0.35, "B": 0.1}]}"#,
    );
    put(
        dir,
        "fuse",
        "theta.json",
        br#"{"frame": ["x", "y"], "evidences": [{"x": 0.6, "*": 0.4}, {"y": 0.7, "*": 0.3}]}"#,
    );
    put(
        dir,
        "fuse",
        "conflict.json",
        br#"{"frame": ["a", "b"], "evidences": [{"a": 1.0}, {"b": 1.0}]}"#,
    );
}

fn main() {
    let out = std::env::args_os()
        .nth(1)
        .map_or_else(|| PathBuf::from("fuzz/seeds"), PathBuf::from);
    let repo = robodiag_testkit::repo_root();
    robodiag_logs(&out);
    raw_logs(&out);
    kept_files(&out, &repo);
    messages(&out);
    arrays(&out);
    bundles(&out);
    specs(&out);
    configs(&out);
    fuse(&out);
    println!("seeds written to {}", out.display());
}
