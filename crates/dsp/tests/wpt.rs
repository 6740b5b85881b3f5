//! Wavelet packet transform: golden parity with PyWavelets 1.9 (`tests/data/wpt/gen_wpt.py`), a slow reference
//! implementation, perfect reconstruction, dirty scratch, f32, and input errors.

use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::wpt::{Mode, WptError, WptPlan, WptPlanError};
use serde_json::Value;

/// Bit-for-bit the generator of `gen_wpt.py`.
fn signal(n: usize, seed: u64) -> Vec<f64> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    (0..n)
        .map(|i| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let u = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            u + 0.5 * (0.05 * (seed + 1) as f64 * i as f64).sin()
        })
        .collect()
}

fn wsum(v: &[f64]) -> f64 {
    v.iter()
        .enumerate()
        .map(|(k, c)| c * (0.7 * k as f64 + 0.3).cos())
        .sum()
}

fn energy(v: &[f64]) -> f64 {
    v.iter().map(|c| c * c).sum()
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn golden_parity_with_pywavelets() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/wpt/wpt_golden.json"
    );
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert!(cases.len() > 150);
    let tol = 1e-10;
    let mut worst = 0.0f64;
    let mut track = |a: f64, b: f64| worst = worst.max((a - b).abs() / b.abs().max(1.0));
    for c in cases {
        let name = c["wavelet"].as_str().unwrap();
        let mode: Mode = c["mode"].as_str().unwrap().parse().unwrap();
        let n = c["n"].as_u64().unwrap() as usize;
        let level = c["level"].as_u64().unwrap() as usize;
        let seed = c["seed"].as_u64().unwrap();
        let ctx = format!("{name} {mode} n={n} L={level}");
        let x = signal(n, seed);
        let plan = WptPlan::<f64>::new(&Wavelet::from_name(name).unwrap(), n, level, mode).unwrap();
        assert_eq!(
            plan.node_len(),
            c["node_len"].as_u64().unwrap() as usize,
            "{ctx}"
        );
        let mut coeffs = vec![0.0; plan.output_len()];
        let mut scratch = vec![0.0; plan.scratch_len()];
        plan.process_decompose(&x, &mut coeffs, &mut scratch)
            .unwrap();
        let e = nums(&c["energy"]);
        let ws = nums(&c["wsum"]);
        for (i, node) in coeffs.chunks_exact(plan.node_len()).enumerate() {
            track(energy(node), e[i]);
            track(wsum(node), ws[i]);
            assert!(
                close(energy(node), e[i], tol),
                "{ctx} node {i} energy {} vs {}",
                energy(node),
                e[i]
            );
            assert!(close(wsum(node), ws[i], tol), "{ctx} node {i} wsum");
        }
        let freq: Vec<String> = c["freq_paths"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p.as_str().unwrap().to_owned())
            .collect();
        for (p, want) in freq.iter().enumerate() {
            assert_eq!(
                &plan.node_path(WptPlan::<f64>::frequency_to_natural(p)),
                want,
                "{ctx}"
            );
            assert_eq!(
                plan.path_to_natural(want),
                Some(WptPlan::<f64>::frequency_to_natural(p))
            );
        }
        let mut rec = vec![0.0; n];
        for (j, k) in c["rec_nodes"].as_array().unwrap().iter().enumerate() {
            let k = k.as_u64().unwrap() as usize;
            plan.process_reconstruct_node(&coeffs, k, &mut rec, &mut scratch)
                .unwrap();
            for (key, got) in [
                ("rec_energy", energy(&rec)),
                ("rec_sum", rec.iter().sum()),
                ("rec_wsum", wsum(&rec)),
            ] {
                let want = nums(&c[key])[j];
                track(got, want);
                assert!(
                    close(got, want, tol),
                    "{ctx} reconstructed node {k} {key}: {got} vs {want}"
                );
            }
        }
        if let Some(nodes) = c.get("nodes") {
            for (i, want) in nodes.as_array().unwrap().iter().enumerate() {
                let want = nums(want);
                let got = &coeffs[i * plan.node_len()..(i + 1) * plan.node_len()];
                for (g, w) in got.iter().zip(&want) {
                    track(*g, *w);
                    assert!(close(*g, *w, tol), "{ctx} node {i} full");
                }
            }
            let mut all = vec![0.0; plan.nodes() * n];
            plan.process_reconstruct_nodes(&coeffs, &mut all, &mut scratch)
                .unwrap();
            for (i, want) in c["rec_all"].as_array().unwrap().iter().enumerate() {
                for (g, w) in all[i * n..(i + 1) * n].iter().zip(&nums(want)) {
                    track(*g, *w);
                    assert!(close(*g, *w, tol), "{ctx} reconstructed node {i} full");
                }
            }
        }
    }
    println!(
        "worst relative deviation from PyWavelets over {} cases: {worst:.3e}",
        cases.len()
    );
}

