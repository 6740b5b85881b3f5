//! `robodiag replay LOG.mcap`: run a recorded log through the engine, exactly as the daemon would, and
//! score it when the log carries labels.
//!
//! Blocks stream from the log to the engine in log-time order (the log is never held whole). Verdicts
//! are written as JSON lines (`--out V.jsonl`) or as an MCAP channel `/robodiag/verdicts` with a JSON
//! schema that Foxglove plots (`--out V.mcap`), and with `--print` to stdout. The closing summary gives
//! the windows, verdicts per class, the undecided count, accuracy (undecided counted as wrong),
//! fault-type accuracy and the confusion matrix when labels are present, the engine's counters,
//! windows per second with the real-time factor, and each sensor's alarm levels (its changes and the
//! sample time spent in each level; `robodiag::alarm`).

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, EngineConfig, Verdict};

use crate::defaults::{NO_DEFAULT_BUNDLE, default_bundle_dir};
use crate::output::{VerdictFormat, verdict_header, verdict_row};
use robodiag_io::log::LogReader;
use robodiag_io::recording::RecordingHashes;
use robodiag_io::score::{EngineCounters, ReplayTally, RunFacts, component_of_fault};
use robodiag_io::sink::VerdictSink;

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
    /// Print every verdict on stdout: a table at a terminal (with a ✓/✗ column against the labels),
    /// JSON lines when piped or with `--json`.
    #[arg(long)]
    pub print: bool,
    /// With `--print`: JSON lines even at a terminal.
    #[arg(long)]
    pub json: bool,
    /// Pace the replay at this multiple of real time (0: as fast as possible).
    #[arg(long, default_value_t = 0.0)]
    pub speed: f64,
    /// Write the summary as JSON to this file too.
    #[arg(long)]
    pub summary_json: Option<PathBuf>,
    /// Only replay these sensors (comma-separated names).
    #[arg(long, value_delimiter = ',')]
    pub sensors: Vec<String>,
    /// Feed pipeline channel PIPELINE from the log's channel SENSOR (repeatable; e.g.
    /// `vibration=linear_acceleration.z`). Channels are matched by name otherwise.
    #[arg(long = "channel-map", value_name = "PIPELINE=SENSOR")]
    pub channel_map: Vec<String>,
    /// Fit the physics stage's detection thresholds on this machine's healthy windows (those labelled
    /// `--healthy-class`) instead of scoring: the bundles are not run, the physics evidence of every
    /// sensor with a bearing is, and the thresholds (the 99 % quantile of the healthy statistics plus a 1
    /// dB guard) are printed as the config line `physics_thresholds_db = [...]`.
    #[arg(long)]
    pub calibrate_physics: bool,
    /// The healthy class of `--calibrate-physics`.
    #[arg(long, default_value = "normal")]
    pub healthy_class: String,
    /// Do not give the engine the labels' shaft speeds: the physics evidence then runs on the config's
    /// (or the bundle's) nominal rpm, refined per window within `rpm_search`, as the daemon does on a
    /// machine whose speed nobody measures.
    #[arg(long)]
    pub ignore_label_rpm: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// A verdict kept until the end of the run, when the recordings' content ids say whether the models
/// were fitted on its window (about 40 bytes a window).
#[derive(Debug, Clone, Copy)]
struct Pending {
    sensor: u32,
    t_end_ns: u64,
    class: Option<u16>,
    novel: bool,
    label: Option<usize>,
    /// The decided component (index into `component_names`), and the label's component.
    component: Option<usize>,
    label_component: Option<usize>,
}

/// The component a window's label names: its `extra.component`, else its fault's
/// ([`robodiag_io::score::component_of_fault`]).
fn label_component(label: &robodiag_io::log::RecordingLabel) -> &str {
    label
        .extra
        .get("component")
        .map_or_else(|| component_of_fault(&label.fault), String::as_str)
}

/// The index of `name` in `names`, added if new.
fn intern(names: &mut Vec<String>, name: &str) -> usize {
    match names.iter().position(|n| n == name) {
        Some(i) => i,
        None => {
            names.push(name.to_owned());
            names.len() - 1
        }
    }
}

