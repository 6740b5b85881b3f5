//! `robodiag report LOG.mcap --out DIR`: the replay of a log as a self-contained HTML page,
//! `DIR/index.html` — the summary and the per-class scores, the confusion matrix, the features the
//! models leaned on, the envelope spectra of the windows with the strongest defect evidence, and per
//! sensor the verdict timeline and a spectrogram, all figures inline SVG (`robodiag_report`).
//!
//! The engine runs exactly as in `robodiag replay` ([`super::replay::replay_log`]); a second pass reads
//! only the blocks of the sensors drawn, for their spectrograms and to run their physics stage again
//! on the chosen windows (the engine keeps no spectra). Sizes are bounded whatever the log's length:
//! at most `--max-sensors` sensors in detail, `--envelope-windows` spectra, and a bounded number of
//! points per figure.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args;
use robodiag::stream::{SampleBlockRef, StreamFront, StreamOptions};
use robodiag::{AlarmLevel, Engine};
use robodiag_features::bearing::BearingGeometry;
use robodiag_physics::PhysicsPlan;
use robodiag_report::charts::BarFigure;
use robodiag_report::envelope::EnvelopeFigure;
use robodiag_report::page::{Leaning, ReportInput, SensorFigures, SensorRow, assemble};
use robodiag_report::spectrogram::SpectrogramBuilder;
use robodiag_report::timeline::{MAX_TIMELINE_POINTS, TimelineFigure, TimelinePoint};

use super::replay::{
    ReplayObserver, ReplayOptions, SeenVerdict, engine_config, label_rpm, replay_log,
};
use robodiag_io::score::component_of_fault;

/// Arguments of `robodiag report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The MCAP log to report on.
    pub log: PathBuf,
    /// Model bundle directory (default: the bundled model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Engine config (TOML); `--model` then replaces its default sensor's bundle.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The report's directory: `DIR/index.html` is written (the directory is made if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Only these sensors (comma-separated names).
    #[arg(long, value_delimiter = ',')]
    pub sensors: Vec<String>,
    /// Feed pipeline channel PIPELINE from the log's channel SENSOR (repeatable).
    #[arg(long = "channel-map", value_name = "PIPELINE=SENSOR")]
    pub channel_map: Vec<String>,
    /// Sensors drawn in detail (timeline, spectrogram): those with the most wrong verdicts, then the
    /// most undecided ones, then by name. Every sensor is in the summary table.
    #[arg(long, default_value_t = 12)]
    pub max_sensors: usize,
    /// Envelope spectra drawn: the windows with the strongest defect evidence, one per sensor.
    #[arg(long, default_value_t = 6)]
    pub envelope_windows: usize,
    /// Do not give the engine the labels' shaft speeds (as `replay --ignore-label-rpm`).
    #[arg(long)]
    pub ignore_label_rpm: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Most sensors drawn in detail, most envelope windows (the page stays a few megabytes).
const MAX_DETAILED: usize = 64;
/// Most verdicts kept for the timelines over all sensors (about 50 bytes each).
const MAX_KEPT_VERDICTS: usize = 1_000_000;

/// One verdict as the report keeps it.
#[derive(Debug, Clone, Copy)]
struct Kept {
    t_end_ns: u64,
    class: Option<usize>,
    label: Option<usize>,
    component: Option<usize>,
    label_component: Option<usize>,
    belief: f64,
    conflict: f64,
    alarm: AlarmLevel,
}

/// One sensor's verdicts and counts.
#[derive(Debug, Default)]
struct SensorLog {
    name: String,
    classes: Vec<String>,
    components: Vec<String>,
    kept: Vec<Kept>,
    windows: u64,
    undecided: u64,
    labelled: u64,
    right: u64,
    /// The strongest physics evidence: (max over defects of the statistic over its threshold, window end).
    strongest: Option<(f64, u64)>,
}

fn intern(names: &mut Vec<String>, name: &str) -> usize {
    match names.iter().position(|n| n == name) {
        Some(i) => i,
        None => {
            names.push(name.to_owned());
            names.len() - 1
        }
    }
}

/// The observer that keeps what the report draws.
#[derive(Default)]
struct Collector {
    sensors: BTreeMap<u32, SensorLog>,
    kept: usize,
    dropped: u64,
}

