//! The daemon's config: the example in `deploy/` parses; every bad field gives one error naming it; the
//! CLI refuses a bad config with one line and a non-zero exit.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use robodiag_edge_daemon::daemon::load_config;

fn write(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("robodiag-daemon-config-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn the_deploy_example_parses() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/daemon.toml");
    let (opts, engine) = load_config(&p).unwrap();
    assert_eq!(opts.services.samples, "robodiag/samples");
    assert_eq!(opts.health_period, Duration::from_secs(1));
    assert_eq!(opts.ring_samples, 1 << 20);
    assert_eq!(opts.spin, Duration::from_micros(200));
    assert_eq!(opts.cpu_dma_latency_us, None);
    assert_eq!(engine.max_sensors, 64);
    assert!(engine.default_sensor.is_some());
}

#[test]
fn the_cpu_latency_request_parses() {
    let p = write(
        "qos.toml",
        "[default_sensor]\nbundle = \"b\"\n[daemon]\ncpu_dma_latency_us = 0\n",
    );
    assert_eq!(load_config(&p).unwrap().0.cpu_dma_latency_us, Some(0));
}

/// The request is held while the value lives and dropped with it: the device reads back the
/// effective value (a binary s32). Needs write access to `/dev/cpu_dma_latency` (root).
#[test]
fn the_cpu_latency_request_is_held_and_released() {
    use robodiag_edge_daemon::daemon::{CPU_DMA_LATENCY, CpuLatencyRequest};
    let read = || {
        let b = std::fs::read(CPU_DMA_LATENCY).unwrap();
        i32::from_ne_bytes(b[..4].try_into().unwrap())
    };
    if std::fs::OpenOptions::new()
        .write(true)
        .open(CPU_DMA_LATENCY)
        .is_err()
    {
        eprintln!("skipped: {CPU_DMA_LATENCY} is not writable here (needs root)");
        return;
    }
    let before = read();
    let r = CpuLatencyRequest::new(7).unwrap();
    assert_eq!(r.us, 7);
    // Another holder may ask for less; ours bounds the effective value from above.
    assert!(read() <= 7, "{}", read());
    drop(r);
    assert_eq!(read(), before);
}

#[test]
fn a_cpu_latency_request_that_cannot_be_made_names_the_field_and_the_device() {
    use robodiag_edge_daemon::daemon::CpuLatencyRequest;
    let err = CpuLatencyRequest::at(Path::new("/nonexistent/cpu_dma_latency"), 0)
        .unwrap_err()
        .to_string();
    assert!(err.contains("daemon.cpu_dma_latency_us"), "{err}");
    assert!(err.contains("/nonexistent/cpu_dma_latency"), "{err}");
}

#[test]
fn prefix_and_names_compose() {
    let p = write(
        "names.toml",
        "[default_sensor]\nbundle = \"b\"\n[daemon]\nservice_prefix = \"x/\"\nverdicts_service = \"v\"\n",
    );
    let (opts, engine) = load_config(&p).unwrap();
    assert_eq!(opts.services.samples, "x/robodiag/samples");
    assert_eq!(opts.services.verdicts, "x/v");
    assert_eq!(
        engine.default_sensor.unwrap().bundle.unwrap(),
        p.parent().unwrap().join("b")
    );
}

#[test]
fn bad_fields_are_named() {
    let base = "[default_sensor]\nbundle = \"b\"\n";
    for (extra, field) in [
        (
            "[daemon]\nhealth_period_s = 0.0\n",
            "daemon.health_period_s",
        ),
        (
            "[daemon]\nhealth_period_s = -1.0\n",
            "daemon.health_period_s",
        ),
        (
            "[daemon]\ncleanup_period_s = 1e9\n",
            "daemon.cleanup_period_s",
        ),
        ("[daemon]\nring_samples = 10\n", "daemon.ring_samples"),
        ("[daemon]\nring_blocks = 0\n", "daemon.ring_blocks"),
        ("[daemon]\ncpu_worker = 100000\n", "daemon.cpu_worker"),
        ("[daemon]\nspin_us = -1.0\n", "daemon.spin_us"),
        ("[daemon]\nspin_us = 1e6\n", "daemon.spin_us"),
        (
            "[daemon]\ncpu_dma_latency_us = -1\n",
            "daemon.cpu_dma_latency_us",
        ),
        (
            "[daemon]\ncpu_dma_latency_us = 2000000\n",
            "daemon.cpu_dma_latency_us",
        ),
        ("[daemon]\ncpu_dma_latency_us = 1.5\n", "cpu_dma_latency_us"),
        (
            "[daemon]\nsamples_service = \"\"\n",
            "daemon.samples_service",
        ),
        ("[daemon]\nhealth_periods = 1\n", "health_periods"),
        ("[daemon]\nhealth_period_s = \"fast\"\n", "health_period_s"),
        ("[fusion]\nmin_belief = 2.0\n", "fusion.min_belief"),
    ] {
        let p = write("bad.toml", &format!("{base}{extra}"));
        let err = load_config(&p).unwrap_err().to_string();
        assert!(err.contains(field), "{extra:?}: {err}");
    }
    let err = load_config(Path::new("/nonexistent/robodiag.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("/nonexistent/robodiag.toml"), "{err}");
}

/// The file is parsed once: errors in either part point at their line in the file itself (not in a
/// re-serialized copy), on one line.
#[test]
fn errors_point_at_the_line_in_the_file() {
    for (text, needles) in [
        (
            "[default_sensor]\nbundle = \"b\"\n[daemon]\nhealth_period_s = \"fast\"\n",
            &["[daemon]", "line 4", "health_period_s"][..],
        ),
        (
            "# a comment\n[daemon]\nring_blocks = 8\n\n[default_sensor]\nbundle = \"b\"\n[fusion]\nmin_beleif = 0.5\n",
            &["line 8", "min_beleif"][..],
        ),
        (
            "[default_sensor]\nbundle = \"b\"\nchanel = 1\n[daemon]\nspin_us = 10.0\n",
            &["line 3", "chanel"][..],
        ),
        ("[daemon\nspin_us = 1.0\n", &["line 1"][..]),
    ] {
        let p = write("lines.toml", text);
        let err = load_config(&p).unwrap_err().to_string();
        assert!(!err.contains('\n'), "{err}");
        assert!(err.contains("lines.toml"), "{err}");
        for n in needles {
            assert!(err.contains(n), "{text:?}: {err} lacks {n:?}");
        }
    }
}

#[test]
fn the_cli_refuses_a_bad_config_in_one_line() {
    let p = write(
        "cli.toml",
        "[default_sensor]\nbundle = \"b\"\n[daemon]\nring_blocks = 0\n",
    );
    let out = Command::new(env!("CARGO_BIN_EXE_robodiag"))
        .arg("daemon")
        .arg("--config")
        .arg(&p)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("daemon.ring_blocks"), "{err}");
}
