//! `robodiag_dsp::resample::{ResamplerPlan, Resampler}` against `scipy.signal.resample_poly` (vectors made by
//! `tests/data/resample_poly/gen_resample_poly.py`), against slow obviously-correct references (zero-stuff,
//! convolve, pick; a direct windowed sinc at every output's position), and for streaming, time stamps and
//! the filter's stated response.

use robodiag_dsp::resample::{
    Resampler, ResamplerKind, ResamplerMethod, ResamplerOptions, ResamplerPlan,
};
use std::f64::consts::PI;

/// A deterministic test signal: two tones and a pseudo-random ±0.1 wobble.
fn signal(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let r = (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
            (i as f64 * 0.05).sin() + 0.4 * (i as f64 * 0.9 + 0.2).cos() + 0.2 * r
        })
        .collect()
}

/// Runs `x` through a fresh resampler in chunks of `chunk`, the output buffer full of garbage each call.
fn run_chunked(plan: &ResamplerPlan, x: &[f64], chunk: usize) -> Vec<f64> {
    let mut r = Resampler::new(plan);
    let mut out = Vec::new();
    let mut buf = vec![f64::NAN; Resampler::max_output_len(plan, chunk)];
    for part in x.chunks(chunk) {
        buf.iter_mut().for_each(|v| *v = f64::NAN);
        let want = r.output_len(part.len());
        assert!(want <= Resampler::max_output_len(plan, part.len()));
        let first = r.next_output_index();
        let n = r.process(part, &mut buf);
        assert_eq!(n, want, "output_len is exact");
        assert_eq!(r.next_output_index(), first + n as u64);
        out.extend_from_slice(&buf[..n]);
    }
    out
}

/// Varying chunk sizes (1, 2, 3, …, 600, then again), to cross every pass boundary.
fn run_ragged(plan: &ResamplerPlan, x: &[f64]) -> Vec<f64> {
    let mut r = Resampler::new(plan);
    let mut out = Vec::new();
    let (mut at, mut len) = (0, 1);
    while at < x.len() {
        let end = (at + len).min(x.len());
        let mut buf = vec![-7.5; Resampler::max_output_len(plan, end - at)];
        let n = r.process(&x[at..end], &mut buf);
        out.extend_from_slice(&buf[..n]);
        at = end;
        len = len * 7 % 601 + 1;
    }
    out
}

fn assert_same_bits(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (p, q)) in a.iter().zip(b).enumerate() {
        assert_eq!(p.to_bits(), q.to_bits(), "{what}: output {i}: {p} vs {q}");
    }
}

