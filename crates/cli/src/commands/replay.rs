//! `robodiag replay LOG.mcap`: run a recorded log through the engine, exactly as the daemon would, and
//! score it when the log carries labels.
//!
//! Blocks stream from the log to the engine in log-time order (the log is never held whole). Verdicts
//! are written as JSON lines (`--out V.jsonl`) or as an MCAP channel `/robodiag/verdicts` with a JSON
//! schema that Foxglove plots (`--out V.mcap`), and with `--print` to stdout. The closing summary gives
//! the windows, verdicts per class, the undecided count, accuracy (undecided counted as wrong),
//! fault-type accuracy and the confusion matrix when labels are present, the engine's counters, and
//! windows per second with the real-time factor.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, EngineConfig, Verdict};

use crate::defaults::{NO_DEFAULT_BUNDLE, default_bundle_dir};
use robodiag_io::log::LogReader;

/// Arguments of `robodiag replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The MCAP log to replay.
    pub log: PathBuf,
    /// Model bundle directory (default: the bundled model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Engine config (TOML); `--model` then replaces its default sensor's bundle.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write verdicts to this file: `.jsonl` for JSON lines, `.mcap` for an MCAP verdict channel.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print every verdict as a JSON line on stdout.
    #[arg(long)]
    pub print: bool,
    /// Pace the replay at this multiple of real time (0: as fast as possible).
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
    /// Write the summary as JSON to this file too.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// Only replay these sensors (comma-separated names).
    #[arg(long, value_delimiter = ',')]
    pub sensors: Vec<String>,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs `robodiag replay`.
///
/// # Errors
///
/// An unreadable log or config, a bundle that does not load or fits another pipeline, a log with no usable
/// channel, or a failing output file.
pub fn run(args: ReplayArgs) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bail!("--speed must be a finite number ≥ 0, got {}", args.speed);
    }
    let mut config = engine_config(args.config.as_deref(), args.model.as_deref())?;
    let reader = LogReader::open(&args.log)?;
    // Offline, every sensor of the log gets a stream: the daemon's cap is about one core's budget.
    config.max_sensors = config.max_sensors.max(reader.sensors().len());
    let mut engine = Engine::new(&config)?;
    let labels: BTreeMap<String, String> = reader
        .labels()
        .iter()
        .map(|(sensor, l)| (sensor.clone(), l.class.clone()))
        .collect();
    let selected =
        |sensor: &str| args.sensors.is_empty() || args.sensors.iter().any(|s| s == sensor);
    // What the blocks hold, from the reader's first pass: the blocks themselves stream below.
    let chosen: Vec<_> = reader
        .sensors()
        .iter()
        .filter(|s| selected(&s.name))
        .collect();
    let n_blocks: u64 = chosen.iter().map(|s| s.blocks).sum();
    if n_blocks == 0 {
        let skipped: Vec<String> = reader
            .skipped_channels()
            .iter()
            .map(|s| s.to_string())
            .collect();
        bail!(
            "{}: no usable sample channel{}{}",
            args.log.display(),
            if args.sensors.is_empty() {
                ""
            } else {
                " for the selected sensors"
            },
            if skipped.is_empty() {
                String::new()
            } else {
                format!(" (skipped: {})", skipped.join("; "))
            }
        );
    }
    let mut out = VerdictSink::open(args.out.as_deref())?;
    let total_frames: u64 = chosen.iter().map(|s| s.frames).sum();
    let progress = progress_bar(args.quiet, total_frames);
    let mut tally = Tally::default();
    let mut line = String::new();
    let stdout = std::io::stdout();
    let mut stdout = stdout.lock();
    let start = Instant::now();
    let t0 = chosen.iter().map(|s| s.t_first_ns).min().unwrap_or(0);
    let mut signal_ns: BTreeMap<String, f64> = BTreeMap::new();
    let mut verdicts: Vec<Verdict> = Vec::with_capacity(64);
    let mut replayed = 0usize;
    for block in reader.blocks() {
        let block = block?;
        if !selected(&block.sensor) {
            continue;
        }
        replayed += 1;
        if args.speed > 0.0 {
            pace(start, block.t_first_ns.saturating_sub(t0), args.speed);
        }
        let signal = block.frames() as f64 * 1e9 / block.sample_rate_hz;
        match signal_ns.get_mut(block.sensor.as_str()) {
            Some(s) => *s += signal,
            None => {
                signal_ns.insert(block.sensor.clone(), 0.0 + signal);
            }
        }
        let view = SampleBlockRef {
            sensor: &block.sensor,
            n_channels: block.channels.len(),
            sample_rate_hz: block.sample_rate_hz,
            t_first_ns: block.t_first_ns,
            sequence: block.sequence,
            samples: &block.samples,
        };
        verdicts.clear();
        let t = Instant::now();
        let pushed = engine.push(&view, &mut |v| verdicts.push(*v));
        let latency_us = t.elapsed().as_secs_f64() * 1e6;
        if let Err(e) = pushed {
            tally
                .errors
                .entry(e.to_string())
                .and_modify(|n| *n += 1)
                .or_insert(1);
        }
        for v in &verdicts {
            let label = labels.get(&block.sensor).map(String::as_str);
            let classes = engine.class_names(v.sensor);
            tally.add(v, classes, label);
            if matches!(out, VerdictSink::None) && !args.print {
                continue; // nobody reads the line: do not format it
            }
            line.clear();
            v.write_json(
                engine.sensor_name(v.sensor),
                classes,
                Some(latency_us),
                label,
                &mut line,
            );
            out.write(&line, v.t_end_ns)?;
            if args.print {
                writeln!(stdout, "{line}")?;
            }
        }
        progress.inc(block.frames() as u64);
    }
    progress.finish_and_clear();
    let elapsed = start.elapsed().as_secs_f64();
    out.finish()?;
    let signal_s = signal_ns.values().sum::<f64>() / 1e9;
    let summary = tally.summary(&engine, elapsed, signal_s, replayed);
    writeln!(stdout, "{}", summary.text)?;
    if let Some(path) = &args.summary_json {
        std::fs::write(path, serde_json::to_string_pretty(&summary.json)?)
            .with_context(|| format!("{}: cannot write the summary", path.display()))?;
    }
    Ok(())
}

