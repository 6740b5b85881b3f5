//! The hot loop: one Gauss–Seidel ADMM sweep over all modes, on the real (phase-rotated) half spectrum.
//!
//! Every quantity at analytic bin `m` is `e^{iφ_m}` times a real number (see the module docs of
//! [`super`]), so a mode update is real arithmetic: the reciprocal of the real Wiener denominator and a
//! dozen multiply-adds per bin.
//!
//! **Bins are independent within a sweep.** Mode `k`'s update reads only the *old* centre frequency
//! `ω_k`, the dual variable, and, per bin, the running sum `s` of the other modes; the new `ω_k` is used
//! only by the next sweep. So the sweep runs stripe by stripe: for a stripe of [`STRIPE`] bins, all `K`
//! modes are updated in turn (vmdpy's order, per bin), while the stripe's spectrum, accumulator, dual and
//! new modes stay in L1 and each old mode is read once; the per-mode sums `Σ|û_k|²`, `Σ ω|û_k|²` and
//! `Σ|û_kⁿ⁺¹ − û_kⁿ|²` are taken in the same pass, in lanes, and added up per stripe in `f64` (so `f32`
//! plans keep accurate centre frequencies and convergence measures). The paper's `Σ|û_kⁿ|²` is the
//! previous sweep's `Σ|û_k|²` (the same values summed in the same order), so it costs nothing.
//!
//! **Shared divisions.** Division is the slowest instruction here and its throughput per element does not
//! improve with vector width, so bins go in groups of four lane vectors `e₀ … e₃` that share one division:
//! `q = 1/((e₀e₁)(e₂e₃))`, `1/e₀ = e₁·(e₂e₃)·q`, and so on. That costs six multiplications and a few ulps
//! (about 1e-15 relative), and is used only when the product of four denominators cannot overflow
//! ([`SweepCoef::pair`]).
//!
//! **CPU dispatch.** [`sweep`] is compiled for AVX-512, AVX2 + FMA, AVX and NEON besides the baseline and
//! picks the best at run time (`multiversion`). `mul_add` is used only in the FMA-compiled versions (in
//! the others it would be a slow library call); the results differ at rounding level only.

use multiversion::multiversion;
use multiversion::target::target_cfg_f;

use super::VmdFloat;

/// Bins per stripe (a multiple of every group size [`G64`], [`G32`]).
const STRIPE: usize = 256;
/// Lanes per vector for `f64` (one AVX-512 register) and the group of four such vectors.
const L64: usize = 8;
const G64: usize = 4 * L64;
/// Lanes per vector for `f32` and its group.
const L32: usize = 16;
const G32: usize = 4 * L32;

/// Sums one mode update produces.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ModeSums {
    /// `Σ |û_k|²` over the analytic bins.
    pub p: f64,
    /// `Σ ω |û_k|²`.
    pub fp: f64,
    /// `Σ |û_kⁿ⁺¹ − û_kⁿ|²`.
    pub d: f64,
    /// `Σ |û_kⁿ|²`: the previous sweep's `p` (the caller zeroes the sums before the first sweep).
    pub o: f64,
}

/// Constants of a sweep.
#[derive(Debug, Clone, Copy)]
pub(super) struct SweepCoef<T> {
    /// `α` (Reference) or `2α` (Paper).
    pub alpha: T,
    /// `τ`.
    pub tau: T,
    /// Keep `ω_0` at 0.
    pub dc: bool,
    /// Share divisions between bins (products of four denominators fit the type).
    pub pair: bool,
}

/// Buffers of one sweep. `old`/`new` hold `K` modes of `h` bins each, mode-major.
pub(super) struct SweepBufs<'a, T> {
    /// Rotated real spectrum of the mirrored signal, `h` bins.
    pub f: &'a [T],
    /// Bin frequencies in cycles per sample, `h` bins.
    pub fr: &'a [T],
    /// Dual variable in vmdpy's sign convention (updated in place when `τ ≠ 0`).
    pub lam: &'a mut [T],
    /// Running accumulator of the other modes (vmdpy's `sum_uk`).
    pub s: &'a mut [T],
    /// Modes before the sweep.
    pub old: &'a [T],
    /// Modes after the sweep (written).
    pub new: &'a mut [T],
    /// Centre frequencies before the sweep.
    pub w_old: &'a [f64],
    /// Centre frequencies after the sweep (written).
    pub w_new: &'a mut [f64],
}