/// What a replay run is given: the log, the checked engine config and how to drive it (shared by
/// `robodiag replay` and `robodiag report`).
#[derive(Debug)]
pub struct ReplayOptions<'a> {
    /// The log.
    pub log: &'a Path,
    /// The engine config (`--config`/`--model`, `--channel-map` applied).
    pub config: EngineConfig,
    /// Only these sensors (empty: all).
    pub sensors: &'a [String],
    /// Pace at this multiple of real time (0: as fast as possible).
    pub speed: f64,
    /// Do not hand the labels' shaft speeds to the engine.
    pub ignore_label_rpm: bool,
    /// No progress bar.
    pub quiet: bool,
}

/// One verdict as the run hands it to its caller, with what the caller needs to print, write or keep
/// it.
#[derive(Debug)]
pub struct SeenVerdict<'a> {
    /// The engine (its sensor and class names, thresholds).
    pub engine: &'a Engine,
    /// The verdict.
    pub verdict: &'a Verdict,
    /// The label of the verdict's window, when the log has one.
    pub label: Option<&'a robodiag_io::log::RecordingLabel>,
    /// The time the block's push took, µs.
    pub latency_us: f64,
    /// Whether the log is labelled at all.
    pub labelled_log: bool,
}

/// A finished replay run: the engine, the scores (windows of recordings the bundle was fitted on
/// apart), the summary and the alarm events.
#[derive(Debug)]
pub struct ReplayRun {
    /// The engine after the last block.
    pub engine: Engine,
    /// The log's reader (its sensors, labels and blocks can be read again).
    pub reader: LogReader,
    /// The scores of the windows the bundle was not fitted on.
    pub tally: ReplayTally,
    /// The scores of the windows it was fitted on.
    pub seen: ReplayTally,
    /// The summary (the `seen_in_training` warning and the alarms included).
    pub summary: robodiag_io::score::ReplaySummary,
    /// Every alarm level change.
    pub alarm_events: Vec<robodiag::AlarmEvent>,
    /// Whether the log is labelled.
    pub labelled_log: bool,
}

impl ReplayRun {
    /// Refuses a run that scored nothing: no window got a verdict, or a labelled log none of whose
    /// labelled windows got one.
    ///
    /// # Errors
    ///
    /// The message naming the log and why.
    pub fn check_scored(&self, log: &Path) -> anyhow::Result<()> {
        let h = self.engine.health();
        let windows = self.tally.windows() + self.seen.windows();
        if windows == 0 {
            bail!(
                "{}: no window got a verdict ({} blocks refused; the errors above say why)",
                log.display(),
                h.refused_blocks + h.refused_sensor_blocks
            );
        }
        if self.labelled_log && self.tally.labelled() + self.seen.labelled() == 0 {
            bail!(
                "{}: the log is labelled, but no labelled window got a verdict: nothing was scored",
                log.display()
            );
        }
        Ok(())
    }
}

/// What a caller of [`replay_log`] does with the run as it goes.
pub trait ReplayObserver {
    /// Called once the log is open and has usable channels, before the first block (to open outputs
    /// only then).
    ///
    /// # Errors
    ///
    /// Whatever stops the run.
    fn start(&mut self, _reader: &LogReader) -> anyhow::Result<()> {
        Ok(())
    }

