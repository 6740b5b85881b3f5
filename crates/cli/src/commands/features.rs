//! `robodiag features`: cut recordings into windows, compute a pipeline's features per window, and write
//! them as `F.npy` (float64, rows × features) with the sidecar `F.json` (pipeline spec and hash, feature
//! names, and for every row its sensor, recording, content id, group, segment, window index, window times
//! and label).
//!
//! Inputs: one or more MCAP logs or `.npy` signals (`--input` is repeatable and takes globs such as
//! `logs/*.mcap`), all into one feature file — one training set from many recordings. For MCAP, every
//! sensor or those `--sensors` picks; labels come from the log (whole-recording labels and labelled
//! segments), and `--label` labels the sensors the log leaves unlabelled. A `.npy` signal (1-D: one
//! channel; 2-D: channels × samples) takes `--fs`, optionally `--channels`, `--sensor`, `--rpm` and
//! `--label`.
//!
//! Channels are matched to the pipeline's by name, as in replay and the daemon
//! ([`robodiag::channels`]): `--channel-map vibration=linear_acceleration.z` renames; a one-channel
//! pipeline takes a one-channel sensor whatever its name. A sensor that lacks a channel is skipped with
//! a warning naming what it has (an error when `--sensors` named it, or when no sensor fits).
//!
//! Windowing is the engine's: every sensor's blocks go through a [`robodiag::stream::StreamFront`], the
//! same stream front `robodiag replay` and the daemon use, so training sees exactly the windows inference
//! will see — a sensor at another rate than the pipeline's `sample_rate_hz` is resampled, the spec's
//! `lowpass_hz` is applied, and a sequence gap or a NaN block resets the stream (the window index starts
//! again from 0; a trailing part shorter than a window is dropped). A pipeline whose rate is `auto` (or
//! absent) is fixed at the rate of the first sensor, and the sidecar's spec records that rate, so the
//! bundle trained from it runs at it. `t_end_ns` is the time of a window's last frame, `t_start_ns` is
//! `t_end_ns − (window − 1) / fs`. The shaft speed of a window is the label's `rpm`, else `--rpm`.
//!
//! Each row's `recording` is `<input file name>:<sensor>`, its `recording_sha256` the SHA-256 of the
//! sensor's samples ([`robodiag_io::recording`]), its `group` the label's, its `segment` the index of
//! the labelled segment it lies in, its `input` an index into `provenance.inputs` (path and SHA-256 of
//! each input file).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, anyhow, bail};
use clap::Args;
use robodiag::channels::resolve_channels;
use robodiag::stream::{MAX_PIPELINE_CHANNELS, SampleBlockRef, StreamFront, StreamOptions};
use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::sidecar::{FeatureSidecar, InputFile, Provenance, RowInfo};
use robodiag_features::spec::PipelineSpec;

use robodiag_io::log::{LogBlock, LogError, LogReader, RecordingLabel};
use robodiag_io::npy::{NpyArray, NpyData};
use robodiag_io::recording::{RecordingHashes, file_sha256};

