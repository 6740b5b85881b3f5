//! The JSON sidecar `F.json` that describes a feature file `F.npy` (contract: `helper-contracts.md`,
//! "Feature files"): the pipeline (name, hash, spec), the feature names, one entry per row (sensor,
//! recording and its content id, group, segment, input, window index per sensor, window times, label),
//! and provenance (the input files with their hashes).
//!
//! ```
//! use robodiag_features::sidecar::{FeatureSidecar, Provenance, RowInfo};
//! use robodiag_features::spec::PipelineSpec;
//! let spec = PipelineSpec::builtin("bearing-physics").unwrap();
//! let mut s = FeatureSidecar::new(&spec, Provenance::new("cwru.mcap"));
//! s.rows.push(RowInfo::new("105_DE", 0, 0, 682_666_666, None));
//! let json = s.to_json_string();
//! let back = FeatureSidecar::from_json_str(&json).unwrap();
//! assert_eq!(back.pipeline.hash, spec.hash());
//! assert_eq!(back.feature_names.len(), 33);
//! ```

use serde::{Deserialize, Serialize};

use crate::spec::PipelineSpec;

/// The sidecar's `format` value.
pub const SIDECAR_FORMAT: &str = "robodiag-features";
/// The sidecar's `version` value.
pub const SIDECAR_VERSION: u32 = 1;

/// The `pipeline` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SidecarPipeline {
    /// Pipeline name.
    pub name: String,
    /// [`PipelineSpec::hash`].
    pub hash: String,
    /// [`PipelineSpec::to_json`].
    pub spec: serde_json::Value,
}

/// One row of the feature file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowInfo {
    /// Sensor name (e.g. `105_DE`).
    pub sensor: String,
    /// Window index within the sensor, from 0.
    pub window: u64,
    /// Time of the window's first sample (ns).
    pub t_start_ns: u64,
    /// Time just after the window's last sample (`t_start + window / fs`, ns).
    pub t_end_ns: u64,
    /// The window's label (a `RecordingLabel` as JSON: the recording's, or its segment's) or null.
    pub label: Option<serde_json::Value>,
    /// The recording: `<input file name>:<sensor>` (absent in sidecars written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording: Option<String>,
    /// SHA-256 (hex) of the sensor's samples in its input (see `robodiag_io::recording`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recording_sha256: Option<String>,
    /// The label's group (a machine, a day, a rig run), for group-wise training splits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// Index of the labelled segment the window lies in, within its sensor (`None`: a recording
    /// label, or none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub segment: Option<usize>,
    /// Index into [`Provenance::inputs`] of the file the window comes from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input: Option<usize>,
}

impl RowInfo {
    /// A row with only the fields every sidecar has.
    pub fn new(
        sensor: impl Into<String>,
        window: u64,
        t_start_ns: u64,
        t_end_ns: u64,
        label: Option<serde_json::Value>,
    ) -> Self {
        Self {
            sensor: sensor.into(),
            window,
            t_start_ns,
            t_end_ns,
            label,
            recording: None,
            recording_sha256: None,
            group: None,
            segment: None,
            input: None,
        }
    }
}

/// One input file of a feature file ([`Provenance::inputs`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputFile {
    /// The path given.
    pub path: String,
    /// SHA-256 (hex) of the file.
    pub sha256: String,
}

/// The `provenance` object (extra fields may be added).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The input file.
    pub input: String,
    /// Version of the robodiag that wrote the file.
    pub robodiag_version: String,
    /// The tool that wrote it.
    pub created_by: String,
    /// Every input file, in the order rows' `input` index them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inputs: Vec<InputFile>,
}

impl Provenance {
    /// Provenance for `robodiag features` on `input`, with this crate's version.
    pub fn new(input: impl Into<String>) -> Self {
        Self {
            input: input.into(),
            robodiag_version: env!("CARGO_PKG_VERSION").to_owned(),
            created_by: "robodiag features".to_owned(),
            inputs: Vec::new(),
        }
    }
}

/// A bad sidecar.
#[derive(Debug, thiserror::Error)]
pub enum SidecarError {
    /// Not JSON of this shape.
    #[error("feature sidecar: {0}")]
    Json(#[from] serde_json::Error),
    /// Another format or version.
    #[error(
        "feature sidecar: expected format {SIDECAR_FORMAT:?} version {SIDECAR_VERSION}, got {format:?} version {version}"
    )]
    Format {
        /// Format found.
        format: String,
        /// Version found.
        version: u32,
    },
}

/// The whole sidecar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureSidecar {
    /// Always [`SIDECAR_FORMAT`].
    pub format: String,
    /// Always [`SIDECAR_VERSION`].
    pub version: u32,
    /// The pipeline.
    pub pipeline: SidecarPipeline,
    /// Feature names, one per column.
    pub feature_names: Vec<String>,
    /// One entry per row.
    pub rows: Vec<RowInfo>,
    /// Where it came from.
    pub provenance: Provenance,
}

impl FeatureSidecar {
    /// A sidecar for `spec` with no rows yet.
    pub fn new(spec: &PipelineSpec, provenance: Provenance) -> Self {
        Self {
            format: SIDECAR_FORMAT.to_owned(),
            version: SIDECAR_VERSION,
            pipeline: SidecarPipeline {
                name: spec.name.clone(),
                hash: spec.hash(),
                spec: spec.to_json(),
            },
            feature_names: spec.feature_names(),
            rows: Vec::new(),
            provenance,
        }
    }

    /// Pretty JSON text.
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(self).expect("a sidecar always serializes")
    }

    /// Parses a sidecar and checks its format and version.
    ///
    /// # Errors
    ///
    /// [`SidecarError`].
    pub fn from_json_str(text: &str) -> Result<Self, SidecarError> {
        let s: Self = serde_json::from_str(text)?;
        if s.format != SIDECAR_FORMAT || s.version != SIDECAR_VERSION {
            return Err(SidecarError::Format {
                format: s.format,
                version: s.version,
            });
        }
        Ok(s)
    }
}
