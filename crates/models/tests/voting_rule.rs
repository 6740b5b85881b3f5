//! The bundle's confidence-weighted vote and the fusion crate's `voting` rule agree: each model's
//! probabilities, Shafer-discounted by its reliability into evidence (as the engine does), fused by
//! `Rule::Voting` on the engine's plan (singletons + Θ), give the bundle's fused probabilities.

mod common;

use robodiag_fusion::{FusionPlan, Rule, RuleChoice, vote_probabilities};
use robodiag_models::Bundle;

#[test]
fn voting_rule_on_discounted_evidence_equals_the_bundle_vote() {
    let bundle = Bundle::load(common::data_dir().join("bundle")).unwrap();
    let exp = common::expected();
    let raw = common::matrix(&exp, "raw_rows");
    let (k, m) = (bundle.n_classes(), bundle.n_models());
    let plan = FusionPlan::singletons_and_theta(k).unwrap();
    let w = plan.width();
    let mut ws = plan.workspace(m);
    let mut scratch = vec![0.0; bundle.predict_scratch_len()];
    let mut per_model = vec![0.0; m * k];
    let (mut fused, mut direct) = (vec![0.0; k], vec![0.0; k]);
    let mut evidences = vec![0.0; m * w];
    let mut out = vec![0.0; w];
    let mut worst: f64 = 0.0;
    for row in &raw {
        bundle
            .predict_models_into(row, &mut scratch, &mut per_model, &mut fused)
            .unwrap();
        vote_probabilities(&per_model, bundle.reliabilities(), &mut direct).unwrap();
        for (a, b) in fused.iter().zip(&direct) {
            worst = worst.max((a - b).abs());
        }
        for (j, (p, ev)) in per_model
            .chunks_exact(k)
            .zip(evidences.chunks_exact_mut(w))
            .enumerate()
        {
            plan.evidence_from_probabilities(p, bundle.reliabilities()[j], ev)
                .unwrap();
        }
        let s = plan
            .process_combine(Rule::Voting, &evidences, &mut ws, &mut out)
            .unwrap();
        assert_eq!(s.rule, Rule::Voting);
        assert_eq!(out[plan.theta_index()], 0.0);
        for (c, &f) in fused.iter().enumerate() {
            worst = worst.max((out[c] - f).abs());
        }
    }
    assert!(worst < 1e-12, "worst difference {worst:e}");
}

/// `rule = "voting"` in a bundle's fusion settings parses and loads.
#[test]
fn a_bundle_may_name_the_voting_rule() {
    let dir = common::bundle_copy("voting-rule");
    let path = dir.join("bundle.json");
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    json["fusion"]["rule"] = "voting".into();
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    let bundle = Bundle::load(&dir).unwrap();
    assert_eq!(bundle.fusion().rule, RuleChoice::Fixed(Rule::Voting));
    let _ = std::fs::remove_dir_all(&dir);
}