fn peak(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

#[test]
fn matches_scipy_resample_poly_in_any_chunking() {
    let text = include_str!("data/resample_poly/resample_poly_golden.json");
    let golden: serde_json::Value = serde_json::from_str(text).unwrap();
    let cases = golden["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for case in cases {
        let vec = |k: &str| -> Vec<f64> {
            case[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let num = |k: &str| case[k].as_u64().unwrap();
        let (fs_in, fs_out) = (num("input_hz") as f64, num("output_hz") as f64);
        let (x, y) = (vec("x"), vec("y"));
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        assert_eq!(
            plan.kind(),
            ResamplerKind::Rational {
                up: num("up"),
                down: num("down")
            }
        );
        // The filter: scipy's, every `taps_every`-th tap.
        assert_eq!(plan.taps().len() as u64, num("taps_len"));
        let every = num("taps_every") as usize;
        let tap_peak = peak(plan.taps());
        for (i, (a, b)) in plan
            .taps()
            .iter()
            .step_by(every)
            .zip(vec("taps"))
            .enumerate()
        {
            assert!(
                (a - b).abs() < 1e-13 * tap_peak,
                "{fs_in}: tap {} {a} vs scipy {b}",
                i * every
            );
        }
        // Output j ≥ D is scipy's y[j − D]; every output the stream writes has its inputs, so none is near
        // scipy's end padding. Bound: 1e-12 of the peak (the filter sums ≈ 100 products of order 1).
        let d = plan.delay();
        let tol = 1e-12 * peak(&y);
        let whole = run_chunked(&plan, &x, x.len());
        assert!(
            whole.len() > d + y.len() * 9 / 10,
            "{fs_in}: {}",
            whole.len()
        );
        assert!(whole.len() - d <= y.len());
        let mut worst = 0.0f64;
        for (j, v) in whole.iter().enumerate().skip(d) {
            worst = worst.max((v - y[j - d]).abs());
        }
        assert!(worst <= tol, "{fs_in} -> {fs_out}: max error {worst}");
        eprintln!(
            "{fs_in} -> {fs_out}: max |stream - scipy| = {worst:e} (peak {})",
            peak(&y)
        );
        for chunk in [1, 7, 64, 513, 1000] {
            assert_same_bits(
                &run_chunked(&plan, &x, chunk),
                &whole,
                &format!("{fs_in} chunk {chunk}"),
            );
        }
        assert_same_bits(&run_ragged(&plan, &x), &whole, &format!("{fs_in} ragged"));
    }
}

/// Zero-stuff by `up`, convolve with the taps, take output `j` at upsampled time `j · down − lead` where
/// `lead = D · down − half` (so output `j` is the zero-phase output `j − D`); as many outputs as have their
/// newest input.
fn reference_rational(x: &[f64], taps: &[f64], up: usize, down: usize, d: usize) -> Vec<f64> {
    let half = (taps.len() - 1) / 2;
    assert_eq!(d, half.div_ceil(down), "D = ⌈half / down⌉");
    let lead = (d * down - half) as i64;
    let mut xup = vec![0.0; x.len() * up];
    for (n, &v) in x.iter().enumerate() {
        xup[n * up] = v;
    }
    let count = (x.len() * up + lead as usize).div_ceil(down);
    (0..count)
        .map(|j| {
            let t = (j * down) as i64 - lead;
            let mut acc = 0.0;
            for (k, &h) in taps.iter().enumerate() {
                let m = t - k as i64;
                if m >= 0 && (m as usize) < xup.len() {
                    acc += h * xup[m as usize];
                }
            }
            acc
        })
        .collect()
}

#[test]
fn rational_matches_the_slow_reference_over_ratios_and_chunkings() {
    for (fs_in, fs_out) in [
        (20_000.0, 12_000.0),
        (25_600.0, 12_000.0),
        (12_000.0, 20_000.0),
        (8_000.0, 12_000.0),
        (48_000.0, 12_000.0),
        (12_000.0, 24_000.0),
        (44_100.0, 48_000.0),
        (3.5, 2.0),
    ] {
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        let ResamplerKind::Rational { up, down } = plan.kind() else {
            panic!("{fs_in} -> {fs_out} should be rational");
        };
        let x = signal(1500, up * 31 + down);
        let want = reference_rational(&x, plan.taps(), up as usize, down as usize, plan.delay());
        let got = run_chunked(&plan, &x, x.len());
        assert_eq!(got.len(), want.len(), "{fs_in} -> {fs_out}");
        let tol = 1e-12 * peak(&want).max(1.0);
        for (j, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(
                (a - b).abs() <= tol,
                "{fs_in} -> {fs_out} [{j}]: {a} vs {b}"
            );
        }
        for chunk in [1, 2, 5, 511, 512, 1000] {
            assert_same_bits(
                &run_chunked(&plan, &x, chunk),
                &got,
                &format!("{fs_in} -> {fs_out} chunk {chunk}"),
            );
        }
        assert_same_bits(&run_ragged(&plan, &x), &got, "ragged");
    }
}

fn bessel_i0(x: f64) -> f64 {
    // Σ ((x/2)^k / k!)², summed to 60 terms.
    (0..60)
        .scan(1.0f64, |term, k| {
            if k > 0 {
                *term *= (x / 2.0) * (x / 2.0) / (k as f64 * k as f64);
            }
            Some(*term)
        })
        .sum()
}

/// The continuous Kaiser-windowed sinc (β = 5) at `t` input samples: cutoff `c` of the input Nyquist,
/// half-length `10 / c` input samples.
fn prototype(t: f64, c: f64) -> f64 {
    let half = 10.0 / c;
    if t.abs() > half {
        return 0.0;
    }
    let ct = c * t;
    let sinc = if ct == 0.0 {
        1.0
    } else {
        (PI * ct).sin() / (PI * ct)
    };
    let r = t / half;
    c * sinc * bessel_i0(5.0 * (1.0 - r * r).max(0.0).sqrt()) / bessel_i0(5.0)
}

/// The direct windowed sinc: output `j` at input position `τ = (j − D) · fs_in / fs_out`, weights
/// `prototype(τ − n)` over the `2 m` inputs around it (`m = ⌊10 / c⌋ + 1`) normalised to sum 1, zero history;
/// as many outputs as have their newest input.
fn reference_direct(x: &[f64], fs_in: f64, fs_out: f64, d: usize) -> Vec<f64> {
    let c = (fs_out / fs_in).min(1.0);
    let m = (10.0 / c).floor() as i64 + 1;
    let step = fs_in / fs_out;
    let mut y = Vec::new();
    for j in 0.. {
        let tau = (j as f64 - d as f64) * step;
        let i = tau.floor() as i64;
        if i + m >= x.len() as i64 {
            break;
        }
        let (mut acc, mut sum) = (0.0, 0.0);
        for n in i - m + 1..=i + m {
            let w = prototype(tau - n as f64, c);
            sum += w;
            if n >= 0 {
                acc += w * x[n as usize];
            }
        }
        y.push(acc / sum);
    }
    y
}

#[test]
fn arbitrary_ratio_matches_the_direct_sinc_within_the_stated_bound() {
    let arbitrary = ResamplerOptions {
        method: ResamplerMethod::Arbitrary,
        ..ResamplerOptions::default()
    };
    for (fs_in, fs_out, options) in [
        (12_000.048, 12_000.0, ResamplerOptions::default()),
        (44_100.5, 12_000.0, ResamplerOptions::default()),
        (12_000.0, 31_999.9, ResamplerOptions::default()),
        (20_000.0, 12_000.0, arbitrary),
        (
            12_000.048,
            12_000.0,
            ResamplerOptions {
                phases: 64,
                ..arbitrary
            },
        ),
    ] {
        let plan = ResamplerPlan::with_options(fs_in, fs_out, options).unwrap();
        assert_eq!(
            plan.kind(),
            ResamplerKind::Arbitrary {
                phases: options.phases
            }
        );
        let bound = plan.error_bound();
        // The stated size of the bound: ≈ 8 c² / P².
        let c = (fs_out / fs_in).min(1.0);
        let p = options.phases as f64;
        assert!(
            bound > 0.0 && bound < 12.0 * c * c / (p * p),
            "{fs_in}: bound {bound}"
        );
        let x = signal(2000, 5);
        let want = reference_direct(&x, fs_in, fs_out, plan.delay());
        let got = run_chunked(&plan, &x, x.len());
        assert_eq!(got.len(), want.len(), "{fs_in} -> {fs_out}");
        let tol = bound * peak(&x);
        let mut worst = 0.0f64;
        for (a, b) in got.iter().zip(&want) {
            worst = worst.max((a - b).abs());
        }
        assert!(
            worst <= tol,
            "{fs_in} -> {fs_out}: error {worst} above the bound {tol}"
        );
        eprintln!("{fs_in} -> {fs_out} P={p}: max error {worst:e}, bound {tol:e}");
        // …and the bound is not vacuous: the measured error is within 100× of it.
        assert!(worst * 100.0 > tol, "{fs_in}: error {worst}, bound {tol}");
        for chunk in [1, 3, 512, 777] {
            assert_same_bits(
                &run_chunked(&plan, &x, chunk),
                &got,
                &format!("{fs_in} chunk {chunk}"),
            );
        }
        assert_same_bits(&run_ragged(&plan, &x), &got, "ragged");
    }
}

#[test]
fn arbitrary_path_agrees_with_scipy_within_its_interpolation_error() {
    // 20 000 -> 12 000 forced onto the arbitrary path samples the same prototype as resample_poly's filter
    // (which normalises its whole filter, not each phase): agreement to 2e-4 of the peak.
    let text = include_str!("data/resample_poly/resample_poly_golden.json");
    let golden: serde_json::Value = serde_json::from_str(text).unwrap();
    let case = &golden["cases"][1];
    assert_eq!(case["input_hz"].as_u64(), Some(20_000));
    let vec = |k: &str| -> Vec<f64> {
        case[k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (x, y) = (vec("x"), vec("y"));
    let plan = ResamplerPlan::with_options(
        20_000.0,
        12_000.0,
        ResamplerOptions {
            method: ResamplerMethod::Arbitrary,
            ..ResamplerOptions::default()
        },
    )
    .unwrap();
    let got = run_chunked(&plan, &x, 100);
    let d = plan.delay();
    let mut worst = 0.0f64;
    for (j, v) in got.iter().enumerate().skip(d) {
        worst = worst.max((v - y[j - d]).abs());
    }
    assert!(worst < 2e-4 * peak(&y), "error {worst}");
    eprintln!(
        "arbitrary path vs resample_poly 20000 -> 12000: {worst:e} (peak {})",
        peak(&y)
    );
}

/// `|H(f)| / up` of the designed filter, `f` in units of the cutoff.
fn gain(taps: &[f64], up: f64, rate: f64, f: f64) -> f64 {
    let w = PI * f / rate;
    let (mut re, mut im) = (0.0, 0.0);
    for (k, &h) in taps.iter().enumerate() {
        re += h * (w * k as f64).cos();
        im -= h * (w * k as f64).sin();
    }
    (re * re + im * im).sqrt() / up
}

#[test]
fn filter_response_meets_the_stated_edges() {
    for (fs_in, fs_out) in [
        (20_000.0, 12_000.0),
        (51_200.0, 12_000.0),
        (12_000.0, 20_000.0),
        (24_000.0, 12_000.0),
        (48_000.0, 12_000.0),
    ] {
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        let ResamplerKind::Rational { up, down } = plan.kind() else {
            panic!("rational");
        };
        let rate = up.max(down) as f64;
        let taps = plan.taps();
        assert!((taps.iter().sum::<f64>() / up as f64 - 1.0).abs() < 1e-12);
        // Passband 0..=0.8 fc: within ±0.25 %.
        for i in 0..=80 {
            let f = i as f64 / 100.0;
            let g = gain(taps, up as f64, rate, f);
            assert!((g - 1.0).abs() <= 0.0025, "{fs_in}: gain {g} at {f} fc");
        }
        // Half gain at fc.
        let g = gain(taps, up as f64, rate, 1.0);
        assert!((g - 0.5).abs() < 0.01, "{fs_in}: gain {g} at fc");
        // Stopband from 1.2 fc to the upsampled Nyquist: at least 54 dB down.
        let floor = 10f64.powf(-54.0 / 20.0);
        let points = 600;
        for i in 0..=points {
            let f = 1.2 + (rate - 1.2) * i as f64 / points as f64;
            let g = gain(taps, up as f64, rate, f);
            assert!(g <= floor, "{fs_in}: gain {g} at {f} fc");
        }
        // Just inside the transition band the filter is not yet down 54 dB: the edge is where it says.
        assert!(gain(taps, up as f64, rate, 1.1) > floor);
    }
}

/// Resamples a tone and returns the largest `|y_j − A sin(ω · input_position(j))|` after the warm-up.
fn tone_error(plan: &ResamplerPlan, cycles_per_input: f64, expected_amplitude: f64) -> f64 {
    let n = 6000;
    let w = 2.0 * PI * cycles_per_input;
    let x: Vec<f64> = (0..n).map(|i| (w * i as f64).sin()).collect();
    let y = run_chunked(plan, &x, 257);
    let settle = plan.delay() * 3 + 10;
    y.iter()
        .enumerate()
        .skip(settle)
        .map(|(j, v)| (v - expected_amplitude * (w * plan.input_position(j as u64)).sin()).abs())
        .fold(0.0, f64::max)
}

#[test]
fn outputs_sit_at_their_input_positions_and_the_stopband_holds() {
    for (fs_in, fs_out) in [
        (51_200.0, 12_000.0),
        (48_828.0, 12_000.0),
        (12_000.048, 12_000.0),
        (12_000.0, 31_999.9),
    ] {
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        let fc = plan.cutoff_hz();
        // A passband tone at 0.5 fc lands on sin(ω · input_position(j)) within the ripple: a timestamp off
        // by a tenth of an input sample would miss by more.
        let err = tone_error(&plan, 0.5 * fc / fs_in, 1.0);
        assert!(err < 0.003, "{fs_in} -> {fs_out}: passband error {err}");
        // A tone at 1.3 fc (above the output Nyquist when downsampling, if below the input's) comes out at
        // least 54 dB down.
        if 1.3 * fc < 0.5 * fs_in {
            let leak = tone_error(&plan, 1.3 * fc / fs_in, 0.0);
            assert!(leak < 0.002, "{fs_in} -> {fs_out}: stopband leak {leak}");
        }
    }
}

#[test]
fn input_positions_follow_the_ratio() {
    let plan = ResamplerPlan::new(48_828.0, 12_000.0).unwrap();
    let d = plan.delay() as u64;
    assert_eq!(plan.input_position(d), 0.0);
    assert_eq!(plan.input_position(d + 1000), 4069.0);
    assert!((plan.input_position(d + 1) - 4.069).abs() < 1e-15);
    assert!(plan.input_position(0) < 0.0);
    // A long stream: 10¹² outputs in, the position is still exact to the rounding of the f64.
    let far = plan.input_position(d + 1_000_000_000_000);
    assert_eq!(far, 4_069_000_000_000.0);
    let arb = ResamplerPlan::new(12_000.048, 12_000.0).unwrap();
    let d = arb.delay() as u64;
    assert_eq!(arb.input_position(d), 0.0);
    let step = 12_000.048 / 12_000.0;
    for j in [1u64, 7, 12_345, 1 << 40] {
        let want = j as f64 * step;
        assert!(
            (arb.input_position(d + j) - want).abs() <= want * 1e-15,
            "{j}"
        );
    }
    // The delay is the filter's half-length: about 10 output samples downsampling, 10 inputs upsampling.
    assert_eq!(ResamplerPlan::new(51_200.0, 12_000.0).unwrap().delay(), 10);
    assert_eq!(ResamplerPlan::new(20_000.0, 12_000.0).unwrap().delay(), 10);
    assert_eq!(arb.delay(), 11);
}

#[test]
fn reset_starts_over_and_empty_input_writes_nothing() {
    for (fs_in, fs_out) in [(51_200.0, 12_000.0), (12_000.048, 12_000.0)] {
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        let x = signal(3000, 9);
        let first = run_chunked(&plan, &x, 100);
        let mut r = Resampler::new(&plan);
        let mut buf = vec![0.0; Resampler::max_output_len(&plan, x.len())];
        assert_eq!(r.process(&[], &mut buf), 0);
        r.process(&signal(999, 1), &mut buf);
        r.reset();
        assert_eq!(r.next_output_index(), 0);
        let n = r.process(&x, &mut buf);
        assert_same_bits(&buf[..n], &first, "after reset");
    }
}
