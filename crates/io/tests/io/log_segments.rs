//! Segment labels (`robodiag.segment`) and recording groups: written, read back, looked up per window,
//! and malformed records refused with the file and sensor named.

use std::collections::BTreeMap;
use std::path::Path;

use robodiag_io::log::{
    LogError, LogReader, LogWriter, LogWriterOptions, RecordingLabel, SegmentLabel, SegmentProblem,
};

const S: u64 = 1_000_000_000;

fn label(class: &str) -> RecordingLabel {
    RecordingLabel {
        class: class.into(),
        fault: class.into(),
        diameter_in: None,
        load_hp: None,
        rpm: Some(1797.0),
        source: "test".into(),
        extra: BTreeMap::new(),
        group: Some("rig-1".into()),
    }
}

fn seg(sensor: &str, start: u64, end: u64, class: &str) -> SegmentLabel {
    SegmentLabel {
        sensor: sensor.into(),
        t_start_ns: start,
        t_end_ns: end,
        label: label(class),
    }
}

#[test]
fn segments_round_trip_sorted_and_label_windows() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("seg.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    w.write_recording("b", &["x".into()], 100.0, 0, &[0.0; 400], 64)
        .unwrap();
    w.write_recording("a", &["x".into()], 100.0, 0, &[0.0; 400], 64)
        .unwrap();
    // Written out of order, two sensors; adjacent segments are allowed.
    w.add_segment(&seg("b", 2 * S, 4 * S, "inner")).unwrap();
    w.add_segment(&seg("b", 0, 2 * S, "normal")).unwrap();
    w.add_segment(&seg("a", S, 3 * S, "outer")).unwrap();
    w.set_label("a", &label("ignored")).unwrap();
    w.set_label("c", &label("whole")).unwrap();
    w.finish().unwrap();

    let r = LogReader::open(&path).unwrap();
    let got: Vec<(&str, u64, u64, &str)> = r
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
        got,
        vec![
            ("a", S, 3 * S, "outer"),
            ("b", 0, 2 * S, "normal"),
            ("b", 2 * S, 4 * S, "inner"),
        ]
    );
    assert_eq!(r.segments()[0].label.group.as_deref(), Some("rig-1"));

    let at = |sensor: &str, a: u64, b: u64| {
        r.label_at(sensor, a, b)
            .map(|w| (w.label.class.clone(), w.segment))
    };
    // Inside, and touching the ends of the half-open segment.
    assert_eq!(at("b", 0, S), Some(("normal".into(), Some(0))));
    assert_eq!(at("b", S, 2 * S), Some(("normal".into(), Some(0))));
    assert_eq!(at("b", 2 * S, 4 * S), Some(("inner".into(), Some(1))));
    // Straddling the boundary, or past the end: unlabelled.
    assert_eq!(at("b", S, 2 * S + 1), None);
    assert_eq!(at("b", 4 * S, 5 * S), None);
    assert_eq!(at("b", 3 * S, 5 * S), None);
    // A sensor with segments ignores its recording label outside them.
    assert_eq!(at("a", 0, S / 2), None);
    assert_eq!(at("a", S, 2 * S), Some(("outer".into(), Some(0))));
    // A sensor without segments: its recording label, wherever the window is.
    assert_eq!(at("c", 7 * S, 9 * S), Some(("whole".into(), None)));
    assert_eq!(at("nobody", 0, S), None);
}

#[test]
fn writer_refuses_empty_and_overlapping_segments() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    let err = w.add_segment(&seg("a", 5, 5, "x")).unwrap_err();
    assert!(
        matches!(
            &err,
            LogError::BadSegment { sensor, problem: SegmentProblem::Empty { t_start_ns: 5, t_end_ns: 5 }, .. }
                if sensor == "a"
        ),
        "{err}"
    );
    assert!(err.to_string().contains("bad.mcap"), "{err}");
    w.add_segment(&seg("a", 0, 10, "x")).unwrap();
    // Another sensor may use the same times.
    w.add_segment(&seg("b", 0, 10, "x")).unwrap();
    let err = w.add_segment(&seg("a", 9, 20, "y")).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: bad robodiag.segment label for sensor \"a\": segment [9, 20) ns overlaps the segment [0, 10) ns",
            path.display()
        )
    );
    w.add_segment(&seg("a", 10, 20, "y")).unwrap();
    w.finish().unwrap();
    assert_eq!(LogReader::open(&path).unwrap().segments().len(), 3);
}

