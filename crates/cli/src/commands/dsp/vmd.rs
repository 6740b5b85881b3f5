//! `robodiag dsp vmd`: variational mode decomposition of a 1-D signal into `K` modes.
//!
//! Writes the modes as a `K × N` array (one row per mode, rising centre frequency; f64 for f64 input,
//! f32 for f32) and a JSON sidecar beside it (`MODES.npy` → `MODES.json`) with the centre frequencies
//! (Hz when `--fs` is given, else cycles per sample), the iteration count, the converged flag and the
//! options used. The defaults are vmdpy's usual call (`tau = 0`, no DC mode, uniform init, `tol = 1e-7`,
//! at most 499 sweeps); `--paper` runs the algorithm as the paper writes it.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use robodiag_dsp::vmd::{VmdFloat, VmdInit, VmdOptions, VmdOutput, VmdPlan, VmdVariant};
use serde_json::json;

use robodiag_features::spec::{
    DEFAULT_MAX_VMD_ITERATIONS, DEFAULT_MAX_VMD_MODES, DEFAULT_MAX_VMD_WORK,
};
use robodiag_io::npy::{NpyArray, NpyData};

/// Arguments of `robodiag dsp vmd`.
#[derive(Debug, clap::Args)]
pub struct VmdArgs {
    /// Input signal (.npy, 1-D; f32 or f64).
    #[arg(long)]
    pub input: PathBuf,
    /// Number of modes K (at least 1).
    #[arg(long, default_value_t = 8)]
    pub k: usize,
    /// Bandwidth penalty alpha (finite, > 0).
    #[arg(long, default_value_t = 2000.0, allow_negative_numbers = true)]
    pub alpha: f64,
    /// Dual-ascent step tau (finite, >= 0; 0 = noise slack).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub tau: f64,
    /// Initial centre frequencies: zero, uniform, random (with --seed), or F1,F2,.. (one per mode;
    /// in Hz when --fs is given, else cycles per sample).
    #[arg(long, default_value = "uniform")]
    pub init: String,
    /// Seed of --init random.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Convergence tolerance (absolute for the reference mode, relative with --paper).
    #[arg(long, default_value_t = 1e-7)]
    pub tol: f64,
    /// Maximum ADMM sweeps [default: 499, vmdpy's cap; 500 with --paper].
    #[arg(long)]
    pub max_iter: Option<usize>,
    /// Sample rate in Hz: centre frequencies (and --init values) in Hz.
    #[arg(long, allow_negative_numbers = true)]
    pub fs: Option<f64>,
    /// Keep the first mode at DC.
    #[arg(long)]
    pub dc: bool,
    /// The paper's algorithm instead of the vmdpy-compatible one.
    #[arg(long)]
    pub paper: bool,
    /// Output .npy: K × N modes; the sidecar goes to the same path with extension .json.
    #[arg(long)]
    pub out: PathBuf,
}

/// Parses `--init` (given frequencies divided by `fs` when present).
fn parse_init(s: &str, seed: u64, fs: Option<f64>) -> anyhow::Result<VmdInit> {
    Ok(match s.trim() {
        "zero" | "0" => VmdInit::Zero,
        "uniform" | "1" => VmdInit::Uniform,
        "random" | "2" => VmdInit::Random { seed },
        list => {
            let mut v = Vec::new();
            for (i, f) in list.split(',').enumerate() {
                let x: f64 = f.trim().parse().map_err(|_| {
                    anyhow::anyhow!(
                        "--init: expected zero, uniform, random or comma-separated frequencies, \
                         item #{i} is {f:?}"
                    )
                })?;
                v.push(fs.map_or(x, |fs| x / fs));
            }
            VmdInit::Given(v)
        }
    })
}

/// Checks `--fs`.
fn check_fs(fs: Option<f64>) -> anyhow::Result<()> {
    if let Some(fs) = fs
        && !(fs.is_finite() && fs > 0.0)
    {
        bail!(
            "--fs: the sample rate must be finite and greater than 0 Hz, got {}",
            crate::output::compact(fs)
        );
    }
    Ok(())
}