// ---- slow, obviously-correct reference: PyWavelets' definitions written out directly --------------------

fn ext(x: &[f64], i: isize, mode: Mode) -> f64 {
    let n = x.len() as isize;
    if (0..n).contains(&i) {
        return x[i as usize];
    }
    match mode {
        Mode::Zero => 0.0,
        Mode::Constant => x[if i < 0 { 0 } else { n as usize - 1 }],
        Mode::Periodic => x[i.rem_euclid(n) as usize],
        Mode::Symmetric => {
            let m = i.rem_euclid(2 * n);
            x[(if m < n { m } else { 2 * n - 1 - m }) as usize]
        }
        Mode::Reflect => {
            let m = i.rem_euclid(2 * n - 2);
            x[(if m < n { m } else { 2 * n - 2 - m }) as usize]
        }
        Mode::Periodization => unreachable!(),
    }
}

/// a[o] = Σ_j h[j] · x̃[2o + 1 − j] (periodization: x̃ periodic over the even-padded signal, centre F/2).
fn ref_dwt(x: &[f64], h: &[f64], mode: Mode) -> Vec<f64> {
    let f = h.len();
    if mode == Mode::Periodization {
        let mut xp = x.to_vec();
        if x.len() % 2 == 1 {
            xp.push(*x.last().unwrap());
        }
        let m = xp.len() as isize;
        return (0..xp.len() / 2)
            .map(|o| {
                (0..f)
                    .map(|j| {
                        h[j] * xp[(2 * o as isize + (f / 2) as isize - j as isize).rem_euclid(m)
                            as usize]
                    })
                    .sum()
            })
            .collect();
    }
    (0..(x.len() + f - 1) / 2)
        .map(|o| {
            (0..f)
                .map(|j| h[j] * ext(x, 2 * o as isize + 1 - j as isize, mode))
                .sum()
        })
        .collect()
}

/// The transpose of `ref_dwt`'s operator applied to `c` (PyWavelets' idwt), trimmed to `len`.
fn ref_idwt(c: &[f64], g: &[f64], mode: Mode, len: usize) -> Vec<f64> {
    let f = g.len() as isize;
    let nc = c.len() as isize;
    let mut y = vec![0.0; len];
    for (k, yk) in y.iter_mut().enumerate() {
        let k = k as isize;
        for n in 0..nc {
            if mode == Mode::Periodization {
                let m2 = 2 * nc;
                for m in 0..f {
                    if (m - (k + f / 2 - 1 - 2 * n)).rem_euclid(m2) == 0 {
                        *yk += c[n as usize] * g[m as usize];
                    }
                }
            } else {
                let m = k + f - 2 - 2 * n;
                if (0..f).contains(&m) {
                    *yk += c[n as usize] * g[m as usize];
                }
            }
        }
    }
    y
}

fn ref_decompose(x: &[f64], w: &Wavelet, mode: Mode, level: usize) -> Vec<Vec<f64>> {
    let mut nodes = vec![x.to_vec()];
    for _ in 0..level {
        nodes = nodes
            .iter()
            .flat_map(|p| [ref_dwt(p, w.dec_lo(), mode), ref_dwt(p, w.dec_hi(), mode)])
            .collect();
    }
    nodes
}

fn ref_reconstruct(nodes: &[Vec<f64>], w: &Wavelet, mode: Mode, lens: &[usize]) -> Vec<f64> {
    let mut cur = nodes.to_vec();
    for l in (1..lens.len()).rev() {
        let len = lens[l - 1];
        cur = cur
            .chunks(2)
            .map(|p| {
                let a = ref_idwt(&p[0], w.rec_lo(), mode, len);
                let d = ref_idwt(&p[1], w.rec_hi(), mode, len);
                a.iter().zip(&d).map(|(a, d)| a + d).collect()
            })
            .collect();
    }
    cur.pop().unwrap()
}

