//! Published and computed test vectors, to 4 decimals. Sources: the issue (#7) and
//! `shared/notes/reference-values.md` §4 (Zadeh; Deng et al. 2004, DSS 38:489–493, five-evidence example;
//! the Xiao 2019 variant and Murphy's singleton version as in Information-Fusion `Deng.m`).

use robodiag_fusion::{
    AutoCombiner, CombineError, FocalSet, Fusion, FusionPlan, MassFunction, Rule, combine,
    dempster, jousselme_distance,
};

const A: FocalSet = FocalSet(0b001);
const B: FocalSet = FocalSet(0b010);
const C: FocalSet = FocalSet(0b100);
const AC: FocalSet = FocalSet(0b101);
const THETA: FocalSet = FocalSet(0b111);

fn m(values: [f64; 4]) -> MassFunction {
    MassFunction::new(3, [A, B, C, AC].into_iter().zip(values)).unwrap()
}

fn deng_example() -> Vec<MassFunction> {
    vec![
        m([0.5, 0.2, 0.3, 0.0]),
        m([0.0, 0.9, 0.1, 0.0]),
        m([0.55, 0.1, 0.0, 0.35]),
        m([0.55, 0.1, 0.0, 0.35]),
        m([0.6, 0.1, 0.0, 0.3]),
    ]
}

fn xiao_example() -> Vec<MassFunction> {
    let mut e = deng_example();
    e[0] = m([0.41, 0.29, 0.3, 0.0]);
    e[2] = m([0.58, 0.07, 0.0, 0.35]);
    e
}

fn zadeh() -> Vec<MassFunction> {
    vec![
        MassFunction::new(3, [(A, 0.99), (B, 0.01)]).unwrap(),
        MassFunction::new(3, [(C, 0.99), (B, 0.01)]).unwrap(),
    ]
}

#[track_caller]
fn close(got: f64, want: f64) {
    assert!(
        (got - want).abs() < 5e-5,
        "got {got:.6}, want {want} (to 4 decimals)"
    );
}

#[track_caller]
fn masses(f: &MassFunction, want: [f64; 4]) {
    for (set, w) in [A, B, C, AC].into_iter().zip(want) {
        let got = f.mass(set);
        assert!(
            (got - w).abs() < 5e-5,
            "m({set:?}) = {got:.6}, want {w}; fused = {f:?}"
        );
    }
}

/// The same combination through the planned dense path must agree with the allocating one.
#[track_caller]
fn planned_agrees(rule: Rule, evidences: &[MassFunction], fused: &Fusion) {
    let plan = FusionPlan::new(3, &[A, B, C, AC]).unwrap();
    let w = plan.width();
    let mut flat = vec![0.0; w * evidences.len()];
    for (e, row) in evidences.iter().zip(flat.chunks_exact_mut(w)) {
        plan.to_dense(e, row).unwrap();
    }
    let mut ws = plan.workspace(evidences.len());
    let mut out = vec![0.0; w];
    let summary = plan
        .process_combine(rule, &flat, &mut ws, &mut out)
        .unwrap();
    let planned = plan.to_mass(&out).unwrap();
    for set in [A, B, C, AC, THETA] {
        assert!(
            (planned.mass(set) - fused.mass.mass(set)).abs() < 1e-12,
            "{rule} {set:?}"
        );
    }
    assert!((summary.conflict - fused.conflict).abs() < 1e-12);
    if let Some(weights) = &fused.weights {
        for (a, b) in ws.weights().iter().zip(weights) {
            assert!((a - b).abs() < 1e-12);
        }
    }
}

#[test]
fn zadeh_dempster_gives_all_to_b() {
    let z = zadeh();
    let (fused, k) = dempster(&z[0], &z[1]).unwrap();
    close(k, 0.9999);
    close(fused.mass(B), 1.0);
    let f = combine(Rule::Dempster, &z).unwrap();
    close(f.conflict, 0.9999);
    planned_agrees(Rule::Dempster, &z, &f);
}

#[test]
fn zadeh_averaging_rules_split_a_and_c() {
    let z = zadeh();
    for rule in [Rule::Murphy, Rule::Deng, Rule::Improved] {
        let f = combine(rule, &z).unwrap();
        close(f.mass.mass(A), 0.4999);
        close(f.mass.mass(B), 0.0002);
        close(f.mass.mass(C), 0.4999);
        close(f.conflict, 0.9999);
        let w = f.weights.as_ref().unwrap();
        close(w[0], 0.5);
        close(w[1], 0.5);
        planned_agrees(rule, &z, &f);
    }
}

#[test]
fn zadeh_yager_moves_conflict_to_theta() {
    let z = zadeh();
    let f = combine(Rule::Yager, &z).unwrap();
    close(f.mass.mass(B), 0.0001);
    close(f.mass.mass(THETA), 0.9999);
    assert!(f.weights.is_none());
    planned_agrees(Rule::Yager, &z, &f);
}

