//! Property tests: every rule gives a valid mass function; Dempster is commutative and associative; the
//! vacuous mass is neutral; discounting by 1 is the identity and by 0 gives the vacuous mass; the planned
//! dense path agrees with the allocating reference on random inputs.

use proptest::prelude::*;
use robodiag_fusion::{
    CombineError, DecisionOptions, FocalSet, FusionPlan, MassFunction, Rule, combine, decide,
    dempster,
};

const FRAME: usize = 5;

fn mass_strategy() -> impl Strategy<Value = MassFunction> {
    prop::collection::vec((1u64..(1 << FRAME), 0.01f64..1.0), 1..6).prop_map(|entries| {
        let mut dedup: Vec<(FocalSet, f64)> = Vec::new();
        for (bits, w) in entries {
            if !dedup.iter().any(|&(s, _)| s.bits() == bits) {
                dedup.push((FocalSet(bits), w));
            }
        }
        let total: f64 = dedup.iter().map(|&(_, w)| w).sum();
        MassFunction::new(FRAME, dedup.into_iter().map(|(s, w)| (s, w / total))).unwrap()
    })
}

fn assert_valid(m: &MassFunction) {
    let sum: f64 = m.focal_elements().iter().map(|&(_, x)| x).sum();
    assert!((sum - 1.0).abs() < 1e-9, "sum {sum}");
    for &(s, x) in m.focal_elements() {
        assert!(!s.is_empty());
        assert!(s.is_subset_of(m.theta()));
        assert!(x.is_finite() && x > 0.0);
    }
    // Revalidating through the public constructor succeeds.
    MassFunction::new(m.frame_len(), m.focal_elements().iter().copied()).unwrap();
}

