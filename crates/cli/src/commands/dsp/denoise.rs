//! `robodiag dsp denoise`: wavelet (packet) threshold denoising of a 1-D signal.

use std::path::PathBuf;

use anyhow::{Context, bail};
use robodiag_dsp::basis::Cost;
use robodiag_dsp::denoise::{
    DenoiseBasis, DenoiseOptions, DenoisePlan, NoiseEstimate, ThresholdRule, Thresholding,
};
use robodiag_dsp::metrics::{rmse, snr_db};

use super::wpt::read_signal;
use robodiag_io::npy::{NpyArray, NpyData};

/// Arguments of `robodiag dsp denoise`.
#[derive(Debug, clap::Args)]
pub struct DenoiseArgs {
    /// Input signal (.npy, 1-D; f32 or f64).
    #[arg(long)]
    pub input: PathBuf,
    /// Wavelet: db1–db10, sym2–sym10, coif1–coif5.
    #[arg(long, default_value = "db4")]
    pub wavelet: String,
    /// Decomposition level.
    #[arg(long, default_value_t = 3)]
    pub level: usize,
    /// Extension mode.
    #[arg(long, default_value = "symmetric")]
    pub mode: String,
    /// Basis: dwt, level (all level-L packet nodes), best-shannon, best-log-energy.
    #[arg(long, default_value = "level")]
    pub basis: String,
    /// Threshold rule: universal, sure, minimax.
    #[arg(long, default_value = "universal")]
    pub rule: String,
    /// soft or hard.
    #[arg(long, default_value = "soft")]
    pub thresholding: String,
    /// Noise estimate: finest (one σ from the level-1 detail) or per-node (level-dependent).
    #[arg(long, default_value = "finest")]
    pub noise: String,
    /// Clean reference (.npy, same length): print SNR and RMSE before and after.
    #[arg(long)]
    pub clean: Option<PathBuf>,
    /// Output .npy (same length and dtype as the input).
    #[arg(long)]
    pub out: PathBuf,
}

fn options(a: &DenoiseArgs) -> anyhow::Result<DenoiseOptions> {
    let basis = match a.basis.as_str() {
        "dwt" => DenoiseBasis::Dwt,
        "level" => DenoiseBasis::FullLevel,
        "best-shannon" => DenoiseBasis::Best(Cost::Shannon),
        "best-log-energy" => DenoiseBasis::Best(Cost::LogEnergy),
        other => bail!("--basis {other:?}: expected dwt, level, best-shannon or best-log-energy"),
    };
    let rule = match a.rule.as_str() {
        "universal" => ThresholdRule::Universal,
        "sure" => ThresholdRule::Sure,
        "minimax" => ThresholdRule::Minimax,
        other => bail!("--rule {other:?}: expected universal, sure or minimax"),
    };
    let thresholding = match a.thresholding.as_str() {
        "soft" => Thresholding::Soft,
        "hard" => Thresholding::Hard,
        other => bail!("--thresholding {other:?}: expected soft or hard"),
    };
    let noise = match a.noise.as_str() {
        "finest" => NoiseEstimate::FinestDetail,
        "per-node" => NoiseEstimate::PerNode,
        other => bail!("--noise {other:?}: expected finest or per-node"),
    };
    Ok(DenoiseOptions {
        wavelet: a.wavelet.clone(),
        level: a.level,
        mode: a.mode.parse().context("--mode")?,
        basis,
        rule,
        thresholding,
        noise,
    })
}

/// Runs `robodiag dsp denoise`.
///
/// # Errors
///
/// Unreadable or bad input, invalid options, a failing write.
pub fn run(args: DenoiseArgs) -> anyhow::Result<()> {
    super::check_level("--level", args.level)?;
    let mut inputs = vec![args.input.as_path()];
    inputs.extend(args.clean.as_deref());
    crate::output::check_output(&args.out, &inputs)?;
    let opts = options(&args)?;
    let data = read_signal(&args.input)?;
    let input = args.input.display().to_string();
    let n = data.len();
    let x64 = data.to_f64();
    let mut plan = DenoisePlan::<f64>::new(n, &opts).with_context(|| input.clone())?;
    let mut out = vec![0.0; n];
    let mut scratch = vec![0.0; plan.scratch_len()];
    plan.process_denoise(&x64, &mut out, &mut scratch)
        .with_context(|| input.clone())?;
    if let Some(clean) = &args.clean {
        let c = read_signal(clean)?.to_f64();
        if c.len() != n {
            bail!(
                "{}: clean reference has {} samples; expected {n} (the input's length)",
                clean.display(),
                c.len()
            );
        }
        crate::outln!(
            "input:    SNR {:.3} dB, RMSE {:.6}",
            snr_db(&c, &x64)?,
            rmse(&c, &x64)?
        )?;
        crate::outln!(
            "denoised: SNR {:.3} dB, RMSE {:.6}",
            snr_db(&c, &out)?,
            rmse(&c, &out)?
        )?;
    }
    crate::outln!("sigma (finest detail): {:.6}", plan.last_sigma())?;
    let data = if data.is_f64() {
        NpyData::F64(out)
    } else {
        #[allow(clippy::cast_possible_truncation)]
        NpyData::F32(out.iter().map(|&v| v as f32).collect())
    };
    NpyArray {
        shape: vec![n],
        data,
    }
    .write(&args.out)?;
    Ok(())
}
