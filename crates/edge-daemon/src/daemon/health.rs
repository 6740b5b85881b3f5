//! Health bookkeeping: latency histograms, resident memory and the report's two intervals.
//!
//! Everything here is fixed-size and allocation-free, so the worker can update it per verdict.

use crate::wire::HealthCounters;

/// Sub-buckets per power of two: values are kept within 1/16 (6 %) of their true value.
const SUB: usize = 16;
/// Powers of two covered (1 ns … 2^40 ns ≈ 18 min).
const OCTAVES: usize = 40;

/// A log-linear histogram of nanosecond durations with exact count and maximum.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    buckets: [u64; SUB * OCTAVES],
    count: u64,
    max: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            buckets: [0; SUB * OCTAVES],
            count: 0,
            max: 0,
        }
    }
}

fn bucket_of(ns: u64) -> usize {
    if ns < SUB as u64 {
        return ns as usize;
    }
    let octave = 63 - ns.leading_zeros() as usize; // ≥ 4
    let shift = octave - 4; // SUB = 2^4
    let sub = ((ns >> shift) as usize) & (SUB - 1);
    ((octave - 3) * SUB + sub).min(SUB * OCTAVES - 1)
}

fn bucket_upper(b: usize) -> u64 {
    if b < SUB {
        return b as u64;
    }
    let octave = b / SUB + 3;
    let sub = (b % SUB) as u64;
    let shift = octave - 4;
    ((SUB as u64 + sub + 1) << shift) - 1
}

impl LatencyHistogram {
    /// Records one duration.
    pub fn record(&mut self, ns: u64) {
        self.buckets[bucket_of(ns)] += 1;
        self.count += 1;
        self.max = self.max.max(ns);
    }

    /// Values recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The largest value recorded.
    pub fn max(&self) -> u64 {
        self.max
    }

    /// The `q` quantile (0..=1), as the upper edge of its bucket (never above the maximum); 0 when empty.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return bucket_upper(b).min(self.max);
            }
        }
        self.max
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        self.buckets.fill(0);
        self.count = 0;
        self.max = 0;
    }
}

/// Resident set size of this process, bytes (0 when `/proc` cannot be read). Reads `/proc/self/statm`
/// into a stack buffer: no allocation.
pub fn rss_bytes() -> u64 {
    use std::io::Read as _;
    let mut buf = [0u8; 128];
    let Ok(mut f) = std::fs::File::open("/proc/self/statm") else {
        return 0;
    };
    let Ok(n) = f.read(&mut buf) else {
        return 0;
    };
    let text = std::str::from_utf8(&buf[..n]).unwrap_or("");
    let pages: u64 = text
        .split_ascii_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    pages * 4096
}

/// Two latency histograms (since start, since last report) for one quantity.
#[derive(Debug, Clone, Default)]
pub struct TwoIntervals {
    /// Since start.
    pub total: LatencyHistogram,
    /// Since the last report.
    pub last: LatencyHistogram,
}

impl TwoIntervals {
    /// Records into both.
    pub fn record(&mut self, ns: u64) {
        self.total.record(ns);
        self.last.record(ns);
    }
}

/// Writes p50/p99/max of the histograms into the counters.
pub fn fill_latency(lat: &LatencyHistogram, compute: &LatencyHistogram, c: &mut HealthCounters) {
    c.latency_p50_ns = lat.quantile(0.5);
    c.latency_p99_ns = lat.quantile(0.99);
    c.latency_max_ns = lat.max();
    c.compute_p50_ns = compute.quantile(0.5);
    c.compute_p99_ns = compute.quantile(0.99);
    c.compute_max_ns = compute.max();
}

/// `now - before`, field by field, for the "since last report" counters (latencies are not deltas).
pub fn delta(now: &HealthCounters, before: &HealthCounters) -> HealthCounters {
    let d = |a: u64, b: u64| a.saturating_sub(b);
    let mut per_class = [0u64; robodiag::MAX_CLASSES];
    for (i, p) in per_class.iter_mut().enumerate() {
        *p = d(now.per_class[i], before.per_class[i]);
    }
    HealthCounters {
        blocks: d(now.blocks, before.blocks),
        frames: d(now.frames, before.frames),
        windows: d(now.windows, before.windows),
        verdicts: d(now.verdicts, before.verdicts),
        undecided: d(now.undecided, before.undecided),
        gaps: d(now.gaps, before.gaps),
        overruns: d(now.overruns, before.overruns),
        dropped_frames: d(now.dropped_frames, before.dropped_frames),
        bad_samples: d(now.bad_samples, before.bad_samples),
        bad_blocks: d(now.bad_blocks, before.bad_blocks),
        rate_changes: d(now.rate_changes, before.rate_changes),
        resets: d(now.resets, before.resets),
        refused_sensors: d(now.refused_sensors, before.refused_sensors),
        engine_errors: d(now.engine_errors, before.engine_errors),
        verdicts_undelivered: d(now.verdicts_undelivered, before.verdicts_undelivered),
        publishers_gone: d(now.publishers_gone, before.publishers_gone),
        dead_nodes_cleaned: d(now.dead_nodes_cleaned, before.dead_nodes_cleaned),
        per_class,
        ..HealthCounters::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_within_a_bucket_of_the_exact_ones() {
        let mut h = LatencyHistogram::default();
        let mut values: Vec<u64> = (0..10_000u64).map(|i| (i * 7919) % 1_000_003 + 1).collect();
        for &v in &values {
            h.record(v);
        }
        values.sort_unstable();
        for q in [0.5, 0.9, 0.99] {
            let exact = values[((q * values.len() as f64).ceil() as usize) - 1];
            let got = h.quantile(q);
            assert!(
                got >= exact && (got as f64) <= exact as f64 * 1.07 + 1.0,
                "q {q}: {got} vs {exact}"
            );
        }
        assert_eq!(h.max(), *values.last().unwrap());
        assert_eq!(h.quantile(1.0), h.max());
        h.clear();
        assert_eq!(h.quantile(0.5), 0);
    }

    #[test]
    fn buckets_cover_small_and_huge_values() {
        for v in [0u64, 1, 15, 16, 17, 31, 32, 1000, 1 << 39, u64::MAX] {
            let b = bucket_of(v);
            assert!(b < SUB * OCTAVES);
            if v < (1 << 40) {
                assert!(bucket_upper(b) >= v, "{v}");
            }
        }
        assert!(rss_bytes() > 0);
    }
}