fn assert_same(a: &MassFunction, b: &MassFunction, tol: f64) {
    let mut sets: Vec<FocalSet> = a.focal_elements().iter().map(|&(s, _)| s).collect();
    sets.extend(b.focal_elements().iter().map(|&(s, _)| s));
    for s in sets {
        assert!(
            (a.mass(s) - b.mass(s)).abs() < tol,
            "m({s:?}): {} vs {}",
            a.mass(s),
            b.mass(s)
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn every_rule_returns_a_valid_mass(evs in prop::collection::vec(mass_strategy(), 1..6)) {
        for rule in Rule::ALL {
            let input: &[MassFunction] = if rule == Rule::Pcr5 {
                if evs.len() < 2 { continue; }
                &evs[..2]
            } else {
                &evs
            };
            match combine(rule, input) {
                Ok(f) => {
                    assert_valid(&f.mass);
                    prop_assert!((0.0..=1.0 + 1e-12).contains(&f.conflict));
                    if let Some(w) = &f.weights {
                        prop_assert_eq!(w.len(), input.len());
                        prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-9);
                        prop_assert!(w.iter().all(|&x| x >= 0.0));
                    }
                }
                // Only Dempster's rule may meet total conflict.
                Err(CombineError::TotalConflict { .. }) => prop_assert_eq!(rule, Rule::Dempster),
                Err(e) => prop_assert!(false, "{rule}: {e}"),
            }
        }
    }

    #[test]
    fn dempster_is_commutative(a in mass_strategy(), b in mass_strategy()) {
        match (dempster(&a, &b), dempster(&b, &a)) {
            (Ok((ab, k1)), Ok((ba, k2))) => {
                assert_same(&ab, &ba, 1e-12);
                prop_assert!((k1 - k2).abs() < 1e-12);
            }
            (Err(e1), Err(e2)) => prop_assert_eq!(e1, e2),
            (x, y) => prop_assert!(false, "{x:?} vs {y:?}"),
        }
    }

    #[test]
    fn dempster_is_associative(a in mass_strategy(), b in mass_strategy(), c in mass_strategy()) {
        let left = dempster(&a, &b).and_then(|(ab, _)| dempster(&ab, &c));
        let right = dempster(&b, &c).and_then(|(bc, _)| dempster(&a, &bc));
        if let (Ok((l, _)), Ok((r, _))) = (&left, &right) {
            assert_same(l, r, 1e-9);
        } else {
            // Total conflict of the three is total conflict either way.
            prop_assert!(left.is_err() && right.is_err());
        }
    }

    #[test]
    fn vacuous_is_neutral(a in mass_strategy()) {
        let v = MassFunction::vacuous(FRAME).unwrap();
        let (av, k) = dempster(&a, &v).unwrap();
        assert_same(&av, &a, 1e-12);
        prop_assert_eq!(k, 0.0);
        let f = combine(Rule::Yager, &[a.clone(), v.clone()]).unwrap();
        assert_same(&f.mass, &a, 1e-12);
        let f = combine(Rule::Pcr5, &[v, a.clone()]).unwrap();
        assert_same(&f.mass, &a, 1e-12);
    }

    #[test]
    fn discount_by_one_is_identity_and_by_zero_is_vacuous(a in mass_strategy(), r in 0.0f64..=1.0) {
        assert_same(&a.discount(1.0).unwrap(), &a, 1e-15);
        assert_same(&a.discount(0.0).unwrap(), &MassFunction::vacuous(FRAME).unwrap(), 1e-15);
        let d = a.discount(r).unwrap();
        assert_valid(&d);
        // Discounting never lowers plausibility nor raises belief of a proper subset.
        for bits in 1u64..(1 << FRAME) - 1 {
            let s = FocalSet(bits);
            prop_assert!(d.belief(s) <= a.belief(s) + 1e-12);
            prop_assert!(d.plausibility(s) >= a.plausibility(s) - 1e-12);
        }
    }

    #[test]
    fn belief_plausibility_pignistic_are_consistent(a in mass_strategy()) {
        let betp = a.pignistic_distribution();
        prop_assert!((betp.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        for bits in 1u64..(1 << FRAME) {
            let s = FocalSet(bits);
            let p: f64 = s.iter().map(|i| betp[i]).sum();
            prop_assert!(a.belief(s) <= p + 1e-12 && p <= a.plausibility(s) + 1e-12);
            let complement = FocalSet(!bits & ((1 << FRAME) - 1));
            prop_assert!((a.plausibility(s) - (1.0 - a.belief(complement))).abs() < 1e-12);
        }
    }

    #[test]
    fn planned_path_matches_the_reference(evs in prop::collection::vec(mass_strategy(), 1..7)) {
        let sets: Vec<FocalSet> = evs.iter().flat_map(|m| m.focal_elements().iter().map(|&(s, _)| s)).collect();
        let plan = FusionPlan::new(FRAME, &sets).unwrap();
        let w = plan.width();
        let mut flat = vec![0.0; w * evs.len()];
        for (e, row) in evs.iter().zip(flat.chunks_exact_mut(w)) {
            plan.to_dense(e, row).unwrap();
        }
        let mut ws = plan.workspace(evs.len());
        let mut out = vec![0.0; w];
        for rule in Rule::ALL {
            if rule == Rule::Pcr5 && evs.len() != 2 { continue; }
            let reference = combine(rule, &evs);
            let planned = plan.process_combine(rule, &flat, &mut ws, &mut out);
            match (reference, planned) {
                (Ok(f), Ok(p)) => {
                    assert_same(&plan.to_mass(&out).unwrap(), &f.mass, 1e-9);
                    prop_assert!((p.conflict - f.conflict).abs() < 1e-12);
                    prop_assert_eq!(ws.weights().len(), f.weights.as_ref().map_or(0, Vec::len));
                    for (x, y) in ws.weights().iter().zip(f.weights.iter().flatten()) {
                        prop_assert!((x - y).abs() < 1e-12);
                    }
                    let opts = DecisionOptions::default();
                    prop_assert_eq!(plan.decide(&out, &opts).class(), decide(&f.mass, &opts).class());
                }
                (Err(e1), Err(e2)) => prop_assert_eq!(e1, e2),
                (x, y) => prop_assert!(false, "{rule}: {x:?} vs {y:?}"),
            }
        }
    }
}

/// Size sweep over the engine's case (singletons + Θ), fixed seed: planned vs reference.
#[test]
fn singleton_plan_sweep() {
    // A fixed-seed xorshift64*: uniform in [0, 1).
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut uniform = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    for k in [2usize, 3, 7, 10, 16] {
        let plan = FusionPlan::singletons_and_theta(k).unwrap();
        let w = plan.width();
        assert_eq!(w, k + 1);
        for n in 1..=10 {
            let mut flat = vec![0.0; w * n];
            let mut evs = Vec::new();
            for row in flat.chunks_exact_mut(w) {
                let raw: Vec<f64> = (0..k).map(|_| uniform() + 1e-3).collect();
                let total: f64 = raw.iter().sum();
                let probs: Vec<f64> = raw.iter().map(|x| x / total).collect();
                let rel = 0.5 + 0.5 * uniform();
                plan.evidence_from_probabilities(&probs, rel, row).unwrap();
                evs.push(MassFunction::from_probabilities(&probs, rel).unwrap());
            }
            let mut ws = plan.workspace(10);
            let mut out = vec![0.0; w];
            for rule in Rule::ALL {
                if rule == Rule::Pcr5 && n != 2 {
                    continue;
                }
                let f = combine(rule, &evs).unwrap();
                plan.process_combine(rule, &flat, &mut ws, &mut out)
                    .unwrap();
                assert_same(&plan.to_mass(&out).unwrap(), &f.mass, 1e-9);
            }
        }
    }
}
