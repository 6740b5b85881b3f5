//! `robodiag import manifest`: one manifest over every file type (WAV, CSV, .npy, .mat, MCAP, all
//! written by the test except the scipy-made .mat fixture), with a multi-channel sensor, segment
//! labels, two files for one sensor and recording labels, read back sample by sample; bad rows each
//! fail with their line, column and cause; imports that would write nothing fail.

use std::path::{Path, PathBuf};
use std::process::Output;

use robodiag_io::log::{LogReader, LogWriter, LogWriterOptions};
use robodiag_io::npy::{NpyArray, NpyData};

const S: u64 = 1_000_000_000;

fn robodiag(args: &[&std::ffi::OsStr]) -> Output {
    std::process::Command::new(robodiag_testkit::robodiag_bin())
        .args(args)
        .output()
        .unwrap()
}

fn import(manifest: &Path, out: &Path) -> Output {
    robodiag(&[
        "import".as_ref(),
        "manifest".as_ref(),
        manifest.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ])
}

/// The one `robodiag: error:` line of a failed run.
fn error_line(out: &Output) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let lines: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("robodiag: error: "))
        .collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    lines[0].to_owned()
}

fn mat_fixture() -> PathBuf {
    robodiag_testkit::repo_root().join("crates/sim/tests/data/manifest/signals.mat")
}

/// The WAV's two channels: x = i/2000 - 0.5 scaled to 16 bits, y = its negation.
fn wav_sample(i: usize, channel: usize) -> i16 {
    let x = ((i as f64 / 2000.0 - 0.5) * 32768.0) as i16;
    if channel == 0 { x } else { x.saturating_neg() }
}