/// One sweep; returns per-mode sums through `sums` (length `K`; `sums[k].p` must hold the previous
/// sweep's value, or 0 before the first sweep).
#[multiversion(targets(
    "x86_64+avx512f+avx512vl+avx2+fma",
    "x86_64+avx2+fma",
    "x86_64+avx",
    "aarch64+neon"
))]
pub(super) fn sweep<T: VmdFloat>(c: &SweepCoef<T>, b: SweepBufs<'_, T>, sums: &mut [ModeSums]) {
    let fma = target_cfg_f!(any(target_feature = "fma", target_feature = "neon"));
    let lam_on = c.tau != T::ZERO;
    macro_rules! go {
        ($l:expr, $g:expr) => {
            match (lam_on, c.pair, fma) {
                (false, false, false) => sweep_impl::<T, $l, $g, false, false, false>(c, b, sums),
                (false, false, true) => sweep_impl::<T, $l, $g, false, false, true>(c, b, sums),
                (false, true, false) => sweep_impl::<T, $l, $g, false, true, false>(c, b, sums),
                (false, true, true) => sweep_impl::<T, $l, $g, false, true, true>(c, b, sums),
                (true, false, false) => sweep_impl::<T, $l, $g, true, false, false>(c, b, sums),
                (true, false, true) => sweep_impl::<T, $l, $g, true, false, true>(c, b, sums),
                (true, true, false) => sweep_impl::<T, $l, $g, true, true, false>(c, b, sums),
                (true, true, true) => sweep_impl::<T, $l, $g, true, true, true>(c, b, sums),
            }
        };
    }
    if size_of::<T>() == 4 {
        go!(L32, G32);
    } else {
        go!(L64, G64);
    }
}

/// `a·b + c`, fused only when `FMA` (compiled with the instruction).
#[inline(always)]
fn madd<T: VmdFloat, const FMA: bool>(a: T, b: T, c: T) -> T {
    if FMA { a.mul_add(b, c) } else { a * b + c }
}

/// Lane accumulators of one mode over one stripe (one per vector of a group).
struct Acc<T, const L: usize> {
    p: [V<T, L>; 4],
    fp: [V<T, L>; 4],
    d: [V<T, L>; 4],
}

impl<T: VmdFloat, const L: usize> Acc<T, L> {
    #[inline(always)]
    fn new() -> Self {
        let z = V::splat(T::ZERO);
        Self {
            p: [z; 4],
            fp: [z; 4],
            d: [z; 4],
        }
    }

    /// Adds the lanes into `sums` (in `f64`).
    #[inline(always)]
    fn flush(&self, sums: &mut ModeSums) {
        let total = |a: &[V<T, L>; 4]| -> f64 {
            let mut t = 0.0;
            for l in 0..L {
                t += (a[0].0[l].to_f64() + a[1].0[l].to_f64())
                    + (a[2].0[l].to_f64() + a[3].0[l].to_f64());
            }
            t
        };
        sums.p += total(&self.p);
        sums.fp += total(&self.fp);
        sums.d += total(&self.d);
    }
}

#[inline(always)]
fn sweep_impl<
    T: VmdFloat,
    const L: usize,
    const G: usize,
    const LAM: bool,
    const PAIR: bool,
    const FMA: bool,