#[test]
fn zadeh_jousselme_distance() {
    let z = zadeh();
    close(jousselme_distance(&z[0], &z[1]), 0.99);
}

#[test]
fn deng_example_dempster_per_step() {
    let e = deng_example();
    let want_b = [0.8571, 0.6316, 0.3288, 0.1404];
    let want_c = [0.1429, 0.3684, 0.6712, 0.8596];
    let want_k = [0.79, 0.8643, 0.8079, 0.7658];
    let mut acc = e[0].clone();
    for n in 2..=5 {
        let (next, k) = dempster(&acc, &e[n - 1]).unwrap();
        acc = next;
        close(acc.mass(A), 0.0);
        close(acc.mass(B), want_b[n - 2]);
        close(acc.mass(C), want_c[n - 2]);
        close(k, want_k[n - 2]);
        let f = combine(Rule::Dempster, &e[..n]).unwrap();
        masses(&f.mass, [0.0, want_b[n - 2], want_c[n - 2], 0.0]);
        planned_agrees(Rule::Dempster, &e[..n], &f);
    }
    // For two sources the reported conflict is Dempster's K.
    close(combine(Rule::Dempster, &e[..2]).unwrap().conflict, 0.79);
}

#[test]
fn deng_example_murphy() {
    let e = deng_example();
    let want = [
        [0.1543, 0.7469, 0.0988, 0.0],
        [0.5568, 0.3562, 0.0781, 0.0088],
        [0.8653, 0.0891, 0.0382, 0.0075],
        [0.9688, 0.0156, 0.0127, 0.0029],
    ];
    for n in 2..=5 {
        let f = combine(Rule::Murphy, &e[..n]).unwrap();
        masses(&f.mass, want[n - 2]);
        assert_eq!(f.weights.as_ref().unwrap().len(), n);
        planned_agrees(Rule::Murphy, &e[..n], &f);
    }
}

#[test]
fn deng_example_deng() {
    let e = deng_example();
    let want = [
        [0.1543, 0.7469, 0.0988, 0.0],
        [0.7369, 0.1618, 0.0915, 0.0098],
        [0.9484, 0.0120, 0.0310, 0.0086],
        [0.9869, 0.0010, 0.0088, 0.0032],
    ];
    for n in 2..=5 {
        let f = combine(Rule::Deng, &e[..n]).unwrap();
        masses(&f.mass, want[n - 2]);
        planned_agrees(Rule::Deng, &e[..n], &f);
    }
    let f = combine(Rule::Deng, &e).unwrap();
    let weights = f.weights.unwrap();
    for (got, want) in weights.iter().zip([0.2101, 0.0824, 0.2370, 0.2370, 0.2335]) {
        close(*got, want);
    }
    // Jousselme distances from m1 and m2.
    for (j, want) in [0.0, 0.6245, 0.2622, 0.2622, 0.2646]
        .into_iter()
        .enumerate()
    {
        close(jousselme_distance(&e[0], &e[j]), want);
    }
    for (j, want) in [0.6245, 0.0, 0.785, 0.785, 0.7906].into_iter().enumerate() {
        close(jousselme_distance(&e[1], &e[j]), want);
    }
}

#[test]
fn deng_example_improved() {
    let e = deng_example();
    let want_a = [0.6659, 0.9295, 0.9841];
    for n in 3..=5 {
        let f = combine(Rule::Improved, &e[..n]).unwrap();
        close(f.mass.mass(A), want_a[n - 3]);
        planned_agrees(Rule::Improved, &e[..n], &f);
    }
    let f = combine(Rule::Improved, &e).unwrap();
    for (got, want) in f
        .weights
        .unwrap()
        .iter()
        .zip([0.2332, 0.1112, 0.2191, 0.2191, 0.2175])
    {
        close(*got, want);
    }
    // Two sources: equal distances to the mean, so the improved rule is Murphy's.
    let two = combine(Rule::Improved, &e[..2]).unwrap();
    masses(&two.mass, [0.1543, 0.7469, 0.0988, 0.0]);
}

#[test]
fn xiao_variant() {
    let e = xiao_example();
    let d = combine(Rule::Dempster, &e).unwrap();
    close(d.mass.mass(B), 0.1422);
    close(d.mass.mass(C), 0.8578);
    let mu = combine(Rule::Murphy, &e).unwrap();
    masses(&mu.mass, [0.9620, 0.0210, 0.0138, 0.0032]);
    let de = combine(Rule::Deng, &e).unwrap();
    masses(&de.mass, [0.9851, 0.0017, 0.0096, 0.0035]);
}

