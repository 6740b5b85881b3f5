//! The C header of the daemon's wire types, `clients/c/robodiag_wire.h`, generated here from the Rust
//! layout (`offset_of!`/`size_of` of the `#[repr(C)]` types of `robodiag_edge_daemon::wire`) and
//! compared with the committed file; with `ROBODIAG_BLESS=1` the file is written instead.
//!
//! A field added to a Rust type and not to the tables below fails the test (every type's fields must
//! cover its size exactly: the wire types have no padding). The header carries a `_Static_assert` per
//! field, so a C compiler that lays it out otherwise refuses it; the test compiles it with `cc` when
//! there is one (and says so when there is none). No cbindgen: it would be a build-time tool for five
//! flat structures.

use std::fmt::Write as _;
use std::mem::{offset_of, size_of};

use robodiag_edge_daemon::wire::{
    self, Health, HealthCounters, SampleBlock, SensorAlarmSlot, WireVerdict,
};

/// One field: its name, its C element type, its array dimensions, its Rust offset and size.
struct Field {
    name: &'static str,
    c_type: &'static str,
    dims: Vec<usize>,
    offset: usize,
    size: usize,
}

struct CType {
    c_name: &'static str,
    rust_name: &'static str,
    /// iceoryx2's type name (the version is part of it).
    type_name: &'static str,
    size: usize,
    align: usize,
    fields: Vec<Field>,
}

fn elem_size(c_type: &str) -> usize {
    match c_type {
        "uint8_t" => 1,
        "uint16_t" => 2,
        "int32_t" | "uint32_t" | "float" => 4,
        "uint64_t" | "double" => 8,
        "robodiag_health_counters" => size_of::<HealthCounters>(),
        "robodiag_sensor_alarm_slot" => size_of::<SensorAlarmSlot>(),
        other => panic!("no size for {other}"),
    }
}

macro_rules! fields {
    ($t:ty; $($name:ident : $cty:literal $([$($d:expr),*])?),* $(,)?) => {{
        let probe = <$t>::default();
        vec![$(Field {
            name: stringify!($name),
            c_type: $cty,
            dims: vec![$($($d),*)?],
            offset: offset_of!($t, $name),
            size: size_of_val(&probe.$name),
        }),*]
    }};
}

fn types() -> Vec<CType> {
    use robodiag::MAX_CLASSES;
    use wire::{BLOCK_CAPACITY, CHANNEL_NAMES_LEN, CLASS_NAME_LEN, MAX_HEALTH_ALARMS, NAME_LEN};
    let component_len = robodiag::verdict::COMPONENT_NAME_LEN;
    vec![
        CType {
            c_name: "robodiag_sample_block",
            rust_name: "SampleBlock",
            type_name: "robodiag::wire::SampleBlock.v2",
            size: size_of::<SampleBlock>(),
            align: align_of::<SampleBlock>(),
            fields: fields!(SampleBlock;
                sequence: "uint64_t", t_first_ns: "uint64_t", t_sent_ns: "uint64_t",
                sample_rate_hz: "double", version: "uint16_t", n_channels: "uint16_t",
                n_frames: "uint32_t", sensor_id: "uint32_t", flags: "uint32_t",
                sensor: "uint8_t" [NAME_LEN], channel_names: "uint8_t" [CHANNEL_NAMES_LEN],
                samples: "float" [BLOCK_CAPACITY],
            ),
        },
        CType {
            c_name: "robodiag_verdict",
            rust_name: "WireVerdict",
            type_name: "robodiag::wire::Verdict.v4",
            size: size_of::<WireVerdict>(),
            align: align_of::<WireVerdict>(),
            fields: fields!(WireVerdict;
                window: "uint64_t", t_end_ns: "uint64_t", latency_ns: "uint64_t",
                compute_ns: "uint64_t", sequence: "uint64_t", masses: "double" [MAX_CLASSES + 1],
                belief: "double", plausibility: "double", uncertainty: "double", conflict: "double",
                component_belief: "double", component_plausibility: "double",
                class_id: "int32_t", sensor_id: "uint32_t", evidences: "uint32_t",
                decimation: "uint32_t", version: "uint16_t", n_classes: "uint16_t",
                rule: "uint8_t", flags: "uint8_t", n_components: "uint8_t", alarm: "uint8_t",
                sensor: "uint8_t" [NAME_LEN], class_names: "uint8_t" [MAX_CLASSES, CLASS_NAME_LEN],
                component_name: "uint8_t" [component_len],
            ),
        },
        CType {
            c_name: "robodiag_health_counters",
            rust_name: "HealthCounters",
            type_name: "robodiag::wire::HealthCounters.v1",
            size: size_of::<HealthCounters>(),
            align: align_of::<HealthCounters>(),
            fields: fields!(HealthCounters;
                blocks: "uint64_t", frames: "uint64_t", windows: "uint64_t", verdicts: "uint64_t",
                undecided: "uint64_t", gaps: "uint64_t", overruns: "uint64_t",
                dropped_frames: "uint64_t", bad_samples: "uint64_t", bad_blocks: "uint64_t",
                rate_changes: "uint64_t", resets: "uint64_t", refused_sensors: "uint64_t",
                engine_errors: "uint64_t", verdicts_undelivered: "uint64_t",
                publishers_gone: "uint64_t", dead_nodes_cleaned: "uint64_t",
                latency_p50_ns: "uint64_t", latency_p99_ns: "uint64_t", latency_max_ns: "uint64_t",
                compute_p50_ns: "uint64_t", compute_p99_ns: "uint64_t", compute_max_ns: "uint64_t",
                per_class: "uint64_t" [MAX_CLASSES],
            ),
        },
        CType {
            c_name: "robodiag_sensor_alarm_slot",
            rust_name: "SensorAlarmSlot",
            type_name: "robodiag::wire::SensorAlarmSlot.v1",
            size: size_of::<SensorAlarmSlot>(),
            align: align_of::<SensorAlarmSlot>(),
            fields: fields!(SensorAlarmSlot;
                sensor: "uint8_t" [NAME_LEN], changes: "uint32_t", level: "uint8_t",
                reserved: "uint8_t" [3],
            ),
        },
        CType {
            c_name: "robodiag_health",
            rust_name: "Health",
            type_name: "robodiag::wire::Health.v2",
            size: size_of::<Health>(),
            align: align_of::<Health>(),
            fields: fields!(Health;
                sequence: "uint64_t", t_ns: "uint64_t", uptime_ns: "uint64_t",
                interval_ns: "uint64_t", rss_bytes: "uint64_t", rss_start_bytes: "uint64_t",
                ring_capacity: "uint64_t", ring_max_fill: "uint64_t",
                total: "robodiag_health_counters", last: "robodiag_health_counters",
                n_sensors: "uint32_t", version: "uint16_t", n_classes: "uint16_t",
                is_final: "uint8_t", reserved: "uint8_t", reload_failures: "uint16_t",
                reloads: "uint32_t", class_names: "uint8_t" [MAX_CLASSES, CLASS_NAME_LEN],
                alarms: "robodiag_sensor_alarm_slot" [MAX_HEALTH_ALARMS], n_alarms: "uint32_t",
                alarm_events_dropped: "uint32_t",
            ),
        },
    ]
}

