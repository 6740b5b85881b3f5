//! `robodiag model inspect|predict`: show a model bundle; predict class probabilities for a feature file.
//!
//! `predict` reads `F.npy` (rows × n_features, f32 or f64) and its sidecar `F.json` (written by `robodiag
//! features`), refuses features whose `pipeline.hash` differs from the bundle's, and writes:
//!
//! - `P.npy`: float64, `rows × n_classes`, the bundle's fused (confidence-weighted voting) probabilities,
//!   columns in the bundle's class order;
//! - with `--per-model`, `P.per_model.npy`: float64, `rows × n_models × n_classes`, each model's
//!   probabilities (models in the bundle's order);
//! - when the bundle has a healthy baseline, `P.baseline.npy`: float64, `rows`, each row's distance to it
//!   (`robodiag_models::baseline`);
//! - `P.json`: `{"format": "robodiag-predictions", "version": 1, "bundle", "features", "classes",
//!   "models": [names], "fused": "P.npy", "per_model": "P.per_model.npy" | null,
//!   "baseline": {"file": "P.baseline.npy", "class", "threshold"} | null}`.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args, Subcommand};
use robodiag_models::{Bundle, Model};

use robodiag_io::npy::{NpyArray, NpyData};

/// `robodiag model ...`.
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Show a bundle: classes, models, pipeline, preprocessing, fusion settings, sizes.
    Inspect(InspectArgs),
    /// Predict class probabilities for a feature file.
    Predict(PredictArgs),
}

/// Arguments of `robodiag model inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// The bundle directory (holding bundle.json).
    pub dir: PathBuf,
}

/// Arguments of `robodiag model predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// The bundle directory (holding bundle.json).
    pub dir: PathBuf,
    /// Features (.npy, rows × n_features) with their sidecar (.json, same stem).
    #[arg(long)]
    pub features: PathBuf,
    /// Output .npy: rows × n_classes float64 fused probabilities.
    #[arg(long)]
    pub out: PathBuf,
    /// Also write each model's probabilities to `<out stem>.per_model.npy` (rows × models × classes).
    #[arg(long)]
    pub per_model: bool,
}

/// Runs `robodiag model ...`.
///
/// # Errors
///
/// An unreadable or invalid bundle or feature file, a pipeline or feature-count mismatch, a failing write.
pub fn run(cmd: ModelCommand) -> anyhow::Result<()> {
    match cmd {
        ModelCommand::Inspect(args) => inspect(&args),
        ModelCommand::Predict(args) => predict(&args),
    }
}

fn inspect(args: &InspectArgs) -> anyhow::Result<()> {
    let bundle = Bundle::load(&args.dir)?;
    // A pipeline spec the bundle carries is held to the spec's limits too (as the engine does when it
    // loads the bundle), so one asking for gigabytes is refused here, not at the first sample. A
    // `pipeline.spec` that is not a spec at all (test fixtures) is described as it is.
    if let Ok(spec) = serde_json::from_value::<robodiag_features::spec::PipelineSpec>(
        bundle.pipeline().spec.clone(),
    ) {
        spec.validate().with_context(|| {
            format!(
                "{}: `pipeline.spec`",
                args.dir.join("bundle.json").display()
            )
        })?;
    }
    crate::out!("{}", describe(&bundle))?;
    Ok(())
}

