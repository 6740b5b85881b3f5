//! `robodiag dsp wpt`: the wavelet packet transform of a 1-D signal, one row per level-L node.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use robodiag_dsp::Real;
use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::wpt::{Mode, Order, WptPlan};

use robodiag_io::npy::{NpyArray, NpyData};

/// Arguments of `robodiag dsp wpt`.
#[derive(Debug, clap::Args)]
pub struct WptArgs {
    /// Input signal (.npy, 1-D or a single row; f32 or f64).
    #[arg(long)]
    pub input: PathBuf,
    /// Wavelet: db1–db10, sym2–sym10, coif1–coif5.
    #[arg(long, default_value = "db4")]
    pub wavelet: String,
    /// Decomposition level (1–8, limited by the signal length).
    #[arg(long, default_value_t = 3)]
    pub level: usize,
    /// Extension mode: symmetric, periodization, zero, constant, reflect, periodic.
    #[arg(long, default_value = "symmetric")]
    pub mode: String,
    /// Row order: natural or freq.
    #[arg(long, default_value = "natural")]
    pub order: String,
    /// Write each node reconstructed alone to the input length instead of its coefficients.
    #[arg(long)]
    pub reconstruct: bool,
    /// Output .npy: shape (2^level, node length) or (2^level, n) with --reconstruct; f64 for f64 input.
    #[arg(long)]
    pub out: PathBuf,
}

/// Reads a 1-D signal (or a 1-row 2-D array) from `path`.
pub(crate) fn read_signal(path: &Path) -> anyhow::Result<NpyData> {
    let a = NpyArray::read_1d_or_2d(path)?;
    let (rows, cols) = a.rows_cols().with_context(|| path.display().to_string())?;
    if a.shape.len() == 2 && rows != 1 {
        bail!(
            "{}: expected a 1-D signal (or one row), got shape {:?}",
            path.display(),
            a.shape
        );
    }
    if cols == 0 {
        bail!(
            "{}: the signal is empty; expected at least one sample",
            path.display()
        );
    }
    Ok(a.data)
}

fn transform<T: Real>(
    x: &[T],
    plan: &WptPlan<T>,
    order: Order,
    reconstruct: bool,
) -> Result<(Vec<T>, usize), robodiag_dsp::wpt::WptError> {
    let coeffs = plan.decompose(x)?;
    let mut scratch = vec![T::ZERO; plan.scratch_len()];
    let (rows, width) = if reconstruct {
        let mut rows = vec![T::ZERO; plan.nodes() * x.len()];
        plan.process_reconstruct_nodes(&coeffs, &mut rows, &mut scratch)?;
        (rows, x.len())
    } else {
        (coeffs, plan.node_len())
    };
    let mut out = Vec::with_capacity(rows.len());
    for i in plan.node_order(order) {
        out.extend_from_slice(&rows[i * width..(i + 1) * width]);
    }
    Ok((out, width))
}

/// Runs `robodiag dsp wpt`.
///
/// # Errors
///
/// Unreadable or bad input, invalid options, a failing write.
pub fn run(args: WptArgs) -> anyhow::Result<()> {
    super::check_level("--level", args.level)?;
    crate::output::check_output(&args.out, &[&args.input])?;
    let data = read_signal(&args.input)?;
    let wavelet = Wavelet::from_name(&args.wavelet).context("--wavelet")?;
    let mode: Mode = args.mode.parse().context("--mode")?;
    let order: Order = args.order.parse().context("--order")?;
    let n = data.len();
    let input = args.input.display().to_string();
    let nodes = 1usize << args.level.min(16);
    let (data, width) = match data {
        NpyData::F64(x) => {
            let plan = WptPlan::<f64>::new(&wavelet, n, args.level, mode)
                .with_context(|| input.clone())?;
            let (v, w) =
                transform(&x, &plan, order, args.reconstruct).with_context(|| input.clone())?;
            (NpyData::F64(v), w)
        }
        NpyData::F32(x) => {
            let plan = WptPlan::<f32>::new(&wavelet, n, args.level, mode)
                .with_context(|| input.clone())?;
            let (v, w) =
                transform(&x, &plan, order, args.reconstruct).with_context(|| input.clone())?;
            (NpyData::F32(v), w)
        }
    };
    NpyArray {
        shape: vec![nodes, width],
        data,
    }
    .write(&args.out)?;
    Ok(())
}