/// Writes a log whose only record is one `robodiag.segment` metadata record with these keys.
fn raw_segments(path: &Path, records: &[&[(&str, &str)]]) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    for keys in records {
        w.write_metadata(&mcap::records::Metadata {
            name: "robodiag.segment".into(),
            metadata: keys
                .iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect(),
        })
        .unwrap();
    }
    w.finish().unwrap();
}

/// The keys of one metadata record.
type Record<'a> = Vec<(&'a str, &'a str)>;

#[test]
fn malformed_segment_records_name_the_file_and_sensor() {
    let dir = tempfile::tempdir().unwrap();
    let json = serde_json::to_string(&label("inner")).unwrap();
    let cases: Vec<(Vec<Record>, &str)> = vec![
        (
            vec![vec![
                ("sensor", "s1"),
                ("t_start_ns", "0"),
                ("label", &json),
            ]],
            "for sensor \"s1\": no \"t_end_ns\" key",
        ),
        (
            vec![vec![
                ("sensor", "s1"),
                ("t_start_ns", "-3"),
                ("t_end_ns", "9"),
                ("label", &json),
            ]],
            "for sensor \"s1\": t_start_ns is \"-3\", expected a decimal integer of nanoseconds",
        ),
        (
            vec![vec![
                ("sensor", "s2"),
                ("t_start_ns", "0"),
                ("t_end_ns", "9"),
                ("label", "{\"class\": 3}"),
            ]],
            "for sensor \"s2\": bad label JSON",
        ),
        (
            vec![vec![
                ("sensor", "s2"),
                ("t_start_ns", "9"),
                ("t_end_ns", "3"),
                ("label", &json),
            ]],
            "for sensor \"s2\": t_end_ns 3 is not after t_start_ns 9",
        ),
        (
            vec![vec![
                ("t_start_ns", "0"),
                ("t_end_ns", "9"),
                ("label", &json),
            ]],
            "for sensor \"\": no \"sensor\" key",
        ),
        (
            vec![
                vec![
                    ("sensor", "s3"),
                    ("t_start_ns", "5"),
                    ("t_end_ns", "15"),
                    ("label", &json),
                ],
                vec![
                    ("sensor", "s3"),
                    ("t_start_ns", "0"),
                    ("t_end_ns", "10"),
                    ("label", &json),
                ],
            ],
            "for sensor \"s3\": segment [5, 15) ns overlaps the segment [0, 10) ns",
        ),
    ];
    for (i, (records, want)) in cases.iter().enumerate() {
        let path = dir.path().join(format!("case{i}.mcap"));
        let slices: Vec<&[(&str, &str)]> = records.iter().map(Vec::as_slice).collect();
        raw_segments(&path, &slices);
        let err = LogReader::open(&path).unwrap_err();
        let text = err.to_string();
        assert!(
            matches!(err, LogError::BadSegment { .. }),
            "case {i}: {text}"
        );
        assert!(
            text.starts_with(&format!("{}: bad robodiag.segment label ", path.display())),
            "case {i}: {text}"
        );
        assert!(text.contains(want), "case {i}: {text} lacks {want}");
    }
}

#[test]
fn group_is_absent_from_the_json_when_none_and_round_trips_when_set() {
    let mut l = RecordingLabel::normal("x");
    let json = serde_json::to_string(&l).unwrap();
    assert!(!json.contains("group"), "{json}");
    // Labels written before the field existed still read.
    let old: RecordingLabel = serde_json::from_str(&json).unwrap();
    assert_eq!(old.group, None);
    l.group = Some("day-2".into());
    let json = serde_json::to_string(&l).unwrap();
    assert!(json.contains("\"group\":\"day-2\""), "{json}");
    assert_eq!(serde_json::from_str::<RecordingLabel>(&json).unwrap(), l);
}
