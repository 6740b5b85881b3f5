//! `robodiag features`: cut recordings into windows, compute a pipeline's features per window, and write
//! them as `F.npy` (float64, rows × features) with the sidecar `F.json` (pipeline spec and hash, feature
//! names, and sensor / window index / window times / label of every row).
//!
//! Input: an MCAP log (every sensor, or those `--sensors` picks; labels come from the log) or a `.npy`
//! signal (1-D: one channel; 2-D: channels × samples) with `--fs`, optionally `--channels`, `--sensor`,
//! `--rpm` and `--label`.
//!
//! Channel mapping: a sensor's channels are matched to the spec's `channels` by name; if they do not all
//! match but the sensor has exactly as many channels as the spec, they are taken in order (so the built-in
//! one-channel pipelines, whose channel is `vibration`, run on a CWRU sensor `105_DE` with channel `DE`).
//! Sensors that fit neither way are skipped with a warning (an error if `--sensors` named them).
//!
//! Windows start at `0, hop, 2·hop, …` samples of each sensor's whole signal (blocks concatenated); a
//! trailing part shorter than a window is dropped. `t_start_ns` is the block time of the first sample plus
//! `start / fs`; `t_end_ns` is `t_start_ns + window / fs`. The shaft speed of a window is the label's `rpm`,
//! else `--rpm`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use clap::Args;
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::sidecar::{FeatureSidecar, Provenance, RowInfo};
use robodiag_features::spec::PipelineSpec;

use crate::log::{LogReader, RecordingLabel};
use crate::npy::{NpyArray, NpyData};