fn header() -> String {
    let mut h = String::new();
    h.push_str(
        "/* robodiag_wire.h: the robodiag daemon's shared-memory wire types (crates/edge-daemon/src/wire.rs).\n\
         *\n\
         * GENERATED by crates/bridge/tests/c_header.rs from the Rust layout; do not edit. Regenerate with\n\
         *   ROBODIAG_BLESS=1 cargo test -p robodiag-bridge --test c_header\n\
         *\n\
         * Every sample on the daemon's iceoryx2 services is one of these structures, with the iceoryx2\n\
         * type name given below (the layout version is part of it); check `version` against\n\
         * ROBODIAG_WIRE_VERSION before trusting a sample. Strings are UTF-8, NUL-padded.\n\
         */\n\
         #ifndef ROBODIAG_WIRE_H\n#define ROBODIAG_WIRE_H\n\n#include <stddef.h>\n#include <stdint.h>\n\n",
    );
    let consts: [(&str, String); 14] = [
        ("ROBODIAG_WIRE_VERSION", wire::WIRE_VERSION.to_string()),
        ("ROBODIAG_BLOCK_CAPACITY", wire::BLOCK_CAPACITY.to_string()),
        ("ROBODIAG_MAX_CHANNELS", wire::MAX_CHANNELS.to_string()),
        ("ROBODIAG_NAME_LEN", wire::NAME_LEN.to_string()),
        (
            "ROBODIAG_CHANNEL_NAMES_LEN",
            wire::CHANNEL_NAMES_LEN.to_string(),
        ),
        ("ROBODIAG_CLASS_NAME_LEN", wire::CLASS_NAME_LEN.to_string()),
        (
            "ROBODIAG_COMPONENT_NAME_LEN",
            robodiag::verdict::COMPONENT_NAME_LEN.to_string(),
        ),
        ("ROBODIAG_MAX_CLASSES", robodiag::MAX_CLASSES.to_string()),
        (
            "ROBODIAG_MAX_HEALTH_ALARMS",
            wire::MAX_HEALTH_ALARMS.to_string(),
        ),
        (
            "ROBODIAG_FLAG_STREAM_START",
            wire::FLAG_STREAM_START.to_string(),
        ),
        ("ROBODIAG_UNDECIDED", wire::UNDECIDED.to_string()),
        ("ROBODIAG_VERDICT_NOVEL", wire::VERDICT_NOVEL.to_string()),
        ("ROBODIAG_RULE_SINGLE", wire::RULE_SINGLE.to_string()),
        (
            "ROBODIAG_EV_DATA",
            robodiag_edge_daemon::transport::shm::EV_DATA.to_string(),
        ),
    ];
    for (name, v) in &consts {
        let _ = writeln!(h, "#define {name} {v}");
    }
    h.push_str("/* Alarm levels (the ROS 2 DiagnosticStatus levels). */\n");
    for l in [
        robodiag::AlarmLevel::Ok,
        robodiag::AlarmLevel::Warn,
        robodiag::AlarmLevel::Error,
        robodiag::AlarmLevel::Stale,
    ] {
        let _ = writeln!(
            h,
            "#define ROBODIAG_ALARM_{} {}",
            l.name().to_ascii_uppercase(),
            l.code()
        );
    }
    h.push_str(
        "/* Service names (prefixed with the daemon's --prefix); each has an event service \"<name>/event\". */\n\
         #define ROBODIAG_SERVICE_SAMPLES \"robodiag/samples\"\n\
         #define ROBODIAG_SERVICE_VERDICTS \"robodiag/verdicts\"\n\
         #define ROBODIAG_SERVICE_HEALTH \"robodiag/health\"\n\n",
    );
    for t in types() {
        let _ = writeln!(
            h,
            "/* {} (Rust `robodiag_edge_daemon::wire::{}`), {} bytes, aligned to {}. */",
            t.c_name, t.rust_name, t.size, t.align
        );
        let _ = writeln!(
            h,
            "#define {}_TYPE_NAME \"{}\"",
            t.c_name.to_ascii_uppercase(),
            t.type_name
        );
        let _ = writeln!(h, "typedef struct {} {{", t.c_name);
        for f in &t.fields {
            let dims: String = f.dims.iter().map(|d| format!("[{d}]")).collect();
            let _ = writeln!(h, "    {} {}{dims};", f.c_type, f.name);
        }
        let _ = writeln!(h, "}} {};\n", t.c_name);
        let _ = writeln!(
            h,
            "_Static_assert(sizeof({0}) == {1}, \"{0}: size\");\n_Static_assert(_Alignof({0}) == {2}, \"{0}: alignment\");",
            t.c_name, t.size, t.align
        );
        for f in &t.fields {
            let _ = writeln!(
                h,
                "_Static_assert(offsetof({0}, {1}) == {2}, \"{0}.{1}\");",
                t.c_name, f.name, f.offset
            );
        }
        h.push('\n');
    }
    h.push_str("#endif /* ROBODIAG_WIRE_H */\n");
    h
}

