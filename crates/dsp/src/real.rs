//! The float types the planned stages run on (`f32` and `f64`), the finite check every stage shares
//! ([`all_finite`], [`first_non_finite`]) and the fixed-lane sums whose bits do not depend on the CPU
//! ([`sum_lanes`], [`lane_map_sum`]).

use core::fmt::Debug;
use core::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

use multiversion::multiversion;

/// A real sample type (`f32` or `f64`); sealed, so only those two implement it.
pub trait Real:
    Copy
    + Send
    + Sync
    + Debug
    + Default
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + sealed::Sealed
    + 'static
{
    /// Zero.
    const ZERO: Self;
    /// One.
    const ONE: Self;
    /// Converts from `f64` (rounding for `f32`).
    fn from_f64(v: f64) -> Self;
    /// Converts to `f64` (exact).
    fn to_f64(self) -> f64;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Neither NaN nor infinite.
    fn is_finite(self) -> bool;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

macro_rules! impl_real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}
impl_real!(f32);
impl_real!(f64);

/// Whether every value of `x` is finite (neither NaN nor infinite); `true` for an empty slice.
///
/// The one finite check of the workspace (the DSP plans, the feature extractor and the stream front call it on
/// every window or block). Branch-free and vectorised: `Σ 0·x[i]`, kept in sixteen partial sums, is 0 (or
/// −0) while every sample is finite and NaN as soon as one is NaN or infinite; compiled for AVX-512, AVX2,
/// AVX and NEON besides the baseline and picked at run time (`multiversion`, no `unsafe`).
///
/// ```
/// use robodiag_dsp::real::all_finite;
/// assert!(all_finite(&[0.0f32, -1.5, 3e38]));
/// assert!(!all_finite(&[0.0f64, f64::NAN]));
/// ```
#[multiversion(targets(
    "x86_64+avx512f+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+avx",
    "aarch64+neon"
))]
pub fn all_finite<T: Real>(x: &[T]) -> bool {
    const L: usize = 16;
    let chunks = x.chunks_exact(L);
    let tail = chunks.remainder();
    let mut acc = [T::ZERO; L];
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += v * T::ZERO;
        }
    }
    let s = tail.iter().fold(T::ZERO, |s, &v| s + v * T::ZERO);
    acc.iter().fold(s, |s, &a| s + a) == T::ZERO
}

/// Index of the first value of `x` that is NaN or infinite, if any.
///
/// [`all_finite`] first (the usual case: every sample finite, one vectorised pass); the position is
/// searched for only when it fails.
///
/// ```
/// use robodiag_dsp::real::first_non_finite;
/// assert_eq!(first_non_finite(&[1.0f64, 2.0, 3.0]), None);
/// assert_eq!(first_non_finite(&[1.0f32, f32::INFINITY, f32::NAN]), Some(1));
/// ```
pub fn first_non_finite<T: Real>(x: &[T]) -> Option<usize> {
    if all_finite(x) {
        None
    } else {
        x.iter().position(|v| !v.is_finite())
    }
}

/// Number of partial sums [`lane_map_sum`] keeps.
pub const SUM_LANES: usize = 64;

