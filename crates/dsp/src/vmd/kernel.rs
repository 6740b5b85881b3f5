//! The hot loop: one Gauss–Seidel ADMM sweep over all modes, on the real (phase-rotated) half spectrum.
//!
//! Every quantity at analytic bin `m` is `e^{iφ_m}` times a real number (see the module docs of
//! [`super`]), so a mode update is real arithmetic: the reciprocal of the real Wiener denominator, a dozen
//! multiply-adds, and lane-wise partial sums that the compiler keeps in SIMD registers. Bins go in chunks
//! of [`L`], written statement by statement over the lanes so each statement becomes packed SIMD.
//!
//! Division is the slowest instruction here and its throughput per element does not improve with vector
//! width, so a chunk's eight reciprocals share two divisions: with `p = d₀d₄`, `q = p₀p₂` (pairs of lanes),
//! `1/p₀ = p₂/q`, `1/d₀ = d₄/p₀`, and so on. That costs a few extra multiplications and a few ulps
//! (about 1e-15 relative), and is used only when the product of four denominators cannot overflow
//! ([`SweepCoef::pair`]). Partial sums are flushed to `f64` every [`BLOCK`] bins, so `f32` plans keep
//! accurate centre frequencies and convergence measures.

use super::{VmdFloat, cast};

/// Bins per chunk.
const L: usize = 8;
/// Lanes of the partial sums (`L / 2`: lane `l` sums bins `l` and `l + A` of each chunk).
const A: usize = L / 2;
/// Bins per `f64` flush of the partial sums (a multiple of `L`).
const BLOCK: usize = 256;

/// Sums one mode update produces.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ModeSums {
    /// `Σ |û_k|²` over the analytic bins.
    pub p: f64,
    /// `Σ ω |û_k|²`.
    pub fp: f64,
    /// `Σ |û_kⁿ⁺¹ − û_kⁿ|²`.
    pub d: f64,
    /// `Σ |û_kⁿ|²` (only for the relative criterion, else 0).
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
    /// Also sum `‖û_kⁿ‖²` (relative criterion).
    pub norms: bool,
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

/// One sweep; returns per-mode sums through `sums` (length `K`).
pub(super) fn sweep<T: VmdFloat>(c: &SweepCoef<T>, b: SweepBufs<'_, T>, sums: &mut [ModeSums]) {
    let h = b.f.len();
    let k_modes = b.w_old.len();
    debug_assert_eq!(b.fr.len(), h);
    debug_assert_eq!(b.lam.len(), h);
    debug_assert_eq!(b.s.len(), h);
    debug_assert_eq!(b.old.len(), k_modes * h);
    debug_assert_eq!(b.new.len(), k_modes * h);
    debug_assert_eq!(b.w_new.len(), k_modes);
    debug_assert_eq!(sums.len(), k_modes);
    let lam_on = c.tau != T::ZERO;
    for k in 0..k_modes {
        let (done, rest) = b.new.split_at_mut(k * h);
        let cur = &mut rest[..h];
        let prev = if k == 0 {
            &b.old[(k_modes - 1) * h..]
        } else {
            &done[(k - 1) * h..]
        };
        let old = &b.old[k * h..(k + 1) * h];
        let w = cast::<T>(b.w_old[k]);
        let last = k + 1 == k_modes;
        let m = Mode {
            f: b.f,
            fr: b.fr,
            prev,
            old,
            w,
            alpha: c.alpha,
            tau: c.tau,
        };
        let r = dispatch(&m, lam_on, last, c.norms, c.pair, b.lam, b.s, cur);
        b.w_new[k] = if c.dc && k == 0 {
            0.0
        } else if r.p > 0.0 {
            r.fp / r.p
        } else {
            // An all-zero mode has no centre; keep the old one (vmdpy would produce NaN here).
            b.w_old[k]
        };
        sums[k] = r;
    }
}