/// The text `robodiag model inspect` prints.
pub fn describe(bundle: &Bundle) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let p = bundle.pipeline();
    let _ = writeln!(s, "bundle     {}", bundle.dir().display());
    let _ = writeln!(s, "pipeline   {} (hash {})", p.name, p.hash);
    let _ = writeln!(s, "features   {}", bundle.n_features());
    let _ = writeln!(
        s,
        "classes    {}: {}",
        bundle.n_classes(),
        bundle.classes().join(", ")
    );
    let pre = bundle.preprocessing();
    let scaler = match pre.scaler() {
        None => "none",
        Some(robodiag_models::preprocess::Scaler::MinMax { .. }) => "min-max",
        Some(robodiag_models::preprocess::Scaler::ZScore { .. }) => "z-score",
    };
    let pca = pre.pca().map_or_else(
        || "none".to_owned(),
        |p| format!("{} components", p.n_components()),
    );
    let _ = writeln!(
        s,
        "preprocess scaler {scaler}, PCA {pca} -> {} model inputs",
        pre.n_out()
    );
    let _ = writeln!(s, "models     {}", bundle.n_models());
    for m in bundle.models() {
        let shape = match &m.model {
            Model::Dbn(d) => {
                let w: Vec<String> = d.widths().iter().map(usize::to_string).collect();
                format!("layers {}, {} parameters", w.join("-"), d.n_parameters())
            }
            Model::Forest(f) => {
                let st = f.tree_stats();
                let nodes: usize = st.iter().map(|t| t.nodes).sum();
                let leaves: usize = st.iter().map(|t| t.leaves).sum();
                let depth = st.iter().map(|t| t.depth).max().unwrap_or(0);
                format!(
                    "{} trees, {nodes} nodes, {leaves} leaves, max depth {depth}, {} KiB in memory",
                    f.n_trees(),
                    f.layout_bytes().div_ceil(1024)
                )
            }
        };
        let _ = writeln!(
            s,
            "  {:<16} {:<13} reliability {:.4}  {} ({} bytes): {shape}",
            m.name,
            m.kind.name(),
            m.reliability,
            m.file,
            m.file_bytes
        );
    }
    let f = bundle.fusion();
    let _ = writeln!(
        s,
        "fusion     rule {}, conflict threshold {}, temporal window {}, min belief {}, max uncertainty {}, min margin {}",
        f.rule.name(),
        f.conflict_threshold,
        f.temporal_window,
        f.min_belief,
        f.max_uncertainty,
        f.min_margin
    );
    match bundle.baseline() {
        None => {
            let _ = writeln!(s, "baseline   none");
        }
        Some(b) => {
            let _ = writeln!(
                s,
                "baseline   healthy class {:?}: a verdict of it needs Mahalanobis distance <= {:.3} to the healthy training windows",
                bundle.classes()[b.class()],
                b.threshold()
            );
        }
    }
    s
}

/// The sidecar path of a features file: same stem, `.json`.
fn sidecar_of(features: &Path) -> PathBuf {
    features.with_extension("json")
}

/// Reads `pipeline.hash` from a features sidecar.
fn sidecar_hash(path: &Path) -> anyhow::Result<String> {
    let text = crate::output::read_text(path, robodiag_io::limits::DEFAULT_MAX_JSON_BYTES)
        .with_context(|| {
            format!(
                "{}: cannot read the features sidecar (needed to check the pipeline)",
                path.display()
            )
        })?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{}: invalid JSON", path.display()))?;
    match value.pointer("/pipeline/hash") {
        Some(serde_json::Value::String(h)) => Ok(h.clone()),
        Some(_) => bail!("{}: `pipeline.hash` is not a string", path.display()),
        None => bail!("{}: `pipeline.hash` is missing", path.display()),
    }
}

