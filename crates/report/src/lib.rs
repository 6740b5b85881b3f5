//! robodiag's pictures: the figures of `robodiag report` and `robodiag plot`, drawn with plotters'
//! SVG backend (SVG text is laid out by the viewer, so no font file is needed), the self-contained
//! HTML page that holds them, and the Foxglove export of sample logs.
//!
//! Each figure is a plain data type that a test can check, with a `to_svg` that draws it:
//!
//! - [`timeline::TimelineFigure`]: one sensor's verdicts over time — class and component against the
//!   label, belief and conflict, the alarm level;
//! - [`envelope::EnvelopeFigure`]: a window's squared envelope spectrum from the physics stage
//!   ([`robodiag_physics::PhysicsResult`]) with the bearing's FTF, BPFO, BPFI and BSF harmonics
//!   ([`envelope::defect_markers`]) and the detected lines circled;
//! - [`spectrogram::SpectrogramFigure`], built from streamed samples in bounded size by
//!   [`spectrogram::SpectrogramBuilder`];
//! - [`charts::ConfusionFigure`] (from a replay's [`robodiag_io::score::ReplayTally`]),
//!   [`charts::BarFigure`] (feature importances) and [`charts::LineFigure`].
//!
//! [`page::assemble`] turns what a replay collected ([`page::ReportInput`]) into an
//! [`html::Report`], whose [`html::Report::to_html`] is one file with no external reference
//! ([`html::external_references`] checks). [`foxglove`] rewrites a sample log as JSON messages that
//! Foxglove plots.
//!
//! # Example
//!
//! ```
//! use robodiag_features::bearing::BearingGeometry;
//! use robodiag_physics::{PhysicsOptions, PhysicsPlan};
//! use robodiag_report::envelope::{EnvelopeFigure, DefectFrequency, vertical_lines};
//!
//! let (fs, n) = (12_000.0, 4096);
//! let x: Vec<f64> = (0..n).map(|i| ((i * 7919) % 101) as f64 / 50.0 - 1.0).collect();
//! let plan = PhysicsPlan::new(PhysicsOptions::default(), n, fs)?;
//! let (mut scratch, mut result) = (plan.make_scratch(), plan.make_result());
//! let g = BearingGeometry::SKF_6205;
//! plan.process(&x, 1797.0 / 60.0, &g, &mut scratch, &mut result)?;
//! let fig = EnvelopeFigure::from_result("window", &g, &result, [3.0; 4]);
//! let svg = fig.to_svg()?;
//! // One vertical line per BPFO harmonic on the axis.
//! let bpfo = fig.markers.iter().filter(|m| m.kind == DefectFrequency::Bpfo).count();
//! assert_eq!(vertical_lines(&svg, DefectFrequency::Bpfo.colour()).len(), bpfo);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod charts;
pub mod envelope;
pub mod figure;
pub mod foxglove;
pub mod html;
pub mod page;
pub mod spectrogram;
pub mod timeline;

pub use figure::FigureError;
