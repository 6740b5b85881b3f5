//! VMD behaviour: the three-tone recovery, bad input, odd lengths, the Paper variant, f32, dirty scratch,
//! warm start and the iteration cap.

mod vmd_common;

use robodiag_dsp::vmd::{VmdInit, VmdOptions, VmdPlan, VmdPlanError, VmdProcessError, VmdVariant};
use vmd_common::tone_signal;

fn three_tone(n: usize) -> Vec<f64> {
    let f = n as f64 / 1000.0;
    tone_signal(
        n,
        &[
            [1.0, 2.0 * f, 0.0],
            [0.25, 24.0 * f, 0.0],
            [0.0625, 288.0 * f, 0.0],
        ],
    )
}

#[test]
fn three_tones_within_a_tenth_of_a_percent() {
    let x = three_tone(1000);
    for variant in [VmdVariant::Reference, VmdVariant::Paper] {
        let opts = VmdOptions {
            variant,
            ..VmdOptions::reference(3, 2000.0)
        };
        let plan = VmdPlan::<f64>::new(1000, opts).unwrap();
        let out = plan.decompose(&x).unwrap();
        assert!(out.converged(), "{variant:?}");
        for (w, truth) in out.center_frequencies().iter().zip([0.002, 0.024, 0.288]) {
            assert!(
                (w - truth).abs() <= 1e-3 * truth,
                "{variant:?}: {w} vs {truth}"
            );
        }
        // The modes add up to the signal (tau = 0 only approximately).
        let err = (0..1000)
            .map(|i| ((0..3).map(|k| out.mode(k)[i]).sum::<f64>() - x[i]).abs())
            .fold(0.0, f64::max);
        assert!(err < 0.05, "{variant:?}: reconstruction error {err}");
        eprintln!(
            "{variant:?}: omega*N = {:?}, {} iterations",
            out.center_frequencies()
                .iter()
                .map(|w| w * 1000.0)
                .collect::<Vec<_>>(),
            out.iterations()
        );
    }
}

#[test]
fn bad_input_is_rejected() {
    let ok = VmdOptions::reference(3, 2000.0);
    assert_eq!(
        VmdPlan::<f64>::new(3, ok.clone()).unwrap_err(),
        VmdPlanError::TooShort { len: 3, min: 4 }
    );
    assert_eq!(
        VmdPlan::<f64>::new(64, VmdOptions { k: 0, ..ok.clone() }).unwrap_err(),
        VmdPlanError::NoModes
    );
    assert!(matches!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                alpha: 0.0,
                ..ok.clone()
            }
        ),
        Err(VmdPlanError::Alpha { .. })
    ));
    assert!(matches!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                alpha: f64::NAN,
                ..ok.clone()
            }
        ),
        Err(VmdPlanError::Alpha { .. })
    ));
    assert!(matches!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                tol: -1.0,
                ..ok.clone()
            }
        ),
        Err(VmdPlanError::Tol { .. })
    ));
    assert!(matches!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                tau: -0.1,
                ..ok.clone()
            }
        ),
        Err(VmdPlanError::Tau { .. })
    ));
    assert_eq!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                max_iterations: 0,
                ..ok.clone()
            }
        )
        .unwrap_err(),
        VmdPlanError::NoIterations
    );
    assert!(matches!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                init: VmdInit::Given(vec![0.1]),
                ..ok.clone()
            }
        ),
        Err(VmdPlanError::InitCount {
            expected: 3,
            got: 1
        })
    ));
    assert!(matches!(
        VmdPlan::<f64>::new(
            64,
            VmdOptions {
                init: VmdInit::Given(vec![0.1, 0.7, 0.2]),
                ..ok.clone()
            }
        ),
        Err(VmdPlanError::InitValue { index: 1, .. })
    ));
    let plan = VmdPlan::<f64>::new(64, ok).unwrap();
    let mut x = vec![0.5; 64];
    assert_eq!(
        plan.decompose(&x[..63]).unwrap_err(),
        VmdProcessError::InputLength {
            expected: 64,
            got: 63
        }
    );
    x[7] = f64::NAN;
    assert!(matches!(
        plan.decompose(&x),
        Err(VmdProcessError::NonFinite { index: 7, .. })
    ));
    x[7] = f64::INFINITY;
    let e = plan.decompose(&x).unwrap_err();
    assert!(e.to_string().contains("sample 7"), "{e}");
}

