//! `robodiag fuse`: combine mass functions given as JSON and print the fused result.
//!
//! Input (exactly this shape; any other key is an error):
//!
//! ```json
//! {"frame": ["A", "B", "C"],
//!  "evidences": [{"A": 0.5, "B": 0.2, "C": 0.3}, {"B": 0.9, "C": 0.1}, {"A": 0.55, "A,C": 0.35, "B": 0.1}]}
//! ```
//!
//! A compound focal element is its hypotheses joined by commas; `*` is Θ. Output, one JSON object:
//! `{"rule": "improved", "masses": {"A": …, "A,C": …}, "conflict": K, "weights": [...] | null,
//! "evidences": n, "decision": "A" | null}`. `conflict` is the evidence conflict (the largest pairwise
//! Dempster K; see `robodiag_fusion::combine`), `weights` the credibility weights of the averaging rules.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::Args;
use robodiag_fusion::{
    AutoCombiner, CombineError, CombineLimits, Decision, DecisionCriterion, DecisionOptions, Frame,
    MassFunction, Rule, combine, decide,
};
use serde_json::{Map, Value};

/// Arguments of `robodiag fuse`.
#[derive(Debug, Args)]
pub struct FuseArgs {
    /// The combination rule: dempster, yager, murphy, deng, improved, pcr5 (two evidences) or voting.
    #[arg(long, default_value = "dempster", conflicts_with = "auto")]
    pub rule: Rule,
    /// Pick the rule by conflict instead: Dempster below THRESHOLD, improved at or above it.
    #[arg(long, value_name = "THRESHOLD")]
    pub auto: Option<f64>,
    /// Decide only if the best class's belief (or pignistic probability) is at least this.
    #[arg(long, default_value_t = 0.0)]
    pub min_belief: f64,
    /// Decide only if the mass on Θ is at most this.
    #[arg(long, default_value_t = 1.0)]
    pub max_uncertainty: f64,
    /// Decide only if the best class leads the runner-up by at least this (a tie never decides).
    #[arg(long, default_value_t = 0.0)]
    pub min_margin: f64,
    /// Rank classes by pignistic probability instead of belief.
    #[arg(long)]
    pub pignistic: bool,
    /// The JSON file with the frame and the evidences.
    pub file: PathBuf,
}

/// The parsed input.
struct FuseInput {
    frame: Frame,
    evidences: Vec<MassFunction>,
}

fn parse_input(path: &Path, text: &str) -> anyhow::Result<FuseInput> {
    let shown = path.display();
    let value: Value =
        serde_json::from_str(text).with_context(|| format!("{shown}: malformed JSON"))?;
    let Value::Object(top) = value else {
        bail!("{shown}: expected a JSON object with \"frame\" and \"evidences\"");
    };
    if let Some(key) = top.keys().find(|k| *k != "frame" && *k != "evidences") {
        bail!("{shown}: unexpected key {key:?}; expected only \"frame\" and \"evidences\"");
    }
    let Some(Value::Array(names)) = top.get("frame") else {
        bail!("{shown}: \"frame\" must be an array of hypothesis names");
    };
    let mut frame_names = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let Value::String(name) = name else {
            bail!("{shown}: frame[{i}] must be a string, got {name}");
        };
        frame_names.push(name.clone());
    }
    let frame = Frame::new(frame_names).with_context(|| format!("{shown}: frame"))?;
    let Some(Value::Array(evidences)) = top.get("evidences") else {
        bail!("{shown}: \"evidences\" must be an array of objects mapping focal sets to masses");
    };
    if evidences.is_empty() {
        bail!("{shown}: \"evidences\" is empty; expected at least one");
    }
    // The limits of the combination, checked before any evidence is built.
    let limits = CombineLimits::default();
    if evidences.len() > limits.max_evidences {
        return Err(CombineError::EvidenceLimit {
            max: limits.max_evidences,
            got: evidences.len(),
        })
        .with_context(|| format!("{shown}: cannot combine"));
    }
    let mut out = Vec::with_capacity(evidences.len());
    for (i, ev) in evidences.iter().enumerate() {
        let Value::Object(entries) = ev else {
            bail!(
                "{shown}: evidences[{i}] must be an object mapping focal sets to masses, got {ev}"
            );
        };
        if entries.len() > limits.max_focal_elements {
            return Err(CombineError::FocalLimit {
                index: i,
                max: limits.max_focal_elements,
                got: entries.len(),
            })
            .with_context(|| format!("{shown}: cannot combine"));
        }
        let mut focal = Vec::with_capacity(entries.len());
        for (key, mass) in entries {
            let set = frame
                .parse_set(key)
                .with_context(|| format!("{shown}: evidences[{i}]"))?;
            let Some(mass) = mass.as_f64() else {
                bail!("{shown}: evidences[{i}][{key:?}] must be a number, got {mass}");
            };
            focal.push((set, mass));
        }
        let m = MassFunction::new(frame.len(), focal)
            .with_context(|| format!("{shown}: evidences[{i}]"))?;
        out.push(m);
    }
    Ok(FuseInput {
        frame,
        evidences: out,
    })
}

fn number(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// Runs `robodiag fuse`: prints one JSON object on stdout.
///
/// # Errors
///
/// An unreadable or malformed file, invalid evidence (masses not summing to 1, negative, unknown focal
/// names), bad thresholds, or a rule that cannot combine the input (total conflict for Dempster, pcr5
/// with other than two evidences).
pub fn run(args: FuseArgs) -> anyhow::Result<()> {
    let opts = DecisionOptions {
        criterion: if args.pignistic {
            DecisionCriterion::Pignistic
        } else {
            DecisionCriterion::Belief
        },
        min_belief: args.min_belief,
        max_uncertainty: args.max_uncertainty,
        min_margin: args.min_margin,
    };
    opts.validate().context("decision options")?;
    let text = crate::output::read_text(&args.file, robodiag_io::limits::DEFAULT_MAX_JSON_BYTES)?;
    let input = parse_input(&args.file, &text)?;
    let fused = match args.auto {
        Some(threshold) => AutoCombiner::new(threshold)
            .context("--auto")?
            .combine(&input.evidences),
        None => combine(args.rule, &input.evidences),
    }
    .with_context(|| format!("{}: cannot combine", args.file.display()))?;

    let mut masses = Map::new();
    let mut sets: Vec<_> = fused.mass.focal_elements().to_vec();
    sets.sort_by_key(|(s, _)| (s.len(), s.bits()));
    for (set, m) in sets {
        masses.insert(input.frame.format_set(set), number(m));
    }
    let decision = match decide(&fused.mass, &opts) {
        Decision::Class { class, .. } => Value::String(input.frame.names()[class].clone()),
        Decision::Undecided { .. } => Value::Null,
    };
    let weights = fused.weights.as_ref().map_or(Value::Null, |w| {
        Value::Array(w.iter().copied().map(number).collect())
    });
    let mut out = Map::new();
    out.insert("rule".into(), Value::String(fused.rule.name().into()));
    out.insert("masses".into(), Value::Object(masses));
    out.insert("conflict".into(), number(fused.conflict));
    out.insert("weights".into(), weights);
    out.insert("evidences".into(), Value::from(input.evidences.len()));
    out.insert("decision".into(), decision);
    crate::outln!("{}", Value::Object(out))?;
    Ok(())
}
