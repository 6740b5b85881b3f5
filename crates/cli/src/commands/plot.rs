//! `robodiag plot envelope|spectrum|timeline … --out FIG.svg`: one figure of `robodiag report` on its
//! own, as an SVG file (`robodiag_report`'s figures).
//!
//! Only SVG: plotters' bitmap backend needs a font file to draw its text, which robodiag neither
//! ships nor loads from the system; a `.png` output is refused with that reason (a browser, or
//! `chromium --headless --screenshot`, turns the SVG into pixels).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use robodiag::AlarmLevel;
use robodiag_features::bearing::BearingGeometry;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};
use robodiag_report::charts::LineFigure;
use robodiag_report::envelope::EnvelopeFigure;
use robodiag_report::timeline::{MAX_TIMELINE_POINTS, TimelineFigure, TimelinePoint};

use super::dsp::wpt::read_signal;

/// The figures `robodiag plot` draws.
#[derive(Debug, Subcommand)]
pub enum PlotCommand {
    /// The squared envelope spectrum of a signal (the physics stage on the whole signal as one window)
    /// with the bearing's defect frequencies marked and the detections circled.
    Envelope(EnvelopeArgs),
    /// The amplitude spectrum of a signal (dB).
    Spectrum(SpectrumArgs),
    /// The verdict timeline of one sensor from a verdict file (`robodiag replay --out V.jsonl`).
    Timeline(TimelineArgs),
}

/// Arguments of `robodiag plot envelope`.
#[derive(Debug, Args)]
pub struct EnvelopeArgs {
    /// Input signal (.npy, 1-D; f32 or f64).
    #[arg(long)]
    pub input: PathBuf,
    /// Sample rate in Hz.
    #[arg(long)]
    pub sample_rate: f64,
    /// Shaft speed in rpm (taken as exact).
    #[arg(long)]
    pub rpm: f64,
    /// The bearing: `skf6205` (CWRU's drive end), or `BALLS,BALL_DIAMETER,PITCH_DIAMETER,CONTACT_ANGLE_DEG`.
    #[arg(long, default_value = "skf6205")]
    pub bearing: String,
    /// The figure (.svg).
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `robodiag plot spectrum`.
#[derive(Debug, Args)]
pub struct SpectrumArgs {
    /// Input signal (.npy, 1-D; f32 or f64).
    #[arg(long)]
    pub input: PathBuf,
    /// Sample rate in Hz.
    #[arg(long, default_value_t = 1.0)]
    pub sample_rate: f64,
    /// The figure (.svg).
    #[arg(long)]
    pub out: PathBuf,
}

/// Arguments of `robodiag plot timeline`.
#[derive(Debug, Args)]
pub struct TimelineArgs {
    /// Verdict JSON lines (`robodiag replay --out V.jsonl`).
    #[arg(long)]
    pub verdicts: PathBuf,
    /// The sensor (default: the first in the file).
    #[arg(long)]
    pub sensor: Option<String>,
    /// The figure (.svg).
    #[arg(long)]
    pub out: PathBuf,
}

/// Refuses an output that is not `.svg` (a `.png` with the reason), or that may not be written.
///
/// # Errors
///
/// The message naming the output.
pub fn check_svg_output(out: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    match out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("svg") => {}
        Some("png") => bail!(
            "{}: PNG is not supported: robodiag draws its figures with plotters' SVG backend only (its bitmap backend needs a font file for the text, which robodiag does not ship); write .svg, which any browser shows (`chromium --headless --screenshot` makes a PNG of it)",
            out.display()
        ),
        _ => bail!("{}: expected a .svg output", out.display()),
    }
    crate::output::check_output(out, inputs)
}

/// Writes `svg` to `out`.
fn write_svg(out: &Path, svg: &str) -> anyhow::Result<()> {
    std::fs::write(out, svg).with_context(|| format!("{}: cannot write", out.display()))
}

/// Parses `--bearing`.
fn bearing(text: &str) -> anyhow::Result<BearingGeometry> {
    if text.eq_ignore_ascii_case("skf6205") {
        return Ok(BearingGeometry::SKF_6205);
    }
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [n, d, p, a] = parts.as_slice() else {
        bail!(
            "--bearing {text:?}: expected skf6205 or BALLS,BALL_DIAMETER,PITCH_DIAMETER,CONTACT_ANGLE_DEG"
        );
    };
    let num = |s: &str, what: &str| -> anyhow::Result<f64> {
        s.parse()
            .with_context(|| format!("--bearing {text:?}: {what} {s:?} is not a number"))
    };
    let balls: u32 = n
        .parse()
        .with_context(|| format!("--bearing {text:?}: BALLS {n:?} is not a whole number"))?;
    BearingGeometry::new(
        balls,
        num(d, "BALL_DIAMETER")?,
        num(p, "PITCH_DIAMETER")?,
        num(a, "CONTACT_ANGLE_DEG")?,
    )
    .with_context(|| format!("--bearing {text:?}"))
}

/// Most samples a plotted signal may have (the envelope analysis plans one FFT of its length).
const MAX_PLOT_SAMPLES: usize = 1 << 22;

fn signal(path: &Path) -> anyhow::Result<Vec<f64>> {
    let x = read_signal(path)?.to_f64();
    if x.len() > MAX_PLOT_SAMPLES {
        bail!(
            "{}: {} samples; at most {MAX_PLOT_SAMPLES} are plotted (cut the signal first)",
            path.display(),
            x.len()
        );
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        bail!("{}: sample {i} is NaN or infinite", path.display());
    }
    Ok(x)
}

fn rate(fs: f64) -> anyhow::Result<f64> {
    if !(fs.is_finite() && fs > 0.0) {
        bail!("--sample-rate {fs}: expected a positive, finite rate in Hz");
    }
    Ok(fs)
}