#[test]
fn matches_slow_reference_on_a_sweep_with_dirty_scratch() {
    let mut cases = 0;
    for (wi, name) in Wavelet::names().enumerate() {
        let w = Wavelet::from_name(name).unwrap();
        for (mi, mode) in Mode::ALL.into_iter().enumerate() {
            for &n in &[40usize, 41, 77, 130] {
                let max = w.max_level(n).min(3);
                for level in 1..=max {
                    cases += 1;
                    let x = signal(n, (wi * 31 + mi * 7 + n + level) as u64);
                    let plan = WptPlan::<f64>::new(&w, n, level, mode).unwrap();
                    let mut coeffs = vec![f64::NAN; plan.output_len()];
                    let mut scratch = vec![f64::NAN; plan.scratch_len()];
                    plan.process_decompose(&x, &mut coeffs, &mut scratch)
                        .unwrap();
                    let want = ref_decompose(&x, &w, mode, level);
                    let flat: Vec<f64> = want.concat();
                    assert_eq!(flat.len(), coeffs.len(), "{name} {mode} {n} {level}");
                    for (a, b) in coeffs.iter().zip(&flat) {
                        assert!(
                            (a - b).abs() < 1e-12,
                            "{name} {mode} n={n} L={level}: {a} vs {b}"
                        );
                    }
                    // Dirty scratch again (garbage from the previous call plus new garbage): same output.
                    scratch
                        .iter_mut()
                        .enumerate()
                        .for_each(|(i, s)| *s = 1e300 * (i as f64).sin());
                    let mut again = vec![7.0; plan.output_len()];
                    plan.process_decompose(&x, &mut again, &mut scratch)
                        .unwrap();
                    assert_eq!(again, coeffs);
                    let lens: Vec<usize> = (0..=level).map(|l| plan.level_len(l)).collect();
                    let rec_ref = ref_reconstruct(&want, &w, mode, &lens);
                    let mut rec = vec![f64::NAN; n];
                    scratch.fill(f64::NAN);
                    plan.process_reconstruct(&coeffs, &mut rec, &mut scratch)
                        .unwrap();
                    for (a, b) in rec.iter().zip(&rec_ref) {
                        assert!((a - b).abs() < 1e-12, "{name} {mode} reconstruct");
                    }
                    // Node alone == reference with all other nodes zeroed.
                    let k = (n + level) % plan.nodes();
                    let mut only = vec![vec![0.0; plan.node_len()]; plan.nodes()];
                    only[k] = want[k].clone();
                    let rk_ref = ref_reconstruct(&only, &w, mode, &lens);
                    scratch.fill(f64::INFINITY);
                    plan.process_reconstruct_node(&coeffs, k, &mut rec, &mut scratch)
                        .unwrap();
                    for (a, b) in rec.iter().zip(&rk_ref) {
                        assert!((a - b).abs() < 1e-12, "{name} {mode} node {k}");
                    }
                }
            }
        }
    }
    assert!(cases > 1000, "{cases}");
}

#[test]
fn perfect_reconstruction_every_wavelet_and_mode() {
    let mut worst = 0.0f64;
    for name in Wavelet::names() {
        let w = Wavelet::from_name(name).unwrap();
        let tol = (1e-12f64).max(100.0 * w.orthonormality_tolerance());
        for mode in Mode::ALL {
            for &n in &[64usize, 129, 1050, 4096] {
                let max = w.max_level(n).min(6);
                for level in [1, max.div_ceil(2), max] {
                    if level == 0 {
                        continue;
                    }
                    let x = signal(n, 3);
                    let plan = WptPlan::<f64>::new(&w, n, level, mode).unwrap();
                    let mut coeffs = vec![0.0; plan.output_len()];
                    let mut scratch = vec![0.0; plan.scratch_len()];
                    plan.process_decompose(&x, &mut coeffs, &mut scratch)
                        .unwrap();
                    let mut y = vec![0.0; n];
                    plan.process_reconstruct(&coeffs, &mut y, &mut scratch)
                        .unwrap();
                    let err = x
                        .iter()
                        .zip(&y)
                        .map(|(a, b)| (a - b).powi(2))
                        .sum::<f64>()
                        .sqrt()
                        / energy(&x).sqrt();
                    if w.orthonormality_tolerance() < 1e-12 {
                        worst = worst.max(err);
                    }
                    assert!(
                        err < tol,
                        "{name} {mode} n={n} L={level}: relative error {err:e}"
                    );
                    // The reconstructed nodes add up to the signal.
                    let mut rows = vec![0.0; plan.nodes() * n];
                    plan.process_reconstruct_nodes(&coeffs, &mut rows, &mut scratch)
                        .unwrap();
                    for t in (0..n).step_by(17) {
                        let s: f64 = (0..plan.nodes()).map(|i| rows[i * n + t]).sum();
                        assert!((s - x[t]).abs() < 1e3 * tol, "{name} {mode} sum of nodes");
                    }
                }
            }
        }
    }
    println!("worst PR relative error (db, coif, sym9, sym10): {worst:.2e}");
}