/// Writes every fixture into `dir`.
fn fixtures(dir: &Path) {
    // acc.wav: 2000 frames of 2 channels at 1000 Hz.
    let spec = hound::WavSpec {
        channels: 2,
        sample_rate: 1000,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut w = hound::WavWriter::create(dir.join("acc.wav"), spec).unwrap();
    for i in 0..2000 {
        w.write_sample(wav_sample(i, 0)).unwrap();
        w.write_sample(wav_sample(i, 1)).unwrap();
    }
    w.finalize().unwrap();
    // cur.csv: a header, a time column and the current, 500 rows.
    let mut csv = String::from("t,current\n");
    for i in 0..500 {
        csv.push_str(&format!("{},{}\n", i, f64::from(i) * 0.25));
    }
    std::fs::write(dir.join("cur.csv"), csv).unwrap();
    // v.npy: 2 x 300 float32 0..600: row 1 is 300..600.
    NpyArray {
        shape: vec![2, 300],
        data: NpyData::F32((0..600).map(|i| i as f32).collect()),
    }
    .write(dir.join("v.npy"))
    .unwrap();
    std::fs::copy(mat_fixture(), dir.join("signals.mat")).unwrap();
    // in.mcap: sensor imu, channels ax ay at 200 Hz, 400 frames.
    let mut w = LogWriter::create(dir.join("in.mcap"), LogWriterOptions::default()).unwrap();
    let samples: Vec<f32> = (0..800).map(|i| i as f32).collect();
    w.write_recording(
        "imu",
        &["ax".into(), "ay".into()],
        200.0,
        5 * S,
        &samples,
        128,
    )
    .unwrap();
    w.finish().unwrap();
    // Two parts of one sensor: 30 and 20 samples at 10 Hz, no header.
    let p1: String = (0..30).map(|i| format!("{i}\n")).collect();
    let p2: String = (0..20).map(|i| format!("{}\n", 100 + i)).collect();
    std::fs::write(dir.join("p1.csv"), p1).unwrap();
    std::fs::write(dir.join("p2.csv"), p2).unwrap();
}

const MANIFEST: &str = "\
path,sensor,channel,source,sample_rate_hz,class,group,rpm,t_start_s,t_end_s
# a two-channel sensor from one WAV, healthy for 1 s then faulty
acc.wav,arm,x,0,,normal,rig-1,1800,0,1
acc.wav,arm,x,0,,inner,rig-1,1800,1,
acc.wav,arm,y,1,,,,,,
cur.csv,motor,current,current,500,healthy,day-1,,,
v.npy,npy,,1,100,,,,,
signals.mat,mat,vib,vib,,outer,,,,
signals.mat,mat,cur,cur,,,,,,
in.mcap,from_mcap,ay,/robodiag/samples/imu:ay,,,,,,
p1.csv,parts,,,10,a,,,,
p2.csv,parts,,,10,b,,,,
";

#[test]
fn manifest_of_every_file_type_reads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fixtures(dir);
    let manifest = dir.join("manifest.csv");
    std::fs::write(&manifest, MANIFEST).unwrap();
    let out = dir.join("log.mcap");
    let run = import(&manifest, &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );

    let r = LogReader::open(&out).unwrap();
    let layout: Vec<(&str, Vec<&str>, f64, u64)> = r
        .sensors()
        .iter()
        .map(|s| {
            (
                s.name.as_str(),
                s.channels.iter().map(String::as_str).collect(),
                s.sample_rate_hz,
                s.frames,
            )
        })
        .collect();
    let mut layout_sorted = layout.clone();
    layout_sorted.sort_by(|a, b| a.0.cmp(b.0));
    assert_eq!(
        layout_sorted,
        vec![
            ("arm", vec!["x", "y"], 1000.0, 2000),
            ("from_mcap", vec!["ay"], 200.0, 400),
            ("mat", vec!["vib", "cur"], 1000.0, 64),
            ("motor", vec!["current"], 500.0, 500),
            ("npy", vec!["vibration"], 100.0, 300),
            ("parts", vec!["vibration"], 10.0, 50),
        ]
    );

    let samples = |sensor: &str| -> (Vec<f32>, Vec<u64>) {
        let mut v = Vec::new();
        let mut t = Vec::new();
        for b in r.blocks_of(&[sensor]) {
            let b = b.unwrap();
            t.push(b.t_first_ns);
            v.extend(b.samples);
        }
        (v, t)
    };
    let (arm, _) = samples("arm");
    for i in [0, 1, 999, 1999] {
        assert_eq!(arm[2 * i], f32::from(wav_sample(i, 0)) / 32768.0, "x {i}");
        assert_eq!(
            arm[2 * i + 1],
            f32::from(wav_sample(i, 1)) / 32768.0,
            "y {i}"
        );
    }
    let (motor, _) = samples("motor");
    assert_eq!(motor[..3], [0.0, 0.25, 0.5]);
    assert_eq!(motor[499], 124.75);
    let (npy, _) = samples("npy");
    assert_eq!(npy, (300..600).map(|i| i as f32).collect::<Vec<_>>());
    let (mat, _) = samples("mat");
    for i in [0, 10, 63] {
        let vib = (i as f64 * 0.1).sin() as f32;
        assert!((mat[2 * i] - vib).abs() <= 1e-7, "vib {i}");
        assert_eq!(mat[2 * i + 1], (i * 100) as f32 - 3000.0, "cur {i}");
    }
    // The MCAP field ay is the odd samples of the source, its timestamps dropped (starts at 0).
    let (ay, t) = samples("from_mcap");
    assert_eq!(ay, (0..400).map(|i| (2 * i + 1) as f32).collect::<Vec<_>>());
    assert_eq!(t[0], 0);
    // Two parts: the second starts 1 s after the first ends, rounded up to a whole second.
    let (parts, t) = samples("parts");
    assert_eq!(parts[29], 29.0);
    assert_eq!(parts[30], 100.0);
    assert_eq!(t, [0, 4 * S]);

    // Recording labels: the single-file sensors with one whole-file class.
    let labels = r.labels();
    assert_eq!(
        labels.keys().map(String::as_str).collect::<Vec<_>>(),
        ["mat", "motor"]
    );
    let motor = &labels["motor"];
    assert_eq!(
        (
            motor.class.as_str(),
            motor.fault.as_str(),
            motor.group.as_deref(),
            motor.source.as_str()
        ),
        ("healthy", "healthy", Some("day-1"), "cur.csv")
    );
    assert_eq!(motor.extra["manifest_line"], "6");
    assert_eq!(labels["mat"].class, "outer");
    // Segments: arm's two, and the two parts' whole-file labels.
    let segs: Vec<(&str, u64, u64, &str)> = r
        .segments()
        .iter()
        .map(|s| {
            (
                s.sensor.as_str(),
                s.t_start_ns,
                s.t_end_ns,
                s.label.class.as_str(),
            )
        })
        .collect();
    assert_eq!(
        segs,
        vec![
            ("arm", 0, S, "normal"),
            ("arm", S, 2 * S, "inner"),
            ("parts", 0, 3 * S, "a"),
            ("parts", 4 * S, 6 * S, "b"),
        ]
    );
    let seg = &r.segments()[1].label;
    assert_eq!(
        (seg.group.as_deref(), seg.rpm, seg.source.as_str()),
        (Some("rig-1"), Some(1800.0), "acc.wav")
    );
    let class_at = |sensor: &str, a: u64, b: u64| {
        r.label_at(sensor, a, b)
            .map(|w| (w.label.class.clone(), w.segment))
    };
    assert_eq!(class_at("arm", S / 2, S), Some(("normal".into(), Some(0))));
    assert_eq!(class_at("arm", S / 2, S + 1), None);
    assert_eq!(class_at("parts", 4 * S, 5 * S), Some(("b".into(), Some(1))));
    assert_eq!(class_at("motor", 0, S), Some(("healthy".into(), None)));
    assert_eq!(class_at("npy", 0, S), None);
}

