//! Windower, envelope (golden vs scipy.signal.hilbert, `tests/data/envelope/gen_envelope.py`) and Kalman filter.

use robodiag_dsp::envelope::{EnvelopeError, EnvelopePlan};
use robodiag_dsp::kalman::{KalmanModel, KalmanNoise, KalmanOptions, KalmanPlan, estimate};
use robodiag_dsp::window::{WindowError, Windower};
use rustfft::num_complex::Complex;
use serde_json::Value;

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

#[test]
fn windower_matches_slicing_for_any_chunking() {
    let mut rng = Lcg(5);
    for &(ch, len, hop) in &[
        (1, 8, 3),
        (3, 10, 10),
        (2, 7, 11),
        (4, 1, 1),
        (2, 1050, 525),
    ] {
        let frames = 3 * len + 2 * hop + 5;
        let data: Vec<f32> = (0..frames * ch).map(|i| i as f32).collect();
        let mut want = Vec::new();
        let mut s = 0;
        while s + len <= frames {
            for c in 0..ch {
                want.extend((0..len).map(|t| ((s + t) * ch + c) as f32));
            }
            s += hop;
        }
        let mut w = Windower::<f32>::new(ch, len, hop).unwrap();
        let mut got = Vec::new();
        let mut count = 0u64;
        let mut pos = 0;
        while pos < frames {
            let k = (1 + (rng.uniform() * 2.5 * len as f64) as usize).min(frames - pos);
            w.push(&data[pos * ch..(pos + k) * ch], |win| {
                assert_eq!(win.index(), count);
                assert_eq!(win.first_frame(), count * hop as u64);
                assert_eq!(win.channels(), ch);
                got.extend_from_slice(win.data());
                count += 1;
            })
            .unwrap();
            pos += k;
        }
        assert_eq!(got, want, "ch={ch} len={len} hop={hop}");
    }
    assert!(matches!(
        Windower::<f64>::new(0, 4, 1),
        Err(WindowError::Config { .. })
    ));
    let mut w = Windower::<f64>::new(2, 4, 1).unwrap();
    assert_eq!(
        w.push(&[1.0, 2.0, 3.0], |_| {}),
        Err(WindowError::PartialFrame {
            samples: 3,
            channels: 2
        })
    );
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn envelope_matches_scipy() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/envelope/envelope_golden.json"
    );
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for c in doc["cases"].as_array().unwrap() {
        let n = c["n"].as_u64().unwrap() as usize;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let i = i as f64;
                let pi = std::f64::consts::PI;
                (1.0 + 0.6 * (2.0 * pi * 7.0 * i / n as f64).cos()) * (2.0 * pi * 0.23 * i).cos()
                    + 0.1 * (0.9 * i + 0.2).sin()
            })
            .collect();
        let plan = EnvelopePlan::new(n).unwrap();
        let mut scratch = vec![Complex::new(f64::NAN, 0.0); plan.scratch_len()];
        let mut z = vec![Complex::default(); n];
        plan.process_analytic(&x, &mut z, &mut scratch).unwrap();
        for (i, (re, im)) in nums(&c["re"]).iter().zip(nums(&c["im"])).enumerate() {
            assert!(
                (z[i].re - re).abs() < 1e-10 && (z[i].im - im).abs() < 1e-10,
                "n={n} i={i}"
            );
        }
        let mut e = vec![0.0; n];
        plan.process_envelope(&x, &mut e, &mut scratch).unwrap();
        for (a, b) in e.iter().zip(nums(&c["envelope"])) {
            assert!((a - b).abs() < 1e-10);
        }
        let mut s = vec![0.0; plan.spectrum_len()];
        plan.envelope_spectrum(&x, &mut s, &mut scratch).unwrap();
        for (a, b) in s.iter().zip(nums(&c["spectrum"])) {
            assert!((a - b).abs() < 1e-10);
        }
        let band = nums(&c["band"]);
        let bp = EnvelopePlan::new(n)
            .unwrap()
            .with_band(1.0, band[0], band[1])
            .unwrap();
        bp.envelope_spectrum(&x, &mut s, &mut scratch).unwrap();
        for (a, b) in s.iter().zip(nums(&c["band_spectrum"])) {
            assert!((a - b).abs() < 1e-10, "band n={n}");
        }
        // f32 input.
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        plan.process_envelope(&x32, &mut e, &mut scratch).unwrap();
        for (a, b) in e.iter().zip(nums(&c["envelope"])) {
            assert!((a - b).abs() < 1e-5);
        }
    }
    assert!(EnvelopePlan::new(1).is_err());
    assert!(
        EnvelopePlan::new(64)
            .unwrap()
            .with_band(100.0, 30.0, 60.0)
            .is_err()
    );
    let plan = EnvelopePlan::new(8).unwrap();
    let mut s = vec![0.0; 5];
    let mut scratch = vec![Complex::default(); plan.scratch_len()];
    let mut x = [0.0f64; 8];
    x[2] = f64::NAN;
    assert_eq!(
        plan.envelope_spectrum(&x, &mut s, &mut scratch),
        Err(EnvelopeError::NonFinite { index: 2 })
    );
}