/// The engine config from `--config` and `--model`, or the built-in default.
///
/// # Errors
///
/// An invalid config file, or no bundle at all.
pub fn engine_config(config: Option<&Path>, model: Option<&Path>) -> anyhow::Result<EngineConfig> {
    match config {
        Some(path) => {
            let mut c = EngineConfig::from_toml_file(path)?;
            if let (Some(m), Some(d)) = (model, c.default_sensor.as_mut()) {
                d.bundle = m.to_owned();
            }
            Ok(c)
        }
        None => {
            let dir = match model {
                Some(m) => m.to_owned(),
                None => default_bundle_dir().context(NO_DEFAULT_BUNDLE)?,
            };
            Ok(EngineConfig::builtin_default(dir))
        }
    }
}

fn pace(start: Instant, offset_ns: u64, speed: f64) {
    let due = Duration::from_secs_f64(offset_ns as f64 / 1e9 / speed);
    let now = start.elapsed();
    if due > now {
        std::thread::sleep(due - now);
    }
}

fn progress_bar(quiet: bool, total: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if quiet || !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{bar:40} {percent}% {per_sec} frames, eta {eta}")
    {
        bar.set_style(style);
    }
    bar
}

/// Where verdicts go.
enum VerdictSink {
    None,
    Jsonl(BufWriter<File>, PathBuf),
    Mcap(Box<mcap::Writer<BufWriter<File>>>, u16, u32, PathBuf),
}

/// The JSON schema of the verdict channel (for Foxglove and other MCAP tools).
const VERDICT_SCHEMA: &str = r#"{"title":"robodiag verdict","type":"object","properties":{
"sensor":{"type":"string"},"window":{"type":"integer"},"t_end_ns":{"type":"integer"},
"class":{"type":"string"},"class_id":{"type":["integer","null"]},"belief":{"type":"number"},
"plausibility":{"type":"number"},"uncertainty":{"type":"number"},"conflict":{"type":"number"},
"rule":{"type":"string"},"evidences":{"type":"integer"},"masses":{"type":"object"},
"decimation":{"type":"integer"},"novel":{"type":"boolean"},
"latency_us":{"type":"number"},"label":{"type":"string"}}}"#;