/// Runs `robodiag plot`.
///
/// # Errors
///
/// Bad input, a non-SVG output, a failing write.
pub fn run(cmd: PlotCommand) -> anyhow::Result<()> {
    match cmd {
        PlotCommand::Envelope(a) => {
            check_svg_output(&a.out, &[&a.input])?;
            let fs = rate(a.sample_rate)?;
            if !(a.rpm.is_finite() && a.rpm > 0.0) {
                bail!("--rpm {}: expected a positive, finite speed", a.rpm);
            }
            let g = bearing(&a.bearing)?;
            let x = signal(&a.input)?;
            let name = a.input.display().to_string();
            let mut opts = PhysicsOptions::default();
            // The engine's demodulation range starts at 1 kHz (bearing resonances); lower for slow rates.
            opts.kurtogram.band_lo_hz = 1000.0_f64.min(fs / 8.0);
            let plan = PhysicsPlan::new(opts, x.len(), fs).with_context(|| name.clone())?;
            let (mut scratch, mut result) = (plan.make_scratch(), plan.make_result());
            plan.process(&x, a.rpm / 60.0, &g, &mut scratch, &mut result)
                .with_context(|| name.clone())?;
            let thresholds =
                robodiag_physics::calibration::Calibration::white_noise_default().thresholds_db;
            let fig = EnvelopeFigure::for_window(
                format!("{name}: squared envelope spectrum at {} rpm", a.rpm),
                &plan,
                &x,
                &g,
                &result,
                thresholds,
            )
            .with_context(|| name.clone())?;
            write_svg(&a.out, &fig.to_svg()?)?;
            crate::outln!("{}", fig.caption())
        }
        PlotCommand::Spectrum(a) => {
            check_svg_output(&a.out, &[&a.input])?;
            let fs = rate(a.sample_rate)?;
            let x = signal(&a.input)?;
            let db = amplitude_spectrum_db(&x);
            let fig = LineFigure::uniform(
                format!("{}: amplitude spectrum", a.input.display()),
                "frequency (Hz)",
                "amplitude (dB)",
                0.0,
                fs / x.len() as f64,
                &db,
            );
            write_svg(&a.out, &fig.to_svg()?)
        }
        PlotCommand::Timeline(a) => {
            check_svg_output(&a.out, &[&a.verdicts])?;
            let fig = timeline_from_jsonl(&a.verdicts, a.sensor.as_deref())?;
            write_svg(&a.out, &fig.to_svg()?)
        }
    }
}

/// `20 log10` of the single-sided amplitude spectrum of `x` (mean removed), `n / 2 + 1` bins.
pub fn amplitude_spectrum_db(x: &[f64]) -> Vec<f64> {
    use rustfft::num_complex::Complex;
    let n = x.len();
    let mean = x.iter().sum::<f64>() / n.max(1) as f64;
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v - mean, 0.0)).collect();
    rustfft::FftPlanner::new()
        .plan_fft_forward(n)
        .process(&mut buf);
    buf[..n / 2 + 1]
        .iter()
        .map(|c| 20.0 * (2.0 * c.norm() / n as f64 + 1e-12).log10())
        .collect()
}

/// Most bytes of a verdict file read for a timeline.
const MAX_VERDICT_FILE: u64 = 1 << 30;

/// One sensor's timeline from verdict JSON lines.
fn timeline_from_jsonl(path: &Path, sensor: Option<&str>) -> anyhow::Result<TimelineFigure> {
    let text = crate::output::read_text(path, MAX_VERDICT_FILE)?;
    let mut fig = TimelineFigure {
        title: String::new(),
        classes: Vec::new(),
        components: Vec::new(),
        points: Vec::new(),
        stride: 1,
    };
    let intern = |names: &mut Vec<String>, n: &str| match names.iter().position(|x| x == n) {
        Some(i) => i,
        None => {
            names.push(n.to_owned());
            names.len() - 1
        }
    };
    let mut chosen: Option<String> = sensor.map(str::to_owned);
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let v: serde_json::Value = serde_json::from_str(line)
            .with_context(|| format!("{}:{}: not a verdict JSON line", path.display(), i + 1))?;
        let name = v["sensor"].as_str().unwrap_or("");
        match &chosen {
            None => chosen = Some(name.to_owned()),
            Some(c) if c != name => continue,
            Some(_) => {}
        }
        let Some(t_ns) = v["t_end_ns"].as_u64() else {
            bail!("{}:{}: no t_end_ns", path.display(), i + 1);
        };
        let class = v["class"]
            .as_str()
            .filter(|c| *c != "undecided")
            .map(|c| intern(&mut fig.classes, c));
        let label = v["label"].as_str().map(|c| intern(&mut fig.classes, c));
        let component = v["component"]
            .as_str()
            .filter(|c| *c != "undecided")
            .map(|c| intern(&mut fig.components, c));
        let alarm = match v["alarm"].as_str() {
            Some("warn") => AlarmLevel::Warn,
            Some("error") => AlarmLevel::Error,
            Some("stale") => AlarmLevel::Stale,
            _ => AlarmLevel::Ok,
        };
        fig.points.push(TimelinePoint {
            t_s: t_ns as f64 / 1e9,
            class,
            label,
            component,
            label_component: None,
            belief: v["belief"].as_f64().unwrap_or(0.0),
            conflict: v["conflict"].as_f64().unwrap_or(0.0),
            alarm,
        });
    }
    let Some(name) = chosen else {
        bail!("{}: no verdict in the file", path.display());
    };
    if fig.points.is_empty() {
        bail!("{}: no verdict of sensor {name:?}", path.display());
    }
    fig.title = name;
    Ok(fig.thinned(MAX_TIMELINE_POINTS))
}
