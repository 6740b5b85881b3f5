//! The stage's per-bin loops, written branch-free so that they vectorise, and compiled for AVX2 and AVX
//! (and NEON) besides the baseline, picked at run time (`multiversion`, no `unsafe`).
//!
//! Each computes what its scalar form did, with the same operations in the same order per bin, so the same
//! bits; only sums kept in partial sums ([`kurtosis_sums`]) may differ from in-order sums in the last bits
//! (a fixed lane count, so the same bits on every CPU). A bin whose `|c|²` underflows or overflows is left
//! to the caller's exact (`hypot`) path: the kernels say whether they met one.

use rustfft::num_complex::Complex;

/// The `|c|²` for which [`robodiag_dsp::real::magnitude`] is `√|c|²` (its fast path).
pub(crate) const FAST_LO: f64 = 1e-290;
/// See [`FAST_LO`].
pub(crate) const FAST_HI: f64 = f64::MAX;

/// Whether `s = |c|²` is in the fast range.
#[inline(always)]
pub(crate) fn fast(s: f64) -> bool {
    (FAST_LO..=FAST_HI).contains(&s)
}

/// `c / |c|` on the bins whose `|c|²` is in the fast range, 0 where `c` is 0; every other bin is left
/// as it was. Returns false when a bin was left.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
pub(crate) fn unit_modulus(spec: &mut [Complex<f64>]) -> bool {
    let mut all = true;
    for c in spec.iter_mut() {
        let s = c.re * c.re + c.im * c.im;
        let ok = fast(s);
        let zero = s == 0.0;
        let m = if ok { s.sqrt() } else { 1.0 };
        let keep = if zero { 0.0 } else { 1.0 };
        *c = Complex::new(c.re / m * keep, c.im / m * keep);
        all &= ok | zero;
    }
    all
}

/// `out[i] = |c[i]|² · scale · scale` (`out` as long as `c`).
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
pub(crate) fn squared_moduli(c: &[Complex<f64>], scale: f64, out: &mut [f64]) {
    for (o, z) in out.iter_mut().zip(c) {
        *o = (z.re * z.re + z.im * z.im) * scale * scale;
    }
}

/// `out[i] = |c[i]| · scale` where `|c[i]|²` is in the fast range or 0 (`out[i]` left otherwise);
/// returns false when a bin was left.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
pub(crate) fn moduli(c: &[Complex<f64>], scale: f64, out: &mut [f64]) -> bool {
    let mut all = true;
    for (o, z) in out.iter_mut().zip(c) {
        let s = z.re * z.re + z.im * z.im;
        let ok = fast(s) || s == 0.0;
        *o = if ok { s.sqrt() * scale } else { *o };
        all &= ok;
    }
    all
}

/// Partial sums [`kurtosis_sums`] keeps.
pub(crate) const KURTOSIS_LANES: usize = 8;

/// `(Σ |c|², Σ |c|⁴)`, each in [`KURTOSIS_LANES`] partial sums (lane `j` takes `c[j]`, `c[j + 8]`, …),
/// added in lane order, then the remainder in order.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
pub(crate) fn kurtosis_sums(c: &[Complex<f64>]) -> (f64, f64) {
    const L: usize = KURTOSIS_LANES;
    let (mut a2, mut a4) = ([0.0f64; L], [0.0f64; L]);
    let chunks = c.chunks_exact(L);
    let rest = chunks.remainder();
    for chunk in chunks {
        let chunk: &[Complex<f64>; L] = chunk.try_into().expect("chunks of KURTOSIS_LANES");
        for j in 0..L {
            let p = chunk[j].re * chunk[j].re + chunk[j].im * chunk[j].im;
            a2[j] += p;
            a4[j] += p * p;
        }
    }
    let (mut s2, mut s4) = (0.0, 0.0);
    for j in 0..L {
        s2 += a2[j];
        s4 += a4[j];
    }
    for v in rest {
        let p = v.re * v.re + v.im * v.im;
        s2 += p;
        s4 += p * p;
    }
    (s2, s4)
}

/// `row[i] = v[i]²`.
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
pub(crate) fn squares(v: &[f64], row: &mut [f64]) {
    for (r, &x) in row.iter_mut().zip(v) {
        *r = x * x;
    }
}