#[test]
fn murphy_singleton_version() {
    let s = |v: [f64; 3]| MassFunction::new(3, [A, B, C].into_iter().zip(v)).unwrap();
    let e = [
        s([0.5, 0.2, 0.3]),
        s([0.0, 0.9, 0.1]),
        s([0.55, 0.1, 0.35]),
        s([0.55, 0.1, 0.35]),
        s([0.55, 0.1, 0.35]),
    ];
    let mu3 = combine(Rule::Murphy, &e[..3]).unwrap();
    close(mu3.mass.mass(A), 0.3500);
    close(mu3.mass.mass(B), 0.5224);
    close(mu3.mass.mass(C), 0.1276);
    let d5 = combine(Rule::Dempster, &e).unwrap();
    close(d5.mass.mass(B), 0.1228);
    close(d5.mass.mass(C), 0.8772);
    let mu5 = combine(Rule::Murphy, &e).unwrap();
    close(mu5.mass.mass(A), 0.7958);
    close(mu5.mass.mass(B), 0.0932);
    close(mu5.mass.mass(C), 0.1110);
    let de5 = combine(Rule::Deng, &e).unwrap();
    close(de5.mass.mass(A), 0.8909);
    close(de5.mass.mass(B), 0.0086);
    close(de5.mass.mass(C), 0.1005);
}

#[test]
fn pcr5_two_sources() {
    // Zadeh under PCR5, by hand: the conjunctive part is B = .01·.01. Each partial conflict x·y of
    // m1(X) = x, m2(Y) = y with X ∩ Y = ∅ goes back as x²y/(x+y) to X and y²x/(x+y) to Y:
    // A×C (.99·.99) gives A and C .99³/1.98 each; A×B (.99·.01) gives A .99²·.01 and B .01²·.99;
    // B×C likewise. C is symmetric to A.
    let z = zadeh();
    let f = combine(Rule::Pcr5, &z).unwrap();
    let a = 0.99 * 0.99 * 0.99 / 1.98 + 0.99 * 0.99 * 0.01 / 1.0;
    let b = 0.0001 + 2.0 * (0.01 * 0.01 * 0.99 / 1.0);
    close(f.mass.mass(A), a);
    close(f.mass.mass(C), a);
    close(f.mass.mass(B), b);
    assert!((2.0 * a + b - 1.0).abs() < 1e-12);
    planned_agrees(Rule::Pcr5, &z, &f);
    assert_eq!(
        combine(Rule::Pcr5, &deng_example()[..3]),
        Err(CombineError::Pcr5Sources { got: 3 })
    );
}

#[test]
fn total_conflict_is_an_error_not_nan() {
    let m1 = MassFunction::new(3, [(A, 1.0)]).unwrap();
    let m2 = MassFunction::new(3, [(B, 1.0)]).unwrap();
    assert_eq!(
        dempster(&m1, &m2),
        Err(CombineError::TotalConflict { index: 1 })
    );
    assert_eq!(
        combine(Rule::Dempster, &[m1.clone(), m2.clone()]),
        Err(CombineError::TotalConflict { index: 1 })
    );
    // The averaging rules still answer; the weights fall back to uniform (distance 1).
    let f = combine(Rule::Deng, &[m1.clone(), m2.clone()]).unwrap();
    close(f.mass.mass(A), 0.5);
    close(f.conflict, 1.0);
    // Yager gives everything to Θ.
    let y = combine(Rule::Yager, &[m1.clone(), m2.clone()]).unwrap();
    close(y.mass.mass(THETA), 1.0);
    // The auto combiner picks the improved rule for this conflict.
    let auto = AutoCombiner::new(0.9).unwrap().combine(&[m1, m2]).unwrap();
    assert_eq!(auto.rule, Rule::Improved);
}

#[test]
fn auto_combiner_picks_by_conflict() {
    let e = deng_example();
    let low = AutoCombiner::new(0.95).unwrap().combine(&e[..2]).unwrap();
    assert_eq!(low.rule, Rule::Dempster);
    close(low.mass.mass(B), 0.8571);
    let high = AutoCombiner::new(0.5).unwrap().combine(&e).unwrap();
    assert_eq!(high.rule, Rule::Improved);
    close(high.mass.mass(A), 0.9841);
    // Low pairwise conflict but sequential total conflict: falls back to the improved rule.
    let ab = MassFunction::new(3, [(FocalSet(0b011), 1.0)]).unwrap();
    let bc = MassFunction::new(3, [(FocalSet(0b110), 1.0)]).unwrap();
    let ac = MassFunction::new(3, [(AC, 1.0)]).unwrap();
    let f = AutoCombiner::new(0.5)
        .unwrap()
        .combine(&[ab, bc, ac])
        .unwrap();
    assert_eq!(f.conflict, 0.0);
    assert_eq!(f.rule, Rule::Improved);
    assert!(AutoCombiner::new(1.5).is_err());
    assert!(AutoCombiner::new(f64::NAN).is_err());
}
