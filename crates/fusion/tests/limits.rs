//! The issue #20 fusion cases: each input that ran for tens of seconds is refused by [`CombineLimits`],
//! by construction before (or at) the step that would exceed the budget, with an error naming the limit.

use robodiag_fusion::{
    AutoCombiner, CombineError, CombineLimits, DEFAULT_MAX_COMBINE_COST, DEFAULT_MAX_EVIDENCES,
    DEFAULT_MAX_FOCAL_ELEMENTS, FocalSet, MassFunction, Rule, combine, combine_with,
};

/// `count` distinct focal sets over a frame of `frame_len`, equal masses (deterministic bit patterns).
fn wide(frame_len: usize, count: usize, seed: u64) -> MassFunction {
    let theta = FocalSet::theta(frame_len).bits();
    let mut sets = Vec::with_capacity(count);
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    while sets.len() < count {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let bits = x & theta;
        if bits != 0 && !sets.contains(&bits) {
            sets.push(bits);
        }
    }
    let m = 1.0 / count as f64;
    MassFunction::new(frame_len, sets.into_iter().map(|b| (FocalSet(b), m))).unwrap()
}

#[test]
fn two_evidences_of_2000_focal_sets_are_refused_before_combining() {
    let evs = [wide(64, 2000, 1), wide(64, 2000, 2)];
    for rule in Rule::ALL {
        let err = combine(rule, &evs).unwrap_err();
        assert_eq!(
            err,
            CombineError::FocalLimit {
                index: 0,
                max: DEFAULT_MAX_FOCAL_ELEMENTS,
                got: 2000
            }
        );
        assert!(err.to_string().contains("max_focal_elements"), "{err}");
    }
    let err = AutoCombiner::new(0.5).unwrap().combine(&evs).unwrap_err();
    assert!(matches!(err, CombineError::FocalLimit { .. }), "{err}");
}

#[test]
fn the_improved_rule_on_a_wide_frame_stops_at_its_budget() {
    // 10 evidences of 50 focal sets on 64 hypotheses: the self-combinations of the average grow toward
    // every subset of the frame. Each step is charged before it is done, so the work is bounded.
    let evs: Vec<MassFunction> = (0..10).map(|i| wide(64, 50, 10 + i)).collect();
    for rule in [Rule::Improved, Rule::Deng, Rule::Murphy] {
        match combine(rule, &evs) {
            Err(CombineError::CostExceeded {
                rule: r,
                max,
                needed,
                ..
            }) => {
                assert_eq!((r, max), (rule, DEFAULT_MAX_COMBINE_COST));
                assert!(needed > max);
            }
            other => panic!("{rule}: expected CostExceeded, got {other:?}"),
        }
    }
    // With a larger budget the same call is only bounded by it (a tiny budget refuses at once).
    let tiny = CombineLimits {
        max_cost: 10,
        ..CombineLimits::default()
    };
    let err = combine_with(Rule::Improved, &evs, &tiny).unwrap_err();
    assert!(
        matches!(
            err,
            CombineError::CostExceeded {
                step: "evidence conflict",
                ..
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("max_cost"), "{err}");
}

#[test]
fn a_hundred_thousand_evidences_are_refused_by_count() {
    let m = MassFunction::new(
        3,
        [(FocalSet::singleton(0), 0.6), (FocalSet::theta(3), 0.4)],
    )
    .unwrap();
    let evs = vec![m; 100_000];
    for rule in Rule::ALL {
        assert_eq!(
            combine(rule, &evs).unwrap_err(),
            CombineError::EvidenceLimit {
                max: DEFAULT_MAX_EVIDENCES,
                got: 100_000
            }
        );
    }
    // At the count limit the quadratic evidence conflict is what refuses, before any pair is looked at.
    let err = combine(Rule::Dempster, &evs[..DEFAULT_MAX_EVIDENCES]).unwrap_err();
    assert!(
        matches!(
            err,
            CombineError::CostExceeded {
                step: "evidence conflict",
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn ordinary_inputs_are_within_the_limits() {
    // 64 classes, singletons and Θ, 32 sources: the engine's shape at its widest.
    let evs: Vec<MassFunction> = (0..32)
        .map(|i| {
            let mut e: Vec<(FocalSet, f64)> = (0..64)
                .map(|c| {
                    (
                        FocalSet::singleton(c),
                        if c == i { 0.5 } else { 0.4 / 63.0 },
                    )
                })
                .collect();
            e.push((FocalSet::theta(64), 0.1));
            MassFunction::new(64, e).unwrap()
        })
        .collect();
    for rule in [
        Rule::Dempster,
        Rule::Yager,
        Rule::Murphy,
        Rule::Deng,
        Rule::Improved,
    ] {
        combine(rule, &evs).unwrap_or_else(|e| panic!("{rule}: {e}"));
    }
    combine(Rule::Pcr5, &evs[..2]).unwrap();
}

#[test]
fn a_long_focal_list_is_validated_in_n_log_n() {
    // 100,000 distinct sets with one duplicate at the end: found by sorting, not by a quadratic scan.
    let n = 100_000u64;
    let mut entries: Vec<(FocalSet, f64)> =
        (1..=n).map(|b| (FocalSet(b), 1.0 / n as f64)).collect();
    entries.push((FocalSet(1), 0.0));
    let err = MassFunction::new(64, entries).unwrap_err();
    assert!(err.to_string().contains("twice"), "{err}");
}

#[test]
fn huge_numbers_in_messages_are_compact() {
    let err = MassFunction::new(3, [(FocalSet::singleton(0), 1e308)]).unwrap_err();
    assert_eq!(
        err.to_string(),
        "masses sum to 1.000000e308, expected 1 (within 0.000001)"
    );
    let err = AutoCombiner::new(1e300).unwrap_err();
    assert_eq!(
        err.to_string(),
        "conflict threshold must be in [0, 1], got 1.000000e300"
    );
}