    /// Sees every verdict as it comes (to print, write or keep it).
    ///
    /// # Errors
    ///
    /// Whatever stops the run.
    fn verdict(&mut self, seen: &SeenVerdict<'_>) -> anyhow::Result<()>;
}

/// Runs a log through the engine, exactly as the daemon would, and scores it; `observer` sees the start
/// and every verdict.
///
/// # Errors
///
/// An unreadable log, a config the engine refuses, a log with no usable channel (for the selected
/// sensors), or whatever the observer returns.
pub fn replay_log(
    opts: ReplayOptions<'_>,
    observer: &mut dyn ReplayObserver,
) -> anyhow::Result<ReplayRun> {
    let ReplayOptions {
        log,
        mut config,
        sensors,
        speed,
        ignore_label_rpm,
        quiet,
    } = opts;
    if !(speed.is_finite() && speed >= 0.0) {
        bail!("--speed must be a finite number ≥ 0, got {speed}");
    }
    let reader = LogReader::open(log)?;
    // Offline, every sensor of the log gets a stream: the daemon's cap is about one core's budget.
    // (A sensor with several bundles takes one entry per bundle.)
    let per_sensor = 1 + config
        .default_sensor
        .iter()
        .chain(config.sensors.iter().map(|(_, s)| s))
        .map(|s| s.extra_bundles.len())
        .max()
        .unwrap_or(0);
    config.max_sensors = config
        .max_sensors
        .max(reader.sensors().len().saturating_mul(per_sensor));
    let mut engine = Engine::new(&config)?;
    // Whether the log is labelled at all (recording labels or labelled segments); each verdict's label
    // is the one of its window (`LogReader::label_at`).
    let labelled_log = !reader.labels().is_empty() || !reader.segments().is_empty();
    let selected = |sensor: &str| sensors.is_empty() || sensors.iter().any(|s| s == sensor);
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
            log.display(),
            if sensors.is_empty() {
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
    observer.start(&reader)?;
    let total_frames: u64 = chosen.iter().map(|s| s.frames).sum();
    let progress = progress_bar(quiet, total_frames);
    let mut tally = ReplayTally::default();
    let start = Instant::now();
    let t0 = chosen.iter().map(|s| s.t_first_ns).min().unwrap_or(0);
    let mut signal_ns: BTreeMap<String, f64> = BTreeMap::new();
    let mut verdicts: Vec<Verdict> = Vec::with_capacity(64);
    let mut alarm_events: Vec<robodiag::AlarmEvent> = Vec::new();
    let mut replayed = 0usize;
    let mut names: BTreeMap<String, String> = BTreeMap::new();
    // Verdicts are scored at the end of the run: only then are the recordings' content ids known, so
    // that, when a bundle says what it was fitted on, windows the models have seen are scored apart.
    let defer = engine.any_trained_on();
    let mut hashes = RecordingHashes::default();
    let mut pending: Vec<Pending> = Vec::new();
    let mut component_names: Vec<String> = Vec::new();
    // The shaft speed the labels give each sensor, handed to the physics evidence.
    let mut speeds: BTreeMap<String, f64> = BTreeMap::new();
    let label_names: Vec<String> = reader
        .labels()
        .values()
        .map(|l| l.class.clone())
        .chain(reader.segments().iter().map(|g| g.label.class.clone()))
        .collect::<std::collections::BTreeSet<_>>()
        .into_iter()
        .collect();
    // Only the chosen sensors' samples are decoded.
    let blocks = if sensors.is_empty() {
        reader.blocks()
    } else {
        reader.blocks_of(sensors)
    };
    for block in blocks {
        let block = block?;
        if !selected(&block.sensor) {
            continue;
        }
        replayed += 1;
        if speed > 0.0 {
            pace(start, block.t_first_ns.saturating_sub(t0), speed);
        }
        let signal = block.frames() as f64 * 1e9 / block.sample_rate_hz;
        match signal_ns.get_mut(block.sensor.as_str()) {
            Some(s) => *s += signal,
            None => {
                signal_ns.insert(block.sensor.clone(), 0.0 + signal);
            }
        }
        if defer {
            hashes.update(&block.sensor, &block.samples);
        }
        if !names.contains_key(block.sensor.as_str()) {
            names.insert(block.sensor.clone(), block.channels.join(","));
        }
        if !ignore_label_rpm
            && let Some(rpm) = label_rpm(&reader, &block.sensor, block.t_first_ns)
            && speeds.get(block.sensor.as_str()) != Some(&rpm)
        {
            engine.set_rpm(&block.sensor, rpm);
            speeds.insert(block.sensor.clone(), rpm);
        }
        let view = SampleBlockRef {
            sensor: &block.sensor,
            n_channels: block.channels.len(),
            sample_rate_hz: block.sample_rate_hz,
            t_first_ns: block.t_first_ns,
            sequence: block.sequence,
            channel_names: names.get(block.sensor.as_str()).map_or("", String::as_str),
            samples: &block.samples,
        };
        verdicts.clear();
        let t = Instant::now();
        let pushed = engine.push(&view, &mut |v| verdicts.push(*v));
        let latency_us = t.elapsed().as_secs_f64() * 1e6;
        if let Err(e) = pushed {
            tally.add_error(&e.to_string());
        }
        engine
            .alarms_mut()
            .drain_events(&mut |e| alarm_events.push(*e));
        for v in &verdicts {
            let span = engine.window_span_ns(v.sensor);
            let window_label = reader
                .label_at(&block.sensor, v.t_end_ns.saturating_sub(span), v.t_end_ns)
                .map(|w| w.label);
            let label = window_label.map(|l| l.class.as_str());
            let components = (v.n_components > 0).then(|| {
                (
                    v.component().map(|c| intern(&mut component_names, c)),
                    window_label.map(|l| intern(&mut component_names, label_component(l))),
                )
            });
            pending.push(Pending {
                sensor: v.sensor,
                t_end_ns: v.t_end_ns,
                class: v.class_id,
                novel: v.novel,
                label: label.and_then(|l| label_names.iter().position(|n| n == l)),
                component: components.and_then(|c| c.0),
                label_component: components.and_then(|c| c.1),
            });
            observer.verdict(&SeenVerdict {
                engine: &engine,
                verdict: v,
                label: window_label,
                latency_us,
                labelled_log,
            })?;
        }
        progress.inc(block.frames() as u64);
    }
    progress.finish_and_clear();
    let elapsed = start.elapsed().as_secs_f64();
    let mut seen = ReplayTally::default();
    let hashes = hashes.finish();
    for p in &pending {
        let name = engine.sensor_name(p.sensor);
        let span = engine.window_span_ns(p.sensor);
        let fitted = defer
            && engine
                .trained_on(p.sensor)
                .zip(hashes.get(name))
                .and_then(|(t, h)| t.by_sha256(h))
                .is_some_and(|r| {
                    r.overlaps(
                        p.t_end_ns.saturating_sub(span),
                        p.t_end_ns.saturating_add(1),
                    )
                });
        let classes = engine.class_names(p.sensor);
        let class = p
            .class
            .map(|id| classes.get(usize::from(id)).map_or("?", String::as_str));
        let label = p.label.map(|i| label_names[i].as_str());
        let t = if fitted { &mut seen } else { &mut tally };
        t.add(class, p.novel, label);
        if let Some(lc) = p.label_component {
            t.add_component(
                p.component.map(|i| component_names[i].as_str()),
                &component_names[lc],
            );
        }
    }
    let signal_s = signal_ns.values().sum::<f64>() / 1e9;
    let h = engine.health();
    let mut summary = tally.summary(&RunFacts {
        blocks: replayed,
        sensors: engine.n_sensors(),
        elapsed_s: elapsed,
        signal_s,
        engine: EngineCounters {
            gaps: h.gaps,
            bad_samples: h.bad_samples,
            bad_blocks: h.bad_blocks,
            rate_changes: h.rate_changes,
            resets: h.resets,
            refused_blocks: h.refused_blocks,
            refused_sensor_blocks: h.refused_sensor_blocks,
            failed_windows: h.failed_windows,
            stale_evidence: h.stale_evidence,
        },
    });
    if seen.windows() > 0 {
        let accuracy = seen.accuracy().map_or_else(
            || "no labels".to_owned(),
            |a| format!("accuracy {:.2} %", 100.0 * a),
        );
        let warning = format!(
            "{} windows come from recordings the bundle was fitted on ({accuracy} on them); they are not in the figures above",
            seen.windows()
        );
        tracing::warn!("{warning}");
        summary.text.push_str("\nwarning: ");
        summary.text.push_str(&warning);
        summary.json["seen_in_training"] = serde_json::json!({
            "windows": seen.windows(),
            "labelled": seen.labelled(),
            "accuracy": seen.accuracy(),
            "fault_type_accuracy": seen.fault_type_accuracy(),
            "per_class": seen.per_class(),
        });
    }
    alarm_summary(&engine, &alarm_events, &mut summary.text, &mut summary.json);
    Ok(ReplayRun {
        engine,
        reader,
        tally,
        seen,
        summary,
        alarm_events,
        labelled_log,
    })
}

/// The shaft speed (rpm) the label of `sensor`'s stretch starting at `t_ns` gives, if any.
pub fn label_rpm(reader: &LogReader, sensor: &str, t_ns: u64) -> Option<f64> {
    reader
        .label_at(sensor, t_ns, t_ns.saturating_add(1))
        .and_then(|w| w.label.rpm)
}

/// `robodiag replay`'s observer: the verdict file, the printed verdicts, the healthy windows'
/// statistics of `--calibrate-physics`.
struct ReplayPrinter<'a> {
    args: &'a ReplayArgs,
    out: Option<VerdictSink>,
    healthy_stats: Vec<[f64; 4]>,
    line: String,
    print_format: VerdictFormat,
    table_header_done: bool,
    stdout: std::io::StdoutLock<'static>,
}

impl ReplayObserver for ReplayPrinter<'_> {
    fn start(&mut self, _reader: &LogReader) -> anyhow::Result<()> {
        if let Some(out) = &self.args.out {
            crate::output::check_output(out, &[&self.args.log])?;
        }
        self.out = Some(VerdictSink::open(self.args.out.as_deref())?);
        Ok(())
    }

