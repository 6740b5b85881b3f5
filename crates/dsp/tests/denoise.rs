//! Denoising, best basis and metrics.

use robodiag_dsp::basis::{Basis, Cost};
use robodiag_dsp::denoise::{
    DenoiseBasis, DenoiseOptions, DenoisePlan, NoiseEstimate, ThresholdRule, Thresholding,
    mad_sigma, sure_threshold,
};
use robodiag_dsp::metrics::{rmse, snr_db};
use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::wpt::{Mode, WptPlan};

struct Lcg(u64);
impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn gauss(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// A bearing-like test signal: a shaft tone, a mesh tone and decaying resonance bursts every 100 samples.
fn clean_signal(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let t = i as f64;
            let burst = {
                let k = (i % 100) as f64;
                (-k / 12.0).exp() * (0.9 * k).sin()
            };
            (2.0 * std::f64::consts::PI * t / 128.0).sin()
                + 0.5 * (2.0 * std::f64::consts::PI * t / 37.0).sin()
                + burst
        })
        .collect()
}

fn noisy(clean: &[f64], snr_db_in: f64, seed: u64) -> Vec<f64> {
    let p: f64 = clean.iter().map(|c| c * c).sum::<f64>() / clean.len() as f64;
    let sd = (p / 10f64.powf(snr_db_in / 10.0)).sqrt();
    let mut rng = Lcg(seed);
    clean.iter().map(|c| c + sd * rng.gauss()).collect()
}

#[test]
fn universal_soft_raises_snr_at_0_5_10_db() {
    let n = 4096;
    let clean = clean_signal(n);
    for basis in [
        DenoiseBasis::Dwt,
        DenoiseBasis::FullLevel,
        DenoiseBasis::Best(Cost::Shannon),
    ] {
        for level in [4] {
            for (snr_in, min_gain) in [(0.0, 5.0), (5.0, 2.5), (10.0, 0.0)] {
                let x = noisy(&clean, snr_in, 7 + snr_in as u64);
                let opts = DenoiseOptions {
                    level,
                    basis,
                    ..DenoiseOptions::default()
                };
                let mut plan = DenoisePlan::<f64>::new(n, &opts).unwrap();
                let mut out = vec![0.0; n];
                let mut scratch = vec![0.0; plan.scratch_len()];
                plan.process_denoise(&x, &mut out, &mut scratch).unwrap();
                let before = snr_db(&clean, &x).unwrap();
                let after = snr_db(&clean, &out).unwrap();
                println!(
                    "{basis:?} L={level}: input {before:.2} dB -> {after:.2} dB (gain {:.2} dB, RMSE {:.4} -> {:.4})",
                    after - before,
                    rmse(&clean, &x).unwrap(),
                    rmse(&clean, &out).unwrap()
                );
                assert!((before - snr_in).abs() < 0.3, "noise generator: {before}");
                if basis != DenoiseBasis::Best(Cost::Shannon) {
                    assert!(
                        after - before > min_gain,
                        "{basis:?} at {snr_in} dB: gain {}",
                        after - before
                    );
                } else {
                    assert!(after > before, "{basis:?} at {snr_in} dB");
                }
            }
        }
    }
}

#[test]
fn every_rule_and_option_improves_a_noisy_signal() {
    let n = 2048;
    let clean = clean_signal(n);
    let x = noisy(&clean, 5.0, 3);
    let before = snr_db(&clean, &x).unwrap();
    for rule in [
        ThresholdRule::Universal,
        ThresholdRule::Sure,
        ThresholdRule::Minimax,
    ] {
        for thresholding in [Thresholding::Soft, Thresholding::Hard] {
            for noise in [NoiseEstimate::FinestDetail, NoiseEstimate::PerNode] {
                let opts = DenoiseOptions {
                    level: 4,
                    rule,
                    thresholding,
                    noise,
                    basis: DenoiseBasis::Dwt,
                    ..DenoiseOptions::default()
                };
                let mut plan = DenoisePlan::<f64>::new(n, &opts).unwrap();
                let mut out = vec![0.0; n];
                let mut scratch = vec![f64::NAN; plan.scratch_len()];
                plan.process_denoise(&x, &mut out, &mut scratch).unwrap();
                let after = snr_db(&clean, &out).unwrap();
                println!(
                    "{rule:?} {thresholding:?} {noise:?}: gain {:.2} dB",
                    after - before
                );
                assert!(after > before + 1.0, "{rule:?} {thresholding:?} {noise:?}");
                // Dirty scratch: same output.
                let mut again = vec![0.0; n];
                scratch.iter_mut().for_each(|s| *s = -1e200);
                plan.process_denoise(&x, &mut again, &mut scratch).unwrap();
                assert_eq!(again, out);
            }
        }
    }
}

