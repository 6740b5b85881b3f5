//! The report's content, assembled from a replay: what `robodiag report` collects ([`ReportInput`])
//! becomes the page ([`assemble`]).

use robodiag_io::score::ReplayTally;

use crate::charts::{BarFigure, ConfusionFigure};
use crate::envelope::EnvelopeFigure;
use crate::figure::FigureError;
use crate::html::{Block, Report, Section};
use crate::spectrogram::SpectrogramFigure;
use crate::timeline::TimelineFigure;

/// One sensor's line in the overview table.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorRow {
    /// The sensor.
    pub name: String,
    /// Verdicts.
    pub windows: u64,
    /// Undecided verdicts.
    pub undecided: u64,
    /// Labelled verdicts and the right ones among them.
    pub labelled: u64,
    /// Right verdicts (class equal to the label).
    pub right: u64,
    /// The most frequent class.
    pub top_class: String,
    /// The alarm level at the end.
    pub alarm: String,
    /// Whether the sensor has a section of its own below.
    pub detailed: bool,
}

/// One sensor's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFigures {
    /// The sensor.
    pub name: String,
    /// Its verdicts over time.
    pub timeline: TimelineFigure,
    /// Its signal's spectrogram (the vibration channel, at the log's rate).
    pub spectrogram: Option<SpectrogramFigure>,
}

/// What the models leaned on.
#[derive(Debug, Clone, PartialEq)]
pub enum Leaning {
    /// A forest's feature importances (scikit-learn's `feature_importances_`, stored in the bundle),
    /// one figure per forest.
    Importances(Vec<BarFigure>),
    /// Nothing the bundle states honestly; the reason.
    Unavailable(String),
}

/// Everything a report shows.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    /// Key–value facts for the top (log, model, windows, run time).
    pub facts: Vec<(String, String)>,
    /// The replay summary as the terminal prints it.
    pub summary_text: String,
    /// The scores (windows of recordings the bundle was fitted on left out, as in the summary).
    pub tally: &'a ReplayTally,
    /// Every sensor.
    pub sensor_rows: Vec<SensorRow>,
    /// The sensors shown in detail.
    pub sensors: Vec<SensorFigures>,
    /// How the detailed sensors were chosen (for the text).
    pub sensors_note: String,
    /// The envelope spectra of the chosen windows.
    pub envelopes: Vec<EnvelopeFigure>,
    /// How the windows were chosen, or why there are none.
    pub envelopes_note: String,
    /// The features the models leaned on.
    pub leaning: Leaning,
}

fn pct(x: Option<f64>) -> String {
    x.map_or_else(|| "–".to_owned(), |a| format!("{:.2} %", 100.0 * a))
}