impl VerdictSink {
    fn open(path: Option<&Path>) -> anyhow::Result<Self> {
        let Some(path) = path else {
            return Ok(Self::None);
        };
        let file =
            File::create(path).with_context(|| format!("{}: cannot create", path.display()))?;
        let w = BufWriter::new(file);
        match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => {
                let mut writer = mcap::WriteOptions::new()
                    .profile("")
                    .create(w)
                    .with_context(|| format!("{}: cannot start an MCAP file", path.display()))?;
                let schema = writer
                    .add_schema("robodiag.Verdict", "jsonschema", VERDICT_SCHEMA.as_bytes())
                    .with_context(|| format!("{}: cannot write the schema", path.display()))?;
                let channel = writer
                    .add_channel(schema, "/robodiag/verdicts", "json", &BTreeMap::new())
                    .with_context(|| format!("{}: cannot write the channel", path.display()))?;
                Ok(Self::Mcap(Box::new(writer), channel, 0, path.to_owned()))
            }
            Some("jsonl" | "json" | "ndjson") | None => Ok(Self::Jsonl(w, path.to_owned())),
            Some(other) => bail!(
                "{}: unknown verdict format .{other} (expected .jsonl or .mcap)",
                path.display()
            ),
        }
    }

    fn write(&mut self, line: &str, t_ns: u64) -> anyhow::Result<()> {
        match self {
            Self::None => {}
            Self::Jsonl(w, path) => writeln!(w, "{line}")
                .with_context(|| format!("{}: write failed", path.display()))?,
            Self::Mcap(w, channel, seq, path) => {
                let header = mcap::records::MessageHeader {
                    channel_id: *channel,
                    sequence: *seq,
                    log_time: t_ns,
                    publish_time: t_ns,
                };
                *seq = seq.wrapping_add(1);
                w.write_to_known_channel(&header, line.as_bytes())
                    .with_context(|| format!("{}: write failed", path.display()))?;
            }
        }
        Ok(())
    }

    fn finish(self) -> anyhow::Result<()> {
        match self {
            Self::None => {}
            Self::Jsonl(mut w, path) => w
                .flush()
                .with_context(|| format!("{}: write failed", path.display()))?,
            Self::Mcap(mut w, _, _, path) => {
                w.finish()
                    .with_context(|| format!("{}: cannot finish the MCAP file", path.display()))?;
            }
        }
        Ok(())
    }
}

/// Running counts for the summary.
#[derive(Default)]
struct Tally {
    windows: u64,
    per_class: BTreeMap<String, u64>,
    undecided: u64,
    /// Undecided because the healthy baseline refused a healthy verdict.
    novel: u64,
    labelled: u64,
    correct: u64,
    type_correct: u64,
    /// (label, verdict) → count.
    confusion: BTreeMap<(String, String), u64>,
    errors: BTreeMap<String, u64>,
}

struct Summary {
    text: String,
    json: serde_json::Value,
}

fn fault_type(class: &str) -> &str {
    class.split('_').next().unwrap_or(class)
}

impl Tally {
    fn add(&mut self, v: &Verdict, classes: &[String], label: Option<&str>) {
        self.windows += 1;
        if v.novel {
            self.novel += 1;
        }
        let name = match v.class_id {
            Some(id) => classes.get(usize::from(id)).map_or("?", String::as_str),
            None => {
                self.undecided += 1;
                "undecided"
            }
        };
        *self.per_class.entry(name.to_owned()).or_default() += 1;
        if let Some(label) = label {
            self.labelled += 1;
            if name == label {
                self.correct += 1;
            }
            if v.class_id.is_some() && fault_type(name) == fault_type(label) {
                self.type_correct += 1;
            }
            *self
                .confusion
                .entry((label.to_owned(), name.to_owned()))
                .or_default() += 1;
        }
    }

