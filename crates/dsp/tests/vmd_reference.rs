//! The planned [`VmdPlan`] against a slow, obviously-correct transcription of the algorithm.
//!
//! `slow_vmd` below is vmdpy 0.2's `VMD` (and, for [`VmdVariant::Paper`], Dragomiretskiy & Zosso 2014,
//! Algorithm 2) written out line by line in plain complex arithmetic: the full `T = 2N`-bin fftshifted
//! spectrum (rustfft, no real-FFT tricks, no phase rotation, the negative half computed and not assumed
//! to stay zero), one mode update at a time as the equation reads, the centre frequency as the
//! power-weighted mean over the positive half, the dual update with the full sum over the modes,
//! vmdpy's convergence measure, reconstruction by Hermitian completion and an inverse FFT of each mode.
//! The only deliberate departures from vmdpy are the ones the plan documents: odd lengths keep every
//! sample (one more mirrored sample behind than in front), modes are returned sorted by centre frequency,
//! and the initial centre frequencies are the plan's (which covers the seeded random init).
//!
//! The fast plan (half spectrum, real arithmetic, stripes, shared divisions, SIMD, FMA) must agree with it
//! to rounding: equal iteration counts, centre frequencies within 1e-10 cycles per sample, modes within
//! 1e-9 of the signal's peak, for several seeds, sizes (odd and even), K, inits, τ, the DC mode, and both
//! variants. An `f32` plan must agree with the `f64` reference to `f32` accuracy.

use std::f64::consts::PI;

use robodiag_dsp::vmd::{VmdInit, VmdOptions, VmdPlan, VmdVariant};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex64;

/// The reference's result: modes `K × N` sorted by centre frequency, the final centre frequencies
/// (sorted), and the number of sweeps.
struct Slow {
    modes: Vec<Vec<f64>>,
    omega: Vec<f64>,
    iterations: usize,
}

/// vmdpy's `np.fft.fftshift` for an even length: `out[i] = x[(i + T/2) mod T]`.
fn fftshift(x: &[Complex64]) -> Vec<Complex64> {
    let t = x.len();
    (0..t).map(|i| x[(i + t / 2) % t]).collect()
}

/// `np.fft.ifftshift` (the same as `fftshift` for an even length).
fn ifftshift(x: &[Complex64]) -> Vec<Complex64> {
    fftshift(x)
}

fn fft(x: &[Complex64]) -> Vec<Complex64> {
    let mut y = x.to_vec();
    FftPlanner::new().plan_fft_forward(y.len()).process(&mut y);
    y
}

/// Inverse FFT with NumPy's `1/T` scaling.
fn ifft(x: &[Complex64]) -> Vec<Complex64> {
    let mut y = x.to_vec();
    FftPlanner::new().plan_fft_inverse(y.len()).process(&mut y);
    let t = y.len() as f64;
    y.iter().map(|z| z / t).collect()
}