/// `mean[i] = √((Σ_rows row[i]) · inv)`, the rows added in order (`rows` holds whole rows of
/// `mean.len()`).
#[multiversion::multiversion(targets("x86_64+avx2+fma", "x86_64+avx", "aarch64+neon"))]
pub(crate) fn rms_of_rows(rows: &[f64], inv: f64, mean: &mut [f64]) {
    mean.fill(0.0);
    for row in rows.chunks_exact(mean.len()) {
        for (m, &p) in mean.iter_mut().zip(row) {
            *m += p;
        }
    }
    for m in mean.iter_mut() {
        *m = (*m * inv).sqrt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use robodiag_dsp::real::magnitude;

    fn bins() -> Vec<Complex<f64>> {
        let mut c: Vec<Complex<f64>> = (0..37)
            .map(|i| Complex::new((i as f64 * 0.7).sin() * 3.0, (i as f64 * 1.3).cos() - 0.2))
            .collect();
        c[3] = Complex::new(0.0, 0.0);
        c[5] = Complex::new(1e-160, -2e-160); // |c|² underflows the fast range
        c[9] = Complex::new(1e200, 1e200); // |c|² overflows
        c
    }

    #[test]
    fn the_kernels_equal_their_scalar_forms_and_leave_the_extreme_bins() {
        let c = bins();
        let mut u = c.clone();
        assert!(!unit_modulus(&mut u));
        for (i, (got, x)) in u.iter().zip(&c).enumerate() {
            match i {
                3 => assert_eq!(*got, Complex::new(0.0, 0.0)),
                5 | 9 => assert_eq!(got, x, "bin {i} left as it was"),
                _ => {
                    let m = magnitude(*x);
                    assert_eq!(*got, Complex::new(x.re / m, x.im / m), "bin {i}");
                }
            }
        }
        let mut ok = c.clone();
        ok[5] = Complex::new(0.5, 0.5);
        ok[9] = Complex::new(-2.0, 0.0);
        assert!(unit_modulus(&mut ok));

        let mut out = vec![-1.0; c.len()];
        assert!(!moduli(&c, 0.25, &mut out));
        for (i, (got, x)) in out.iter().zip(&c).enumerate() {
            match i {
                5 | 9 => assert_eq!(*got, -1.0, "bin {i} left"),
                3 => assert_eq!(*got, 0.0),
                _ => assert_eq!(*got, magnitude(*x) * 0.25, "bin {i}"),
            }
        }
        squared_moduli(&c[..4], 0.5, &mut out[..4]);
        for (got, x) in out.iter().zip(&c[..4]) {
            assert_eq!(*got, x.norm_sqr() * 0.5 * 0.5);
        }
    }

    #[test]
    fn the_kurtosis_sums_are_the_in_order_sums_to_rounding() {
        for len in [0usize, 1, 7, 8, 9, 31, 682] {
            let c: Vec<Complex<f64>> = (0..len)
                .map(|i| Complex::new((i as f64 * 0.37).sin(), (i as f64 * 0.11).cos()))
                .collect();
            let (s2, s4) = kurtosis_sums(&c);
            let w2: f64 = c.iter().map(|v| v.norm_sqr()).sum();
            let w4: f64 = c.iter().map(|v| v.norm_sqr().powi(2)).sum();
            assert!((s2 - w2).abs() <= 1e-13 * w2.max(1.0), "{len}: {s2} {w2}");
            assert!((s4 - w4).abs() <= 1e-13 * w4.max(1.0), "{len}: {s4} {w4}");
        }
    }

    #[test]
    fn the_mean_of_rows_is_the_root_mean_power() {
        let rows = [1.0, 4.0, 9.0, 3.0, 0.0, 7.0];
        let mut mean = [0.0; 3];
        rms_of_rows(&rows, 0.5, &mut mean);
        assert_eq!(mean, [2.0f64.sqrt(), 2.0f64.sqrt(), 8.0f64.sqrt()]);
        let mut row = [0.0; 3];
        squares(&[1.5, -2.0, 0.0], &mut row);
        assert_eq!(row, [2.25, 4.0, 0.0]);
    }
}