    fn summary(&self, engine: &Engine, elapsed_s: f64, signal_s: f64, blocks: usize) -> Summary {
        use std::fmt::Write as _;
        let mut t = String::new();
        let wps = self.windows as f64 / elapsed_s.max(1e-9);
        let rtf = signal_s / elapsed_s.max(1e-9);
        let _ = writeln!(
            t,
            "replay: {blocks} blocks, {} sensors, {} windows in {elapsed_s:.3} s ({wps:.0} windows/s, {rtf:.0}x real time)",
            engine.n_sensors(),
            self.windows
        );
        let _ = writeln!(t, "verdicts per class:");
        for (c, n) in &self.per_class {
            let _ = writeln!(t, "  {c:<14} {n}");
        }
        if self.novel > 0 {
            let _ = writeln!(
                t,
                "undecided: {} ({} of them healthy verdicts refused by the healthy baseline: features far from healthy vibration)",
                self.undecided, self.novel
            );
        } else {
            let _ = writeln!(t, "undecided: {}", self.undecided);
        }
        let accuracy = (self.labelled > 0).then(|| self.correct as f64 / self.labelled as f64);
        let type_accuracy =
            (self.labelled > 0).then(|| self.type_correct as f64 / self.labelled as f64);
        if let (Some(a), Some(ta)) = (accuracy, type_accuracy) {
            let _ = writeln!(
                t,
                "accuracy: {:.2} % of {} labelled windows (undecided counted wrong); fault type: {:.2} %",
                100.0 * a,
                self.labelled,
                100.0 * ta
            );
            let labels: Vec<&String> = self
                .confusion
                .keys()
                .map(|(l, _)| l)
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            let mut predicted: Vec<&String> = self
                .confusion
                .keys()
                .map(|(_, p)| p)
                .collect::<std::collections::BTreeSet<_>>()
                .into_iter()
                .collect();
            predicted.sort_by_key(|p| (p.as_str() == "undecided", (*p).clone()));
            let _ = writeln!(t, "confusion (rows: label, columns: verdict):");
            let _ = write!(t, "  {:<12}", "");
            for p in &predicted {
                let _ = write!(t, " {:>11}", p);
            }
            let _ = writeln!(t);
            for l in &labels {
                let _ = write!(t, "  {l:<12}");
                for p in &predicted {
                    let n = self
                        .confusion
                        .get(&((*l).clone(), (*p).clone()))
                        .copied()
                        .unwrap_or(0);
                    let _ = write!(t, " {n:>11}");
                }
                let _ = writeln!(t);
            }
        } else {
            let _ = writeln!(t, "accuracy: not scored (the log carries no labels)");
        }
        let h = engine.health();
        let _ = write!(
            t,
            "engine: {} gaps, {} bad samples in {} dropped blocks, {} rate changes, {} resets, {} refused blocks, {} failed windows",
            h.gaps,
            h.bad_samples,
            h.bad_blocks,
            h.rate_changes,
            h.resets,
            h.refused_blocks + h.refused_sensor_blocks,
            h.failed_windows
        );
        for (e, n) in &self.errors {
            let _ = write!(t, "\nerror ({n}x): {e}");
        }
        let confusion: Vec<serde_json::Value> = self
            .confusion
            .iter()
            .map(|((l, p), n)| serde_json::json!({"label": l, "verdict": p, "count": n}))
            .collect();
        let json = serde_json::json!({
            "blocks": blocks,
            "sensors": engine.n_sensors(),
            "windows": self.windows,
            "per_class": self.per_class,
            "undecided": self.undecided,
            "novel": self.novel,
            "labelled": self.labelled,
            "accuracy": accuracy,
            "fault_type_accuracy": type_accuracy,
            "confusion": confusion,
            "elapsed_s": elapsed_s,
            "signal_s": signal_s,
            "windows_per_s": wps,
            "real_time_factor": rtf,
            "engine": {
                "gaps": h.gaps, "bad_samples": h.bad_samples, "bad_blocks": h.bad_blocks,
                "rate_changes": h.rate_changes, "resets": h.resets,
                "refused_blocks": h.refused_blocks, "refused_sensor_blocks": h.refused_sensor_blocks,
                "failed_windows": h.failed_windows,
            },
            "errors": self.errors,
        });
        Summary { text: t, json }
    }
}