/// VMD as written. `omega0` are the initial centre frequencies (cycles per sample).
fn slow_vmd(x: &[f64], opts: &VmdOptions, omega0: &[f64]) -> Slow {
    let paper = opts.variant == VmdVariant::Paper;
    let k_modes = opts.k;
    let n = x.len();

    // Mirror extension: the first ⌊N/2⌋ samples reversed in front, the rest reversed behind.
    let front = n / 2;
    let mut f_mirr = Vec::with_capacity(2 * n);
    for i in (0..front).rev() {
        f_mirr.push(x[i]);
    }
    f_mirr.extend_from_slice(x);
    for i in (front..n).rev() {
        f_mirr.push(x[i]);
    }
    let t = f_mirr.len();
    let tf = t as f64;

    // Time and frequency grids: t = (1..T)/T, freqs = t − 0.5 − 1/T.
    let freqs: Vec<f64> = (1..=t).map(|i| (i as f64 / tf - 0.5) - 1.0 / tf).collect();

    // Spectrum, shifted, with the negative half zeroed.
    let f_mirr_c: Vec<Complex64> = f_mirr.iter().map(|&v| Complex64::new(v, 0.0)).collect();
    let f_hat = fftshift(&fft(&f_mirr_c));
    let mut f_hat_plus = f_hat.clone();
    for v in &mut f_hat_plus[..t / 2] {
        *v = Complex64::new(0.0, 0.0);
    }

    // Reference: 1 + α(ω − ω_k)²; Paper: 1 + 2α(ω − ω_k)².
    let alpha = if paper { 2.0 * opts.alpha } else { opts.alpha };
    let zero = Complex64::new(0.0, 0.0);
    let mut u_old = vec![vec![zero; t]; k_modes];
    let mut omega_old = omega0.to_vec();
    let mut lambda = vec![zero; t];
    let mut sum_uk = vec![zero; t];
    let mut n_sweeps = 0;
    // The state returned (Reference: the one before the last sweep).
    let (u_ret, omega_ret) = loop {
        let mut u_new = vec![vec![zero; t]; k_modes];
        let mut omega_new = omega_old.clone();
        for k in 0..k_modes {
            // The accumulator of the other modes, as vmdpy keeps it.
            let incoming = if k == 0 {
                &u_old[k_modes - 1]
            } else {
                &u_new[k - 1]
            };
            for m in 0..t {
                sum_uk[m] = incoming[m] + sum_uk[m] - u_old[k][m];
            }
            // The Wiener filter update.
            for m in 0..t {
                let dw = freqs[m] - omega_old[k];
                let denom = 1.0 + alpha * dw * dw;
                let numer = if paper {
                    f_hat_plus[m] - sum_uk[m] + lambda[m] / 2.0
                } else {
                    f_hat_plus[m] - sum_uk[m] - lambda[m] / 2.0
                };
                u_new[k][m] = numer / denom;
            }
            // The centre of gravity of the mode's power over the positive half.
            if !(opts.dc && k == 0) {
                let mut num = 0.0;
                let mut den = 0.0;
                for m in t / 2..t {
                    let power = u_new[k][m].norm_sqr();
                    num += freqs[m] * power;
                    den += power;
                }
                omega_new[k] = if den > 0.0 { num / den } else { omega_old[k] };
            }
        }
        // Dual ascent (Paper: λ += τ(f − Σu); Reference: λ += τ(Σu − f)).
        for m in 0..t {
            let total: Complex64 = (0..k_modes).map(|k| u_new[k][m]).sum();
            let step = opts.tau * (total - f_hat_plus[m]);
            lambda[m] = if paper {
                lambda[m] - step
            } else {
                lambda[m] + step
            };
        }
        n_sweeps += 1;
        // Convergence.
        let converged = if paper {
            let mut rel = 0.0;
            for k in 0..k_modes {
                let change: f64 = (0..t).map(|m| (u_new[k][m] - u_old[k][m]).norm_sqr()).sum();
                let size: f64 = (0..t).map(|m| u_old[k][m].norm_sqr()).sum();
                rel += if size > 0.0 {
                    change / size
                } else if change > 0.0 {
                    f64::INFINITY
                } else {
                    0.0
                };
            }
            rel < opts.tol
        } else {
            let mut u_diff = f64::EPSILON;
            for k in 0..k_modes {
                let change: f64 = (0..t).map(|m| (u_new[k][m] - u_old[k][m]).norm_sqr()).sum();
                u_diff += change / tf;
            }
            u_diff <= opts.tol
        };
        let capped = n_sweeps >= opts.max_iterations;
        if converged || capped {
            if paper {
                break (u_new, omega_new);
            }
            break (u_old, omega_old);
        }
        u_old = u_new;
        omega_old = omega_new;
    };

    // Reconstruction: Hermitian completion of each mode's positive half, inverse FFT, real part, crop.
    let mut modes = Vec::with_capacity(k_modes);
    for u_plus in &u_ret {
        let mut u_hat = vec![zero; t];
        for j in 0..t / 2 {
            u_hat[t / 2 + j] = u_plus[t / 2 + j];
        }
        for j in 1..t / 2 {
            u_hat[t / 2 - j] = u_plus[t / 2 + j].conj();
        }
        // Index 0 is the Nyquist bin (−0.5 cycles per sample).
        u_hat[0] = if paper {
            zero
        } else {
            // vmdpy: u_hat[0] = conj(u_hat[-1]), the highest positive bin.
            u_hat[t - 1].conj()
        };
        let u = ifft(&ifftshift(&u_hat));
        modes.push(
            u[front..front + n]
                .iter()
                .map(|z| z.re)
                .collect::<Vec<f64>>(),
        );
    }
    // Sort by centre frequency (ties by index).
    let mut order: Vec<usize> = (0..k_modes).collect();
    order.sort_by(|&i, &j| omega_ret[i].total_cmp(&omega_ret[j]).then(i.cmp(&j)));
    Slow {
        modes: order.iter().map(|&i| modes[i].clone()).collect(),
        omega: order.iter().map(|&i| omega_ret[i]).collect(),
        iterations: n_sweeps,
    }
}

