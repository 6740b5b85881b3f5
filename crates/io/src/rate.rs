//! Sample rates from timestamps: [`plan_runs`] splits a stream of frame stamps into runs (at gaps and
//! at real rate changes) and gives each run a rate that integer-ns truncation, jitter and a few ppm of
//! drift do not move.
//!
//! # Method
//!
//! 1. The nominal step is the median of the positive steps.
//! 2. A **gap** (a step that is not positive or is more than [`RateOptions::gap_factor`] nominal steps)
//!    ends a run.
//! 3. Within a gap-free stretch, the mean step is measured over consecutive windows of
//!    [`RateOptions::window`] steps (the mean over a window is `(t[k+W] − t[k]) / W`, so jitter of the
//!    single stamps enters only through the two ends). A window whose mean step differs from the run's
//!    reference (its first window) by more than [`RateOptions::change_tolerance`] is a change: the new
//!    mean step is the next window's, and the change point is the split of the steps around the
//!    detection (one window either side) that fits the old and the new mean step best in least
//!    squares. A new run starts there. Stretches shorter than two windows are one run.
//! 4. Each run's rate is 1e9 / its **least-squares slope** (stamps against frame index, in f64 about
//!    the run's mean). Runs whose slopes agree within the tolerance are one rate: their rate is the
//!    pooled slope of all of them (within-run regression), so every run at the same real rate gets the
//!    same number, bit for bit.
//!
//! On a 12 kHz stream with integer-ns stamps (`round(i · 1e9 / 12000)`, steps of 83 333 and
//! 83 334 ns) the rate comes out within 1e-6 Hz of 12 000 from 300 frames on (1.3e-9 Hz off for
//! 12 000 frames, the least-squares slope of the rounded stamps); the median step (83 333 ns) gives
//! 12 000.048 Hz. Drift of 5 ppm moves it by those 5 ppm (it is the real rate) and does not split the
//! run; a change of 1 % or more starts a new run, found to the frame on clean stamps.
//!
//! ```
//! use robodiag_io::rate::{plan_runs, RateOptions};
//! let t: Vec<u64> = (0..24_000u64).map(|i| (i as f64 * 1e9 / 12_000.0).round() as u64).collect();
//! let runs = plan_runs(&t, &RateOptions::default());
//! assert_eq!(runs.len(), 1);
//! assert!((runs[0].rate_hz - 12_000.0).abs() < 1e-6, "{}", runs[0].rate_hz);
//! ```

/// Settings of [`plan_runs`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateOptions {
    /// A step longer than this many nominal steps is a gap (default 3).
    pub gap_factor: f64,
    /// Steps per window when looking for a change of rate (default 128).
    pub window: usize,
    /// Relative difference of mean step that is a change of rate (default 0.005 = 0.5 %).
    pub change_tolerance: f64,
}

impl Default for RateOptions {
    fn default() -> Self {
        Self {
            gap_factor: 3.0,
            window: 128,
            change_tolerance: 0.005,
        }
    }
}

/// A run of frames at one rate: `stamps[start..end]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateRun {
    /// First frame.
    pub start: usize,
    /// One past the last frame.
    pub end: usize,
    /// Its rate in Hz; a run of one frame gets the rate of the nearest run with a slope, or
    /// 1e9 / the nominal step if there is none.
    pub rate_hz: f64,
}

/// The median of the positive steps of `t`, if there is one. Allocates one `u64` a step.
pub fn median_positive_step(t: &[u64]) -> Option<u64> {
    median_step_by(t.len(), &|i| t[i])
}

fn median_step_by(n: usize, at: &dyn Fn(usize) -> u64) -> Option<u64> {
    let mut d: Vec<u64> = (1..n)
        .filter(|&i| at(i) > at(i - 1))
        .map(|i| at(i) - at(i - 1))
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    Some(*d.select_nth_unstable(mid).1)
}

/// Least-squares sums of one run: `sxx = Σ (i − ī)²`, `sxy = Σ (i − ī)(t − t̄)`.
fn sums(at: &dyn Fn(usize) -> u64, a: usize, b: usize) -> (f64, f64) {
    let n = (b - a) as f64;
    let t0 = at(a);
    let mean_i = (n - 1.0) / 2.0;
    let mean_t = (a..b).map(|k| at(k).wrapping_sub(t0) as f64).sum::<f64>() / n;
    let mut sxx = 0.0;
    let mut sxy = 0.0;
    for k in a..b {
        let di = (k - a) as f64 - mean_i;
        sxx += di * di;
        sxy += di * (at(k).wrapping_sub(t0) as f64 - mean_t);
    }
    (sxx, sxy)
}

/// Splits the frame stamps `t` (ns, in frame order) into runs and gives each its rate. Empty for
/// fewer than two stamps or when no step is positive. Allocates the result and one `u64` a step.
pub fn plan_runs(t: &[u64], options: &RateOptions) -> Vec<RateRun> {
    plan_runs_by(t.len(), |i| t[i], options)
}

