//! Rate limiting for log events that can repeat per block (refused blocks, overruns, engine errors).
//!
//! A sensor gone wrong can cause one such event per block, thousands per second; each is counted in the
//! health report anyway, so the log only needs enough lines to say that it happens and what it looks
//! like. A [`LogThrottle`] lets through at most `burst` events per `interval` and counts the rest; the
//! next event let through reports how many were suppressed before it:
//!
//! ```
//! use std::time::{Duration, Instant};
//! use robodiag_edge_daemon::daemon::throttle::LogThrottle;
//!
//! let mut overruns = LogThrottle::new(2, Duration::from_secs(1));
//! let t0 = Instant::now();
//! assert_eq!(overruns.admit(t0), Some(0));
//! assert_eq!(overruns.admit(t0), Some(0));
//! assert_eq!(overruns.admit(t0), None); // the third in this second: counted, not logged
//! // A second later the next one is logged and says one line was suppressed.
//! assert_eq!(overruns.admit(t0 + Duration::from_secs(1)), Some(1));
//! ```
//!
//! The caller emits the event through `tracing` with the suppressed count as a field, e.g.
//! `warn!(suppressed, "overrun …")`. It owns no clock (the time comes in) and never allocates.

use std::time::{Duration, Instant};

/// Lines per interval for the daemon's repeating events.
pub const DEFAULT_BURST: u32 = 10;
/// The daemon's interval for [`DEFAULT_BURST`].
pub const DEFAULT_INTERVAL: Duration = Duration::from_secs(10);

/// At most `burst` events per `interval`; the rest are counted (see the module docs).
#[derive(Debug, Clone)]
pub struct LogThrottle {
    burst: u32,
    interval: Duration,
    window_start: Option<Instant>,
    in_window: u32,
    suppressed: u64,
}

impl Default for LogThrottle {
    /// [`DEFAULT_BURST`] per [`DEFAULT_INTERVAL`].
    fn default() -> Self {
        Self::new(DEFAULT_BURST, DEFAULT_INTERVAL)
    }
}

impl LogThrottle {
    /// At most `burst` events (at least 1) per `interval`.
    pub fn new(burst: u32, interval: Duration) -> Self {
        Self {
            burst: burst.max(1),
            interval,
            window_start: None,
            in_window: 0,
            suppressed: 0,
        }
    }

    /// An event happened at `now`: `Some(n)` when it should be logged, `n` being the events suppressed
    /// since the last one logged; `None` when it is suppressed (and counted).
    pub fn admit(&mut self, now: Instant) -> Option<u64> {
        let new_window = self
            .window_start
            .is_none_or(|start| now.saturating_duration_since(start) >= self.interval);
        if new_window {
            self.window_start = Some(now);
            self.in_window = 0;
        }
        if self.in_window < self.burst {
            self.in_window += 1;
            Some(std::mem::take(&mut self.suppressed))
        } else {
            self.suppressed += 1;
            None
        }
    }

    /// Events suppressed since the last one logged.
    pub fn suppressed(&self) -> u64 {
        self.suppressed
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_burst_per_interval_then_the_suppressed_count() {
        let s = Duration::from_secs(1);
        let mut t = LogThrottle::new(3, s);
        let t0 = Instant::now();
        let got: Vec<Option<u64>> = (0..5).map(|_| t.admit(t0)).collect();
        assert_eq!(got, [Some(0), Some(0), Some(0), None, None]);
        assert_eq!(t.suppressed(), 2);
        // Still the same interval.
        assert_eq!(t.admit(t0 + s / 2), None);
        // The next interval: three more, the first saying 3 were suppressed.
        assert_eq!(t.admit(t0 + s), Some(3));
        assert_eq!(t.admit(t0 + s), Some(0));
        assert_eq!(t.suppressed(), 0);
        // The interval starts at the first event of a window, not on a fixed grid.
        assert_eq!(t.admit(t0 + 5 * s / 2), Some(0));
        assert_eq!(t.admit(t0 + 3 * s), Some(0));
        assert_eq!(t.admit(t0 + 3 * s), Some(0));
        assert_eq!(t.admit(t0 + 3 * s), None);
        assert_eq!(t.admit(t0 + 7 * s / 2), Some(1));
    }

    #[test]
    fn a_clock_going_back_and_a_zero_burst_are_harmless() {
        let s = Duration::from_secs(1);
        let t0 = Instant::now() + 10 * s;
        let mut t = LogThrottle::new(0, s);
        assert_eq!(t.admit(t0), Some(0));
        assert_eq!(t.admit(t0), None);
        // Earlier than the window's start: the same window (no panic, no wrap).
        assert_eq!(t.admit(t0 - s), None);
        assert_eq!(t.admit(t0 + s), Some(2));
    }
}