>(
    c: &SweepCoef<T>,
    b: SweepBufs<'_, T>,
    sums: &mut [ModeSums],
) {
    debug_assert_eq!(G, 4 * L);
    debug_assert_eq!(STRIPE % G, 0);
    let h = b.f.len();
    let k_modes = b.w_old.len();
    debug_assert_eq!(b.fr.len(), h);
    debug_assert_eq!(b.lam.len(), h);
    debug_assert_eq!(b.s.len(), h);
    debug_assert_eq!(b.old.len(), k_modes * h);
    debug_assert_eq!(b.new.len(), k_modes * h);
    debug_assert_eq!(b.w_new.len(), k_modes);
    debug_assert_eq!(sums.len(), k_modes);
    for m in sums.iter_mut() {
        *m = ModeSums {
            o: m.p,
            ..ModeSums::default()
        };
    }
    let mut start = 0;
    while start < h {
        let end = (start + STRIPE).min(h);
        let f = &b.f[start..end];
        let fr = &b.fr[start..end];
        let s = &mut b.s[start..end];
        let lam = &mut b.lam[start..end];
        for k in 0..k_modes {
            let (done, rest) = b.new.split_at_mut(k * h);
            let cur = &mut rest[start..end];
            let prev = if k == 0 {
                &b.old[(k_modes - 1) * h + start..(k_modes - 1) * h + end]
            } else {
                &done[(k - 1) * h + start..(k - 1) * h + end]
            };
            let old = &b.old[k * h + start..k * h + end];
            let m = Stripe {
                f,
                fr,
                lam: &*lam,
                prev,
                old,
                w: <T as crate::Real>::from_f64(b.w_old[k]),
                alpha: c.alpha,
            };
            let acc = stripe_mode::<T, L, LAM, PAIR, FMA>(&m, s, cur);
            acc.flush(&mut sums[k]);
        }
        if LAM {
            // Dual ascent, λ̂ += τ(Σ_k û_k − f̂): `s` holds the sum of the other modes at the last one.
            let last = &b.new[(k_modes - 1) * h + start..(k_modes - 1) * h + end];
            for (((l, &sv), &v), &fv) in lam.iter_mut().zip(s.iter()).zip(last).zip(f) {
                *l = madd::<T, FMA>(c.tau, (sv + v) - fv, *l);
            }
        }
        start = end;
    }
    for (k, (r, w)) in sums.iter().zip(b.w_new.iter_mut()).enumerate() {
        *w = if c.dc && k == 0 {
            0.0
        } else if r.p > 0.0 {
            r.fp / r.p
        } else {
            // An all-zero mode has no centre; keep the old one (vmdpy would produce NaN here).
            b.w_old[k]
        };
    }
}

/// Read-only inputs of one mode update over one stripe.
struct Stripe<'a, T> {
    f: &'a [T],
    fr: &'a [T],
    lam: &'a [T],
    /// The accumulator's incoming mode: the new `û_{k−1}`, or the old `û_{K−1}` for `k = 0`.
    prev: &'a [T],
    old: &'a [T],
    w: T,
    alpha: T,
}

/// A vector of `L` lanes, written so each operation becomes one packed SIMD instruction (or a few).
#[derive(Clone, Copy)]
struct V<T, const L: usize>([T; L]);

impl<T: VmdFloat, const L: usize> V<T, L> {
    #[inline(always)]
    fn splat(v: T) -> Self {
        Self([v; L])
    }

    // Index loops over the lanes: the form the vectorizer turns into one packed instruction.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn zip(self, o: Self, g: impl Fn(T, T) -> T) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = g(self.0[l], o.0[l]);
        }
        Self(r)
    }

    /// `self · a + b`, fused only when `FMA`.
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn madd<const FMA: bool>(self, a: Self, b: Self) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = madd::<T, FMA>(self.0[l], a.0[l], b.0[l]);
        }
        Self(r)
    }
}

macro_rules! v_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<T: VmdFloat, const L: usize> core::ops::$tr for V<T, L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                self.zip(o, |a, b| a $op b)
            }
        }
    };
}
v_op!(Add, add, +);
v_op!(Sub, sub, -);
v_op!(Mul, mul, *);
v_op!(Div, div, /);

/// Groups of four `L`-lane vectors (and the scalar tail) of a slice.
#[inline(always)]
fn groups<T, const L: usize>(x: &[T]) -> (&[[[T; L]; 4]], &[T]) {
    let (v, t) = x.as_chunks::<L>();
    let (g, gt) = v.as_chunks::<4>();
    let _ = (t, gt);
    (g, &x[g.len() * 4 * L..])
}

#[inline(always)]
fn groups_mut<T, const L: usize>(x: &mut [T]) -> (&mut [[[T; L]; 4]], &mut [T]) {
    let n_g = x.len() / (4 * L);
    let (head, tail) = x.split_at_mut(n_g * 4 * L);
    let (v, _) = head.as_chunks_mut::<L>();
    let (g, _) = v.as_chunks_mut::<4>();
    (g, tail)
}

