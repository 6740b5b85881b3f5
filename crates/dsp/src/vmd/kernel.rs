//! The hot loop: one Gauss–Seidel ADMM sweep over all modes, on the real (phase-rotated) half spectrum.
//!
//! Every quantity at analytic bin `m` is `e^{iφ_m}` times a real number (see the module docs of
//! [`super`]), so a mode update is real arithmetic: per bin one division (the reciprocal of the real
//! Wiener denominator), a dozen multiply-adds, and lane-wise partial sums that the compiler keeps in SIMD
//! registers. Partial sums are flushed to `f64` every [`BLOCK`] bins, so `f32` plans keep accurate centre
//! frequencies and convergence measures.

use super::{VmdFloat, cast};

/// SIMD lanes of the partial sums.
const L: usize = 4;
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
        let r = match (lam_on, last, c.norms) {
            (false, _, false) => mode_update::<T, false, false, false>(&m, b.lam, b.s, cur),
            (false, _, true) => mode_update::<T, false, false, true>(&m, b.lam, b.s, cur),
            (true, false, false) => mode_update::<T, true, false, false>(&m, b.lam, b.s, cur),
            (true, false, true) => mode_update::<T, true, false, true>(&m, b.lam, b.s, cur),
            (true, true, false) => mode_update::<T, true, true, false>(&m, b.lam, b.s, cur),
            (true, true, true) => mode_update::<T, true, true, true>(&m, b.lam, b.s, cur),
        };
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

#[derive(Clone, Copy)]
struct Lanes<T> {
    p: [T; L],
    fp: [T; L],
    d: [T; L],
    o: [T; L],
}

impl<T: VmdFloat> Lanes<T> {
    fn zero() -> Self {
        Self {
            p: [T::ZERO; L],
            fp: [T::ZERO; L],
            d: [T::ZERO; L],
            o: [T::ZERO; L],
        }
    }

    fn flush(&self, into: &mut ModeSums) {
        for l in 0..L {
            into.p += self.p[l].to_f64();
            into.fp += self.fp[l].to_f64();
            into.d += self.d[l].to_f64();
            into.o += self.o[l].to_f64();
        }
    }
}

/// The update of one bin (vmdpy's operation order, on real numbers):
/// `s ← (prev + s) − old`, `û ← ((f − s) − λ/2) · 1/(1 + α(ω_m − ω_k)²)`, and, after the last mode,
/// `λ ← λ + τ((s + û) − f)`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn bin<T: VmdFloat, const LAM: bool, const UPD: bool, const NORM: bool>(
    m: &Mode<'_, T>,
    f: T,
    fr: T,
    prev: T,
    old: T,
    lam: &mut T,
    s: &mut T,
    out: &mut T,
    acc: &mut Lanes<T>,
    l: usize,
) {
    let half = cast::<T>(0.5);
    let sm = (prev + *s) - old;
    *s = sm;
    let d = fr - m.w;
    let r = T::ONE / (T::ONE + m.alpha * (d * d));
    let mut num = f - sm;
    if LAM {
        num -= *lam * half;
    }
    let v = num * r;
    *out = v;
    let p = v * v;
    acc.p[l] += p;
    acc.fp[l] += fr * p;
    let dd = v - old;
    acc.d[l] += dd * dd;
    if NORM {
        acc.o[l] += old * old;
    }
    if LAM && UPD {
        *lam += m.tau * ((sm + v) - f);
    }
}

fn mode_update<T: VmdFloat, const LAM: bool, const UPD: bool, const NORM: bool>(
    m: &Mode<'_, T>,
    lam: &mut [T],
    s: &mut [T],
    out: &mut [T],
) -> ModeSums {
    let h = m.f.len();
    let mut tot = ModeSums::default();
    let mut start = 0;
    while start < h {
        let end = (start + BLOCK).min(h);
        let mut acc = Lanes::<T>::zero();
        let (f_c, f_t) = m.f[start..end].as_chunks::<L>();
        let (fr_c, fr_t) = m.fr[start..end].as_chunks::<L>();
        let (p_c, p_t) = m.prev[start..end].as_chunks::<L>();
        let (o_c, o_t) = m.old[start..end].as_chunks::<L>();
        let (l_c, l_t) = lam[start..end].as_chunks_mut::<L>();
        let (s_c, s_t) = s[start..end].as_chunks_mut::<L>();
        let (u_c, u_t) = out[start..end].as_chunks_mut::<L>();
        for ((((((f, fr), p), o), la), sa), u) in f_c
            .iter()
            .zip(fr_c)
            .zip(p_c)
            .zip(o_c)
            .zip(l_c.iter_mut())
            .zip(s_c.iter_mut())
            .zip(u_c.iter_mut())
        {
            for l in 0..L {
                bin::<T, LAM, UPD, NORM>(
                    m, f[l], fr[l], p[l], o[l], &mut la[l], &mut sa[l], &mut u[l], &mut acc, l,
                );
            }
        }
        for ((((((f, fr), p), o), la), sa), u) in f_t
            .iter()
            .zip(fr_t)
            .zip(p_t)
            .zip(o_t)
            .zip(l_t.iter_mut())
            .zip(s_t.iter_mut())
            .zip(u_t.iter_mut())
        {
            bin::<T, LAM, UPD, NORM>(m, *f, *fr, *p, *o, la, sa, u, &mut acc, 0);
        }
        acc.flush(&mut tot);
        start = end;
    }
    tot
}