    fn verdict(&mut self, seen: &SeenVerdict<'_>) -> anyhow::Result<()> {
        let args = self.args;
        let (engine, v) = (seen.engine, seen.verdict);
        let label = seen.label.map(|l| l.class.as_str());
        if args.calibrate_physics
            && v.physics
            && label == Some(args.healthy_class.as_str())
            && let Some(t) = engine.physics_thresholds(v.sensor)
        {
            let mut stats = v.physics_db;
            for (s, t) in stats.iter_mut().zip(t) {
                *s += t;
            }
            self.healthy_stats.push(stats);
        }
        let Some(out) = self.out.as_mut() else {
            return Ok(());
        };
        if !out.is_open() && !args.print {
            return Ok(()); // nobody reads the line: do not format it
        }
        let classes = engine.class_names(v.sensor);
        self.line.clear();
        v.write_json(
            engine.sensor_name(v.sensor),
            classes,
            Some(seen.latency_us),
            label,
            &mut self.line,
        );
        out.write(&self.line, v.t_end_ns)?;
        if args.print {
            let stdout = &mut self.stdout;
            if self.print_format == VerdictFormat::Json {
                writeln!(stdout, "{}", self.line)
            } else {
                if !self.table_header_done {
                    self.table_header_done = true;
                    writeln!(stdout, "{}", verdict_header(seen.labelled_log))
                        .context("writing to standard output")?;
                }
                writeln!(
                    stdout,
                    "{}",
                    verdict_row(v, engine.sensor_name(v.sensor), classes, label)
                )
            }
            .context("writing to standard output")?;
        }
        Ok(())
    }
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
    config.apply_channel_map(&super::channel_map(&args.channel_map)?);
    if args.calibrate_physics {
        // The physics evidence alone: one verdict per physics window, no models.
        let sections = config
            .default_sensor
            .iter_mut()
            .chain(config.sensors.iter_mut().map(|(_, s)| s));
        let mut any = false;
        for s in sections {
            // A bundle's own bearing (no bearing configured) is calibrated too.
            if let (None, Some(dir), Some(tuning)) = (&s.physics, &s.bundle, s.physics_from_bundle)
            {
                s.physics = robodiag::engine::bundle_physics(dir, tuning)?;
            }
            s.bundle = None;
            s.extra_bundles.clear();
            any |= s.physics.is_some();
        }
        if !any {
            bail!(
                "--calibrate-physics needs sensors with a bearing and rpm (a config's, or a bundle's own fault-bands bearing); none has"
            );
        }
    }
    let mut printer = ReplayPrinter {
        args: &args,
        out: None,
        healthy_stats: Vec::new(),
        line: String::new(),
        print_format: VerdictFormat::for_stdout(args.json),
        table_header_done: false,
        stdout: std::io::stdout().lock(),
    };
    let run = replay_log(
        ReplayOptions {
            log: &args.log,
            config,
            sensors: &args.sensors,
            speed: args.speed,
            ignore_label_rpm: args.ignore_label_rpm,
            quiet: args.quiet,
        },
        &mut printer,
    )?;
    if let Some(out) = printer.out.take() {
        out.finish()?;
    }
    let ReplayPrinter {
        healthy_stats,
        mut stdout,
        ..
    } = printer;
    writeln!(stdout, "{}", run.summary.text).context("writing to standard output")?;
    if args.calibrate_physics {
        use robodiag_physics::calibration::{Calibration, DEFAULT_ALPHA, DEFAULT_GUARD_DB};
        if healthy_stats.is_empty() {
            bail!(
                "{}: no window labelled {:?} got a physics verdict: nothing to calibrate on",
                args.log.display(),
                args.healthy_class
            );
        }
        let cal = Calibration::fit(&healthy_stats, DEFAULT_ALPHA, DEFAULT_GUARD_DB)?;
        let t = cal.thresholds_db;
        writeln!(
            stdout,
            "# the physics stage's thresholds fitted on {} healthy windows ({:?}; 99 % quantile + {DEFAULT_GUARD_DB} dB{}); put this line in the sensor's config section:\nphysics_thresholds_db = [{:.2}, {:.2}, {:.2}, {:.2}]",
            cal.n_windows,
            args.healthy_class,
            if cal.n_windows < 100 {
                "; fewer than 100 windows: the false-alarm rate is not known to be as low as 1 %"
            } else {
                ""
            },
            t[0],
            t[1],
            t[2],
            t[3]
        )?;
    }
    if let Some(path) = &args.summary_json {
        std::fs::write(path, serde_json::to_string_pretty(&run.summary.json)?)
            .with_context(|| format!("{}: cannot write the summary", path.display()))?;
    }
    run.check_scored(&args.log)
}

