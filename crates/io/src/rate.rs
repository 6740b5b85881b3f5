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
//!    reference (its first window) by more than [`RateOptions::change_tolerance`] starts a new run at
//!    its first stamp. Runs shorter than one window are measured as a whole.
//! 4. Each run's rate is 1e9 / its **least-squares slope** (stamps against frame index, in f64 about
//!    the run's mean). Runs whose slopes agree within the tolerance are one rate: their rate is the
//!    pooled slope of all of them (within-run regression), so every run at the same real rate gets the
//!    same number, bit for bit.
//!
//! On a 12 kHz stream with integer-ns stamps (`round(i · 1e9 / 12000)`, steps of 83 333 and
//! 83 334 ns) of 12 000 frames the rate comes out within 1e-6 Hz of 12 000 (measured by the tests:
//! about 3e-9 relative); the median step (83 333 ns) would give 12 000.048 Hz. Drift of 5 ppm moves it
//! by 5 ppm and no more (it is the real rate); a 1 % change of rate starts a new run.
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
    let mut d: Vec<u64> = t
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| w[1] - w[0])
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    Some(*d.select_nth_unstable(mid).1)
}

/// Least-squares sums of one run: `sxx = Σ (i − ī)²`, `sxy = Σ (i − ī)(t − t̄)`.
fn sums(t: &[u64]) -> (f64, f64) {
    let n = t.len() as f64;
    let t0 = t[0];
    let mean_i = (n - 1.0) / 2.0;
    let mean_t = t.iter().map(|&x| x.wrapping_sub(t0) as f64).sum::<f64>() / n;
    let mut sxx = 0.0;
    let mut sxy = 0.0;
    for (i, &x) in t.iter().enumerate() {
        let di = i as f64 - mean_i;
        sxx += di * di;
        sxy += di * (x.wrapping_sub(t0) as f64 - mean_t);
    }
    (sxx, sxy)
}

/// Splits the frame stamps `t` (ns, in frame order) into runs and gives each its rate. Empty for
/// fewer than two stamps or when no step is positive. Allocates the result and one `u64` a step.
pub fn plan_runs(t: &[u64], options: &RateOptions) -> Vec<RateRun> {
    let Some(nominal) = median_positive_step(t) else {
        return Vec::new();
    };
    let nominal = nominal as f64;
    let window = options.window.max(2);
    let tol = options.change_tolerance.abs();
    // 1. Gap-free stretches, 2. split at rate changes.
    let mut bounds: Vec<(usize, usize)> = Vec::new();
    let mut start = 0usize;
    for k in 1..=t.len() {
        let gap = k == t.len() || t[k] <= t[k - 1] || (t[k] - t[k - 1]) as f64 > options.gap_factor * nominal;
        if gap {
            split_changes(t, start, k, window, tol, &mut bounds);
            start = k;
        }
    }
    // 3. Slopes, pooled over runs that agree.
    let fits: Vec<Option<(f64, f64)>> = bounds
        .iter()
        .map(|&(a, b)| (b - a >= 2).then(|| sums(&t[a..b])))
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

/// Splits the gap-free stretch `t[a..b]` at changes of its windowed mean step.
fn split_changes(t: &[u64], a: usize, b: usize, window: usize, tol: f64, out: &mut Vec<(usize, usize)>) {
    let mut run_start = a;
    let mut reference: Option<f64> = None;
    let mut k = a;
    // Windows of `window` steps: frames k..=k+window.
    while k + window < b {
        let mean = (t[k + window] - t[k]) as f64 / window as f64;
        match reference {
            None => reference = Some(mean),
            Some(r) if (mean / r - 1.0).abs() > tol => {
                out.push((run_start, k));
                run_start = k;
                reference = Some(mean);
            }
            Some(_) => {}
        }
        k += window;
    }
    out.push((run_start, b));
}