/// Read-only inputs of one mode update.
struct Mode<'a, T> {
    f: &'a [T],
    fr: &'a [T],
    /// The accumulator's incoming mode: the new `û_{k−1}`, or the old `û_{K−1}` for `k = 0`.
    prev: &'a [T],
    old: &'a [T],
    w: T,
    alpha: T,
    tau: T,
}

/// Runs [`mode_update`] with the flags as constants.
#[allow(clippy::too_many_arguments, clippy::fn_params_excessive_bools)]
fn dispatch<T: VmdFloat>(
    m: &Mode<'_, T>,
    lam_on: bool,
    last: bool,
    norms: bool,
    pair: bool,
    lam: &mut [T],
    s: &mut [T],
    out: &mut [T],
) -> ModeSums {
    macro_rules! go {
        ($lam:literal, $upd:literal) => {
            match (norms, pair) {
                (false, false) => mode_update::<T, $lam, $upd, false, false>(m, lam, s, out),
                (false, true) => mode_update::<T, $lam, $upd, false, true>(m, lam, s, out),
                (true, false) => mode_update::<T, $lam, $upd, true, false>(m, lam, s, out),
                (true, true) => mode_update::<T, $lam, $upd, true, true>(m, lam, s, out),
            }
        };
    }
    match (lam_on, last) {
        (false, _) => go!(false, false),
        (true, false) => go!(true, false),
        (true, true) => go!(true, true),
    }
}

fn mode_update<
    T: VmdFloat,
    const LAM: bool,
    const UPD: bool,
    const NORM: bool,
    const PAIR: bool,
>(
    m: &Mode<'_, T>,
    lam: &mut [T],
    s: &mut [T],
    out: &mut [T],
) -> ModeSums {
    let h = m.f.len();
    let half = cast::<T>(0.5);
    // Pass 1: the elementwise update (the compiler's loop vectorizer turns it into packed SIMD). With
    // PAIR, bins m and m + h/2 share one division.
    let split = if PAIR { h / 2 } else { 0 };
    let (s_a, s_b) = s.split_at_mut(split);
    let (n_a, n_b) = out.split_at_mut(split);
    let (l_a, l_b) = lam.split_at_mut(split);
    let (p_a, p_b) = m.prev.split_at(split);
    let (o_a, o_b) = m.old.split_at(split);
    let (f_a, f_b) = m.f.split_at(split);
    let (r_a, r_b) = m.fr.split_at(split);
    if PAIR {
        let (s_b, s_c) = s_b.split_at_mut(split);
        let (n_b, n_c) = n_b.split_at_mut(split);
        let (l_b, l_c) = l_b.split_at_mut(split);
        let (p_b, p_c) = p_b.split_at(split);
        let (o_b, o_c) = o_b.split_at(split);
        let (f_b, f_c) = f_b.split_at(split);
        let (r_b, r_c) = r_b.split_at(split);
        let n = split;
        let (s_a, s_b, n_a, n_b) = (&mut s_a[..n], &mut s_b[..n], &mut n_a[..n], &mut n_b[..n]);
        let (p_a, p_b, o_a, o_b) = (&p_a[..n], &p_b[..n], &o_a[..n], &o_b[..n]);
        let (f_a, f_b, r_a, r_b) = (&f_a[..n], &f_b[..n], &r_a[..n], &r_b[..n]);
        if LAM {
            let (l_a, l_b) = (&mut l_a[..n], &mut l_b[..n]);
            for i in 0..n {
                let sa = (p_a[i] + s_a[i]) - o_a[i];
                let sb = (p_b[i] + s_b[i]) - o_b[i];
                s_a[i] = sa;
                s_b[i] = sb;
                let da = r_a[i] - m.w;
                let db = r_b[i] - m.w;
                let ea = T::ONE + m.alpha * (da * da);
                let eb = T::ONE + m.alpha * (db * db);
                let q = T::ONE / (ea * eb);
                let va = ((f_a[i] - sa) - l_a[i] * half) * (eb * q);
                let vb = ((f_b[i] - sb) - l_b[i] * half) * (ea * q);
                n_a[i] = va;
                n_b[i] = vb;
                if UPD {
                    l_a[i] += m.tau * ((sa + va) - f_a[i]);
                    l_b[i] += m.tau * ((sb + vb) - f_b[i]);
                }
            }
        } else {
            for i in 0..n {
                let sa = (p_a[i] + s_a[i]) - o_a[i];
                let sb = (p_b[i] + s_b[i]) - o_b[i];
                s_a[i] = sa;
                s_b[i] = sb;
                let da = r_a[i] - m.w;
                let db = r_b[i] - m.w;
                let ea = T::ONE + m.alpha * (da * da);
                let eb = T::ONE + m.alpha * (db * db);
                let q = T::ONE / (ea * eb);
                n_a[i] = (f_a[i] - sa) * (eb * q);
                n_b[i] = (f_b[i] - sb) * (ea * q);
            }
        }
        // The odd bin left over, if any.
        update_plain::<T, LAM, UPD>(m, half, s_c, p_c, o_c, f_c, r_c, n_c, l_c);
    } else {
        update_plain::<T, LAM, UPD>(m, half, s_b, p_b, o_b, f_b, r_b, n_b, l_b);
    }
    // Pass 2: the sums, in lanes, one sum per loop (so each loop vectorizes across its lanes), over
    // L1-sized blocks.
    let mut tot = ModeSums::default();
    let mut start = 0;
    while start < h {
        let end = (start + BLOCK).min(h);
        let v = &out[start..end];
        let o = &m.old[start..end];
        let f = &m.fr[start..end];
        tot.p += lane_sum(v, v, |a, _| a * a);
        tot.fp += lane_sum(v, f, |a, b| (b * a) * a);
        tot.d += lane_sum(v, o, |a, b| (a - b) * (a - b));
        if NORM {
            tot.o += lane_sum(o, o, |a, _| a * a);
        }
        start = end;
    }
    tot
}