/// [`plan_runs`] over `n` stamps given by `at(0)` … `at(n − 1)`, for stamps kept in another layout
/// (no copy of them is made). Allocates the result and one `u64` a step.
pub fn plan_runs_by(n: usize, at: impl Fn(usize) -> u64, options: &RateOptions) -> Vec<RateRun> {
    let at: &dyn Fn(usize) -> u64 = &at;
    let Some(nominal) = median_step_by(n, at) else {
        return Vec::new();
    };
    let nominal = nominal as f64;
    let window = options.window.max(2);
    let tol = options.change_tolerance.abs();
    // 1. Gap-free stretches, 2. split at rate changes.
    let mut bounds: Vec<(usize, usize)> = Vec::new();
    let mut start = 0usize;
    for k in 1..=n {
        let gap = k == n
            || at(k) <= at(k - 1)
            || (at(k) - at(k - 1)) as f64 > options.gap_factor * nominal;
        if gap {
            split_changes(at, start, k, window, tol, &mut bounds);
            start = k;
        }
    }
    // 3. Slopes, pooled over runs that agree.
    let fits: Vec<Option<(f64, f64)>> = bounds
        .iter()
        .map(|&(a, b)| (b - a >= 2).then(|| sums(at, a, b)))
        .collect();
    let mut rate_of: Vec<Option<f64>> = vec![None; bounds.len()];
    let mut group: Vec<usize> = Vec::new();
    for i in 0..bounds.len() {
        let Some((sxx, sxy)) = fits[i] else { continue };
        if rate_of[i].is_some() {
            continue;
        }
        let slope = sxy / sxx;
        group.clear();
        let (mut pxx, mut pxy) = (0.0, 0.0);
        for (j, fit) in fits.iter().enumerate().skip(i) {
            if let Some((xx, xy)) = *fit
                && rate_of[j].is_none()
                && ((xy / xx) / slope - 1.0).abs() <= tol
            {
                group.push(j);
                pxx += xx;
                pxy += xy;
            }
        }
        let rate = 1e9 / (pxy / pxx);
        for &j in &group {
            rate_of[j] = Some(rate);
        }
    }
    let fallback = 1e9 / nominal;
    (0..bounds.len())
        .map(|i| {
            let rate_hz = rate_of[i]
                .or_else(|| {
                    // A lone frame: the rate of the nearest run with one.
                    (1..bounds.len()).find_map(|d| {
                        i.checked_sub(d)
                            .and_then(|j| rate_of[j])
                            .or_else(|| rate_of.get(i + d).copied().flatten())
                    })
                })
                .unwrap_or(fallback);
            RateRun {
                start: bounds[i].0,
                end: bounds[i].1,
                rate_hz,
            }
        })
        .collect()
}

