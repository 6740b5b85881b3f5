//! Segment labels: a stretch `[t_start_ns, t_end_ns)` of one sensor's recording with its own
//! [`RecordingLabel`], for recordings that change state (healthy, then faulty).
//!
//! Stored as MCAP metadata records named [`SEGMENT_METADATA_NAME`] (`robodiag.segment`) with the keys
//! `sensor`, `t_start_ns`, `t_end_ns` (decimal integers) and `label` (the [`RecordingLabel`] as
//! JSON). [`LogWriter::add_segment`](super::LogWriter::add_segment) writes them,
//! [`LogReader::segments`](super::LogReader::segments) lists them and
//! [`LogReader::label_at`](super::LogReader::label_at) answers "what is this window?":
//!
//! - a sensor with segments: the segment that contains the whole window, else nothing (a window that
//!   straddles a boundary or lies outside every segment is unlabelled);
//! - a sensor without segments: its `robodiag.label` recording label, if any.
//!
//! ```
//! use robodiag_io::log::{LogReader, LogWriter, LogWriterOptions, RecordingLabel, SegmentLabel};
//! let path = std::env::temp_dir().join(format!("segments-doc-{}.mcap", std::process::id()));
//! let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
//! w.write_recording("arm", &["x".into()], 1000.0, 0, &[0.0; 2000], 256).unwrap();
//! let mut faulty = RecordingLabel::normal("doc");
//! faulty.class = "inner".into();
//! faulty.fault = "inner".into();
//! w.add_segment(&SegmentLabel {
//!     sensor: "arm".into(), t_start_ns: 0, t_end_ns: 1_000_000_000, label: RecordingLabel::normal("doc"),
//! }).unwrap();
//! w.add_segment(&SegmentLabel {
//!     sensor: "arm".into(), t_start_ns: 1_000_000_000, t_end_ns: 2_000_000_000, label: faulty,
//! }).unwrap();
//! w.finish().unwrap();
//! let r = LogReader::open(&path).unwrap();
//! assert_eq!(r.segments().len(), 2);
//! let w = r.label_at("arm", 1_200_000_000, 1_500_000_000).unwrap();
//! assert_eq!((w.label.class.as_str(), w.segment), ("inner", Some(1)));
//! assert!(r.label_at("arm", 900_000_000, 1_100_000_000).is_none()); // straddles the boundary
//! # std::fs::remove_file(&path).ok();
//! ```

use std::collections::BTreeMap;
use std::path::Path;

use mcap::records::Metadata;

use super::{LogError, RecordingLabel};

/// Name of the metadata records that carry segment labels.
pub const SEGMENT_METADATA_NAME: &str = "robodiag.segment";

/// The label of the stretch `[t_start_ns, t_end_ns)` (half-open, log time in ns) of one sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentLabel {
    /// The sensor.
    pub sensor: String,
    /// First nanosecond of the segment.
    pub t_start_ns: u64,
    /// First nanosecond after the segment (> `t_start_ns`).
    pub t_end_ns: u64,
    /// What the segment shows.
    pub label: RecordingLabel,
}

/// The label of a window, from [`LogReader::label_at`](super::LogReader::label_at).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowLabel<'a> {
    /// The label.
    pub label: &'a RecordingLabel,
    /// The index of the segment among the sensor's segments (sorted by start), or `None` when the
    /// label is the sensor's recording label.
    pub segment: Option<usize>,
}

/// What is wrong with a segment label, read or written.
#[derive(Debug, thiserror::Error)]
pub enum SegmentProblem {
    /// A key of the metadata record is missing.
    #[error("no {key:?} key")]
    MissingKey {
        /// The key.
        key: &'static str,
    },
    /// A time key is not a decimal integer of nanoseconds.
    #[error("{key} is {found:?}, expected a decimal integer of nanoseconds")]
    BadTime {
        /// The key.
        key: &'static str,
        /// Its value.
        found: String,
    },
    /// The `label` key is not a [`RecordingLabel`] in JSON.
    #[error("bad label JSON: {0}")]
    BadLabel(#[source] serde_json::Error),
    /// The segment is empty or reversed.
    #[error("t_end_ns {t_end_ns} is not after t_start_ns {t_start_ns}")]
    Empty {
        /// Start.
        t_start_ns: u64,
        /// End.
        t_end_ns: u64,
    },
    /// The segment overlaps another segment of the same sensor.
    #[error(
        "segment [{t_start_ns}, {t_end_ns}) ns overlaps the segment [{other_start_ns}, {other_end_ns}) ns"
    )]
    Overlap {
        /// Start.
        t_start_ns: u64,
        /// End.
        t_end_ns: u64,
        /// The other segment's start.
        other_start_ns: u64,
        /// The other segment's end.
        other_end_ns: u64,
    },
}