/// Tones (amplitude, cycles per sample, phase) plus seeded uniform noise (SplitMix64).
fn signal(n: usize, seed: u64, noise: f64) -> Vec<f64> {
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / 9_007_199_254_740_992.0
    };
    let tones: Vec<(f64, f64, f64)> = (0..4)
        .map(|i| {
            let a = 1.0 / (1.0 + i as f64);
            let f = 0.005 + 0.1 * i as f64 + 0.08 * next();
            (a, f, 2.0 * PI * next())
        })
        .collect();
    (0..n)
        .map(|i| {
            let t = i as f64;
            tones
                .iter()
                .map(|&(a, f, p)| a * (2.0 * PI * f * t + p).cos())
                .sum::<f64>()
                + noise * (next() - 0.5)
        })
        .collect()
}

struct Case {
    n: usize,
    seed: u64,
    opts: VmdOptions,
}

fn cases() -> Vec<Case> {
    let r = VmdOptions::reference;
    let p = VmdOptions::paper;
    vec![
        Case {
            n: 64,
            seed: 1,
            opts: r(1, 500.0),
        },
        Case {
            n: 256,
            seed: 2,
            opts: r(3, 2000.0),
        },
        Case {
            n: 257,
            seed: 3,
            opts: VmdOptions {
                init: VmdInit::Zero,
                ..r(2, 1000.0)
            },
        },
        Case {
            n: 500,
            seed: 4,
            opts: VmdOptions {
                tau: 0.1,
                ..r(4, 2000.0)
            },
        },
        Case {
            n: 613,
            seed: 5,
            opts: VmdOptions {
                dc: true,
                ..r(3, 1500.0)
            },
        },
        Case {
            n: 1000,
            seed: 6,
            opts: VmdOptions {
                init: VmdInit::Random { seed: 9 },
                ..r(5, 2000.0)
            },
        },
        Case {
            n: 1024,
            seed: 7,
            opts: r(8, 2000.0),
        },
        Case {
            n: 800,
            seed: 8,
            opts: VmdOptions {
                init: VmdInit::Given(vec![0.01, 0.1, 0.2, 0.3]),
                tol: 1e-9,
                ..r(4, 3000.0)
            },
        },
        Case {
            n: 300,
            seed: 11,
            opts: VmdOptions {
                max_iterations: 7,
                ..r(3, 2000.0)
            },
        },
        Case {
            n: 256,
            seed: 12,
            opts: p(3, 2000.0),
        },
        Case {
            n: 511,
            seed: 13,
            opts: VmdOptions {
                tau: 0.05,
                init: VmdInit::Zero,
                ..p(2, 800.0)
            },
        },
        Case {
            n: 700,
            seed: 14,
            opts: VmdOptions {
                dc: true,
                tol: 1e-6,
                ..p(4, 2000.0)
            },
        },
        Case {
            n: 1024,
            seed: 15,
            opts: VmdOptions {
                tol: 1e-6,
                ..p(8, 2000.0)
            },
        },
        Case {
            n: 400,
            seed: 16,
            opts: VmdOptions {
                init: VmdInit::Random { seed: 3 },
                ..p(3, 2000.0)
            },
        },
    ]
}