impl ReplayObserver for Collector {
    fn verdict(&mut self, seen: &SeenVerdict<'_>) -> anyhow::Result<()> {
        let v = seen.verdict;
        let s = self.sensors.entry(v.sensor).or_insert_with(|| SensorLog {
            name: seen.engine.sensor_name(v.sensor).to_owned(),
            classes: seen.engine.class_names(v.sensor).to_vec(),
            ..SensorLog::default()
        });
        s.windows += 1;
        let class_name = v
            .class_id
            .and_then(|c| seen.engine.class_names(v.sensor).get(usize::from(c)));
        if class_name.is_none() {
            s.undecided += 1;
        }
        let class = class_name.map(|c| intern(&mut s.classes, c));
        let label = seen.label.map(|l| intern(&mut s.classes, &l.class));
        if let Some(l) = seen.label {
            s.labelled += 1;
            if class_name == Some(&l.class) {
                s.right += 1;
            }
        }
        let (component, label_component) = if v.n_components > 0 {
            (
                v.component().map(|c| intern(&mut s.components, c)),
                seen.label.map(|l| {
                    let c = l
                        .extra
                        .get("component")
                        .map_or_else(|| component_of_fault(&l.fault), String::as_str);
                    intern(&mut s.components, c)
                }),
            )
        } else {
            (None, None)
        };
        if v.physics {
            let score = v
                .physics_db
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            if score.is_finite() && s.strongest.is_none_or(|(best, _)| score > best) {
                s.strongest = Some((score, v.t_end_ns));
            }
        }
        if self.kept < MAX_KEPT_VERDICTS {
            self.kept += 1;
            s.kept.push(Kept {
                t_end_ns: v.t_end_ns,
                class,
                label,
                component,
                label_component,
                belief: v.belief,
                conflict: v.conflict,
                alarm: v.alarm,
            });
        } else {
            self.dropped += 1;
        }
        Ok(())
    }
}

/// A sensor's physics stage, copied out of the engine for the second pass.
struct Stage {
    plan: PhysicsPlan,
    geometry: BearingGeometry,
    fr_hz: f64,
    thresholds_db: [f64; 4],
    stream: StreamOptions,
}

fn stage_of(engine: &Engine, sensor: u32) -> Option<Stage> {
    engine.physics_stage(sensor).map(|p| Stage {
        plan: p.plan.clone(),
        geometry: p.geometry,
        fr_hz: p.fr_hz,
        thresholds_db: p.thresholds_db,
        stream: p.stream.clone(),
    })
}

/// What the second pass does for one sensor.
struct Redraw {
    spectrogram: Option<SpectrogramBuilder>,
    /// The vibration channel's index in the blocks.
    channel: usize,
    /// The physics stage to run again on one window.
    physics: Option<Rerun>,
}

/// The physics stage of one sensor run again on the window its strongest verdict fused.
struct Rerun {
    stage: Stage,
    /// The verdict's window end: the latest physics window ending by then is the one.
    target: u64,
    front: StreamFront,
    /// The latest window ending by `target`, and its end.
    window: Vec<f64>,
    end: Option<u64>,
}

/// Checks `--out` and makes the directory; returns the page's path.
fn prepare_out(out: &Path, log: &Path) -> anyhow::Result<PathBuf> {
    if out.exists() && !out.is_dir() {
        bail!(
            "--out {}: is a file; expected a directory (the report is DIR/index.html)",
            out.display()
        );
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("--out {}: cannot make the directory", out.display()))?;
    let page = out.join("index.html");
    crate::output::check_output(&page, &[log])?;
    Ok(page)
}