#[test]
fn sigma_estimate_and_sure_match_brute_force() {
    let mut rng = Lcg(11);
    let c: Vec<f64> = (0..501).map(|_| 2.0 * rng.gauss()).collect();
    let mut work = vec![0.0; c.len()];
    let mut sorted: Vec<f64> = c.iter().map(|v| v.abs()).collect();
    sorted.sort_by(f64::total_cmp);
    assert!((mad_sigma(&c, &mut work) - sorted[250] / 0.6745).abs() < 1e-12);
    assert!((mad_sigma(&c, &mut work) - 2.0).abs() < 0.3);
    let even = &c[..500];
    let mut s: Vec<f64> = even.iter().map(|v| v.abs()).collect();
    s.sort_by(f64::total_cmp);
    assert!((mad_sigma(even, &mut work) - 0.5 * (s[249] + s[250]) / 0.6745).abs() < 1e-12);
    // SURE: brute force over candidate thresholds.
    let sigma = 2.0;
    let risk = |t: f64| -> f64 {
        let m = c.len() as f64;
        m - 2.0 * c.iter().filter(|v| (*v / sigma).abs() <= t).count() as f64
            + c.iter()
                .map(|v| (v / sigma).powi(2).min(t * t))
                .sum::<f64>()
    };
    let best = c
        .iter()
        .map(|v| (v / sigma).abs())
        .min_by(|a, b| risk(*a).total_cmp(&risk(*b)))
        .unwrap();
    let got = sure_threshold(&c, sigma, &mut work);
    assert!(
        (got - best * sigma).abs() < 1e-9,
        "{got} vs {}",
        best * sigma
    );
}

#[test]
fn best_basis_is_cheapest_and_reconstructs() {
    let w = Wavelet::from_name("db4").unwrap();
    let n = 1024;
    let clean = clean_signal(n);
    for mode in Mode::ALL {
        let plan = WptPlan::<f64>::new(&w, n, 5, mode).unwrap();
        let mut tree = vec![0.0; plan.tree_len()];
        let mut scratch = vec![0.0; plan.scratch_len()];
        plan.process_decompose_tree(&clean, &mut tree, &mut scratch)
            .unwrap();
        for cost in [Cost::Shannon, Cost::LogEnergy, Cost::Threshold(0.1)] {
            let mut basis = Basis::new(&plan);
            let leaves = basis.process_select(&plan, &tree, cost).unwrap();
            // The leaves tile the frequency axis: Σ 2^-l = 1.
            let cover: f64 = basis.leaves().map(|(l, _)| 0.5f64.powi(l as i32)).sum();
            assert!((cover - 1.0).abs() < 1e-12 && leaves == basis.leaves().count());
            let node_cost = |l: usize, i: usize| {
                let o = plan.tree_node_offset(l, i);
                cost.of(&tree[o..o + plan.level_len(l)])
            };
            let chosen: f64 = basis.leaves().map(|(l, i)| node_cost(l, i)).sum();
            // No worse than the full level, the DWT basis or the root.
            let full: f64 = (0..32).map(|i| node_cost(5, i)).sum();
            let mut dwt = Basis::new(&plan);
            dwt.set_dwt();
            let dwt_cost: f64 = dwt.leaves().map(|(l, i)| node_cost(l, i)).sum();
            assert!(
                chosen <= full + 1e-9
                    && chosen <= dwt_cost + 1e-9
                    && chosen <= node_cost(0, 0) + 1e-9
            );
            let mut t2 = tree.clone();
            let mut y = vec![0.0; n];
            basis
                .process_reconstruct(&plan, &mut t2, &mut y, &mut scratch)
                .unwrap();
            let err = clean
                .iter()
                .zip(&y)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-10, "{mode} {cost:?}: {err}");
        }
    }
}

#[test]
fn costs_by_hand() {
    let c = [0.0, 0.5, -2.0];
    let sh = -(0.25f64 * 0.25f64.ln() + 4.0 * 4.0f64.ln());
    assert!((Cost::Shannon.of(&c) - sh).abs() < 1e-12);
    assert!((Cost::LogEnergy.of(&c) - (0.25f64.ln() + 4.0f64.ln())).abs() < 1e-12);
    assert_eq!(Cost::Threshold(0.4).of(&c), 2.0);
}

#[test]
fn bad_options_are_reported() {
    let opts = DenoiseOptions {
        wavelet: "db99".into(),
        ..DenoiseOptions::default()
    };
    let err = DenoisePlan::<f64>::new(1024, &opts)
        .unwrap_err()
        .to_string();
    assert!(err.contains("db99") && err.contains("db4"), "{err}");
    let err = DenoisePlan::<f64>::new(20, &DenoiseOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("too short"), "{err}");
    let mut plan = DenoisePlan::<f64>::new(64, &DenoiseOptions::default()).unwrap();
    let mut x = vec![0.0; 64];
    x[3] = f64::INFINITY;
    let mut out = vec![0.0; 64];
    let mut s = vec![0.0; plan.scratch_len()];
    assert!(plan.process_denoise(&x, &mut out, &mut s).is_err());
    assert!(snr_db(&[1.0], &[1.0, 2.0]).is_err());
}