#[test]
fn odd_length_keeps_every_sample() {
    for n in [257usize, 1001] {
        let x = three_tone(n);
        let plan = VmdPlan::<f64>::new(n, VmdOptions::reference(3, 2000.0)).unwrap();
        let out = plan.decompose(&x).unwrap();
        assert_eq!(out.len(), n);
        assert_eq!(out.modes().len(), 3 * n);
        let err = (0..n)
            .map(|i| ((0..3).map(|k| out.mode(k)[i]).sum::<f64>() - x[i]).abs())
            .fold(0.0, f64::max);
        assert!(
            err < 0.1,
            "N={n}: reconstruction error {err} (last sample too)"
        );
    }
}

#[test]
fn f32_agrees_with_f64() {
    let x = three_tone(1024);
    let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
    let p64 = VmdPlan::<f64>::new(1024, VmdOptions::reference(3, 2000.0)).unwrap();
    let p32 = VmdPlan::<f32>::new(1024, VmdOptions::reference(3, 2000.0)).unwrap();
    let a = p64.decompose(&x).unwrap();
    let b = p32.decompose(&x32).unwrap();
    for (w64, w32) in a.center_frequencies().iter().zip(b.center_frequencies()) {
        assert!((w64 - w32).abs() < 1e-5, "{w64} vs {w32}");
    }
    let du = a
        .modes()
        .iter()
        .zip(b.modes())
        .map(|(p, q)| (p - f64::from(*q)).abs())
        .fold(0.0, f64::max);
    assert!(du < 1e-3, "modes differ by {du}");
}

#[test]
fn dirty_scratch_gives_the_same_output() {
    let x = three_tone(512);
    let y: Vec<f64> = x.iter().rev().map(|v| v * 3.0).collect();
    let opts = VmdOptions {
        tau: 0.1,
        record_history: true,
        ..VmdOptions::reference(4, 2000.0)
    };
    let plan = VmdPlan::<f64>::new(512, opts).unwrap();
    let fresh = plan.decompose(&x).unwrap();
    let mut scratch = plan.make_scratch();
    let mut out = plan.make_output();
    plan.process(&y, &mut out, &mut scratch).unwrap();
    scratch.fill_garbage();
    plan.process(&x, &mut out, &mut scratch).unwrap();
    assert_eq!(out.modes(), fresh.modes());
    assert_eq!(out.center_frequencies(), fresh.center_frequencies());
    assert_eq!(out.iterations(), fresh.iterations());
    assert_eq!(out.history(), fresh.history());
}

#[test]
fn warm_start_saves_sweeps_on_a_stationary_stream() {
    let n = 1024;
    let long = tone_signal(
        n * 6,
        &[
            [1.0, 0.011 * 6.0 * n as f64, 0.3],
            [0.5, 0.093 * 6.0 * n as f64, 1.0],
            [0.25, 0.21 * 6.0 * n as f64, 2.0],
        ],
    );
    let plan = VmdPlan::<f64>::new(n, VmdOptions::reference(3, 2000.0)).unwrap();
    let mut scratch = plan.make_scratch();
    let mut cold = plan.make_output();
    let mut warm = plan.make_output();
    let (mut c, mut w) = (0, 0);
    for win in long.chunks_exact(n) {
        plan.process(win, &mut cold, &mut scratch).unwrap();
        plan.process_warm(win, &mut warm, &mut scratch).unwrap();
        c += cold.iterations();
        w += warm.iterations();
        for (a, b) in cold
            .center_frequencies()
            .iter()
            .zip(warm.center_frequencies())
        {
            assert!((a - b).abs() < 1e-3, "warm result {b} far from cold {a}");
        }
    }
    assert!(warm.warm_started());
    eprintln!(
        "6 windows: cold {c} sweeps, warm {w} sweeps ({:.0}% saved)",
        100.0 * (c - w) as f64 / c as f64
    );
    assert!(w < c, "warm {w} vs cold {c}");
}

#[test]
fn iteration_cap_returns_with_a_flag() {
    let x = three_tone(256);
    let opts = VmdOptions {
        tol: 1e-300,
        max_iterations: 37,
        ..VmdOptions::paper(3, 2000.0)
    };
    let plan = VmdPlan::<f64>::new(256, opts).unwrap();
    let out = plan.decompose(&x).unwrap();
    assert!(!out.converged());
    assert_eq!(out.iterations(), 37);
    assert!(out.modes().iter().all(|v| v.is_finite()));
}