#[test]
fn bad_manifests_fail_with_line_column_and_cause() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    fixtures(dir);
    let header = "path,sensor,channel,source,sample_rate_hz,class,t_start_s,t_end_s\n";
    let cases: Vec<(&str, String, String)> = vec![
        (
            "missing file",
            format!("{header}nope.wav,s,,,,,,\n"),
            format!(
                "line 2, column path: {}: No such file or directory",
                dir.join("nope.wav").display()
            ),
        ),
        (
            "unknown column",
            "path,sensor,speed\nacc.wav,s,3\n".to_owned(),
            "line 1: unknown column \"speed\" (known columns: path, sensor, channel, source, \
             sample_rate_hz, class, group, rpm, t_start_s, t_end_s)"
                .to_owned(),
        ),
        (
            "bad rate",
            format!("{header}cur.csv,s,,current,fast,,,\n"),
            "line 2, column sample_rate_hz: \"fast\" is not a number".to_owned(),
        ),
        (
            "zero rate",
            format!("{header}cur.csv,s,,current,0,,,\n"),
            "line 2, column sample_rate_hz: 0 is not a positive sample rate in Hz".to_owned(),
        ),
        (
            "no rate for a CSV",
            format!("{header}cur.csv,s,,current,,,,\n"),
            format!(
                "line 2, column sample_rate_hz: {} carries no sample rate: give sample_rate_hz",
                dir.join("cur.csv").display()
            ),
        ),
        (
            "rate against the file's",
            format!("{header}acc.wav,s,,0,8000,,,\n"),
            "line 2, column sample_rate_hz: 8000 Hz, but the file says 1000 Hz".to_owned(),
        ),
        (
            "overlapping segments",
            format!("{header}acc.wav,s,,0,,normal,0,1\nacc.wav,s,,0,,inner,0.5,2\n"),
            "line 3, column t_start_s: the label [0.5, 2) s of acc.wav overlaps the label \
             [0, 1) s of line 2"
                .to_owned(),
        ),
        (
            "channels of different lengths",
            format!("{header}acc.wav,s,x,0,,,,\ncur.csv,s,y,current,1000,,,\n"),
            "line 3, column channel: channel \"y\": 500 frames at 1000 Hz, but the sensor's \
             channel \"x\" (line 2) has 2000 frames at 1000 Hz"
                .to_owned(),
        ),
        (
            "no such MCAP field",
            format!("{header}in.mcap,s,,/robodiag/samples/imu:az,,,,\n"),
            format!(
                "line 2, column source: {} has no field \"az\" (it has: ax, ay)",
                dir.join("in.mcap").display()
            ),
        ),
        (
            "no rows",
            header.to_owned(),
            "no rows: nothing to import".to_owned(),
        ),
    ];
    for (what, text, want) in cases {
        let manifest = dir.join("bad.csv");
        std::fs::write(&manifest, &text).unwrap();
        let out = dir.join("bad.mcap");
        let line = error_line(&import(&manifest, &out));
        assert!(
            line.starts_with(&format!("robodiag: error: {}: ", manifest.display())),
            "{what}: {line}"
        );
        assert!(line.contains(&want), "{what}: {line:?} lacks {want:?}");
        assert!(!out.exists(), "{what}: a log was left behind");
    }
}

#[test]
fn import_mcap_without_a_usable_channel_fails() {
    let tmp = tempfile::tempdir().unwrap();
    let input = tmp.path().join("junk.mcap");
    let mut w = LogWriter::create(&input, LogWriterOptions::default()).unwrap();
    w.write_json_raw("/status", b"{\"ok\": true}", 0).unwrap();
    w.finish().unwrap();
    let out = tmp.path().join("out.mcap");
    let line = error_line(&robodiag(&[
        "import".as_ref(),
        "mcap".as_ref(),
        input.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]));
    assert!(
        line.contains(&format!(
            "{}: no channel robodiag can read, nothing to import (skipped: /status",
            input.display()
        )),
        "{line}"
    );
    assert!(!out.exists());
}