/// `Σ g(a_i, b_i)` in `A` lanes, flushed to `f64`.
#[inline(always)]
fn lane_sum<T: VmdFloat>(a: &[T], b: &[T], g: impl Fn(T, T) -> T) -> f64 {
    let mut acc = [T::ZERO; A];
    let (a_c, a_t) = a.as_chunks::<A>();
    let (b_c, b_t) = b.as_chunks::<A>();
    for (x, y) in a_c.iter().zip(b_c) {
        for l in 0..A {
            acc[l] += g(x[l], y[l]);
        }
    }
    for (&x, &y) in a_t.iter().zip(b_t) {
        acc[0] += g(x, y);
    }
    acc.iter().map(|v| v.to_f64()).sum()
}

/// The elementwise update with one division per bin (vmdpy's operation order).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn update_plain<T: VmdFloat, const LAM: bool, const UPD: bool>(
    m: &Mode<'_, T>,
    half: T,
    s: &mut [T],
    prev: &[T],
    old: &[T],
    f: &[T],
    fr: &[T],
    out: &mut [T],
    lam: &mut [T],
) {
    if LAM {
        for (((((sv, &pv), &ov), &fv), &frv), (nv, lv)) in s
            .iter_mut()
            .zip(prev)
            .zip(old)
            .zip(f)
            .zip(fr)
            .zip(out.iter_mut().zip(lam.iter_mut()))
        {
            let sm = (pv + *sv) - ov;
            *sv = sm;
            let d = frv - m.w;
            let r = T::ONE / (T::ONE + m.alpha * (d * d));
            let v = ((fv - sm) - *lv * half) * r;
            *nv = v;
            if UPD {
                *lv += m.tau * ((sm + v) - fv);
            }
        }
    } else {
        for (((((sv, &pv), &ov), &fv), &frv), nv) in s
            .iter_mut()
            .zip(prev)
            .zip(old)
            .zip(f)
            .zip(fr)
            .zip(out.iter_mut())
        {
            let sm = (pv + *sv) - ov;
            *sv = sm;
            let d = frv - m.w;
            let r = T::ONE / (T::ONE + m.alpha * (d * d));
            *nv = (fv - sm) * r;
        }
    }
}