/// Arguments of `robodiag features`.
#[derive(Debug, Args)]
pub struct FeaturesArgs {
    /// A built-in pipeline (wpt-energy-entropy, vmd-mpe-cloud, bearing-physics, generic-vibration) or a
    /// spec file (.toml).
    #[arg(long)]
    pub pipeline: String,
    /// An input: an MCAP log or a .npy signal (1-D, or 2-D channels × samples). Repeatable; globs
    /// (`logs/*.mcap`) are expanded.
    #[arg(long, required = true)]
    pub input: Vec<String>,
    /// The output feature file (.npy); the sidecar is written beside it with the extension .json.
    #[arg(long)]
    pub out: PathBuf,
    /// Only these sensors (comma-separated; `*` matches any run of characters, e.g. `*_DE`; `?` one).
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
    /// Label, as RecordingLabel JSON, of a .npy input and of every MCAP sensor the log does not label.
    #[arg(long)]
    pub label: Option<String>,
    /// Feed pipeline channel PIPELINE from the sensor's channel SENSOR (repeatable; e.g.
    /// `vibration=linear_acceleration.z`).
    #[arg(long = "channel-map", value_name = "PIPELINE=SENSOR")]
    pub channel_map: Vec<String>,
    /// Do not draw a progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// One sensor of an input: a `.npy` signal's one block, or an MCAP sensor whose blocks stream from
/// the log when its turn comes.
struct SensorSignal {
    name: String,
    channels: Vec<String>,
    fs: f64,
    frames: u64,
    /// The `.npy` input's block (`None` for an MCAP sensor).
    block: Option<LogBlock>,
    /// The label for windows the log does not label (the sensor's recording label, or `--label`).
    label: Option<RecordingLabel>,
}

/// One input file, opened.
struct Input {
    path: PathBuf,
    /// `None` for a `.npy` signal.
    reader: Option<LogReader>,
    sensors: Vec<SensorSignal>,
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
    let text = crate::output::read_text(path, robodiag_io::limits::DEFAULT_MAX_CONFIG_BYTES)
        .context("reading the pipeline spec")?;
    PipelineSpec::from_toml_str(&text).with_context(|| format!("{}", path.display()))
}

/// Whether `name` matches a `--sensors` pattern (`*` any run of characters, `?` one character). Through
/// the `wildmatch` crate, whose matcher keeps one backtrack point: at most pattern × name steps, so 80
/// `*` in a row cost no more than one (the hand-written recursive matcher this replaced backtracked
/// exponentially).
fn glob_match(pattern: &str, name: &str) -> bool {
    wildmatch::WildMatch::new(pattern).matches(name)
}

fn read_npy(
    args: &FeaturesArgs,
    path: &Path,
    spec: &PipelineSpec,
    label: Option<&RecordingLabel>,
) -> anyhow::Result<Vec<SensorSignal>> {
    let fs = args
        .fs
        .ok_or_else(|| anyhow!("--fs is required for a .npy input ({})", path.display()))?;
    let arr = NpyArray::read_1d_or_2d(path)?;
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
                path.display()
            );
        }
        args.channels.clone()
    } else if rows == spec.channels.len() {
        spec.channels.clone()
    } else {
        (0..rows).map(|i| format!("ch{i}")).collect()
    };
    let label = label.cloned();
    let name = args.sensor.clone().unwrap_or_else(|| {
        path.file_stem()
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
fn read_mcap(
    args: &FeaturesArgs,
    reader: &LogReader,
    label: Option<&RecordingLabel>,
) -> anyhow::Result<Vec<SensorSignal>> {
    let labels = reader.labels();
    let mut sensors: BTreeMap<String, SensorSignal> = BTreeMap::new();
    for info in reader.sensors() {
        if !args.sensors.is_empty() && !args.sensors.iter().any(|p| glob_match(p, &info.name)) {
            continue;
        }
        sensors.insert(
            info.name.clone(),
            SensorSignal {
                label: labels.get(&info.name).or(label).cloned(),
                name: info.name.clone(),
                frames: info.frames,
                block: None,
                channels: info.channels.clone(),
                fs: info.sample_rate_hz,
            },
        );
    }
    Ok(sensors.into_values().collect())
}

/// The `--input` values with globs expanded, in order (a glob's matches sorted).
fn expand_inputs(values: &[String]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for v in values {
        if v.contains(['*', '?', '[']) {
            let mut matches: Vec<PathBuf> = glob::glob(v)
                .with_context(|| format!("--input {v:?}: not a valid glob"))?
                .collect::<Result<_, _>>()
                .with_context(|| format!("--input {v:?}"))?;
            if matches.is_empty() {
                bail!("--input {v:?}: no file matches");
            }
            matches.sort();
            out.extend(matches);
        } else {
            out.push(PathBuf::from(v));
        }
    }
    if out.is_empty() {
        bail!("no --input given");
    }
    Ok(out)
}

/// Runs `robodiag features`.
///
/// # Errors
///
/// Unknown pipeline or bad spec (naming the field), unreadable input, NaN/inf samples (naming sensor,
/// window and channel), no window at all, or a failing write.
pub fn run(args: FeaturesArgs) -> anyhow::Result<()> {
    let mut spec = load_pipeline(&args.pipeline)?;
    if let Some(rpm) = args.rpm
        && !(rpm.is_finite() && rpm > 0.0)
    {
        bail!("--rpm must be a positive number, got {rpm}");
    }
    let label_arg = match &args.label {
        None => None,
        Some(text) => Some(
            serde_json::from_str::<RecordingLabel>(text)
                .context("--label: not RecordingLabel JSON")?,
        ),
    };
    let channel_map = super::channel_map(&args.channel_map)?;
    let paths = expand_inputs(&args.input)?;
    {
        let inputs: Vec<&Path> = paths.iter().map(PathBuf::as_path).collect();
        crate::output::check_output(&args.out, &inputs)?;
        crate::output::check_output(&args.out.with_extension("json"), &inputs)?;
        crate::output::check_not_in_bundle(&args.out)?;
    }
    let mut inputs = Vec::with_capacity(paths.len());
    let mut provenance_inputs = Vec::with_capacity(paths.len());
    for path in paths {
        let is_npy = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("npy"));
        let reader = if is_npy {
            None
        } else {
            Some(LogReader::open(&path)?)
        };
        let sensors = match &reader {
            None => read_npy(&args, &path, &spec, label_arg.as_ref())?,
            Some(r) => read_mcap(&args, r, label_arg.as_ref())?,
        };
        provenance_inputs.push(InputFile {
            sha256: file_sha256(&path).with_context(|| format!("reading {}", path.display()))?,
            path: path.display().to_string(),
        });
        inputs.push(Input {
            path,
            reader,
            sensors,
        });
    }
    for p in &args.sensors {
        if !p.contains(['*', '?'])
            && !inputs
                .iter()
                .any(|i| i.sensors.iter().any(|s| s.name == *p))
        {
            bail!("--sensors: no input has a sensor {p:?}");
        }
    }
    if !args.sensors.is_empty() && inputs.iter().all(|i| i.sensors.is_empty()) {
        bail!(
            "--sensors {}: no sensor of the input(s) matches",
            args.sensors.join(",")
        );
    }

    // Plan: which sensors run, through which channels.
    let mut jobs: Vec<(usize, SensorSignal, Vec<usize>)> = Vec::new();
    let mut skipped = Vec::new();
    for (i, input) in inputs.iter_mut().enumerate() {
        for s in std::mem::take(&mut input.sensors) {
            let mut map = [0usize; MAX_PIPELINE_CHANNELS];
            let n = spec.channels.len().min(MAX_PIPELINE_CHANNELS);
            let joined = s.channels.join(",");
            if let Err(e) = resolve_channels(
                &s.name,
                &spec.channels,
                &channel_map,
                None,
                &joined,
                s.channels.len(),
                &mut map,
            ) {
                let msg = format!("{}: {e}", input.path.display());
                if args.sensors.iter().any(|p| p == &s.name) {
                    bail!("{msg}");
                }
                tracing::warn!("skipping {msg}");
                skipped.push(msg);
                continue;
            }
            jobs.push((i, s, map[..n].to_vec()));
        }
    }
    if jobs.is_empty() {
        bail!(
            "no sensor of the input(s) fits pipeline {:?} (it reads {}){}",
            spec.name,
            spec.channels.join(", "),
            if skipped.is_empty() {
                String::new()
            } else {
                format!(": {}", skipped.join("; "))
            }
        );
    }
    if spec.sample_rate_hz.is_none() {
        // A rate estimated from stamps (10000.000000009 Hz) is recorded as the whole number it is.
        let fs = jobs[0].1.fs;
        let rate = if (fs - fs.round()).abs() <= 1e-6 * fs {
            fs.round()
        } else {
            fs
        };
        tracing::info!(
            "pipeline {:?} has no fixed rate: fixed at {rate} Hz, the rate of sensor {:?} (recorded in the sidecar's spec)",
            spec.name,
            jobs[0].1.name
        );
        spec.sample_rate_hz = Some(rate);
    }
    let rate = spec.sample_rate_hz.unwrap_or(jobs[0].1.fs);
    let total_frames: u64 = jobs.iter().map(|(_, s, _)| s.frames).sum();

    let mut fx =
        FeatureExtractor::new(&spec, rate).with_context(|| format!("pipeline {:?}", spec.name))?;
    let n_features = spec.n_features();
    let mut matrix = Vec::new();
    let input_names: Vec<String> = inputs
        .iter()
        .map(|i| i.path.display().to_string())
        .collect();
    let mut provenance = Provenance::new(input_names.join(", "));
    provenance.inputs = provenance_inputs;
    let mut sidecar = FeatureSidecar::new(&spec, provenance);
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
    // Why each sensor that gave no window gave none (for the error when none did).
    let mut no_window: Vec<String> = Vec::new();
    let window_ns = ((spec.window - 1) as f64 * 1e9 / rate).round() as u64;
    for (input_index, mut s, map) in jobs {
        let input = &inputs[input_index];
        let file_name = input.path.file_name().map_or_else(
            || input.path.display().to_string(),
            |f| f.to_string_lossy().into_owned(),
        );
        let recording = format!("{file_name}:{}", s.name);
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
        let mut failure: Option<anyhow::Error> = None;
        let mut resets = 0u64;
        let mut dropped_blocks = 0u64;
        let first_row = sidecar.rows.len();
        let mut hashes = RecordingHashes::default();
        let joined = s.channels.join(",");
        // A sensor with labelled segments takes each window's label from the segment that holds it
        // (none when the window straddles one); otherwise its recording label, or `--label`.
        let segmented = input
            .reader
            .as_ref()
            .filter(|r| r.segments().iter().any(|g| g.sensor == s.name));
        // The sensor's blocks, in log-time order: streamed from the log, one at a time.
        let blocks: Box<dyn Iterator<Item = Result<LogBlock, LogError>>> =
            match (&input.reader, s.block.take()) {
                (Some(r), _) => Box::new(r.blocks_of(&[&s.name])),
                (None, block) => Box::new(block.into_iter().map(Ok)),
            };
        for block in blocks {
            let block = block?;
            if block.channels != s.channels {
                bail!(
                    "{}: sensor {:?} changes channels at block {} (features need one channel layout per sensor)",
                    input.path.display(),
                    block.sensor,
                    block.sequence
                );
            }
            hashes.update(&s.name, &block.samples);
            let view = SampleBlockRef {
                sensor: &block.sensor,
                n_channels: block.channels.len(),
                sample_rate_hz: block.sample_rate_hz,
                t_first_ns: block.t_first_ns,
                sequence: block.sequence,
                channel_names: &joined,
                samples: &block.samples,
            };
            let report = front
                .push(&view, &mut |w| {
                    if failure.is_some() {
                        return;
                    }
                    let t_start_ns = w.t_end_ns.saturating_sub(window_ns);
                    let label = match segmented {
                        Some(r) => r
                            .label_at(&s.name, t_start_ns, w.t_end_ns)
                            .map(|l| (l.label, l.segment)),
                        None => s.label.as_ref().map(|l| (l, None)),
                    };
                    let ctx = WindowContext {
                        rpm: label.and_then(|(l, _)| l.rpm).or(args.rpm),
                    };
                    let mut refs: [&[f64]; MAX_PIPELINE_CHANNELS] = [&[]; MAX_PIPELINE_CHANNELS];
                    let chans = w.channels_into(&mut refs);
                    if let Err(e) = fx.process_window(chans, &ctx, &mut row) {
                        failure = Some(anyhow!(
                            "{}: sensor {:?} window {}: {e}",
                            input.path.display(),
                            s.name,
                            w.index
                        ));
                        return;
                    }
                    let label_json = match label.map(|(l, _)| serde_json::to_value(l)).transpose() {
                        Ok(v) => v,
                        Err(e) => {
                            failure = Some(e.into());
                            return;
                        }
                    };
                    let group = label_json
                        .as_ref()
                        .and_then(|l| l.get("group"))
                        .and_then(|g| g.as_str())
                        .map(str::to_owned);
                    matrix.extend_from_slice(&row);
                    sidecar.rows.push(RowInfo {
                        sensor: s.name.clone(),
                        window: w.index,
                        t_start_ns,
                        t_end_ns: w.t_end_ns,
                        label: label_json,
                        recording: Some(recording.clone()),
                        recording_sha256: None,
                        group,
                        segment: label.and_then(|(_, seg)| seg),
                        input: Some(input_index),
                    });
                })
                .with_context(|| {
                    format!(
                        "{}: sensor {:?} block {}",
                        input.path.display(),
                        s.name,
                        block.sequence
                    )
                })?;
            if report.reset {
                resets += 1;
            }
            if report.bad_samples > 0 {
                dropped_blocks += 1;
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
        if sidecar.rows.len() == first_row {
            let at_rate = (s.frames as f64 * rate / s.fs).floor();
            let mut why = format!(
                "{}: sensor {:?} has {} frames at {} Hz (about {at_rate} at the pipeline's {rate} Hz)",
                input.path.display(),
                s.name,
                s.frames,
                s.fs
            );
            if at_rate < spec.window as f64 {
                why.push_str(&format!(", fewer than one window of {}", spec.window));
            }
            if resets > 0 {
                why.push_str(&format!(
                    ", the stream was reset {resets} times (gaps, NaN or rate changes) so no run \
                     was a window long"
                ));
            }
            if dropped_blocks > 0 {
                why.push_str(&format!(
                    ", {dropped_blocks} blocks dropped for non-finite samples"
                ));
            }
            no_window.push(why);
        }
        let sha = hashes.finish().remove(&s.name);
        for r in &mut sidecar.rows[first_row..] {
            r.recording_sha256.clone_from(&sha);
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
            "{}: no sensor gave a window for pipeline {:?} (window {} frames at {rate} Hz): {}",
            input_names.join(", "),
            spec.name,
            spec.window,
            no_window.join("; ")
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

    /// Issue #20: 40 `*` took 5.9 s and 80 more than 30 s with the recursive matcher; the matcher now
    /// does at most pattern × name steps, so this is a few thousand steps by construction.
    #[test]
    fn many_stars_do_not_backtrack() {
        let name = "a".repeat(60);
        for stars in [40, 80, 400] {
            let pattern = format!("{}b", "*a".repeat(stars));
            assert!(!glob_match(&pattern, &name), "{stars}");
            assert!(glob_match(&"*".repeat(stars), &name));
        }
    }
}
