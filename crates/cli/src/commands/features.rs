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
//! Windowing is the engine's: every sensor's blocks go through a [`robodiag::stream::StreamFront`], the
//! same stream front `robodiag replay` and the daemon use, so training sees exactly the windows inference
//! will see — a sensor at an integer multiple of the pipeline's `sample_rate_hz` is decimated, the spec's
//! `lowpass_hz` is applied, and a sequence gap or a NaN block resets the stream (the window index starts
//! again from 0; a trailing part shorter than a window is dropped). `t_end_ns` is the time of a window's
//! last frame, `t_start_ns` is `t_end_ns − (window − 1) / fs`. The shaft speed of a window is the label's
//! `rpm`, else `--rpm`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use clap::Args;
use robodiag::stream::{MAX_PIPELINE_CHANNELS, SampleBlockRef, StreamFront, StreamOptions};
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::sidecar::{FeatureSidecar, Provenance, RowInfo};
use robodiag_features::spec::PipelineSpec;

use robodiag_io::log::{LogBlock, LogError, LogReader, RecordingLabel};
use robodiag_io::npy::{NpyArray, NpyData};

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

/// One sensor of the input: a `.npy` signal's one block, or an MCAP sensor whose blocks stream from
/// the log when its turn comes.
struct SensorSignal {
    name: String,
    channels: Vec<String>,
    fs: f64,
    frames: u64,
    /// The `.npy` input's block (`None` for an MCAP sensor).
    block: Option<LogBlock>,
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
    // Channels × samples in the file; interleaved frames in a block.
    let flat = arr.data.to_f32();
    let mut samples = Vec::with_capacity(flat.len());
    for t in 0..cols {
        samples.extend((0..rows).map(|c| flat[c * cols + t]));
    }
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
    let block = LogBlock {
        sensor: name.clone(),
        channels: channels.clone(),
        sample_rate_hz: fs,
        t_first_ns: 0,
        sequence: 0,
        samples,
    };
    Ok(vec![SensorSignal {
        name,
        channels,
        fs,
        frames: block.frames() as u64,
        block: Some(block),
        label,
    }])
}