/// The metadata record of `segment`.
pub(super) fn to_metadata(segment: &SegmentLabel) -> Metadata {
    Metadata {
        name: SEGMENT_METADATA_NAME.to_owned(),
        metadata: BTreeMap::from([
            ("sensor".to_owned(), segment.sensor.clone()),
            ("t_start_ns".to_owned(), segment.t_start_ns.to_string()),
            ("t_end_ns".to_owned(), segment.t_end_ns.to_string()),
            (
                "label".to_owned(),
                serde_json::to_string(&segment.label).unwrap_or_default(),
            ),
        ]),
    }
}

/// Parses a `robodiag.segment` record's keys.
pub(super) fn from_metadata(
    path: &Path,
    keys: &BTreeMap<String, String>,
) -> Result<SegmentLabel, LogError> {
    let sensor = keys.get("sensor").cloned().unwrap_or_default();
    let bad = |problem| LogError::BadSegment {
        path: path.to_path_buf(),
        sensor: sensor.clone(),
        problem,
    };
    let get = |key: &'static str| keys.get(key).ok_or(SegmentProblem::MissingKey { key });
    let time = |key: &'static str| {
        let text = get(key)?;
        text.parse::<u64>().map_err(|_| SegmentProblem::BadTime {
            key,
            found: text.clone(),
        })
    };
    get("sensor").map_err(bad)?;
    let t_start_ns = time("t_start_ns").map_err(bad)?;
    let t_end_ns = time("t_end_ns").map_err(bad)?;
    let label = serde_json::from_str(get("label").map_err(bad)?)
        .map_err(|e| bad(SegmentProblem::BadLabel(e)))?;
    let segment = SegmentLabel {
        sensor: sensor.clone(),
        t_start_ns,
        t_end_ns,
        label,
    };
    check_range(&segment).map_err(bad)?;
    Ok(segment)
}

/// A segment's range is not empty.
pub(super) fn check_range(s: &SegmentLabel) -> Result<(), SegmentProblem> {
    if s.t_end_ns <= s.t_start_ns {
        return Err(SegmentProblem::Empty {
            t_start_ns: s.t_start_ns,
            t_end_ns: s.t_end_ns,
        });
    }
    Ok(())
}

/// Whether `s` overlaps a segment of the same sensor among `existing`.
pub(super) fn check_overlap(
    existing: &[SegmentLabel],
    s: &SegmentLabel,
) -> Result<(), SegmentProblem> {
    match existing
        .iter()
        .find(|o| o.sensor == s.sensor && o.t_start_ns < s.t_end_ns && s.t_start_ns < o.t_end_ns)
    {
        Some(o) => Err(SegmentProblem::Overlap {
            t_start_ns: s.t_start_ns,
            t_end_ns: s.t_end_ns,
            other_start_ns: o.t_start_ns,
            other_end_ns: o.t_end_ns,
        }),
        None => Ok(()),
    }
}

/// Sorts the segments read from a file (by sensor, then start) and refuses overlaps.
pub(super) fn sort_and_check(
    path: &Path,
    mut segments: Vec<SegmentLabel>,
) -> Result<Vec<SegmentLabel>, LogError> {
    segments.sort_by(|a, b| {
        (a.sensor.as_str(), a.t_start_ns, a.t_end_ns).cmp(&(
            b.sensor.as_str(),
            b.t_start_ns,
            b.t_end_ns,
        ))
    });
    for w in segments.windows(2) {
        if w[0].sensor == w[1].sensor && w[1].t_start_ns < w[0].t_end_ns {
            return Err(LogError::BadSegment {
                path: path.to_path_buf(),
                sensor: w[1].sensor.clone(),
                problem: SegmentProblem::Overlap {
                    t_start_ns: w[1].t_start_ns,
                    t_end_ns: w[1].t_end_ns,
                    other_start_ns: w[0].t_start_ns,
                    other_end_ns: w[0].t_end_ns,
                },
            });
        }
    }
    Ok(segments)
}

/// The label of the window `[t_start_ns, t_end_ns)` of `sensor`: see the module documentation.
pub(super) fn label_at<'a>(
    segments: &'a [SegmentLabel],
    labels: &'a BTreeMap<String, RecordingLabel>,
    sensor: &str,
    t_start_ns: u64,
    t_end_ns: u64,
) -> Option<WindowLabel<'a>> {
    let first = segments.partition_point(|s| s.sensor.as_str() < sensor);
    let end = first + segments[first..].partition_point(|s| s.sensor == sensor);
    let own = &segments[first..end];
    if own.is_empty() {
        return labels.get(sensor).map(|label| WindowLabel {
            label,
            segment: None,
        });
    }
    // The last segment starting at or before the window's start is the only candidate.
    let i = own
        .partition_point(|s| s.t_start_ns <= t_start_ns)
        .checked_sub(1)?;
    let s = &own[i];
    (t_end_ns <= s.t_end_ns && t_start_ns < s.t_end_ns).then_some(WindowLabel {
        label: &s.label,
        segment: Some(i),
    })
}