fn predict(args: &PredictArgs) -> anyhow::Result<()> {
    let side = sidecar_of(&args.features);
    let bundle_json = args.dir.join("bundle.json");
    let inputs = [
        args.features.as_path(),
        side.as_path(),
        bundle_json.as_path(),
    ];
    crate::output::check_output(&args.out, &inputs)?;
    crate::output::check_output(&args.out.with_extension("json"), &inputs)?;
    if args.per_model {
        crate::output::check_output(&per_model_path(&args.out), &inputs)?;
    }
    crate::output::check_not_in_bundle(&args.out)?;
    let bundle = Bundle::load(&args.dir)?;
    let hash = sidecar_hash(&side)?;
    if bundle.check_pipeline(&hash).is_err() {
        bail!(
            "{}: `pipeline.hash` is {hash}, but the bundle {} has `pipeline.hash` {}: these features come from another pipeline",
            side.display(),
            args.dir.join("bundle.json").display(),
            bundle.pipeline().hash
        );
    }
    let x = NpyArray::read_1d_or_2d(&args.features)?;
    let (rows, cols) = x.rows_cols()?;
    if cols != bundle.n_features() {
        bail!(
            "{}: rows have {cols} features, but the bundle {} has `n_features` {}",
            args.features.display(),
            args.dir.join("bundle.json").display(),
            bundle.n_features()
        );
    }
    let features = x.data.to_f64();
    let (k, m) = (bundle.n_classes(), bundle.n_models());
    let mut scratch = vec![0.0; bundle.predict_scratch_len()];
    let mut per_model = vec![0.0; rows * m * k];
    let mut fused = vec![0.0; rows * k];
    bundle
        .predict_models_batch_into(&features, &mut scratch, &mut per_model, &mut fused)
        .map_err(|e| match e {
            robodiag_models::PredictError::NotFinite { index, value } => anyhow::anyhow!(
                "{}: row {} column {} is {value}, expected a finite number",
                args.features.display(),
                index / cols.max(1),
                index % cols.max(1)
            ),
            e => anyhow::anyhow!("{}: {e}", args.features.display()),
        })?;
    NpyArray {
        shape: vec![rows, k],
        data: NpyData::F64(fused),
    }
    .write(&args.out)?;
    let per_model_path = args.per_model.then(|| per_model_path(&args.out));
    if let Some(path) = &per_model_path {
        NpyArray {
            shape: vec![rows, m, k],
            data: NpyData::F64(per_model),
        }
        .write(path)?;
    }
    let file_name = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    let baseline = match bundle.baseline() {
        None => serde_json::Value::Null,
        Some(b) => {
            let mut scratch = vec![0.0; b.scratch_len()];
            let distances: Vec<f64> = features
                .chunks_exact(cols.max(1))
                .map(|row| b.distance(row, &mut scratch))
                .collect();
            let path = sibling(&args.out, "baseline");
            NpyArray {
                shape: vec![rows],
                data: NpyData::F64(distances),
            }
            .write(&path)?;
            serde_json::json!({
                "file": file_name(&path),
                "class": bundle.classes()[b.class()],
                "threshold": b.threshold(),
            })
        }
    };
    let meta = serde_json::json!({
        "format": "robodiag-predictions",
        "version": 1,
        "bundle": args.dir,
        "features": args.features,
        "classes": bundle.classes(),
        "models": bundle.models().iter().map(|m| m.name.as_str()).collect::<Vec<_>>(),
        "fused": file_name(&args.out),
        "per_model": per_model_path.as_deref().and_then(file_name),
        "baseline": baseline,
    });
    let meta_path = args.out.with_extension("json");
    std::fs::write(&meta_path, serde_json::to_string_pretty(&meta)? + "\n")
        .with_context(|| format!("{}: cannot write", meta_path.display()))?;
    tracing::info!("{rows} rows x {k} classes -> {}", args.out.display());
    Ok(())
}

/// `P.npy` → `P.per_model.npy`.
fn per_model_path(out: &Path) -> PathBuf {
    sibling(out, "per_model")
}

/// `P.npy` → `P.<what>.npy`.
fn sibling(out: &Path, what: &str) -> PathBuf {
    let stem = out.file_stem().map_or_else(
        || "predictions".into(),
        |s| s.to_string_lossy().into_owned(),
    );
    out.with_file_name(format!("{stem}.{what}.npy"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[test]
    fn parses_predict_args() {
        let cli = crate::cli::Cli::try_parse_from([
            "robodiag",
            "model",
            "predict",
            "m",
            "--features",
            "F.npy",
            "--out",
            "P.npy",
            "--per-model",
        ])
        .unwrap();
        match cli.command {
            crate::cli::Command::Model(ModelCommand::Predict(a)) => {
                assert!(a.per_model);
                assert_eq!(a.features, PathBuf::from("F.npy"));
            }
            other => panic!("parsed as {other:?}"),
        }
        assert_eq!(
            per_model_path(Path::new("x/P.npy")),
            PathBuf::from("x/P.per_model.npy")
        );
    }
}