/// The sensors of the log that `--sensors` picks (all by default); their blocks stay in the log.
fn read_mcap(args: &FeaturesArgs, reader: &LogReader) -> anyhow::Result<Vec<SensorSignal>> {
    let labels = reader.labels();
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
                frames: info.frames,
                block: None,
                channels: info.channels.clone(),
                fs: info.sample_rate_hz,
            },
        );
    }
    for p in &args.sensors {
        if !p.contains('*') && !sensors.contains_key(p) {
            bail!("--sensors: {} has no sensor {p:?}", args.input.display());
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
    let reader = if is_npy {
        None
    } else {
        Some(LogReader::open(&args.input)?)
    };
    let sensors = match &reader {
        None => read_npy(&args, &spec)?,
        Some(r) => read_mcap(&args, r)?,
    };
    if let Some(rpm) = args.rpm
        && !(rpm.is_finite() && rpm > 0.0)
    {
        bail!("--rpm must be a positive number, got {rpm}");
    }

    // Plan: which sensors run, through which channels.
    let mut jobs = Vec::new();
    for s in sensors {
        let Some(map) = map_channels(&spec, &s.channels) else {
            let msg = format!(
                "sensor {:?} has channels {:?}; pipeline {:?} reads {:?}",
                s.name, s.channels, spec.name, spec.channels
            );
            if args.sensors.iter().any(|p| p == &s.name) {
                bail!("{msg}");
            }
            tracing::warn!("skipping {msg}");
            continue;
        };
        jobs.push((s, map));
    }
    let total_frames: u64 = jobs.iter().map(|(s, _)| s.frames).sum();

    let mut extractors: Vec<(f64, FeatureExtractor)> = Vec::new();
    let n_features = spec.n_features();
    let mut matrix = Vec::new();
    let mut sidecar = FeatureSidecar::new(&spec, Provenance::new(args.input.display().to_string()));
    let bar = if args.quiet || total_frames < 2_000_000 {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total_frames)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {percent}% of the frames ({eta})",
        )
        .expect("valid template"),
    );
    let mut row = vec![0.0; n_features];
    for (mut s, map) in jobs {
        let rate = spec.sample_rate_hz.unwrap_or(s.fs);
        let idx = match extractors.iter().position(|(fs, _)| *fs == rate) {
            Some(i) => i,
            None => {
                let fx = FeatureExtractor::new(&spec, rate)
                    .with_context(|| format!("sensor {:?}", s.name))?;
                extractors.push((rate, fx));
                extractors.len() - 1
            }
        };
        let fx = &mut extractors[idx].1;
        let mut front = StreamFront::new(StreamOptions {
            window_len: spec.window,
            hop: spec.hop,
            pipeline_rate_hz: rate,
            channels: map,
            resample_auto: true,
            lowpass_hz: spec.lowpass_hz,
        })
        .with_context(|| format!("pipeline {:?} for sensor {:?}", spec.name, s.name))?;
        bar.set_message(s.name.clone());
        let ctx = WindowContext {
            rpm: s.label.as_ref().and_then(|l| l.rpm).or(args.rpm),
        };
        let label_json = s.label.as_ref().map(serde_json::to_value).transpose()?;
        let window_ns = ((spec.window - 1) as f64 * 1e9 / rate).round() as u64;
        let mut failure: Option<anyhow::Error> = None;
        let mut resets = 0u64;
        // The sensor's blocks, in log-time order: streamed from the log, one at a time.
        let blocks: Box<dyn Iterator<Item = Result<LogBlock, LogError>>> =
            match (&reader, s.block.take()) {
                (Some(r), _) => Box::new(r.blocks_of(&[&s.name])),
                (None, block) => Box::new(block.into_iter().map(Ok)),
            };
        for block in blocks {
            let block = block?;
            if block.channels != s.channels {
                bail!(
                    "{}: sensor {:?} changes channels at block {} (features need one channel layout per sensor)",
                    args.input.display(),
                    block.sensor,
                    block.sequence
                );
            }
            let view = SampleBlockRef {
                sensor: &block.sensor,
                n_channels: block.channels.len(),
                sample_rate_hz: block.sample_rate_hz,
                t_first_ns: block.t_first_ns,
                sequence: block.sequence,
                samples: &block.samples,
            };
            let report = front
                .push(&view, &mut |w| {
                    if failure.is_some() {
                        return;
                    }
                    let mut refs: [&[f64]; MAX_PIPELINE_CHANNELS] = [&[]; MAX_PIPELINE_CHANNELS];
                    let chans = w.channels_into(&mut refs);
                    if let Err(e) = fx.process_window(chans, &ctx, &mut row) {
                        failure = Some(anyhow!(
                            "{}: sensor {:?} window {}: {e}",
                            args.input.display(),
                            s.name,
                            w.index
                        ));
                        return;
                    }
                    matrix.extend_from_slice(&row);
                    sidecar.rows.push(RowInfo {
                        sensor: s.name.clone(),
                        window: w.index,
                        t_start_ns: w.t_end_ns.saturating_sub(window_ns),
                        t_end_ns: w.t_end_ns,
                        label: label_json.clone(),
                    });
                })
                .with_context(|| {
                    format!(
                        "{}: sensor {:?} block {}",
                        args.input.display(),
                        s.name,
                        block.sequence
                    )
                })?;
            if report.reset {
                resets += 1;
            }
            if report.bad_samples > 0 {
                tracing::warn!(
                    "sensor {:?} block {}: {} non-finite samples, block dropped",
                    s.name,
                    block.sequence,
                    report.bad_samples
                );
            }
            if let Some(e) = failure.take() {
                return Err(e);
            }
            bar.inc(block.frames() as u64);
        }
        if resets > 0 {
            tracing::warn!(
                "sensor {:?}: the stream was reset {resets} times (gaps, NaN or rate changes)",
                s.name
            );
        }
        if front.decimation() > 1 {
            tracing::info!(
                "sensor {:?}: {} Hz decimated by {} to the pipeline's {rate} Hz",
                s.name,
                s.fs,
                front.decimation()
            );
        }
    }
    bar.finish_and_clear();

    let rows = sidecar.rows.len();
    if rows == 0 {
        bail!(
            "{}: no sensor gave a window for pipeline {:?}",
            args.input.display(),
            spec.name
        );
    }
    NpyArray {
        shape: vec![rows, n_features],
        data: NpyData::F64(matrix),
    }
    .write(&args.out)?;
    let side = args.out.with_extension("json");
    std::fs::write(&side, sidecar.to_json_string())
        .with_context(|| format!("writing {}", side.display()))?;
    tracing::info!(
        "{rows} windows × {n_features} features ({}) → {} + {}",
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