/// Splits the gap-free stretch `at(a..b)` at changes of its windowed mean step.
fn split_changes(
    at: &dyn Fn(usize) -> u64,
    a: usize,
    b: usize,
    window: usize,
    tol: f64,
    out: &mut Vec<(usize, usize)>,
) {
    let step = |i: usize| (at(i + 1) - at(i)) as f64;
    let mean = |from: usize, to: usize| (at(to) - at(from)) as f64 / (to - from) as f64;
    let mut run_start = a;
    let mut reference: Option<f64> = None;
    let mut k = a;
    // Windows of `window` steps: frames k..=k+window.
    while k + window < b {
        let m = mean(k, k + window);
        match reference {
            None => reference = Some(m),
            Some(old) if (m / old - 1.0).abs() > tol => {
                // The new rate: the next window (after the change if it lies before k + window),
                // else what is left.
                let new = if k + 2 * window < b {
                    mean(k + window, k + 2 * window)
                } else {
                    mean(k, b - 1)
                };
                // The change point: steps before `j` at the old mean step, from `j` on at the new
                // one, least squares over the windows around the detection.
                let lo = k.saturating_sub(window).max(run_start);
                let hi = (k + 2 * window).min(b - 1);
                let mut cost: f64 = (lo..hi).map(|i| (step(i) - new).powi(2)).sum();
                let (mut best, mut best_cost) = (lo, cost);
                for i in lo..hi {
                    cost += (step(i) - old).powi(2) - (step(i) - new).powi(2);
                    if cost < best_cost {
                        best = i + 1;
                        best_cost = cost;
                    }
                }
                if best > run_start {
                    out.push((run_start, best));
                    run_start = best;
                }
                reference = Some(new);
                k = best.max(k + 1);
                continue;
            }
            Some(_) => {}
        }
        k += window;
    }
    out.push((run_start, b));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamps(n: usize, rate: f64, t0: u64) -> Vec<u64> {
        (0..n)
            .map(|i| t0 + (i as f64 * 1e9 / rate).round() as u64)
            .collect()
    }

    /// A small deterministic generator (xorshift), for jitter.
    fn jitter(n: usize, amplitude_ns: f64) -> Vec<f64> {
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                ((x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) * amplitude_ns
            })
            .collect()
    }

    #[test]
    fn integer_ns_truncation_gives_the_exact_rate() {
        for (rate, n) in [
            (12_000.0, 12_000),
            (12_000.0, 300),
            (48_000.0, 5000),
            (200.0, 50),
        ] {
            let t = stamps(n, rate, 1_700_000_000_000_000_000);
            let runs = plan_runs(&t, &RateOptions::default());
            assert_eq!(runs.len(), 1, "{rate} {n}");
            assert_eq!((runs[0].start, runs[0].end), (0, n));
            let rel = (runs[0].rate_hz - rate).abs() / rate;
            assert!(
                rel < 1e-9,
                "{rate} Hz, {n} stamps: {} ({rel:e})",
                runs[0].rate_hz
            );
        }
        // The median step alone is off by 4 ppm.
        let t = stamps(12_000, 12_000.0, 0);
        let m = median_positive_step(&t).unwrap();
        assert_eq!(m, 83_333);
        assert!((1e9 / m as f64 - 12_000.048).abs() < 1e-3);
    }

    #[test]
    fn jitter_and_drift_do_not_split_or_bias() {
        // 1 kHz with ±200 us of uniform jitter (20 % of a step): one run, rate within 10 ppm.
        let j = jitter(20_000, 200_000.0);
        let t: Vec<u64> = (0..20_000)
            .map(|i| (1e12 + i as f64 * 1e6 + j[i]).round() as u64)
            .collect();
        let runs = plan_runs(&t, &RateOptions::default());
        assert_eq!(runs.len(), 1);
        assert!(
            (runs[0].rate_hz - 1000.0).abs() < 0.01,
            "{}",
            runs[0].rate_hz
        );
        // 5 ppm of drift (a clock 5 ppm slow): the rate is the clock's, 5 ppm off, one run.
        let t: Vec<u64> = (0..24_000)
            .map(|i| (i as f64 * 1e9 / 12_000.0 * (1.0 + 5e-6)).round() as u64)
            .collect();
        let runs = plan_runs(&t, &RateOptions::default());
        assert_eq!(runs.len(), 1);
        let want = 12_000.0 / (1.0 + 5e-6);
        assert!((runs[0].rate_hz - want).abs() < 1e-5, "{}", runs[0].rate_hz);
    }

    #[test]
    fn a_real_change_starts_a_new_rate() {
        for (a, b) in [(12_000.0, 24_000.0), (12_000.0, 12_120.0), (1000.0, 990.0)] {
            let mut t = stamps(4000, a, 0);
            let last = t[3999];
            t.extend(stamps(4001, b, last).into_iter().skip(1));
            let runs = plan_runs(&t, &RateOptions::default());
            assert_eq!(runs.len(), 2, "{a} -> {b}: {runs:?}");
            assert!((runs[0].rate_hz - a).abs() / a < 1e-4, "{runs:?}");
            assert!((runs[1].rate_hz - b).abs() / b < 1e-3, "{runs:?}");
            // The change point is found to the frame.
            assert!(runs[1].start.abs_diff(4000) <= 1, "{runs:?}");
            assert_eq!(runs[1].end, 8000);
        }
    }

    #[test]
    fn gaps_split_runs_and_runs_at_one_rate_share_it() {
        let mut t = stamps(1000, 12_000.0, 0);
        t.extend(stamps(1000, 12_000.0, 1_000_000_000));
        t.extend(stamps(777, 12_000.0, 5_000_000_000));
        let runs = plan_runs(&t, &RateOptions::default());
        assert_eq!(runs.len(), 3);
        assert_eq!(
            runs.iter().map(|r| (r.start, r.end)).collect::<Vec<_>>(),
            [(0, 1000), (1000, 2000), (2000, 2777)]
        );
        // Pooled: bit-identical rates, so blocks of one sensor agree.
        assert!(
            runs.iter()
                .all(|r| r.rate_hz.to_bits() == runs[0].rate_hz.to_bits())
        );
        assert!((runs[0].rate_hz - 12_000.0).abs() < 1e-4);
        // A step back in time is a gap too.
        let t = [0, 1000, 2000, 3000, 1500, 2500, 3500];
        let runs = plan_runs(&t, &RateOptions::default());
        assert_eq!(runs.len(), 2);
        assert_eq!(runs[1].start, 4);
        assert!(runs.iter().all(|r| (r.rate_hz - 1e6).abs() < 1e-6));
    }

    #[test]
    fn too_few_stamps() {
        assert!(plan_runs(&[], &RateOptions::default()).is_empty());
        assert!(plan_runs(&[5], &RateOptions::default()).is_empty());
        assert!(plan_runs(&[5, 5, 5], &RateOptions::default()).is_empty());
        let runs = plan_runs(&[0, 1_000_000], &RateOptions::default());
        assert_eq!(runs.len(), 1);
        assert!((runs[0].rate_hz - 1000.0).abs() < 1e-9);
        // A lone frame after a gap gets the rate of its neighbour.
        let runs = plan_runs(&[0, 1000, 2000, 3000, 100_000], &RateOptions::default());
        assert_eq!(runs.len(), 2);
        assert_eq!((runs[1].start, runs[1].end), (4, 5));
        assert_eq!(runs[1].rate_hz, runs[0].rate_hz);
    }
}