/// The scalar filter written out by hand.
fn reference_level(x: &[f64], q: f64, r: f64) -> Vec<f64> {
    let (mut s, mut p) = (x[0], r);
    let mut out = Vec::new();
    for (i, &z) in x.iter().enumerate() {
        if i > 0 {
            p += q;
        }
        let k = p / (p + r);
        s += k * (z - s);
        p *= 1.0 - k;
        out.push(s);
    }
    out
}

fn reference_velocity(x: &[f64], q: f64, r: f64) -> Vec<f64> {
    let (mut a, mut b) = (x[0], 0.0);
    let (mut p00, mut p01, mut p11) = (r, 0.0, r);
    let mut out = Vec::new();
    for (i, &z) in x.iter().enumerate() {
        if i > 0 {
            a += b;
            // P = F P F' + Q with F = [[1,1],[0,1]].
            let n00 = p00 + 2.0 * p01 + p11 + q / 3.0;
            let n01 = p01 + p11 + q / 2.0;
            let n11 = p11 + q;
            (p00, p01, p11) = (n00, n01, n11);
        }
        let sv = p00 + r;
        let (k0, k1) = (p00 / sv, p01 / sv);
        let innov = z - a;
        a += k0 * innov;
        b += k1 * innov;
        let (n00, n01, n11) = (p00 - k0 * p00, p01 - k0 * p01, p11 - k1 * p01);
        (p00, p01, p11) = (n00, n01, n11);
        out.push(a);
    }
    out
}

#[test]
fn kalman_matches_hand_written_filters_and_denoises() {
    let n = 2500;
    let mut rng = Lcg(21);
    let clean: Vec<f64> = (0..n)
        .map(|i| (i as f64 * 2.0 * std::f64::consts::PI / 512.0).sin())
        .collect();
    let sigma = 0.3;
    let x: Vec<f64> = clean.iter().map(|c| c + sigma * rng.gauss()).collect();
    for model in [KalmanModel::ConstantLevel, KalmanModel::ConstantVelocity] {
        let fixed = KalmanOptions {
            model,
            noise: KalmanNoise::Fixed { q: 1e-4, r: 0.09 },
            q_scale: 1.0,
        };
        let plan = KalmanPlan::new(n, fixed).unwrap();
        let mut out = vec![0.0; n];
        let mut scratch = vec![f64::NAN; plan.scratch_len()];
        plan.process_window(&x, &mut out, &mut scratch).unwrap();
        let want = match model {
            KalmanModel::ConstantLevel => reference_level(&x, 1e-4, 0.09),
            KalmanModel::ConstantVelocity => reference_velocity(&x, 1e-4, 0.09),
        };
        for (a, b) in out.iter().zip(&want) {
            assert!((a - b).abs() < 1e-9, "{model:?}");
        }
        // Default: noise estimated from the window.
        let plan = KalmanPlan::new(
            n,
            KalmanOptions {
                model,
                ..KalmanOptions::default()
            },
        )
        .unwrap();
        let used = plan.process_window(&x, &mut out, &mut scratch).unwrap();
        assert!(
            (used.r.sqrt() / sigma - 1.0).abs() < 0.1,
            "{model:?} sigma estimate {}",
            used.r.sqrt()
        );
        let mse = |y: &[f64]| {
            y.iter()
                .zip(&clean)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                / n as f64
        };
        let gain = 10.0 * (mse(&x) / mse(&out)).log10();
        println!(
            "{model:?}: q = {:.3e}, r = {:.3e}, SNR gain {gain:.2} dB",
            used.q, used.r
        );
        assert!(gain > 5.0, "{model:?}: gain {gain}");
        // f32 agrees.
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let mut o32 = vec![0f32; n];
        let mut s32 = vec![0f32; n];
        plan.process_window(&x32, &mut o32, &mut s32).unwrap();
        for (a, b) in o32.iter().zip(&out) {
            assert!((*a as f64 - b).abs() < 1e-3);
        }
    }
    let mut w = vec![0.0; n];
    let e = estimate(&x, KalmanModel::ConstantLevel, &mut w);
    assert!(e.q > 0.0);
    assert!(KalmanPlan::new(2, KalmanOptions::default()).is_err());
    assert!(
        KalmanPlan::new(
            10,
            KalmanOptions {
                noise: KalmanNoise::Fixed { q: 1.0, r: 0.0 },
                ..KalmanOptions::default()
            }
        )
        .is_err()
    );
    let plan = KalmanPlan::new(4, KalmanOptions::default()).unwrap();
    let mut out = [0.0; 4];
    let mut s = [0.0; 4];
    assert!(
        plan.process_window(&[0.0, f64::NAN, 0.0, 0.0], &mut out, &mut s)
            .is_err()
    );
    assert!(plan.process_window(&[0.0; 3], &mut out, &mut s).is_err());
}