/// Reads a strictly 1-D signal.
fn read_1d(path: &Path) -> anyhow::Result<NpyData> {
    let a = NpyArray::read(path)?;
    if a.shape.len() != 1 {
        bail!(
            "{}: expected a 1-D signal, got shape {:?} (decompose one signal at a time)",
            path.display(),
            a.shape
        );
    }
    Ok(a.data)
}

fn decompose<T: VmdFloat>(x: &[T], opts: &VmdOptions, input: &str) -> anyhow::Result<VmdOutput<T>> {
    let plan = VmdPlan::<T>::new(x.len(), opts.clone()).with_context(|| input.to_owned())?;
    plan.decompose(x).with_context(|| input.to_owned())
}

fn sidecar<T: VmdFloat>(
    out: &VmdOutput<T>,
    opts: &VmdOptions,
    fs: Option<f64>,
) -> serde_json::Value {
    let scale = fs.unwrap_or(1.0);
    let freqs: Vec<f64> = out.center_frequencies().iter().map(|w| w * scale).collect();
    let init = match &opts.init {
        VmdInit::Zero => json!("zero"),
        VmdInit::Uniform => json!("uniform"),
        VmdInit::Random { seed } => json!({ "random": { "seed": seed } }),
        VmdInit::Given(v) => json!({ "given_cycles_per_sample": v }),
    };
    json!({
        "center_frequencies": freqs,
        "unit": if fs.is_some() { "Hz" } else { "cycles/sample" },
        "iterations": out.iterations(),
        "converged": out.converged(),
        "final_update": out.final_update(),
        "shape": [out.num_modes(), out.len()],
        "options": {
            "k": opts.k,
            "alpha": opts.alpha,
            "tau": opts.tau,
            "dc": opts.dc,
            "init": init,
            "tol": opts.tol,
            "max_iterations": opts.max_iterations,
            "variant": match opts.variant {
                VmdVariant::Paper => "paper",
                VmdVariant::Reference => "reference",
            },
            "fs": fs,
        },
    })
}

/// Runs `robodiag dsp vmd`.
///
/// # Errors
///
/// Unreadable, non-1-D, too short or non-finite input, invalid options, a failing write.
pub fn run(args: VmdArgs) -> anyhow::Result<()> {
    check_fs(args.fs)?;
    let side = args.out.with_extension("json");
    crate::output::check_output(&args.out, &[&args.input])?;
    crate::output::check_output(&side, &[&args.input, &args.out])?;
    super::at_most("--k", args.k as u64, DEFAULT_MAX_VMD_MODES as u64, "modes")?;
    if let Some(n) = args.max_iter {
        super::at_most(
            "--max-iter",
            n as u64,
            DEFAULT_MAX_VMD_ITERATIONS as u64,
            "sweeps",
        )?;
    }
    let base = if args.paper {
        VmdOptions::paper(args.k, args.alpha)
    } else {
        VmdOptions::reference(args.k, args.alpha)
    };
    let opts = VmdOptions {
        tau: args.tau,
        dc: args.dc,
        init: parse_init(&args.init, args.seed, args.fs)?,
        tol: args.tol,
        max_iterations: args.max_iter.unwrap_or(base.max_iterations),
        ..base
    };
    let data = read_1d(&args.input)?;
    let n = match &data {
        NpyData::F64(x) => x.len(),
        NpyData::F32(x) => x.len(),
    };
    super::at_most(
        "--k × signal length",
        (args.k as u64).saturating_mul(n as u64),
        DEFAULT_MAX_VMD_WORK,
        "mode samples",
    )?;
    let input = args.input.display().to_string();
    let (shape, json, data) = match data {
        NpyData::F64(x) => {
            let out = decompose(&x, &opts, &input)?;
            let json = sidecar(&out, &opts, args.fs);
            (
                vec![out.num_modes(), out.len()],
                json,
                NpyData::F64(out.modes().to_vec()),
            )
        }
        NpyData::F32(x) => {
            let out = decompose(&x, &opts, &input)?;
            let json = sidecar(&out, &opts, args.fs);
            (
                vec![out.num_modes(), out.len()],
                json,
                NpyData::F32(out.modes().to_vec()),
            )
        }
    };
    NpyArray { shape, data }.write(&args.out)?;
    let text = serde_json::to_string_pretty(&json).context("sidecar JSON")?;
    std::fs::write(&side, text + "\n").with_context(|| format!("writing {}", side.display()))?;
    Ok(())
}