/// `Σ f(x[i])` in [`SUM_LANES`] partial sums: lane `j` adds `x[j]`, `x[j + 64]`, …, the lanes are then added
/// pairwise, then the remainder (`len % 64` values) in order.
///
/// The lanes are independent addition chains, which the compiler keeps in vector registers (one running sum
/// must be added in order and neither vectorises nor hides the addition latency). The lane count is fixed,
/// not taken from the CPU, so the result is the same bits on every machine and with every vector width; it
/// may differ from an in-order sum in the last bits. `#[inline(always)]`: inside a function compiled for
/// wider vectors (`multiversion`) it is compiled for them too.
///
/// ```
/// use robodiag_dsp::real::{lane_map_sum, sum_lanes};
/// let x: Vec<f64> = (0..100).map(f64::from).collect();
/// assert_eq!(sum_lanes(&x), 4950.0);
/// assert_eq!(lane_map_sum(&x, |v| v * v), 328_350.0);
/// ```
#[inline(always)]
pub fn lane_map_sum(x: &[f64], f: impl Fn(f64) -> f64) -> f64 {
    let mut acc = [0.0; SUM_LANES];
    let chunks = x.chunks_exact(SUM_LANES);
    let rest = chunks.remainder();
    for c in chunks {
        let c: &[f64; SUM_LANES] = c.try_into().expect("chunks of SUM_LANES");
        for j in 0..SUM_LANES {
            acc[j] += f(c[j]);
        }
    }
    let mut n = SUM_LANES;
    while n > 1 {
        n /= 2;
        for i in 0..n {
            acc[i] += acc[i + n];
        }
    }
    rest.iter().fold(acc[0], |s, &v| s + f(v))
}

/// `Σ x[i]` as [`lane_map_sum`] adds it: vectorisable, the same bits on every CPU.
#[inline(always)]
pub fn sum_lanes(x: &[f64]) -> f64 {
    lane_map_sum(x, |v| v)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check<T: Real>(from: fn(f64) -> T, bad: [T; 3]) {
        for n in [0usize, 1, 7, 15, 16, 17, 31, 32, 33, 100, 1096] {
            let x: Vec<T> = (0..n)
                .map(|i| from((i as f64 * 0.37).sin() * 1e3 - 1.0))
                .collect();
            assert!(all_finite(&x), "n={n}");
            assert_eq!(first_non_finite(&x), None);
            for b in bad {
                for at in [0, n / 2, n.saturating_sub(1)] {
                    if n == 0 {
                        continue;
                    }
                    let mut y = x.clone();
                    y[at] = b;
                    if at + 1 < n {
                        y[n - 1] = b; // a later one is not reported
                    }
                    assert!(!all_finite(&y), "n={n} at={at} {b:?}");
                    assert_eq!(first_non_finite(&y), Some(at), "n={n} {b:?}");
                }
            }
        }
    }

    #[test]
    fn every_nan_or_infinity_is_found_at_its_first_place() {
        check::<f64>(|v| v, [f64::NAN, f64::INFINITY, f64::NEG_INFINITY]);
        check::<f32>(|v| v as f32, [f32::NAN, f32::INFINITY, f32::NEG_INFINITY]);
        // The largest finite values and the smallest subnormals are finite.
        assert!(all_finite(&[f64::MAX, f64::MIN, 5e-324, -0.0]));
        assert!(all_finite(&[f32::MAX, f32::MIN, 1e-45, -0.0]));
    }
}

/// `|c|`: `sqrt(re² + im²)` where the squares neither overflow nor underflow (every value a window of
/// samples gives in practice), else `hypot` (exact over the whole range, but several times slower).
#[inline]
pub fn magnitude(c: rustfft::num_complex::Complex<f64>) -> f64 {
    let s = c.re * c.re + c.im * c.im;
    if s.is_finite() && s >= 1e-290 {
        s.sqrt()
    } else {
        c.norm()
    }
}

#[cfg(test)]
mod magnitude_tests {
    use super::magnitude;
    use rustfft::num_complex::Complex;

    #[test]
    fn magnitude_is_hypot_over_the_whole_range() {
        for (re, im) in [
            (3.0, 4.0),
            (1e200, 1e200),
            (1e-200, 3e-200),
            (0.0, 0.0),
            (-2.5, 1e-3),
            (f64::MAX, 0.0),
        ] {
            let c = Complex::new(re, im);
            let (got, want) = (magnitude(c), c.norm());
            assert!(
                (got - want).abs() <= 4.0 * f64::EPSILON * want,
                "{c}: {got} vs {want}"
            );
        }
        assert!(magnitude(Complex::new(f64::NAN, 0.0)).is_nan());
    }
}
