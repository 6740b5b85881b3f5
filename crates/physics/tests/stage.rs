//! The physics stage end to end: golden vectors from numpy/scipy, slow references, errors, the white-noise
//! null, and detection on simulated bearings.

use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::calibration::{
    Calibration, CalibrationSource, DEFAULT_GUARD_DB, WHITE_NOISE_Q99_DB, quantile_inverted_cdf,
};
use robodiag_physics::detect::Defect;
use robodiag_physics::evidence::{Component, EvidenceOptions, evidence_masses};
use robodiag_physics::{
    KurtogramOptions, PhysicsError, PhysicsOptions, PhysicsPlan, PhysicsPlanError, Prewhitening,
};
use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};
use rustfft::num_complex::Complex;

/// A second geometry whose defect families stay apart (8 balls, d/D = 0.166: BPFO 3.34, BPFI 4.66,
/// 2×BSF 5.86 orders).
fn other_geometry() -> BearingGeometry {
    BearingGeometry::new(8, 7.5, 45.2, 0.0).unwrap()
}

struct Gauss(u64);

impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        (-2.0 * self.uniform().ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
    }
}

// ---------------------------------------------------------------------------------------------------
// Golden vectors (tests/data/make_golden.py).

fn golden() -> serde_json::Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/golden.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap_or(f64::NAN))
        .collect()
}