#[test]
fn planned_vmd_matches_the_slow_reference() {
    for (i, c) in cases().iter().enumerate() {
        let x = signal(c.n, c.seed, 0.3);
        let plan = VmdPlan::<f64>::new(c.n, c.opts.clone()).unwrap();
        let slow = slow_vmd(&x, &c.opts, plan.initial_center_frequencies());
        let fast = plan.decompose(&x).unwrap();
        let tag = format!(
            "case {i} (N={} K={} {:?} init={:?} tau={} dc={})",
            c.n, c.opts.k, c.opts.variant, c.opts.init, c.opts.tau, c.opts.dc
        );
        assert_eq!(fast.iterations(), slow.iterations, "{tag}: iterations");
        assert!(
            slow.iterations >= 2,
            "{tag}: a case must run more than one sweep"
        );
        let dw = fast
            .center_frequencies()
            .iter()
            .zip(&slow.omega)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(dw <= 1e-10, "{tag}: centre frequencies differ by {dw:e}");
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut du = 0.0f64;
        for (k, mode) in slow.modes.iter().enumerate() {
            assert_eq!(fast.mode(k).len(), c.n, "{tag}: mode {k} length");
            for (a, b) in fast.mode(k).iter().zip(mode) {
                du = du.max((a - b).abs());
            }
        }
        assert!(
            du <= 1e-9 * peak,
            "{tag}: modes differ by {du:e} (peak {peak})"
        );
        println!(
            "{tag}: {} sweeps, |dw| <= {dw:.1e}, |du| <= {du:.1e}",
            slow.iterations
        );
        // The modes carry the signal: they are not all zero.
        let energy: f64 = fast.modes().iter().map(|v| v * v).sum();
        assert!(energy > 0.01 * c.n as f64, "{tag}: modes are (nearly) zero");
    }
}

#[test]
fn f32_plan_agrees_with_the_f64_reference() {
    for (n, k, seed) in [(512, 3, 21), (1000, 4, 22), (2500, 8, 23)] {
        let x = signal(n, seed, 0.1);
        let opts = VmdOptions::reference(k, 2000.0);
        let plan = VmdPlan::<f32>::new(n, opts.clone()).unwrap();
        let slow = slow_vmd(&x, &opts, plan.initial_center_frequencies());
        let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        let fast = plan.decompose(&x32).unwrap();
        let tag = format!("f32 N={n} K={k}");
        // Rounding can move the stopping sweep by a few; the result barely changes near convergence.
        let di = fast.iterations().abs_diff(slow.iterations);
        assert!(
            di <= 3 + slow.iterations / 20,
            "{tag}: iterations {} vs {}",
            fast.iterations(),
            slow.iterations
        );
        let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (kk, (mode, w)) in slow.modes.iter().zip(&slow.omega).enumerate() {
            let dw = (fast.center_frequencies()[kk] - w).abs();
            assert!(dw < 1e-4, "{tag}: mode {kk} centre frequency off by {dw:e}");
            let du = fast
                .mode(kk)
                .iter()
                .zip(mode)
                .map(|(a, b)| (f64::from(*a) - b).abs())
                .fold(0.0, f64::max);
            assert!(
                du < 2e-3 * peak,
                "{tag}: mode {kk} off by {du:e} (peak {peak})"
            );
        }
    }
}