/// The page of `input`.
///
/// # Errors
///
/// [`FigureError`] when a figure cannot be drawn.
pub fn assemble(title: &str, input: &ReportInput<'_>) -> Result<Report, FigureError> {
    let mut sections = Vec::new();
    let t = input.tally;
    let mut overview = vec![Block::Pre(input.summary_text.clone())];
    overview.push(Block::Table {
        head: [
            "sensor",
            "windows",
            "undecided",
            "labelled",
            "accuracy",
            "most frequent class",
            "alarm at the end",
        ]
        .map(String::from)
        .to_vec(),
        rows: input
            .sensor_rows
            .iter()
            .map(|r| {
                vec![
                    if r.detailed {
                        format!("{} ↓", r.name)
                    } else {
                        r.name.clone()
                    },
                    r.windows.to_string(),
                    r.undecided.to_string(),
                    r.labelled.to_string(),
                    pct((r.labelled > 0).then(|| r.right as f64 / r.labelled as f64)),
                    r.top_class.clone(),
                    r.alarm.clone(),
                ]
            })
            .collect(),
    });
    sections.push(Section {
        heading: "Summary".into(),
        id: "summary".into(),
        blocks: overview,
    });
    if let (Some(report), Some(confusion)) = (t.class_report(), ConfusionFigure::from_tally(t)) {
        let mut rows: Vec<Vec<String>> = report
            .classes
            .iter()
            .map(|(c, s)| {
                vec![
                    c.clone(),
                    format!("{:.3}", s.precision),
                    format!("{:.3}", s.recall),
                    format!("{:.3}", s.f1),
                    s.support.to_string(),
                ]
            })
            .collect();
        for (name, s) in [
            ("macro avg", report.macro_avg),
            ("weighted avg", report.weighted_avg),
        ] {
            rows.push(vec![
                name.to_owned(),
                format!("{:.3}", s.precision),
                format!("{:.3}", s.recall),
                format!("{:.3}", s.f1),
                s.support.to_string(),
            ]);
        }
        sections.push(Section {
            heading: "Scores against the labels".into(),
            id: "scores".into(),
            blocks: vec![
                Block::Text(format!(
                    "{} labelled windows: accuracy {} (undecided counted wrong), fault type {}, component {}; faults called normal: {}, normals called faulty: {}.",
                    t.labelled(),
                    pct(t.accuracy()),
                    pct(t.fault_type_accuracy()),
                    pct(t.component_accuracy()),
                    t.faults_called_normal(),
                    t.normals_called_faulty()
                )),
                Block::Figure {
                    svg: confusion.to_svg()?,
                    caption: "Confusion matrix of the scored windows (windows of recordings the bundle was fitted on are left out, as in the summary).".into(),
                },
                Block::Table {
                    head: ["class", "precision", "recall", "F1", "support"]
                        .map(String::from)
                        .to_vec(),
                    rows,
                },
            ],
        });
    }
    let mut leaning = Vec::new();
    match &input.leaning {
        Leaning::Importances(figs) => {
            leaning.push(Block::Text(
                "What the models leaned on: each random forest's feature importances (mean decrease in impurity, as scikit-learn computed them at training and the bundle stores them). The deep belief network states no importances and is not shown.".into(),
            ));
            for f in figs {
                leaning.push(Block::Figure {
                    svg: f.to_svg()?,
                    caption: format!("{}: the {} most important features.", f.title, f.bars.len()),
                });
            }
        }
        Leaning::Unavailable(why) => leaning.push(Block::Text(why.clone())),
    }
    sections.push(Section {
        heading: "Features the models leaned on".into(),
        id: "features".into(),
        blocks: leaning,
    });
    let mut env = vec![Block::Text(input.envelopes_note.clone())];
    for e in &input.envelopes {
        env.push(Block::Figure {
            svg: e.to_svg()?,
            caption: e.caption(),
        });
    }
    sections.push(Section {
        heading: "Envelope spectra".into(),
        id: "envelope".into(),
        blocks: env,
    });
    let mut per = vec![Block::Text(input.sensors_note.clone())];
    for s in &input.sensors {
        per.push(Block::Heading(format!("Sensor {}", s.name)));
        let stride = if s.timeline.stride > 1 {
            format!(" Every {}th window drawn.", s.timeline.stride)
        } else {
            String::new()
        };
        per.push(Block::Figure {
            svg: s.timeline.to_svg()?,
            caption: format!("{}: the verdict of each window over time.{stride}", s.name),
        });
        if let Some(sp) = &s.spectrogram {
            per.push(Block::Figure {
                svg: sp.to_svg()?,
                caption: format!(
                    "{}: spectrogram of the vibration channel (Hann window of {} samples, a column every {:.2} s, {} dB range).",
                    s.name,
                    crate::spectrogram::NFFT,
                    sp.column_s,
                    crate::spectrogram::RANGE_DB
                ),
            });
        }
    }
    sections.push(Section {
        heading: "Sensors".into(),
        id: "sensors".into(),
        blocks: per,
    });
    Ok(Report {
        title: title.to_owned(),
        facts: input.facts.clone(),
        sections,
    })
}