/// Runs `robodiag report`.
///
/// # Errors
///
/// As `robodiag replay`, a log with nothing to score, a `--out` that is a file or cannot be made, a
/// failing write.
pub fn run(args: ReportArgs) -> anyhow::Result<()> {
    let start = Instant::now();
    if args.max_sensors > MAX_DETAILED || args.envelope_windows > MAX_DETAILED {
        bail!("--max-sensors and --envelope-windows: at most {MAX_DETAILED} each");
    }
    if !args.log.is_file() {
        bail!("{}: no such log file", args.log.display());
    }
    let page = prepare_out(&args.out, &args.log)?;
    let mut config = engine_config(args.config.as_deref(), args.model.as_deref())?;
    config.apply_channel_map(&super::channel_map(&args.channel_map)?);
    let bundles: Vec<PathBuf> = config
        .default_sensor
        .iter()
        .chain(config.sensors.iter().map(|(_, s)| s))
        .flat_map(|s| s.bundle.iter().chain(s.extra_bundles.iter()).cloned())
        .fold(Vec::new(), |mut v, d| {
            if !v.contains(&d) {
                v.push(d);
            }
            v
        });
    let mut collector = Collector::default();
    let run = replay_log(
        ReplayOptions {
            log: &args.log,
            config,
            sensors: &args.sensors,
            speed: 0.0,
            ignore_label_rpm: args.ignore_label_rpm,
            quiet: args.quiet,
        },
        &mut collector,
    )?;
    run.check_scored(&args.log)?;
    let replay_s = start.elapsed().as_secs_f64();
    let engine = &run.engine;
    let reader = &run.reader;

    // The sensors in detail: most wrong, then most undecided, then by name.
    let mut order: Vec<&SensorLog> = collector.sensors.values().collect();
    order.sort_by(|a, b| {
        let wrong = |s: &SensorLog| s.labelled - s.right;
        wrong(b)
            .cmp(&wrong(a))
            .then(b.undecided.cmp(&a.undecided))
            .then(a.name.cmp(&b.name))
    });
    let detailed: Vec<u32> = order
        .iter()
        .take(args.max_sensors)
        .filter_map(|s| engine.sensor_index(&s.name))
        .collect();
    // The envelope windows: the strongest physics evidence, one per sensor.
    let mut strongest: Vec<(f64, u32, u64)> = collector
        .sensors
        .iter()
        .filter_map(|(&i, s)| s.strongest.map(|(score, t)| (score, i, t)))
        .collect();
    strongest.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    strongest.truncate(args.envelope_windows);

    // The second pass: spectrograms of the detailed sensors, the physics stage on the chosen windows.
    let mut redraw: BTreeMap<String, Redraw> = BTreeMap::new();
    for &i in &detailed {
        let name = engine.sensor_name(i);
        let Some(info) = reader.sensors().iter().find(|s| s.name == name) else {
            continue;
        };
        let channel = engine
            .physics_stage(i)
            .and_then(|p| p.stream.channels.first().copied())
            .unwrap_or(0);
        redraw.insert(
            name.to_owned(),
            Redraw {
                spectrogram: Some(SpectrogramBuilder::new(info.sample_rate_hz, info.frames)),
                channel,
                physics: None,
            },
        );
    }
    for &(_, i, t) in &strongest {
        let Some(stage) = stage_of(engine, i) else {
            continue;
        };
        let front = StreamFront::new(stage.stream.clone())
            .context("the physics stage's windows for the report")?;
        let n = stage.plan.window_len();
        let channel = stage.stream.channels.first().copied().unwrap_or(0);
        let r = redraw
            .entry(engine.sensor_name(i).to_owned())
            .or_insert(Redraw {
                spectrogram: None,
                channel,
                physics: None,
            });
        r.physics = Some(Rerun {
            stage,
            target: t,
            front,
            window: vec![0.0; n],
            end: None,
        });
    }
    let names: Vec<String> = redraw.keys().cloned().collect();
    let mut envelopes = Vec::new();
    if !names.is_empty() {
        for block in reader.blocks_of(&names) {
            let block = block?;
            let Some(r) = redraw.get_mut(&block.sensor) else {
                continue;
            };
            let width = block.channels.len().max(1);
            if let Some(sp) = &mut r.spectrogram
                && r.channel < width
            {
                sp.push(
                    block
                        .samples
                        .iter()
                        .skip(r.channel)
                        .step_by(width)
                        .map(|&x| f64::from(x)),
                );
            }
            if let Some(Rerun {
                target,
                front,
                window,
                end,
                ..
            }) = &mut r.physics
            {
                let view = SampleBlockRef {
                    sensor: &block.sensor,
                    n_channels: block.channels.len(),
                    sample_rate_hz: block.sample_rate_hz,
                    t_first_ns: block.t_first_ns,
                    sequence: block.sequence,
                    channel_names: "",
                    samples: &block.samples,
                };
                if end.is_none_or(|e| e <= *target) {
                    // A refused block resets the front, as in the engine; its windows are simply missing.
                    let _ = front.push(&view, &mut |w| {
                        if w.t_end_ns <= *target {
                            window.copy_from_slice(w.channel(0));
                            *end = Some(w.t_end_ns);
                        }
                    });
                }
            }
        }
        for &(_, i, t) in &strongest {
            let name = engine.sensor_name(i);
            let Some(Redraw {
                physics:
                    Some(Rerun {
                        stage,
                        window,
                        end: Some(end),
                        ..
                    }),
                ..
            }) = redraw.get(name)
            else {
                continue;
            };
            let fr = if args.ignore_label_rpm {
                None
            } else {
                label_rpm(reader, name, *end).map(|rpm| rpm / 60.0)
            }
            .unwrap_or(stage.fr_hz);
            let mut scratch = stage.plan.make_scratch();
            let mut result = stage.plan.make_result();
            stage
                .plan
                .process(window, fr, &stage.geometry, &mut scratch, &mut result)
                .with_context(|| {
                    format!("the physics stage of {name} at {} s", *end as f64 / 1e9)
                })?;
            let s = &collector.sensors[&i];
            let at = s.kept.iter().find(|k| k.t_end_ns == t);
            let class = at
                .and_then(|k| k.class)
                .map_or("undecided", |c| s.classes[c].as_str());
            let label = at
                .and_then(|k| k.label)
                .map_or(String::new(), |l| format!(", label {}", s.classes[l]));
            envelopes.push(
                EnvelopeFigure::for_window(
                    format!(
                        "{name}: window ending at {:.2} s (verdict {class}{label})",
                        *end as f64 / 1e9
                    ),
                    &stage.plan,
                    window,
                    &stage.geometry,
                    &result,
                    stage.thresholds_db,
                )
                .with_context(|| format!("the envelope spectrum of {name}"))?,
            );
        }
    }
    let envelopes_note = if strongest.is_empty() {
        "No sensor has the physics evidence (no bearing configured, and the bundle brings none): no envelope spectra.".to_owned()
    } else {
        format!(
            "The squared envelope spectra of the {} windows with the strongest defect evidence (the largest statistic over its threshold, one window per sensor), recomputed by the sensor's own physics stage on that one window (the verdict's evidence may also have come from the mean spectrum of the sensor's last windows, `physics_average_windows`, which is not redrawn here). Vertical lines: harmonics 1–3 of FTF, BPFO and BPFI and 1–6 of BSF for the bearing at the window's shaft speed; circles: the lines found of each detected defect.",
            envelopes.len()
        )
    };

    let mut sensor_figs = Vec::new();
    for &i in &detailed {
        let s = &collector.sensors[&i];
        let t0 = reader
            .sensors()
            .iter()
            .find(|x| x.name == s.name)
            .map_or(0, |x| x.t_first_ns);
        let timeline = TimelineFigure {
            title: s.name.clone(),
            classes: s.classes.clone(),
            components: s.components.clone(),
            points: s
                .kept
                .iter()
                .map(|k| TimelinePoint {
                    t_s: k.t_end_ns.saturating_sub(t0) as f64 / 1e9,
                    class: k.class,
                    label: k.label,
                    component: k.component,
                    label_component: k.label_component,
                    belief: k.belief,
                    conflict: k.conflict,
                    alarm: k.alarm,
                })
                .collect(),
            stride: 1,
        }
        .thinned(MAX_TIMELINE_POINTS);
        if timeline.points.is_empty() {
            continue;
        }
        let spectrogram = redraw
            .remove(&s.name)
            .and_then(|r| r.spectrogram)
            .and_then(|b| b.finish(format!("{}: spectrogram", s.name)));
        sensor_figs.push(SensorFigures {
            name: s.name.clone(),
            timeline,
            spectrogram,
        });
    }
    let rows = collector
        .sensors
        .iter()
        .map(|(&i, s)| {
            let mut counts: BTreeMap<&str, u64> = BTreeMap::new();
            for k in &s.kept {
                *counts
                    .entry(k.class.map_or("undecided", |c| s.classes[c].as_str()))
                    .or_default() += 1;
            }
            let top = counts
                .iter()
                .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
                .map_or(String::new(), |(c, n)| format!("{c} ({n})"));
            SensorRow {
                name: s.name.clone(),
                windows: s.windows,
                undecided: s.undecided,
                labelled: s.labelled,
                right: s.right,
                top_class: top,
                alarm: engine
                    .alarms()
                    .sensors()
                    .get(i as usize)
                    .map_or("-", |a| a.level.name())
                    .to_uppercase(),
                detailed: detailed.contains(&i),
            }
        })
        .collect();
    let leaning = leaning(&bundles);
    let mut facts = vec![
        ("log".to_owned(), args.log.display().to_string()),
        (
            "model".to_owned(),
            match (&args.config, bundles.is_empty()) {
                (Some(c), true) => format!("config {} (physics evidence alone)", c.display()),
                (Some(c), false) => format!(
                    "config {}; bundles {}",
                    c.display(),
                    bundles
                        .iter()
                        .map(|b| b.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                (None, _) => bundles
                    .iter()
                    .map(|b| b.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
            },
        ),
        (
            "sensors".to_owned(),
            format!(
                "{} ({} drawn in detail)",
                collector.sensors.len(),
                sensor_figs.len()
            ),
        ),
        (
            "windows".to_owned(),
            format!(
                "{} ({} scored, {} of recordings the bundle was fitted on)",
                run.tally.windows() + run.seen.windows(),
                run.tally.windows(),
                run.seen.windows()
            ),
        ),
        (
            "made by".to_owned(),
            concat!("robodiag ", env!("CARGO_PKG_VERSION"), " report").to_owned(),
        ),
    ];
    if collector.dropped > 0 {
        facts.push((
            "note".to_owned(),
            format!(
                "{} verdicts past the first {MAX_KEPT_VERDICTS} are not drawn",
                collector.dropped
            ),
        ));
    }
    let input = ReportInput {
        facts,
        summary_text: run.summary.text.clone(),
        tally: &run.tally,
        sensor_rows: rows,
        sensors: sensor_figs,
        sensors_note: format!(
            "The {} sensors with the most wrong verdicts (then the most undecided ones, then by name), of {}; `--max-sensors` sets how many. Each: the class and component of every window against its label, belief and conflict, the alarm level; and a spectrogram of its vibration channel.",
            detailed.len(),
            collector.sensors.len()
        ),
        envelopes,
        envelopes_note,
        leaning,
    };
    let title = format!(
        "robodiag report: {}",
        args.log.file_name().map_or_else(
            || args.log.display().to_string(),
            |n| n.to_string_lossy().into_owned()
        )
    );
    let html = assemble(&title, &input)?.to_html();
    std::fs::write(&page, &html).with_context(|| format!("{}: cannot write", page.display()))?;
    crate::outln!(
        "wrote {} ({} bytes: {} sensors in detail, {} envelope spectra) in {:.2} s (replay {:.2} s)",
        page.display(),
        html.len(),
        input.sensors.len(),
        input.envelopes.len(),
        start.elapsed().as_secs_f64(),
        replay_s
    )?;
    Ok(())
}

/// The features the bundles' forests leaned on (their stored importances), or why there are none.
fn leaning(bundles: &[PathBuf]) -> Leaning {
    use robodiag_models::bundle::Model;
    if bundles.is_empty() {
        return Leaning::Unavailable(
            "No model bundle: the verdicts are the physics evidence alone (see the envelope spectra)."
                .to_owned(),
        );
    }
    let mut figs = Vec::new();
    let mut without = Vec::new();
    for dir in bundles {
        let Ok(b) = robodiag_models::Bundle::load(dir) else {
            continue; // the engine loaded it: it cannot fail now but for a race
        };
        let names = b
            .feature_names()
            .map(<[String]>::to_vec)
            .unwrap_or_default();
        let dir_name = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        for m in b.models() {
            match &m.model {
                Model::Forest(f) => match f.feature_importances() {
                    Some(imp) => figs.push(BarFigure::top(
                        format!("{dir_name}: {}", m.name),
                        &names,
                        imp,
                        15,
                    )),
                    None => without.push(format!("{dir_name}: {} (no importances stored)", m.name)),
                },
                Model::Dbn(_) => without.push(format!("{dir_name}: {} (a DBN)", m.name)),
            }
        }
    }
    if figs.is_empty() {
        Leaning::Unavailable(format!(
            "No model of the bundle states which features it leaned on ({}); feature importances are shown for random forests whose bundle stores them.",
            without.join("; ")
        ))
    } else {
        Leaning::Importances(figs)
    }
}