/// Arguments of `robodiag features`.
#[derive(Debug, Args)]
pub struct FeaturesArgs {
    /// A built-in pipeline (wpt-energy-entropy, vmd-mpe-cloud, bearing-physics) or a spec file (.toml).
    #[arg(long)]
    pub pipeline: String,
    /// The input: an MCAP log or a .npy signal (1-D, or 2-D channels × samples).
    #[arg(long)]
    pub input: PathBuf,
    /// The output feature file (.npy); the sidecar is written beside it with the extension .json.
    #[arg(long)]
    pub out: PathBuf,
    /// Only these sensors (comma-separated; `*` matches any run of characters, e.g. `*_DE`).
    #[arg(long, value_delimiter = ',')]
    pub sensors: Vec<String>,
    /// Sample rate of a .npy input, Hz.
    #[arg(long)]
    pub fs: Option<f64>,
    /// Channel names of a .npy input's rows (default: the spec's channels).
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
    /// Sensor name of a .npy input (default: the file stem).
    #[arg(long)]
    pub sensor: Option<String>,
    /// Shaft speed (rpm) for windows whose label has none.
    #[arg(long)]
    pub rpm: Option<f64>,
    /// Label of a .npy input, as RecordingLabel JSON.
    #[arg(long)]
    pub label: Option<String>,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// One sensor's whole signal, de-interleaved.
struct SensorSignal {
    name: String,
    channels: Vec<String>,
    fs: f64,
    t0_ns: u64,
    data: Vec<Vec<f64>>,
    label: Option<RecordingLabel>,
}

/// Loads a built-in pipeline by name or a TOML spec from a file.
///
/// # Errors
///
/// An unknown name that is not a readable file, or a spec that does not parse or validate (the message
/// names the file and the field).
pub fn load_pipeline(arg: &str) -> anyhow::Result<PipelineSpec> {
    if robodiag_features::spec::BUILTIN_NAMES.contains(&arg) {
        return Ok(PipelineSpec::builtin(arg)?);
    }
    let path = Path::new(arg);
    if !path.exists() {
        bail!(
            "--pipeline {arg:?}: not a built-in pipeline ({}) and no such file",
            robodiag_features::spec::BUILTIN_NAMES.join(", ")
        );
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading pipeline spec {}", path.display()))?;
    PipelineSpec::from_toml_str(&text).with_context(|| format!("{}", path.display()))
}

fn glob_match(pattern: &str, name: &str) -> bool {
    let Some((head, tail)) = pattern.split_once('*') else {
        return pattern == name;
    };
    let Some(rest) = name.strip_prefix(head) else {
        return false;
    };
    tail.is_empty()
        || (0..=rest.len())
            .filter(|&i| rest.is_char_boundary(i))
            .any(|i| glob_match(tail, &rest[i..]))
}

fn read_npy(args: &FeaturesArgs, spec: &PipelineSpec) -> anyhow::Result<Vec<SensorSignal>> {
    let fs = args.fs.ok_or_else(|| {
        anyhow!(
            "--fs is required for a .npy input ({})",
            args.input.display()
        )
    })?;
    let arr = NpyArray::read_1d_or_2d(&args.input)?;
    let (rows, cols) = arr.rows_cols()?;
    let flat = arr.data.to_f64();
    let data: Vec<Vec<f64>> = flat
        .chunks_exact(cols.max(1))
        .map(<[f64]>::to_vec)
        .collect();
    let channels = if !args.channels.is_empty() {
        if args.channels.len() != rows {
            bail!(
                "--channels names {} channels, {} has {rows}",
                args.channels.len(),
                args.input.display()
            );
        }
        args.channels.clone()
    } else if rows == spec.channels.len() {
        spec.channels.clone()
    } else {
        (0..rows).map(|i| format!("ch{i}")).collect()
    };
    let label = match &args.label {
        None => None,
        Some(text) => Some(
            serde_json::from_str::<RecordingLabel>(text)
                .context("--label: not RecordingLabel JSON")?,
        ),
    };
    let name = args.sensor.clone().unwrap_or_else(|| {
        args.input
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "signal".to_owned())
    });
    Ok(vec![SensorSignal {
        name,
        channels,
        fs,
        t0_ns: 0,
        data,
        label,
    }])
}

fn read_mcap(args: &FeaturesArgs) -> anyhow::Result<Vec<SensorSignal>> {
    let reader = LogReader::open(&args.input)?;
    let labels = reader.labels().clone();
    let mut sensors: BTreeMap<String, SensorSignal> = BTreeMap::new();
    for info in reader.sensors() {
        if !args.sensors.is_empty() && !args.sensors.iter().any(|p| glob_match(p, &info.name)) {
            continue;
        }
        sensors.insert(
            info.name.clone(),
            SensorSignal {
                label: labels.get(&info.name).cloned(),
                name: info.name.clone(),
                data: vec![Vec::with_capacity(info.frames as usize); info.channels.len()],
                channels: info.channels,
                fs: info.sample_rate_hz,
                t0_ns: info.t_first_ns,
            },
        );
    }
    for p in &args.sensors {
        if !p.contains('*') && !sensors.contains_key(p) {
            bail!("--sensors: {} has no sensor {p:?}", args.input.display());
        }
    }
    for block in reader.blocks() {
        let block = block?;
        let Some(s) = sensors.get_mut(&block.sensor) else {
            continue;
        };
        if block.channels != s.channels || (block.sample_rate_hz - s.fs).abs() > 1e-9 * s.fs {
            bail!(
                "{}: sensor {:?} changes channels or sample rate at block {} (features need one layout per sensor)",
                args.input.display(),
                block.sensor,
                block.sequence
            );
        }
        let nc = s.channels.len();
        for frame in block.samples.chunks_exact(nc) {
            for (c, &v) in frame.iter().enumerate() {
                s.data[c].push(f64::from(v));
            }
        }
    }
    Ok(sensors.into_values().collect())
}

/// Maps a sensor's channels onto the spec's: by name, else by position when the counts agree.
fn map_channels(spec: &PipelineSpec, sensor: &[String]) -> Option<Vec<usize>> {
    let by_name: Option<Vec<usize>> = spec
        .channels
        .iter()
        .map(|c| sensor.iter().position(|s| s == c))
        .collect();
    by_name.or_else(|| (sensor.len() == spec.channels.len()).then(|| (0..sensor.len()).collect()))
}

/// Runs `robodiag features`.
///
/// # Errors
///
/// Unknown pipeline or bad spec (naming the field), unreadable input, NaN/inf samples (naming sensor,
/// window and channel), no window at all, or a failing write.
pub fn run(args: FeaturesArgs) -> anyhow::Result<()> {
    let spec = load_pipeline(&args.pipeline)?;
    let is_npy = args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
    let sensors = if is_npy {
        read_npy(&args, &spec)?
    } else {
        read_mcap(&args)?
    };
    if let Some(rpm) = args.rpm
        && !(rpm.is_finite() && rpm > 0.0)
    {
        bail!("--rpm must be a positive number, got {rpm}");
    }

    // Plan: which sensors run, and how many windows each gives.
    let (window, hop) = (spec.window, spec.hop);
    let mut jobs = Vec::new();
    for s in &sensors {
        let Some(map) = map_channels(&spec, &s.channels) else {
            let msg = format!(
                "sensor {:?} has channels {:?}; pipeline {:?} reads {:?}",
                s.name, s.channels, spec.name, spec.channels
            );
            if args.sensors.iter().any(|p| p == &s.name) {
                bail!("{msg}");
            }
            eprintln!("robodiag: warning: skipping {msg}");
            continue;
        };
        let len = s.data.first().map_or(0, Vec::len);
        if len < window {
            eprintln!(
                "robodiag: warning: skipping sensor {:?}: {len} samples, shorter than one window ({window})",
                s.name
            );
            continue;
        }
        jobs.push((s, map, (len - window) / hop + 1));
    }
    let total: usize = jobs.iter().map(|j| j.2).sum();
    if total == 0 {
        bail!(
            "{}: no sensor gave a window for pipeline {:?}",
            args.input.display(),
            spec.name
        );
    }

    let mut extractors: Vec<(f64, FeatureExtractor)> = Vec::new();
    let n_features = spec.n_features();
    let mut matrix = Vec::with_capacity(total * n_features);
    let mut sidecar = FeatureSidecar::new(&spec, Provenance::new(args.input.display().to_string()));
    let bar = if args.quiet || total < 200 {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} windows ({per_sec}, {eta})",
        )
        .expect("valid template"),
    );
    let mut row = vec![0.0; n_features];
    for (s, map, n_windows) in jobs {
        let idx = match extractors.iter().position(|(fs, _)| *fs == s.fs) {
            Some(i) => i,
            None => {
                let fx = FeatureExtractor::new(&spec, s.fs)
                    .with_context(|| format!("sensor {:?}", s.name))?;
                extractors.push((s.fs, fx));
                extractors.len() - 1
            }
        };
        let fx = &mut extractors[idx].1;
        bar.set_message(s.name.clone());
        let ctx = WindowContext {
            rpm: s.label.as_ref().and_then(|l| l.rpm).or(args.rpm),
        };
        let label_json = s.label.as_ref().map(serde_json::to_value).transpose()?;
        let ns_per_sample = 1e9 / s.fs;
        for w in 0..n_windows {
            let start = w * hop;
            let chans: Vec<&[f64]> = map
                .iter()
                .map(|&c| &s.data[c][start..start + window])
                .collect();
            fx.process_window(&chans, &ctx, &mut row).with_context(|| {
                format!("{}: sensor {:?} window {w}", args.input.display(), s.name)
            })?;
            matrix.extend_from_slice(&row);
            let t_start_ns = s.t0_ns + (start as f64 * ns_per_sample).round() as u64;
            sidecar.rows.push(RowInfo {
                sensor: s.name.clone(),
                window: w as u64,
                t_start_ns,
                t_end_ns: t_start_ns + (window as f64 * ns_per_sample).round() as u64,
                label: label_json.clone(),
            });
            bar.inc(1);
        }
    }
    bar.finish_and_clear();

    let rows = sidecar.rows.len();
    NpyArray {
        shape: vec![rows, n_features],
        data: NpyData::F64(matrix),
    }
    .write(&args.out)?;
    let side = args.out.with_extension("json");
    std::fs::write(&side, sidecar.to_json_string())
        .with_context(|| format!("writing {}", side.display()))?;
    eprintln!(
        "robodiag: {rows} windows × {n_features} features ({}) → {} + {}",
        spec.name,
        args.out.display(),
        side.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs() {
        assert!(glob_match("*_DE", "105_DE"));
        assert!(!glob_match("*_DE", "105_FE"));
        assert!(glob_match("105_*", "105_FE"));
        assert!(glob_match("105_DE", "105_DE"));
        assert!(glob_match("1*5_*E", "105_DE"));
        assert!(!glob_match("105", "105_DE"));
    }

    #[test]
    fn channel_mapping() {
        let spec = PipelineSpec::builtin("wpt-energy-entropy").unwrap();
        assert_eq!(map_channels(&spec, &["DE".to_owned()]), Some(vec![0]));
        assert_eq!(
            map_channels(&spec, &["DE".to_owned(), "FE".to_owned()]),
            None
        );
        assert_eq!(
            map_channels(&spec, &["x".to_owned(), "vibration".to_owned()]),
            Some(vec![1])
        );
    }
}
