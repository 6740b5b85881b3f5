//! `robodiag report`, `robodiag plot`, `robodiag dsp envelope --plot` and `robodiag export foxglove`
//! end to end on `robodiag simulate` data: the page is self-contained and marks the configured bearing's
//! defect frequencies, a log with nothing to score and bad input fail with a clear message, PNG is
//! refused with its reason, and the Foxglove export parses with the `mcap` crate and carries the
//! input's values.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use robodiag_features::bearing::BearingGeometry;
use robodiag_io::log::{LogBlock, LogReader, LogWriter, LogWriterOptions, frame_offset_ns};
use robodiag_testkit::robodiag_bin;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("robodiag-report-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn robodiag(args: &[&str]) -> Output {
    Command::new(robodiag_bin()).args(args).output().unwrap()
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A failing run: non-zero, one error line, no panic; its output.
fn fails(args: &[&str]) -> String {
    let o = robodiag(args);
    let t = text(&o);
    assert!(!o.status.success(), "{args:?} succeeded: {t}");
    assert!(!t.contains("panicked"), "{args:?} panicked: {t}");
    assert!(t.contains("robodiag: error: "), "{args:?}: {t}");
    t
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A simulated outer-race fault at 25.6 kHz and 1300 rpm, 6 s.
fn simulate(dir: &Path, fault: &str) -> PathBuf {
    let log = dir.join(format!("{fault}.mcap"));
    let o = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        fault,
        "--seed",
        "5",
        "--fs",
        "25600",
        "--rpm",
        "1300",
        "--seconds",
        "6",
        "--out",
        s(&log),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    log
}

/// The simulator's bearing at an exact speed (no refinement): the physics evidence alone.
fn physics_config(dir: &Path) -> PathBuf {
    let config = dir.join("physics.toml");
    std::fs::write(
        &config,
        "[default_sensor]\nbearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }\nrpm = 1300\nrpm_search = 0\n",
    )
    .unwrap();
    config
}

/// What a self-contained page must not have: an external script, stylesheet, image or frame, a `src`
/// or `href` that is not an in-page anchor, a URL with a scheme or a protocol-relative one.
fn external_references(html: &str) -> Vec<String> {
    let lower = html.to_ascii_lowercase();
    let mut bad: Vec<String> = [
        "<script", "<link", "<img", "<iframe", "<object", "<embed", "url(",
    ]
    .iter()
    .filter(|n| lower.contains(*n))
    .map(|n| (*n).to_owned())
    .collect();
    for attr in [" src=", " href=", " xlink:href="] {
        for (at, _) in lower.match_indices(attr) {
            let v: String = lower[at + attr.len()..]
                .trim_start_matches(['"', '\''])
                .chars()
                .take_while(|c| !matches!(c, '"' | '\'' | '>' | ' '))
                .collect();
            if !v.starts_with('#') {
                bad.push(format!("{attr}{v}"));
            }
        }
    }
    for scheme in ["http:", "https:", "file:", "=\"//", "='//"] {
        if lower.contains(scheme) {
            bad.push(scheme.to_owned());
        }
    }
    bad
}

#[test]
fn a_report_on_simulated_data_is_self_contained_and_marks_the_defect_frequencies() {
    let dir = tmp("sim");
    let log = simulate(&dir, "outer");
    let config = physics_config(&dir);
    let out = dir.join("report");
    let o = robodiag(&[
        "report",
        s(&log),
        "--config",
        s(&config),
        "--out",
        s(&out),
        "-q",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("index.html"), "{}", text(&o));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert_eq!(external_references(&html), Vec::<String>::new());
    // Every figure inline: a timeline, a spectrogram and an envelope spectrum at least.
    assert!(
        html.matches("<svg").count() >= 3,
        "{} svgs",
        html.matches("<svg").count()
    );
    // The envelope figure names the configured bearing's defect frequencies at the configured speed.
    let g = BearingGeometry::new(9, 0.3126, 1.537, 0.0).unwrap();
    let f = g.fault_frequencies(1300.0);
    for (name, hz) in [
        ("BPFO", f.bpfo),
        ("BPFI", f.bpfi),
        ("BSF", f.bsf),
        ("FTF", f.ftf),
    ] {
        let label = format!("{name} {hz:.1} Hz");
        assert!(html.contains(&label), "no {label:?} in the page");
    }
    // The outer race, which the log holds, is detected in the drawn window.
    assert!(
        html.contains("outer_race +") && html.contains("(detected"),
        "no detection shown"
    );
    // The labels are scored: the component accuracy is on the page.
    assert!(html.contains("component"), "no component accuracy");
    // Sizes stay bounded: a 6 s log gives a page of a few hundred kB.
    assert!(html.len() < 3_000_000, "{} bytes", html.len());
}

#[test]
fn a_report_of_nothing_to_score_and_bad_input_fail_clearly() {
    let dir = tmp("bad");
    // A log too short for any window: nothing to score.
    let short = dir.join("short.mcap");
    let mut w = LogWriter::create(&short, LogWriterOptions::default()).unwrap();
    w.write_block(&LogBlock {
        sensor: "s".into(),
        channels: vec!["DE".into()],
        sample_rate_hz: 12_000.0,
        t_first_ns: 0,
        sequence: 0,
        samples: vec![0.25; 100],
    })
    .unwrap();
    w.finish().unwrap();
    let out = dir.join("r");
    let err = fails(&["report", s(&short), "--out", s(&out), "-q"]);
    assert!(err.contains("no window got a verdict"), "{err}");
    assert!(!out.join("index.html").exists());
    // A missing log.
    let err = fails(&["report", s(&dir.join("nope.mcap")), "--out", s(&out)]);
    assert!(err.contains("nope.mcap: no such log file"), "{err}");
    // A truncated log.
    let log = simulate(&dir, "inner");
    let bytes = std::fs::read(&log).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let err = fails(&["report", s(&cut), "--out", s(&out), "-q"]);
    assert!(err.contains("cut.mcap"), "{err}");
    // --out naming a file, and one that cannot be made.
    let file = dir.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let err = fails(&["report", s(&log), "--out", s(&file), "-q"]);
    assert!(err.contains("is a file; expected a directory"), "{err}");
    let err = fails(&["report", s(&log), "--out", s(&file.join("sub")), "-q"]);
    assert!(err.contains("cannot make the directory"), "{err}");
}

/// A 1-D f64 .npy of `x`.
fn write_npy(path: &Path, x: &[f64]) {
    robodiag_io::npy::NpyArray {
        shape: vec![x.len()],
        data: robodiag_io::npy::NpyData::F64(x.to_vec()),
    }
    .write(path)
    .unwrap();
}

#[test]
fn plots_are_svg_and_png_is_refused_with_its_reason() {
    let dir = tmp("plot");
    let fs = 12_000.0;
    let x: Vec<f64> = (0..8192)
        .map(|i| {
            let t = i as f64 / fs;
            (std::f64::consts::TAU * 3000.0 * t).sin()
                * (1.0 + (std::f64::consts::TAU * 107.0 * t).sin())
        })
        .collect();
    let npy = dir.join("x.npy");
    write_npy(&npy, &x);
    let fig = dir.join("env.svg");
    let o = robodiag(&[
        "plot",
        "envelope",
        "--input",
        s(&npy),
        "--sample-rate",
        "12000",
        "--rpm",
        "1797",
        "--out",
        s(&fig),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let svg = std::fs::read_to_string(&fig).unwrap();
    let f = BearingGeometry::SKF_6205.fault_frequencies(1797.0);
    assert!(
        svg.contains(&format!("BPFO {:.1} Hz", f.bpfo)),
        "no BPFO label"
    );
    let fig = dir.join("spec.svg");
    let o = robodiag(&[
        "plot",
        "spectrum",
        "--input",
        s(&npy),
        "--sample-rate",
        "12000",
        "--out",
        s(&fig),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(std::fs::read_to_string(&fig).unwrap().contains("<polyline"));
    let err = fails(&[
        "plot",
        "spectrum",
        "--input",
        s(&npy),
        "--out",
        s(&dir.join("spec.png")),
    ]);
    assert!(
        err.contains("PNG is not supported") && err.contains("font"),
        "{err}"
    );
    assert!(!dir.join("spec.png").exists());
    // dsp envelope draws what it writes.
    let fig = dir.join("dsp.svg");
    let o = robodiag(&[
        "dsp",
        "envelope",
        "--input",
        s(&npy),
        "--sample-rate",
        "12000",
        "--out",
        s(&dir.join("e.npy")),
        "--plot",
        s(&fig),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        std::fs::read_to_string(&fig)
            .unwrap()
            .contains("envelope spectrum")
    );
    // A timeline from a replay's verdicts.
    let log = simulate(&dir, "ball");
    let v = dir.join("v.jsonl");
    let config = physics_config(&dir);
    let o = robodiag(&[
        "replay",
        s(&log),
        "--config",
        s(&config),
        "--out",
        s(&v),
        "-q",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let fig = dir.join("timeline.svg");
    let o = robodiag(&["plot", "timeline", "--verdicts", s(&v), "--out", s(&fig)]);
    assert!(o.status.success(), "{}", text(&o));
    let svg = std::fs::read_to_string(&fig).unwrap();
    assert!(
        svg.contains("ball") && svg.contains("belief"),
        "timeline lacks its classes"
    );
    let err = fails(&[
        "plot",
        "timeline",
        "--verdicts",
        s(&v),
        "--sensor",
        "nobody",
        "--out",
        s(&fig),
    ]);
    assert!(err.contains("no verdict of sensor \"nobody\""), "{err}");
}

#[test]
fn the_foxglove_export_parses_and_carries_the_inputs_values() {
    let dir = tmp("fox");
    let log = simulate(&dir, "outer");
    let config = physics_config(&dir);
    let verdicts = dir.join("v.mcap");
    let o = robodiag(&[
        "replay",
        s(&log),
        "--config",
        s(&config),
        "--out",
        s(&verdicts),
        "-q",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let out = dir.join("fox.mcap");
    let o = robodiag(&[
        "export",
        "foxglove",
        s(&log),
        "--verdicts",
        s(&verdicts),
        "--every",
        "3",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let input = LogReader::open(&log).unwrap();
    let blocks: Vec<LogBlock> = input.blocks().collect::<Result<_, _>>().unwrap();
    let bytes = std::fs::read(&out).unwrap();
    let mut frames = Vec::new();
    let mut verdict_messages = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if let Some(sensor) = m.channel.topic.strip_prefix("/robodiag/signal/") {
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(m.channel.message_encoding, "json");
            let sch: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
            assert!(sch["properties"]["t_ns"].is_object());
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            let obj = v.as_object().unwrap();
            assert!(obj.keys().all(|k| !k.contains('.')), "{v}");
            assert_eq!(obj["t_ns"].as_u64(), Some(m.log_time));
            frames.push((sensor.to_owned(), m.log_time, v));
        } else if m.channel.topic.starts_with("/robodiag/verdicts/") {
            verdict_messages += 1;
            let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            assert!(v["belief"].is_number(), "{v}");
        }
    }
    assert!(verdict_messages > 0, "no verdicts copied in");
    // Every 3rd frame of the input, with its time and its value.
    let mut want = Vec::new();
    let mut n = 0u64;
    for b in &blocks {
        for (i, frame) in b.samples.chunks(b.channels.len()).enumerate() {
            if n.is_multiple_of(3) {
                want.push((
                    b.sensor.clone(),
                    b.t_first_ns + frame_offset_ns(i, b.sample_rate_hz),
                    b.channels.clone(),
                    frame.to_vec(),
                ));
            }
            n += 1;
        }
    }
    assert_eq!(frames.len(), want.len());
    for ((sensor, t, v), (ws, wt, ch, x)) in frames.iter().zip(&want) {
        assert_eq!((sensor, t), (ws, wt));
        for (c, &x) in ch.iter().zip(x) {
            let got = v[robodiag_io::sink::foxglove_key(c)].as_f64().unwrap();
            #[allow(clippy::cast_possible_truncation)]
            let got = got as f32;
            assert_eq!(got.to_bits(), x.to_bits(), "{sensor} {t} {c}");
        }
    }
    let err = fails(&[
        "export",
        "foxglove",
        s(&log),
        "--every",
        "0",
        "--out",
        s(&out),
    ]);
    assert!(err.contains("every 0"), "{err}");
}