fn header_path() -> std::path::PathBuf {
    robodiag_testkit::repo_root().join("clients/c/robodiag_wire.h")
}

#[test]
fn the_tables_cover_every_byte_of_every_wire_type() {
    for t in types() {
        let mut end = 0;
        for f in &t.fields {
            let n: usize = f.dims.iter().product();
            assert_eq!(
                f.size,
                elem_size(f.c_type) * n,
                "{}.{}: C type {} {:?} is not its Rust size",
                t.rust_name,
                f.name,
                f.c_type,
                f.dims
            );
            assert_eq!(
                f.offset, end,
                "{}.{}: a gap or a field missing before it",
                t.rust_name, f.name
            );
            end = f.offset + f.size;
        }
        assert_eq!(
            end, t.size,
            "{}: fields missing at the end (or padding)",
            t.rust_name
        );
    }
}

#[test]
fn the_committed_header_is_the_generated_one() {
    let want = header();
    let path = header_path();
    if std::env::var_os("ROBODIAG_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &want).unwrap();
        eprintln!("wrote {}", path.display());
    }
    let have = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        have == want,
        "{} is not the header of the Rust layout; regenerate it with ROBODIAG_BLESS=1 cargo test -p robodiag-bridge --test c_header",
        path.display()
    );
}

#[test]
fn a_c_compiler_agrees_with_the_layout() {
    let dir = std::env::temp_dir().join(format!("robodiag-c-header-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("check.c");
    std::fs::write(
        &src,
        format!(
            "#include \"{}\"\nint main(void) {{ return 0; }}\n",
            header_path().display()
        ),
    )
    .unwrap();
    let out = std::process::Command::new("cc")
        .args(["-std=c11", "-Wall", "-Werror", "-fsyntax-only"])
        .arg(&src)
        .output();
    let _ = std::fs::remove_dir_all(&dir);
    match out {
        Err(e) => eprintln!("skipped: no C compiler `cc` ({e})"),
        Ok(o) => assert!(
            o.status.success(),
            "cc refuses the header:\n{}",
            String::from_utf8_lossy(&o.stderr)
        ),
    }
}