/// Updates one mode over one stripe: `s ← prev + s − old`, `û ← (f̂ − s − λ̂/2)/(1 + α(ω − ω_k)²)`, and
/// the lane sums.
#[inline(always)]
fn stripe_mode<T: VmdFloat, const L: usize, const LAM: bool, const PAIR: bool, const FMA: bool>(
    m: &Stripe<'_, T>,
    s: &mut [T],
    out: &mut [T],
) -> Acc<T, L> {
    let one = T::ONE;
    let half = <T as crate::Real>::from_f64(0.5);
    let mut acc = Acc::<T, L>::new();
    let (f_g, f_t) = groups::<T, L>(m.f);
    let (r_g, r_t) = groups::<T, L>(m.fr);
    let (l_g, l_t) = groups::<T, L>(m.lam);
    let (p_g, p_t) = groups::<T, L>(m.prev);
    let (o_g, o_t) = groups::<T, L>(m.old);
    let (s_g, s_t) = groups_mut::<T, L>(s);
    let (n_g, n_t) = groups_mut::<T, L>(out);
    let w = V::<T, L>::splat(m.w);
    let alpha = V::<T, L>::splat(m.alpha);
    let vone = V::<T, L>::splat(one);
    let mhalf = V::<T, L>::splat(-half);
    for ((((((f, fr), lam), prev), old), s), out) in f_g
        .iter()
        .zip(r_g)
        .zip(l_g)
        .zip(p_g)
        .zip(o_g)
        .zip(s_g.iter_mut())
        .zip(n_g.iter_mut())
    {
        let mut sm = [vone; 4];
        let mut e = [vone; 4];
        for j in 0..4 {
            sm[j] = (V(prev[j]) + V(s[j])) - V(old[j]);
            s[j] = sm[j].0;
            let d = V(fr[j]) - w;
            e[j] = alpha.madd::<FMA>(d * d, vone);
        }
        // Reciprocals, four bins per division.
        let inv = if PAIR {
            let p01 = e[0] * e[1];
            let p23 = e[2] * e[3];
            let q = vone / (p01 * p23);
            let r01 = p23 * q;
            let r23 = p01 * q;
            [e[1] * r01, e[0] * r01, e[3] * r23, e[2] * r23]
        } else {
            [vone / e[0], vone / e[1], vone / e[2], vone / e[3]]
        };
        for j in 0..4 {
            let num = if LAM {
                mhalf.madd::<FMA>(V(lam[j]), V(f[j]) - sm[j])
            } else {
                V(f[j]) - sm[j]
            };
            let v = num * inv[j];
            out[j] = v.0;
            let dv = v - V(old[j]);
            acc.p[j] = v.madd::<FMA>(v, acc.p[j]);
            acc.fp[j] = (V(fr[j]) * v).madd::<FMA>(v, acc.fp[j]);
            acc.d[j] = dv.madd::<FMA>(dv, acc.d[j]);
        }
    }
    // The bins left over (fewer than a group), one division each.
    let (ap, afp, ad) = (&mut acc.p[0].0[0], &mut acc.fp[0].0[0], &mut acc.d[0].0[0]);
    for ((((((&fv, &frv), &lv), &pv), &ov), sv), nv) in f_t
        .iter()
        .zip(r_t)
        .zip(l_t)
        .zip(p_t)
        .zip(o_t)
        .zip(s_t.iter_mut())
        .zip(n_t.iter_mut())
    {
        let sm = (pv + *sv) - ov;
        *sv = sm;
        let d = frv - m.w;
        let e = madd::<T, FMA>(m.alpha, d * d, one);
        let num = if LAM {
            madd::<T, FMA>(-half, lv, fv - sm)
        } else {
            fv - sm
        };
        let v = num * (one / e);
        *nv = v;
        let dv = v - ov;
        *ap = madd::<T, FMA>(v, v, *ap);
        *afp = madd::<T, FMA>(frv * v, v, *afp);
        *ad = madd::<T, FMA>(dv, dv, *ad);
    }
    acc
}