/// Level changes listed per sensor in the JSON summary (the count is always there).
const MAX_LISTED_ALARM_EVENTS: usize = 1000;

/// Appends each sensor's alarm levels to the summary: its final level, its changes (each one in the
/// JSON, up to [`MAX_LISTED_ALARM_EVENTS`] a sensor) and the sample time spent in each level.
fn alarm_summary(
    engine: &Engine,
    events: &[robodiag::AlarmEvent],
    text: &mut String,
    json: &mut serde_json::Value,
) {
    use std::fmt::Write as _;
    let alarms = engine.alarms();
    let mut out = serde_json::Map::new();
    let _ = write!(
        text,
        "\nalarms (raise {}, clear {}, stale after {} s):",
        alarms.options().raise,
        alarms.options().clear,
        alarms.options().stale_after_ns as f64 / 1e9
    );
    for (i, s) in alarms.sensors().iter().enumerate() {
        let index = u32::try_from(i).unwrap_or(u32::MAX);
        let name = engine.sensor_name(index);
        let times: serde_json::Map<String, serde_json::Value> = robodiag::AlarmLevel::ALL
            .iter()
            .map(|l| {
                let ns = s.time_in_ns[usize::from(l.code())];
                (l.name().to_owned(), serde_json::json!(ns as f64 / 1e9))
            })
            .collect();
        let listed: Vec<serde_json::Value> = events
            .iter()
            .filter(|e| e.sensor == index)
            .take(MAX_LISTED_ALARM_EVENTS)
            .map(|e| serde_json::json!({"t_ns": e.t_ns, "from": e.from.name(), "to": e.to.name()}))
            .collect();
        let _ = write!(
            text,
            "\n  {name}: {} now, {} change{}; time in ok {:.1} s, warn {:.1} s, error {:.1} s, stale {:.1} s",
            s.level.name().to_uppercase(),
            s.changes,
            if s.changes == 1 { "" } else { "s" },
            s.time_in_ns[0] as f64 / 1e9,
            s.time_in_ns[1] as f64 / 1e9,
            s.time_in_ns[2] as f64 / 1e9,
            s.time_in_ns[3] as f64 / 1e9,
        );
        out.insert(
            name.to_owned(),
            serde_json::json!({
                "level": s.level.name(),
                "changes": s.changes,
                "time_in_s": times,
                "events": listed,
            }),
        );
    }
    json["alarms"] = serde_json::Value::Object(out);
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
                d.bundle = Some(m.to_owned());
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

/// A progress bar over `total` frames on stderr, hidden when `quiet` or stderr is not a terminal.
pub fn progress_bar(quiet: bool, total: u64) -> indicatif::ProgressBar {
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