#[test]
fn kurtogram_ses_and_statistics_match_numpy() {
    let g = golden();
    for case in g["cases"].as_array().unwrap() {
        let name = case["name"].as_str().unwrap();
        let x = floats(&case["x"]);
        let fs = case["fs"].as_f64().unwrap();
        let fr = case["fr"].as_f64().unwrap();
        let gv = floats(&case["geometry"]);
        let geom = BearingGeometry::new(gv[0] as u32, gv[1], gv[2], gv[3]).unwrap();
        // The kurtogram band alone (`broadband` off), then with the whole range's SES searched too.
        let band_only = PhysicsOptions {
            kurtogram: KurtogramOptions {
                broadband: false,
                ..Default::default()
            },
            ..Default::default()
        };
        let plan = PhysicsPlan::new(band_only, x.len(), fs).unwrap();
        let mut scratch = plan.make_scratch();
        let mut kurt = vec![0.0; plan.kurtogram_len()];
        plan.kurtogram_into(&x, &mut scratch, &mut kurt).unwrap();
        let want = floats(&case["kurtogram"]);
        assert_eq!(kurt.len(), want.len(), "{name}");
        for (i, (a, b)) in kurt.iter().zip(&want).enumerate() {
            assert!(
                (a.is_nan() && b.is_nan()) || (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                "{name} kurtogram[{i}]: {a} vs {b}"
            );
        }
        let mut r = plan.make_result();
        plan.process(&x, fr, &geom, &mut scratch, &mut r).unwrap();
        let band = &case["band"];
        assert_eq!(
            r.band.index as u64,
            band["index"].as_u64().unwrap(),
            "{name}"
        );
        assert!((r.band.level - band["level"].as_f64().unwrap()).abs() < 1e-12);
        assert!((r.band.kurtosis - band["kurtosis"].as_f64().unwrap()).abs() < 1e-9);
        let ses = floats(&case["ses"]);
        let top = ses.iter().fold(0.0f64, |m, v| m.max(*v));
        for (k, (a, b)) in r.ses().iter().zip(&ses).enumerate() {
            assert!((a - b).abs() <= 1e-10 * top, "{name} ses[{k}]: {a} vs {b}");
        }
        let stats = floats(&case["statistics"]);
        for (d, (a, b)) in r.statistics().iter().zip(&stats).enumerate() {
            assert!((a - b).abs() < 1e-6, "{name} statistic {d}: {a} vs {b}");
        }
        let plan = PhysicsPlan::new(PhysicsOptions::default(), x.len(), fs).unwrap();
        let mut scratch = plan.make_scratch();
        plan.process(&x, fr, &geom, &mut scratch, &mut r).unwrap();
        let stats = floats(&case["statistics_with_broadband"]);
        for (d, (a, b)) in r.statistics().iter().zip(&stats).enumerate() {
            assert!(
                (a - b).abs() < 1e-6,
                "{name} statistic {d} with the broad band: {a} vs {b}"
            );
        }
        for (d, (a, b)) in r.ses().iter().zip(&ses).enumerate() {
            assert!(
                (a - b).abs() <= 1e-10 * top,
                "{name} ses[{d}] with the broad band"
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Slow references: direct DFTs, straight from the definitions.

fn dft(x: &[Complex<f64>], sign: f64) -> Vec<Complex<f64>> {
    let n = x.len();
    (0..n)
        .map(|k| {
            x.iter()
                .enumerate()
                .fold(Complex::new(0.0, 0.0), |acc, (i, v)| {
                    let a = sign * std::f64::consts::TAU * ((k * i) % n) as f64 / n as f64;
                    acc + v * Complex::from_polar(1.0, a)
                })
        })
        .collect()
}

/// Sample `t` of the window with its mean removed (`raw` is its spectrum with DC zeroed; only its length
/// is used, the mean comes from `x`).
fn x_c(raw: &[Complex<f64>], x: &[f64], t: usize) -> f64 {
    debug_assert_eq!(raw.len(), x.len());
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    x[t] - mean
}

/// The Yule–Walker coefficients `φ` of `r[0..=p]` (`Σ_j φ_j r[|i − j|] = r[i]`, `i = 1..=p`), by Gaussian
/// elimination with partial pivoting.
fn solve_toeplitz(r: &[f64]) -> Vec<f64> {
    let p = r.len() - 1;
    let mut m: Vec<Vec<f64>> = (1..=p)
        .map(|i| {
            let mut row: Vec<f64> = (1..=p).map(|j| r[i.abs_diff(j)]).collect();
            row.push(r[i]);
            row
        })
        .collect();
    for c in 0..p {
        let piv = (c..p)
            .max_by(|&a, &b| m[a][c].abs().total_cmp(&m[b][c].abs()))
            .unwrap();
        m.swap(c, piv);
        let pivot = m[c].clone();
        for row in m.iter_mut().skip(c + 1) {
            let f = row[c] / pivot[c];
            for (v, pv) in row[c..].iter_mut().zip(&pivot[c..]) {
                *v -= f * pv;
            }
        }
    }
    let mut phi = vec![0.0; p];
    for c in (0..p).rev() {
        let s: f64 = (c + 1..p).map(|k| m[c][k] * phi[k]).sum();
        phi[c] = (m[c][p] - s) / m[c][c];
    }
    phi
}

#[test]
fn the_stage_matches_a_slow_reference() {
    let mut rng = Gauss(5);
    let fs = 12_000.0;
    let geom = BearingGeometry::SKF_6205;
    for n in [256usize, 300, 512] {
        for prewhiten in [
            Prewhitening::Cepstral,
            Prewhitening::None,
            Prewhitening::SelectionOnly,
            Prewhitening::Ar { order: 12 },
        ] {
            let opts = PhysicsOptions {
                prewhiten,
                kurtogram: KurtogramOptions {
                    max_level: 4,
                    min_band_bins: 4,
                    band_lo_hz: 400.0,
                    band_hi_hz: Some(5500.0),
                    band_hi_nyquist_fraction: 1.0,
                    min_bandwidth_factor: 0.0,
                    broadband: false,
                },
                ..Default::default()
            };
            let plan = PhysicsPlan::new(opts, n, fs).unwrap();
            let x: Vec<f64> = (0..n)
                .map(|i| rng.normal() + if i % 37 == 3 { 6.0 } else { 0.0 })
                .collect();
            // The reference spectrum, whitened.
            let xc: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(v, 0.0)).collect();
            let mut w = dft(&xc, -1.0);
            w[0] = Complex::new(0.0, 0.0);
            let raw = w.clone();
            if let Prewhitening::Ar { order } = prewhiten {
                // Circular autocorrelation by its definition, Yule–Walker by Gaussian elimination.
                let r: Vec<f64> = (0..=order)
                    .map(|lag| {
                        (0..n)
                            .map(|t| x_c(&raw, &x, t) * x_c(&raw, &x, (t + lag) % n))
                            .sum::<f64>()
                            / n as f64
                    })
                    .collect();
                let phi = solve_toeplitz(&r);
                let mut a = vec![Complex::new(0.0, 0.0); n];
                a[0] = Complex::new(1.0, 0.0);
                for (j, v) in phi.iter().enumerate() {
                    a[j + 1] = Complex::new(-v, 0.0);
                }
                let fa = dft(&a, -1.0);
                for (c, f) in w.iter_mut().zip(&fa) {
                    *c *= f;
                }
            } else if prewhiten != Prewhitening::None {
                for c in w.iter_mut() {
                    let m = c.norm();
                    *c = if m > 0.0 { *c / m } else { *c };
                }
            }
            let half = n / 2;
            let df = fs / n as f64;
            let keep = ((400.0 / df).ceil() as usize, (5500.0 / df).floor() as usize);
            let in_range = |k: usize| k >= keep.0 && k <= keep.1;
            let mut want = Vec::new();
            for (_, nb) in plan.kurtogram_layout() {
                let bins = half / nb;
                for j in 0..nb {
                    let start = j * half / nb;
                    let c: Vec<Complex<f64>> = (start..start + bins)
                        .map(|k| {
                            if in_range(k) {
                                w[k]
                            } else {
                                Complex::new(0.0, 0.0)
                            }
                        })
                        .collect();
                    let kept = (start..start + bins).filter(|&k| in_range(k)).count();
                    let c = dft(&c, 1.0);
                    let p: Vec<f64> = c.iter().map(|v| v.norm_sqr()).collect();
                    let m2 = p.iter().sum::<f64>() / bins as f64;
                    let m4 = p.iter().map(|v| v * v).sum::<f64>() / bins as f64;
                    want.push(if kept == 0 {
                        f64::NAN
                    } else if m2 > 0.0 {
                        m4 / (m2 * m2) - 2.0
                    } else {
                        0.0
                    });
                }
            }
            // Dirty scratch, twice.
            let mut scratch = plan.make_scratch();
            let mut r = plan.make_result();
            for _ in 0..2 {
                let mut got = vec![f64::NAN; plan.kurtogram_len()];
                plan.kurtogram_into(&x, &mut scratch, &mut got).unwrap();
                for (i, (a, b)) in got.iter().zip(&want).enumerate() {
                    assert!(
                        (a.is_nan() && b.is_nan()) || (a - b).abs() < 1e-9 * b.abs().max(1.0),
                        "n {n} {prewhiten:?} K[{i}]: {a} vs {b}"
                    );
                }
                plan.process(&x, 29.95, &geom, &mut scratch, &mut r)
                    .unwrap();
            }
            // The SES of the band it chose, by the definition.
            let (nb, j) = (
                plan.kurtogram_layout()
                    .iter()
                    .find(|(l, _)| *l == r.band.level)
                    .unwrap()
                    .1,
                r.band.index,
            );
            let (start, bins) = (j * half / nb, half / nb);
            let mut zs = vec![Complex::new(0.0, 0.0); n];
            for k in start..start + bins {
                if in_range(k) {
                    zs[k] = if prewhiten == Prewhitening::SelectionOnly {
                        raw[k]
                    } else {
                        w[k]
                    } * 2.0;
                }
            }
            let z: Vec<Complex<f64>> = dft(&zs, 1.0).iter().map(|c| c / n as f64).collect();
            let e2: Vec<f64> = z.iter().map(|c| c.norm_sqr()).collect();
            let mean = e2.iter().sum::<f64>() / n as f64;
            let ec: Vec<Complex<f64>> = e2.iter().map(|v| Complex::new(v - mean, 0.0)).collect();
            let e = dft(&ec, -1.0);
            let top = r.ses().iter().fold(0.0f64, |m, v| m.max(*v));
            for k in 0..=half {
                let want = match k {
                    0 => 0.0,
                    k if n % 2 == 0 && k == half => e[k].norm() / n as f64,
                    k => 2.0 * e[k].norm() / n as f64,
                };
                assert!(
                    (r.ses()[k] - want).abs() <= 1e-10 * top,
                    "n {n} ses[{k}]: {} vs {want}",
                    r.ses()[k]
                );
            }
            // The chosen band has the largest kurtosis of the candidates (all bands with at least half
            // their bins in range, the width rule being off).
            let mut best = f64::NEG_INFINITY;
            let mut slot = 0;
            for (_, nb) in plan.kurtogram_layout() {
                let bins = half / nb;
                for j in 0..nb {
                    let start = j * half / nb;
                    let kept = (start..start + bins).filter(|&k| in_range(k)).count();
                    if 2 * kept >= bins {
                        best = best.max(want[slot]);
                    }
                    slot += 1;
                }
            }
            assert!(
                (r.band.kurtosis - best).abs() < 1e-9,
                "{} vs {best}",
                r.band.kurtosis
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Errors: no panic on bad input.

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let plan = PhysicsPlan::new(PhysicsOptions::default(), 1024, 12_000.0).unwrap();
    let mut s = plan.make_scratch();
    let mut r = plan.make_result();
    let g = BearingGeometry::SKF_6205;
    let x = vec![0.0f32; 1024];
    assert_eq!(
        plan.process(&x[..1000], 30.0, &g, &mut s, &mut r),
        Err(PhysicsError::Length {
            what: "window",
            expected: 1024,
            got: 1000
        })
    );
    let mut bad = x.clone();
    bad[17] = f32::NAN;
    assert_eq!(
        plan.process(&bad, 30.0, &g, &mut s, &mut r),
        Err(PhysicsError::NonFinite { index: 17 })
    );
    for fr in [0.0, -3.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            plan.process(&x, fr, &g, &mut s, &mut r),
            Err(PhysicsError::ShaftRate { .. })
        ));
    }
    let broken = BearingGeometry {
        balls: 0,
        ..BearingGeometry::SKF_6205
    };
    assert!(matches!(
        plan.process(&x, 30.0, &broken, &mut s, &mut r),
        Err(PhysicsError::Geometry(_))
    ));
    // Scratch and result of another plan.
    let other = PhysicsPlan::new(PhysicsOptions::default(), 2048, 12_000.0).unwrap();
    let mut s2 = other.make_scratch();
    assert!(matches!(
        plan.process(&x, 30.0, &g, &mut s2, &mut r),
        Err(PhysicsError::Length { .. })
    ));
    let mut r2 = other.make_result();
    assert!(matches!(
        plan.process(&x, 30.0, &g, &mut s, &mut r2),
        Err(PhysicsError::Length { .. })
    ));
    // A silent window and an absurd speed (every line above Nyquist) are valid: zeros, no lines.
    plan.process(&x, 30.0, &g, &mut s, &mut r).unwrap();
    assert!(r.statistics().iter().all(|v| *v == 0.0));
    plan.process(&x, 50_000.0, &g, &mut s, &mut r).unwrap();
    assert!(!r.band.candidate);
    assert!(r.detections.iter().all(|d| d.lines_in_range() == 0));
    // Plan errors.
    assert_eq!(
        PhysicsPlan::new(PhysicsOptions::default(), 10, 12_000.0).unwrap_err(),
        PhysicsPlanError::WindowTooShort { len: 10, min: 64 }
    );
    assert!(matches!(
        PhysicsPlan::new(PhysicsOptions::default(), 1024, 0.0),
        Err(PhysicsPlanError::SampleRate { .. })
    ));
    let mut o = PhysicsOptions::default();
    o.kurtogram.band_lo_hz = 7000.0;
    assert!(matches!(
        PhysicsPlan::new(o, 1024, 12_000.0),
        Err(PhysicsPlanError::Option {
            field: "kurtogram.band_lo_hz",
            ..
        })
    ));
    let mut o = PhysicsOptions::default();
    o.detection.harmonics = 9;
    assert!(matches!(
        PhysicsPlan::new(o, 1024, 12_000.0),
        Err(PhysicsPlanError::Option {
            field: "detection.harmonics",
            ..
        })
    ));
    // Options round-trip through serde.
    let json = serde_json::to_string(&PhysicsOptions::default()).unwrap();
    let back: PhysicsOptions = serde_json::from_str(&json).unwrap();
    assert_eq!(back, PhysicsOptions::default());
}

// ---------------------------------------------------------------------------------------------------
// The white-noise null behind the default thresholds.

/// Re-measures the statistics' null on Gaussian white noise (fewer windows than the 4096 behind
/// `WHITE_NOISE_Q99_DB`, measured with `examples/null.rs`) and checks that the default thresholds hold
/// the false-alarm rate near α = 1 %: at most 3 % of 400 fresh windows per length and defect.
#[test]
fn white_noise_default_thresholds() {
    let g = BearingGeometry::SKF_6205;
    let fr = 1797.0 / 60.0;
    let cal = Calibration::white_noise_default();
    let mut rng = Gauss(777);
    for n in [2048usize, 8192] {
        let windows = if n == 8192 { 150 } else { 400 };
        let plan = PhysicsPlan::new(PhysicsOptions::default(), n, 12_000.0).unwrap();
        let mut s = plan.make_scratch();
        let mut r = plan.make_result();
        let mut x = vec![0.0f64; n];
        let mut cols: Vec<Vec<f64>> = vec![Vec::new(); 4];
        let mut alarms = [0usize; 4];
        for _ in 0..windows {
            x.iter_mut().for_each(|v| *v = rng.normal());
            plan.process(&x, fr, &g, &mut s, &mut r).unwrap();
            for (d, hit) in cal.detected(&r).iter().enumerate() {
                alarms[d] += usize::from(*hit);
                cols[d].push(r.statistics()[d]);
            }
        }
        for d in 0..4 {
            let q = quantile_inverted_cdf(&mut cols[d], 0.99);
            assert!(
                alarms[d] * 100 <= 3 * windows,
                "n {n} defect {d}: {} false alarms in {windows}, q99 {q}",
                alarms[d]
            );
            // The measured quantile is near the stored one (the null does not drift with the code).
            assert!(
                (q - WHITE_NOISE_Q99_DB[d]).abs() < 1.5,
                "n {n} defect {d}: q99 {q} vs stored {}",
                WHITE_NOISE_Q99_DB[d]
            );
        }
        assert_eq!(
            cal.thresholds_db[0],
            WHITE_NOISE_Q99_DB[0] + DEFAULT_GUARD_DB
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// Simulated bearings.

struct Case {
    fs: f64,
    rpm: f64,
    geometry: BearingGeometry,
    resonance_hz: f64,
    n: usize,
}

fn defect_of(fault: BearingFault) -> Option<Defect> {
    match fault {
        BearingFault::Normal => None,
        BearingFault::Inner => Some(Defect::InnerRace),
        BearingFault::Outer => Some(Defect::OuterRace),
        BearingFault::Ball => Some(Defect::Ball),
    }
}

/// Detects outer, inner and ball faults at their frequencies and calls healthy windows healthy, at 12 and
/// 48 kHz, for two geometries and speeds; the evidence puts its largest mass on the right component.
#[test]
fn simulated_faults_are_found_at_their_frequencies() {
    let cases = [
        Case {
            fs: 12_000.0,
            rpm: 1797.0,
            geometry: BearingGeometry::SKF_6205,
            resonance_hz: 3_000.0,
            n: 8192,
        },
        Case {
            fs: 12_000.0,
            rpm: 1200.0,
            geometry: other_geometry(),
            resonance_hz: 4_000.0,
            n: 8192,
        },
        Case {
            fs: 48_000.0,
            rpm: 1730.0,
            geometry: BearingGeometry::SKF_6205,
            resonance_hz: 9_000.0,
            n: 16_384,
        },
        Case {
            fs: 48_000.0,
            rpm: 2400.0,
            geometry: other_geometry(),
            resonance_hz: 12_000.0,
            n: 16_384,
        },
    ];
    let cal = Calibration::white_noise_default();
    let ev = EvidenceOptions::default();
    for c in &cases {
        let plan = PhysicsPlan::new(PhysicsOptions::default(), c.n, c.fs).unwrap();
        let mut s = plan.make_scratch();
        let mut r = plan.make_result();
        for (seed, fault) in [
            BearingFault::Normal,
            BearingFault::Outer,
            BearingFault::Inner,
            BearingFault::Ball,
        ]
        .into_iter()
        .enumerate()
        {
            let o = BearingSimOptions {
                fault,
                fs: c.fs,
                rpm: c.rpm,
                seconds: 3.0 * c.n as f64 / c.fs,
                geometry: c.geometry,
                resonance_hz: c.resonance_hz,
                seed: seed as u64 + 11,
                ..Default::default()
            };
            let x = simulate_bearing(&o).unwrap();
            for w in 0..3 {
                let win = &x[w * c.n..(w + 1) * c.n];
                plan.process(win, c.rpm / 60.0, &c.geometry, &mut s, &mut r)
                    .unwrap();
                let what = format!(
                    "fs {} rpm {} {:?} window {w}: stats {:.1?} band {:?}",
                    c.fs,
                    c.rpm,
                    fault,
                    r.statistics(),
                    r.band
                );
                let masses = evidence_masses(&r, &cal, &ev).unwrap();
                let top = (0..5)
                    .max_by(|&a, &b| masses[a].total_cmp(&masses[b]))
                    .unwrap();
                match defect_of(fault) {
                    None => {
                        assert!(
                            cal.detected(&r).iter().all(|d| !d),
                            "healthy flagged: {what}"
                        );
                        // No baseline, no health: with the white-noise thresholds a line-free window
                        // is Θ; with thresholds fitted on healthy windows it is evidence of health.
                        assert!(
                            masses[Component::Normal.index()] == 0.0
                                && masses[Component::Theta.index()] == 1.0,
                            "{what} {masses:?}"
                        );
                        let fitted = Calibration {
                            source: CalibrationSource::Healthy,
                            ..cal
                        };
                        let m = evidence_masses(&r, &fitted, &ev).unwrap();
                        let top = (0..5).max_by(|&a, &b| m[a].total_cmp(&m[b])).unwrap();
                        assert_eq!(top, Component::Normal.index(), "{what} {m:?}");
                    }
                    Some(d) => {
                        let ex = cal.exceedances(&r);
                        assert!(ex[d.index()] > 3.0, "missed: {what}");
                        // The fault's own family is the strongest of the three the simulator can make.
                        for other in [Defect::InnerRace, Defect::OuterRace, Defect::Ball] {
                            if other != d {
                                assert!(
                                    r.statistics()[d.index()] > r.statistics()[other.index()] + 3.0,
                                    "{other:?} rivals: {what}"
                                );
                            }
                        }
                        assert_eq!(top, Component::of(d).index(), "{what} {masses:?}");
                        // Its first carrier was found within the ±2 % tolerance of the expected line.
                        let det = r.detection(d);
                        let carrier = det.lines().iter().find(|l| l.sideband == 0).unwrap();
                        assert!(
                            (carrier.found_hz - carrier.expected_hz).abs()
                                <= 0.02 * carrier.expected_hz + r.ses_bin_hz,
                            "{what} {carrier:?}"
                        );
                        assert!(r.band.kurtosis > 1.0, "{what}");
                    }
                }
            }
        }
    }
}

/// With healthy windows to calibrate on, the fitted thresholds sit above every healthy statistic seen
/// and below the faults'.
#[test]
fn calibration_on_simulated_healthy_windows() {
    let n = 4096;
    let fs = 12_000.0;
    let plan = PhysicsPlan::new(PhysicsOptions::default(), n, fs).unwrap();
    let mut s = plan.make_scratch();
    let mut r = plan.make_result();
    let g = BearingGeometry::SKF_6205;
    let healthy = simulate_bearing(&BearingSimOptions {
        seconds: 60.0 * n as f64 / fs,
        seed: 3,
        ..Default::default()
    })
    .unwrap();
    let stats: Vec<[f64; 4]> = healthy
        .chunks_exact(n)
        .map(|w| {
            plan.process(w, 1797.0 / 60.0, &g, &mut s, &mut r).unwrap();
            r.statistics()
        })
        .collect();
    let cal = Calibration::fit(&stats, 0.01, DEFAULT_GUARD_DB).unwrap();
    assert_eq!(cal.n_windows, 60);
    for row in &stats {
        for (v, t) in row.iter().zip(&cal.thresholds_db) {
            assert!(v < t);
        }
    }
    let outer = simulate_bearing(&BearingSimOptions {
        fault: BearingFault::Outer,
        seconds: 2.0 * n as f64 / fs,
        seed: 4,
        ..Default::default()
    })
    .unwrap();
    plan.process(&outer[..n], 1797.0 / 60.0, &g, &mut s, &mut r)
        .unwrap();
    // Detected, and far the strongest (the other families may brush their tight healthy thresholds where
    // their lines fall near BPFO's harmonics).
    let ex = cal.exceedances(&r);
    assert!(ex[1] > 6.0, "{ex:?}");
    assert!([0, 2, 3].iter().all(|&d| ex[1] > ex[d] + 6.0), "{ex:?}");
}

/// A simulated outer-race fault under a speed ramp (1200 → 1800 rpm in 1.5 s, `rpm_end` of the
/// simulator): at the mean speed the defect's lines smear over ±20 % and the family is lost; resampled
/// to constant shaft angle with the simulator's speed channel ([`OrderResampler`]), the stage run in
/// orders (a "sample rate" of samples per revolution, a shaft rate of 1) finds it.
#[test]
fn order_tracking_recovers_a_defect_under_a_speed_ramp() {
    use robodiag_physics::order::OrderResampler;
    use robodiag_sim::bearing::simulate_speed_rpm;
    let o = BearingSimOptions {
        fault: BearingFault::Outer,
        rpm: 1200.0,
        rpm_end: Some(1800.0),
        seconds: 1.5,
        seed: 5,
        ..BearingSimOptions::default()
    };
    let x = simulate_bearing(&o).unwrap();
    let speed: Vec<f64> = simulate_speed_rpm(&o)
        .unwrap()
        .iter()
        .map(|&r| f64::from(r) / 60.0)
        .collect();
    let n = x.len();
    let g = BearingGeometry::SKF_6205;
    // Without tracking: the window at its mean speed.
    let n_raw = 16_384;
    let plan = PhysicsPlan::new(PhysicsOptions::default(), n_raw, o.fs).unwrap();
    let mut s = plan.make_scratch();
    let mut r = plan.make_result();
    let mean_fr = speed[..n_raw].iter().sum::<f64>() / n_raw as f64;
    plan.process(&x[..n_raw], mean_fr, &g, &mut s, &mut r)
        .unwrap();
    let smeared = r.detection(Defect::OuterRace).statistic_db;
    // Tracked: 256 samples per revolution (12 kHz at 2800 rpm), 8192 of them (32 revolutions).
    let spr = 256;
    let tracker = OrderResampler::new(n, o.fs, spr).unwrap();
    let mut scratch = vec![0.0; tracker.scratch_len()];
    let mut orders = vec![0.0; 16_384];
    let m = tracker
        .process(&x, &speed, &mut scratch, &mut orders)
        .unwrap();
    let m_plan = 8192;
    assert!(m >= m_plan, "{m} resampled values");
    let mut opts = PhysicsOptions::default();
    // 500 Hz at 1500 rpm is 20 orders.
    opts.kurtogram.band_lo_hz = 20.0;
    let plan = PhysicsPlan::new(opts, m_plan, spr as f64).unwrap();
    let mut s = plan.make_scratch();
    let mut r = plan.make_result();
    plan.process(&orders[..m_plan], 1.0, &g, &mut s, &mut r)
        .unwrap();
    let tracked = r.detection(Defect::OuterRace).statistic_db;
    eprintln!("outer race: {tracked:.2} dB order-tracked, {smeared:.2} dB at the mean speed");
    let cal = Calibration::white_noise_default();
    assert!(
        cal.detected(&r)[Defect::OuterRace.index()],
        "tracked {tracked} dB"
    );
    assert!(
        tracked > smeared + 5.0,
        "tracked {tracked} dB vs {smeared} dB at the mean speed"
    );
    assert!(r.detection(Defect::InnerRace).statistic_db < tracked / 2.0);
}

/// The detection rate of the inner race on `windows` simulated windows at noise `noise`, each window alone
/// and with the mean of the last 4 (one steady speed).
fn inner_race_rates(noise: f64, windows: usize) -> (usize, usize) {
    let (fs, n, rpm) = (12_000.0, 8192, 1797.0);
    let x = simulate_bearing(&BearingSimOptions {
        fault: BearingFault::Inner,
        fs,
        rpm,
        noise,
        seconds: (windows * n) as f64 / fs,
        seed: 41,
        ..Default::default()
    })
    .unwrap();
    let plan = PhysicsPlan::new(PhysicsOptions::default(), n, fs).unwrap();
    let (mut s, mut r) = (plan.make_scratch(), plan.make_result());
    let mut avg = plan.make_average(4).unwrap();
    let cal = Calibration::white_noise_default();
    let g = BearingGeometry::SKF_6205;
    let (mut alone, mut averaged) = (0, 0);
    let w: Vec<f64> = x.iter().map(|&v| f64::from(v)).collect();
    for c in w.chunks_exact(n) {
        plan.process(c, rpm / 60.0, &g, &mut s, &mut r).unwrap();
        alone += usize::from(cal.detected(&r)[Defect::InnerRace.index()]);
        plan.average(&mut avg, true, &mut s, &mut r);
        let hits = cal.detected(&r);
        // The mean never names another component than the fault's.
        assert!(
            !hits[Defect::OuterRace.index()] && !hits[Defect::Ball.index()],
            "{r:?}"
        );
        averaged += usize::from(hits[Defect::InnerRace.index()]);
    }
    (alone, averaged)
}

#[test]
fn a_family_too_weak_for_one_window_stands_out_of_the_mean_of_four() {
    // Noise that hides the inner race's family in about half the single windows (13 of 24 found alone,
    // 23 with the mean when this was written).
    let windows = 24;
    let (alone, averaged) = inner_race_rates(0.5, windows);
    assert!(
        averaged >= alone + windows / 4 && averaged * 2 >= windows,
        "inner race detected in {alone} windows alone, {averaged} with the mean, of {windows}"
    );
}

#[test]
fn the_mean_keeps_the_white_noise_false_alarm_rate_and_restarts_on_a_speed_change() {
    let g = BearingGeometry::SKF_6205;
    let cal = Calibration::white_noise_default();
    let n = 8192;
    let plan = PhysicsPlan::new(PhysicsOptions::default(), n, 12_000.0).unwrap();
    let (mut s, mut r) = (plan.make_scratch(), plan.make_result());
    let mut avg = plan.make_average(4).unwrap();
    let mut rng = Gauss(4242);
    let mut x = vec![0.0f64; n];
    let windows = 200;
    let mut alarms = [0usize; 4];
    for _ in 0..windows {
        x.iter_mut().for_each(|v| *v = rng.normal());
        plan.process(&x, 1797.0 / 60.0, &g, &mut s, &mut r).unwrap();
        plan.average(&mut avg, true, &mut s, &mut r);
        for (d, hit) in cal.detected(&r).iter().enumerate() {
            alarms[d] += usize::from(*hit);
        }
    }
    assert_eq!((avg.len(), r.averaged_windows), (4, 4));
    for (d, a) in alarms.iter().enumerate() {
        assert!(
            a * 100 <= 3 * windows,
            "defect {d}: {a} false alarms in {windows}"
        );
    }
    // A shaft rate 2 % off: the mean restarts with this window alone.
    plan.process(&x, 1.02 * 1797.0 / 60.0, &g, &mut s, &mut r)
        .unwrap();
    plan.average(&mut avg, true, &mut s, &mut r);
    assert_eq!(
        (avg.len(), r.averaged_windows, r.from_average),
        (1, 0, [false; 4])
    );
    // A window that does not join reads the mean without adding to it.
    plan.process(&x, 1.02 * 1797.0 / 60.0, &g, &mut s, &mut r)
        .unwrap();
    plan.average(&mut avg, true, &mut s, &mut r);
    plan.process(&x, 1.02 * 1797.0 / 60.0, &g, &mut s, &mut r)
        .unwrap();
    plan.average(&mut avg, false, &mut s, &mut r);
    assert_eq!((avg.len(), r.averaged_windows), (2, 2));
    avg.clear();
    assert!(avg.is_empty());
    assert!(plan.make_average(0).is_err() && plan.make_average(65).is_err());
}
