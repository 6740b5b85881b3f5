//! Golden parity of the Reference variant with vmdpy 0.2 (vectors made by `tests/data/vmd/gen_vmd.py`):
//! modes within 1e-8, centre frequencies within 1e-9 (cycles per sample), equal iteration counts, in f64.

mod vmd_common;

use robodiag_dsp::vmd::{VmdInit, VmdOptions, VmdPlan};
use vmd_common::{Case, data_dir, golden_cases, read_npy_f64, tone_signal};

fn options(c: &Case, history: bool) -> VmdOptions {
    let init = match c.init.as_str() {
        "zero" => VmdInit::Zero,
        "uniform" => VmdInit::Uniform,
        "given" => VmdInit::Given(c.init_omega.clone().expect("given init has init_omega")),
        other => panic!("unknown init {other}"),
    };
    VmdOptions {
        tau: c.tau,
        dc: c.dc,
        init,
        tol: c.tol,
        record_history: history,
        ..VmdOptions::reference(c.k, c.alpha)
    }
}

#[test]
fn reference_matches_vmdpy() {
    let cases = golden_cases();
    assert!(cases.len() >= 20, "golden set too small: {}", cases.len());
    let mut worst_mode = 0.0f64;
    let mut worst_omega = 0.0f64;
    for c in &cases {
        let x = tone_signal(c.n, &c.tones);
        let plan = VmdPlan::<f64>::new(c.n, options(c, c.history_file.is_some())).unwrap();
        let out = plan.decompose(&x).unwrap();
        let tag = format!(
            "case {} (N={} K={} init={} dc={} tau={})",
            c.id, c.n, c.k, c.init, c.dc, c.tau
        );
        assert_eq!(
            out.iterations(),
            c.iterations,
            "{tag}: iterations (final update {:e})",
            out.final_update()
        );
        // vmdpy does not say whether a run that reached its cap converged on its last sweep.
        if c.iterations < 499 {
            assert!(out.converged(), "{tag}: converged flag");
        }
        let dw = out
            .center_frequencies()
            .iter()
            .zip(&c.omega)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            dw <= 1e-9,
            "{tag}: centre frequencies differ by {dw:e}: {:?} vs {:?}",
            out.center_frequencies(),
            c.omega
        );
        worst_omega = worst_omega.max(dw);
        if let Some(file) = &c.modes_file {
            let (shape, want) = read_npy_f64(&data_dir().join(file));
            assert_eq!(shape, vec![c.k, c.n], "{tag}: modes shape");
            let du = out
                .modes()
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(du <= 1e-8, "{tag}: modes differ by {du:e}");
            worst_mode = worst_mode.max(du);
        }
        if let Some(file) = &c.history_file {
            let (shape, want) = read_npy_f64(&data_dir().join(file));
            assert_eq!(shape, vec![c.iterations, c.k], "{tag}: history shape");
            assert_eq!(out.history_rows(), c.iterations, "{tag}: history rows");
            let dh = out
                .history()
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(dh <= 1e-9, "{tag}: history differs by {dh:e}");
        }
        eprintln!("{tag}: {} iterations, |Δω| {dw:.1e}", out.iterations());
    }
    eprintln!(
        "worst |Δmode| {worst_mode:.2e}, worst |Δω| {worst_omega:.2e} over {} cases",
        cases.len()
    );
}