#[test]
fn f32_agrees_with_f64() {
    let w = Wavelet::from_name("db4").unwrap();
    for mode in Mode::ALL {
        let x = signal(1050, 9);
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let p64 = WptPlan::<f64>::new(&w, 1050, 3, mode).unwrap();
        let p32 = WptPlan::<f32>::new(&w, 1050, 3, mode).unwrap();
        let c64 = p64.decompose(&x).unwrap();
        let c32 = p32.decompose(&x32).unwrap();
        for (a, b) in c64.iter().zip(&c32) {
            assert!((a - *b as f64).abs() < 1e-5, "{mode}");
        }
        let mut e = vec![0f32; 8];
        p32.node_energies(&c32, &mut e).unwrap();
        let mut s = vec![0f32; p32.scratch_len()];
        let mut y = vec![0f32; 1050];
        p32.process_reconstruct(&c32, &mut y, &mut s).unwrap();
        for (a, b) in x32.iter().zip(&y) {
            assert!((a - b).abs() < 1e-5);
        }
    }
}

#[test]
fn bad_input_is_reported() {
    let w = Wavelet::from_name("db4").unwrap();
    assert!(matches!(
        WptPlan::<f64>::new(&w, 1050, 0, Mode::Symmetric),
        Err(WptPlanError::LevelOutOfRange { level: 0, max: 8 })
    ));
    assert!(matches!(
        WptPlan::<f64>::new(&w, 1050, 9, Mode::Symmetric),
        Err(WptPlanError::LevelOutOfRange { level: 9, .. })
    ));
    let err = WptPlan::<f64>::new(&w, 1050, 8, Mode::Symmetric).unwrap_err();
    assert_eq!(
        err,
        WptPlanError::SignalTooShort {
            len: 1050,
            level: 8,
            filter_len: 8,
            min_len: 1792,
            max_level: 7
        }
    );
    assert!(err.to_string().contains("at least 1792"), "{err}");
    assert!(matches!(
        WptPlan::<f64>::new(&w, 0, 1, Mode::Symmetric),
        Err(WptPlanError::SignalTooShort { len: 0, .. })
    ));
    let plan = WptPlan::<f64>::new(&w, 100, 2, Mode::Symmetric).unwrap();
    let mut x = vec![0.0; 100];
    let mut out = vec![0.0; plan.output_len()];
    let mut scratch = vec![0.0; plan.scratch_len()];
    x[42] = f64::NAN;
    assert_eq!(
        plan.process_decompose(&x, &mut out, &mut scratch),
        Err(WptError::NonFinite { index: 42 })
    );
    x[42] = 0.0;
    assert!(matches!(
        plan.process_decompose(&x[..99], &mut out, &mut scratch),
        Err(WptError::Length {
            buffer: "input",
            expected: 100,
            actual: 99
        })
    ));
    assert!(matches!(
        plan.process_decompose(&x, &mut out, &mut scratch[..3]),
        Err(WptError::Scratch { .. })
    ));
    let mut y = vec![0.0; 100];
    assert!(matches!(
        plan.process_reconstruct_node(&out, 4, &mut y, &mut scratch),
        Err(WptError::NodeOutOfRange { node: 4, nodes: 4 })
    ));
}

#[test]
fn order_paths_and_bands() {
    let w = Wavelet::from_name("db4").unwrap();
    let plan = WptPlan::<f64>::new(&w, 1050, 3, Mode::Symmetric).unwrap();
    assert_eq!(plan.node_path(2), "ada");
    let freq: Vec<String> = plan
        .node_order(robodiag_dsp::wpt::Order::Frequency)
        .into_iter()
        .map(|i| plan.node_path(i))
        .collect();
    assert_eq!(
        freq,
        ["aaa", "aad", "add", "ada", "dda", "ddd", "dad", "daa"]
    );
    for i in 0..8 {
        assert_eq!(
            WptPlan::<f64>::natural_to_frequency(WptPlan::<f64>::frequency_to_natural(i)),
            i
        );
    }
    // "dda" is the 5th band from the bottom: [4, 5) * 12000 / 16.
    let (lo, hi) = plan.node_band(plan.path_to_natural("dda").unwrap(), 12_000.0);
    assert_eq!((lo, hi), (3000.0, 3750.0));
}
