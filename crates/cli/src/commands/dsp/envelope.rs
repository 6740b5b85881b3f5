//! `robodiag dsp envelope`: envelope or envelope spectrum of a 1-D signal.

use std::path::PathBuf;

use anyhow::{Context, bail};
use robodiag_dsp::envelope::{Complex, EnvelopePlan};

use super::wpt::read_signal;
use robodiag_io::npy::{NpyArray, NpyData};

/// Arguments of `robodiag dsp envelope`.
#[derive(Debug, clap::Args)]
pub struct EnvelopeArgs {
    /// Input signal (.npy, 1-D; f32 or f64).
    #[arg(long)]
    pub input: PathBuf,
    /// Sample rate in Hz (for --band and the printed bin spacing).
    #[arg(long, default_value_t = 1.0)]
    pub sample_rate: f64,
    /// Band-pass before the envelope, `LO:HI` in Hz (an FFT-bin mask).
    #[arg(long)]
    pub band: Option<String>,
    /// What to write: `spectrum` (n/2+1 amplitudes) or `envelope` (n samples).
    #[arg(long, default_value = "spectrum")]
    pub output: String,
    /// Output .npy (f64).
    #[arg(long)]
    pub out: PathBuf,
    /// Also draw the result as an SVG figure (the spectrum over Hz, the envelope over s).
    #[arg(long, value_name = "FIG.svg")]
    pub plot: Option<PathBuf>,
}

/// Runs `robodiag dsp envelope`.
///
/// # Errors
///
/// Unreadable or bad input, invalid options, a failing write.
pub fn run(args: EnvelopeArgs) -> anyhow::Result<()> {
    crate::output::check_output(&args.out, &[&args.input])?;
    if let Some(fig) = &args.plot {
        crate::commands::plot::check_svg_output(fig, &[&args.input, &args.out])?;
    }
    let x = read_signal(&args.input)?.to_f64();
    let input = args.input.display().to_string();
    let mut plan = EnvelopePlan::new(x.len()).with_context(|| input.clone())?;
    if let Some(band) = &args.band {
        let Some((lo, hi)) = band.split_once(':') else {
            bail!("--band {band:?}: expected LO:HI in Hz, e.g. 2000:5000");
        };
        let lo: f64 = lo
            .trim()
            .parse()
            .with_context(|| format!("--band {band:?}: LO is not a number"))?;
        let hi: f64 = hi
            .trim()
            .parse()
            .with_context(|| format!("--band {band:?}: HI is not a number"))?;
        plan = plan.with_band(args.sample_rate, lo, hi).context("--band")?;
    }
    let mut scratch = vec![Complex::default(); plan.scratch_len()];
    let values = match args.output.as_str() {
        "spectrum" => {
            let mut s = vec![0.0; plan.spectrum_len()];
            plan.envelope_spectrum(&x, &mut s, &mut scratch)
                .with_context(|| input.clone())?;
            crate::outln!(
                "bin spacing: {} Hz",
                plan.bin_frequency(1, args.sample_rate)
            )?;
            s
        }
        "envelope" => {
            let mut e = vec![0.0; x.len()];
            plan.process_envelope(&x, &mut e, &mut scratch)
                .with_context(|| input.clone())?;
            e
        }
        other => bail!("--output {other:?}: expected spectrum or envelope"),
    };
    if let Some(fig) = &args.plot {
        let name = args.input.display();
        let figure = if args.output == "spectrum" {
            robodiag_report::charts::LineFigure::uniform(
                format!("{name}: envelope spectrum"),
                "frequency (Hz)",
                "amplitude",
                0.0,
                plan.bin_frequency(1, args.sample_rate),
                &values,
            )
        } else {
            robodiag_report::charts::LineFigure::uniform(
                format!("{name}: envelope"),
                "time (s)",
                "envelope",
                0.0,
                1.0 / args.sample_rate,
                &values,
            )
        };
        std::fs::write(fig, figure.to_svg()?)
            .with_context(|| format!("{}: cannot write", fig.display()))?;
    }
    NpyArray {
        shape: vec![values.len()],
        data: NpyData::F64(values),
    }
    .write(&args.out)?;
    Ok(())
}
