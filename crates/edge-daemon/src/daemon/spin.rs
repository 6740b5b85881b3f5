//! The worker's short, bounded spin just before a block is due.
//!
//! Handing a block to a parked thread on another CPU costs a cross-CPU wake-up (an inter-processor
//! interrupt and a context switch): ~50 µs on the 2-vCPU development VM, a few µs to tens of µs on bare
//! metal depending on the C-state. A thread that is already running on its CPU sees the block in the
//! ring within a microsecond, and the ingest thread woken for that block can run on the spinning CPU
//! without an interrupt either (the spinner yields to it).
//!
//! Sensors publish at a steady rate, so the next block of each sensor is predictable. [`Cadence`] learns
//! each sensor's period from the publishers' send stamps and, when the worker has nothing to do, says
//! what to do ([`Cadence::plan`]): park until a little before the earliest expected block, then spin
//! until it arrives or a bounded window passes. It only spins for a sensor whose last gaps agreed (a
//! stable cadence), never for a sensor that is late (a stopped or stalled sensor costs nothing), and
//! never beyond a budget per second (many sensors at different phases would otherwise keep it spinning).
//! It is sans-IO: times come in as arguments, so the tests need no clock.
//!
//! The worker spins only under a real-time policy (SCHED_FIFO or SCHED_RR, see
//! [`realtime_policy`]), where it yields on every turn of the loop (`sched_yield`: a same-priority
//! ingest thread queued on this CPU runs at once). Under SCHED_OTHER a spinning thread competes with
//! every other process for its time slice and loses (measured: worse tails than parking).

use std::time::Duration;

use crate::wire::NAME_LEN;

/// Gaps agreeing within 1/8 of the period count as the same cadence.
const AGREE_SHIFT: u32 = 3;
/// Consecutive agreeing gaps before a sensor's cadence is trusted.
const STABLE_GAPS: u8 = 2;
/// Periods longer than this are not predicted (a sensor that slow gains nothing from a spin).
const MAX_PERIOD_NS: u64 = 10_000_000_000;

/// What the worker should do when its ring is empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Plan {
    /// Spin (yielding) until a block arrives or the wall clock reaches this time (ns since the epoch).
    Spin {
        /// End of the window.
        until_ns: u64,
    },
    /// Park until woken or until this wall-clock time (ns since the epoch); `None`: no block is expected.
    Park {
        /// When the next spin window opens (already corrected for the timer's lateness).
        until_ns: Option<u64>,
    },
}

#[derive(Debug, Clone, Copy)]
struct Track {
    sensor: [u8; NAME_LEN],
    last_ns: u64,
    period_ns: u64,
    /// Decaying maximum of |gap − period|.
    jitter_ns: u64,
    stable: u8,
}

/// Per-sensor cadence and the spin budget (see the module docs). Sized once; never allocates afterwards.
#[derive(Debug)]
pub struct Cadence {
    tracks: Vec<Track>,
    max_tracks: usize,
    spin_ns: u64,
    budget_ns: u64,
    budget_start_ns: u64,
    spent_ns: u64,
    /// Decaying maximum of how late a timed park returned.
    timer_late_ns: u64,
    spins: u64,
    spin_hits: u64,
    total_spent_ns: u64,
}

/// Counters of the spins since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SpinStats {
    /// Spin windows entered.
    pub spins: u64,
    /// Of those, how many ended with a block (the others timed out).
    pub hits: u64,
    /// Time spent spinning.
    pub spent: Duration,
}

impl Cadence {
    /// Tracks up to `max_sensors` sensors; `spin` is the window per expected block (`Duration::ZERO`:
    /// never spin), `budget` the most spinning per second of wall time.
    pub fn new(max_sensors: usize, spin: Duration, budget: Duration) -> Self {
        Self {
            tracks: Vec::with_capacity(max_sensors.max(1)),
            max_tracks: max_sensors.max(1),
            spin_ns: u64::try_from(spin.as_nanos()).unwrap_or(u64::MAX),
            budget_ns: u64::try_from(budget.as_nanos()).unwrap_or(u64::MAX),
            budget_start_ns: 0,
            spent_ns: 0,
            timer_late_ns: 0,
            spins: 0,
            spin_hits: 0,
            total_spent_ns: 0,
        }
    }

    /// Whether spinning is enabled at all.
    pub fn enabled(&self) -> bool {
        self.spin_ns > 0 && self.budget_ns > 0
    }

    /// Records a block of `sensor` sent (or, without a send stamp, received) at `t_ns`.
    pub fn observe(&mut self, sensor: &[u8; NAME_LEN], t_ns: u64) {
        if !self.enabled() || t_ns == 0 {
            return;
        }
        let Some(i) = self.tracks.iter().position(|t| t.sensor == *sensor) else {
            if self.tracks.len() < self.max_tracks {
                self.tracks.push(Track {
                    sensor: *sensor,
                    last_ns: t_ns,
                    period_ns: 0,
                    jitter_ns: 0,
                    stable: 0,
                });
            }
            return;
        };
        let t = &mut self.tracks[i];
        if t_ns <= t.last_ns {
            // Clock step or reordering: start over.
            t.stable = 0;
            t.period_ns = 0;
            t.last_ns = t_ns;
            return;
        }
        let gap = t_ns - t.last_ns;
        t.last_ns = t_ns;
        if gap > MAX_PERIOD_NS {
            t.period_ns = 0;
            t.stable = 0;
            return;
        }
        let dev = gap.abs_diff(t.period_ns);
        if t.period_ns > 0 && dev <= t.period_ns >> AGREE_SHIFT {
            t.stable = t.stable.saturating_add(1).min(8);
            t.period_ns = (7 * t.period_ns + gap) / 8;
            t.jitter_ns = dev.max(t.jitter_ns - t.jitter_ns / 16);
        } else {
            t.period_ns = gap;
            t.jitter_ns = 0;
            t.stable = 0;
        }
    }

    /// The spin window of a track: `[expected − lead, expected + lag]`, the lead and lag widened by the
    /// sensor's jitter (at most by the spin length).
    fn window(&self, t: &Track) -> Option<(u64, u64)> {
        if t.stable < STABLE_GAPS {
            return None;
        }
        let expected = t.last_ns.saturating_add(t.period_ns);
        let widen = t.jitter_ns.saturating_mul(2).min(self.spin_ns);
        let lead = self.spin_ns / 4 + widen;
        let lag = self.spin_ns - self.spin_ns / 4 + widen;
        Some((expected.saturating_sub(lead), expected.saturating_add(lag)))
    }

    /// What to do at wall time `now_ns` with an empty ring.
    pub fn plan(&mut self, now_ns: u64) -> Plan {
        if !self.enabled() {
            return Plan::Park { until_ns: None };
        }
        if now_ns >= self.budget_start_ns.saturating_add(1_000_000_000) {
            self.budget_start_ns = now_ns;
            self.spent_ns = 0;
        }
        let mut best: Option<(u64, u64)> = None;
        for t in &self.tracks {
            if let Some((start, end)) = self.window(t)
                && end > now_ns
                && best.is_none_or(|(s, _)| start < s)
            {
                best = Some((start, end));
            }
        }
        match best {
            None => Plan::Park { until_ns: None },
            Some((start, end)) if start <= now_ns => {
                if self.spent_ns >= self.budget_ns {
                    // Over budget: wait for the next budget second, or for the block itself.
                    Plan::Park {
                        until_ns: Some(self.budget_start_ns.saturating_add(1_000_000_000)),
                    }
                } else {
                    Plan::Spin {
                        until_ns: end.min(now_ns.saturating_add(self.budget_ns - self.spent_ns)),
                    }
                }
            }
            Some((start, _)) => Plan::Park {
                until_ns: Some(
                    start
                        .saturating_sub(self.timer_late_ns)
                        .max(now_ns.saturating_add(1)),
                ),
            },
        }
    }

    /// A timed park asked to return at `asked_ns` returned at `woke_ns` (not woken by a block).
    pub fn timer_returned(&mut self, asked_ns: u64, woke_ns: u64) {
        let late = woke_ns.saturating_sub(asked_ns).min(self.spin_ns);
        self.timer_late_ns = late.max(self.timer_late_ns - self.timer_late_ns / 16);
    }

    /// A spin lasted `spent_ns` and ended with a block (`hit`) or by timing out.
    pub fn spun(&mut self, spent_ns: u64, hit: bool) {
        self.spins += 1;
        self.spin_hits += u64::from(hit);
        self.spent_ns = self.spent_ns.saturating_add(spent_ns);
        self.total_spent_ns = self.total_spent_ns.saturating_add(spent_ns);
    }

    /// Counters since start.
    pub fn stats(&self) -> SpinStats {
        SpinStats {
            spins: self.spins,
            hits: self.spin_hits,
            spent: Duration::from_nanos(self.total_spent_ns),
        }
    }
}

/// Whether the calling thread runs under SCHED_FIFO or SCHED_RR (read from `/proc/thread-self/stat`;
/// false when it cannot be read, e.g. off Linux).
pub fn realtime_policy() -> bool {
    let Ok(stat) = std::fs::read_to_string("/proc/thread-self/stat") else {
        return false;
    };
    // Fields after the command name (which may hold spaces and parentheses); `policy` is field 41 of
    // proc(5), the 39th after the name.
    let Some((_, rest)) = stat.rsplit_once(')') else {
        return false;
    };
    matches!(rest.split_whitespace().nth(38), Some("1" | "2"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const US: u64 = 1_000;
    const MS: u64 = 1_000_000;

    fn name(s: &str) -> [u8; NAME_LEN] {
        let mut n = [0; NAME_LEN];
        n[..s.len()].copy_from_slice(s.as_bytes());
        n
    }

    fn cadence() -> Cadence {
        Cadence::new(4, Duration::from_micros(200), Duration::from_millis(100))
    }

    #[test]
    fn no_spin_until_the_cadence_is_stable() {
        let mut c = cadence();
        let a = name("a");
        c.observe(&a, 100 * MS);
        assert_eq!(c.plan(100 * MS + 1), Plan::Park { until_ns: None });
        c.observe(&a, 110 * MS);
        c.observe(&a, 120 * MS);
        assert_eq!(c.plan(120 * MS + 1), Plan::Park { until_ns: None });
        c.observe(&a, 130 * MS);
        // Stable now: park until 50 µs before 140 ms, then spin until 150 µs after it.
        assert_eq!(
            c.plan(130 * MS + 1),
            Plan::Park {
                until_ns: Some(140 * MS - 50 * US)
            }
        );
        assert_eq!(
            c.plan(140 * MS - 50 * US),
            Plan::Spin {
                until_ns: 140 * MS + 150 * US
            }
        );
        // Past the window: the block is late, no more spinning for it.
        assert_eq!(c.plan(140 * MS + 151 * US), Plan::Park { until_ns: None });
    }

    #[test]
    fn the_earliest_sensor_wins_and_a_broken_cadence_resets() {
        let mut c = cadence();
        let (a, b) = (name("a"), name("b"));
        for k in 0..4 {
            c.observe(&a, 100 * MS + k * 10 * MS);
            c.observe(&b, 103 * MS + k * 10 * MS);
        }
        let Plan::Park { until_ns: Some(t) } = c.plan(134 * MS) else {
            panic!("expected a park")
        };
        assert_eq!(t, 140 * MS - 50 * US);
        // b: the next expected block is at 143 ms; after a's block, b's window is next.
        c.observe(&a, 140 * MS);
        let Plan::Park { until_ns: Some(t) } = c.plan(140 * MS + 1) else {
            panic!("expected a park")
        };
        assert_eq!(t, 143 * MS - 50 * US);
        // A gap of twice the period (a lost block) breaks a's cadence.
        c.observe(&a, 160 * MS);
        c.observe(&b, 143 * MS);
        let Plan::Park { until_ns: Some(t) } = c.plan(150 * MS) else {
            panic!("expected a park")
        };
        assert_eq!(t, 153 * MS - 50 * US);
    }

    #[test]
    fn the_budget_bounds_spinning_per_second() {
        let mut c = Cadence::new(1, Duration::from_micros(200), Duration::from_micros(300));
        let a = name("a");
        for k in 0..4 {
            c.observe(&a, 1000 * MS + k * MS);
        }
        let now = 1004 * MS - 50 * US;
        assert!(matches!(c.plan(now), Plan::Spin { .. }));
        c.spun(200 * US, true);
        c.observe(&a, 1004 * MS);
        // 100 µs of budget left: the window is cut to it.
        assert_eq!(
            c.plan(1005 * MS - 50 * US),
            Plan::Spin {
                until_ns: 1005 * MS + 50 * US
            }
        );
        c.spun(100 * US, false);
        // Budget spent: park until the next second.
        let Plan::Park { until_ns: Some(t) } = c.plan(1005 * MS + 50 * US) else {
            panic!("expected a park")
        };
        assert_eq!(t, 2004 * MS - 50 * US);
        assert_eq!(
            c.stats(),
            SpinStats {
                spins: 2,
                hits: 1,
                spent: Duration::from_micros(300)
            }
        );
    }

    #[test]
    fn a_late_timer_moves_the_wake_up_earlier_and_jitter_widens_the_window() {
        let mut c = cadence();
        let a = name("a");
        for (k, jitter) in [0, 20, 0, 20].into_iter().enumerate() {
            c.observe(&a, 100 * MS + k as u64 * 10 * MS + jitter * US);
        }
        c.timer_returned(1000, 1000 + 30 * US);
        // Last at 130.02 ms, period ~10 ms (smoothed), jitter ~40 µs decaying: the lead is 50 µs plus
        // twice the jitter, and the park ends 30 µs earlier still for the late timer.
        let Plan::Park { until_ns: Some(t) } = c.plan(131 * MS) else {
            panic!("expected a park")
        };
        let track = c.tracks[0];
        assert!((35 * US..=40 * US).contains(&track.jitter_ns), "{track:?}");
        let expected = 130 * MS + 20 * US + track.period_ns;
        assert_eq!(t, expected - (50 * US + 2 * track.jitter_ns) - 30 * US);
        // The window's end is widened as much.
        assert_eq!(
            c.plan(t + 30 * US),
            Plan::Spin {
                until_ns: expected + 150 * US + 2 * track.jitter_ns
            }
        );
    }

    #[test]
    fn disabled_never_spins_and_tracks_are_bounded() {
        let mut c = Cadence::new(2, Duration::ZERO, Duration::from_millis(100));
        let a = name("a");
        for k in 0..5 {
            c.observe(&a, (k + 1) * MS);
        }
        assert_eq!(c.plan(6 * MS - 10 * US), Plan::Park { until_ns: None });
        let mut c = Cadence::new(2, Duration::from_micros(200), Duration::from_millis(100));
        for s in ["a", "b", "c"] {
            c.observe(&name(s), MS);
        }
        assert_eq!(c.tracks.len(), 2);
    }

    /// Stamps near `u64::MAX` saturate instead of wrapping (a wrap would give nonsense windows in a
    /// release build, where overflow does not panic): every value below is the exact saturated one.
    #[test]
    fn hostile_stamps_saturate() {
        let mut c = cadence();
        let a = name("a");
        // Gaps of 0.5 ms ending at MAX − 200 µs: period 0.5 ms, stable, no jitter.
        for k in 0..5 {
            c.observe(&a, u64::MAX - 200 * US - (4 - k) * (MS / 2));
        }
        let t = c.tracks[0];
        assert_eq!(
            (t.last_ns, t.period_ns, t.jitter_ns, t.stable),
            (u64::MAX - 200 * US, MS / 2, 0, 3)
        );
        // The next block is due after MAX (saturated to MAX): the window is [MAX − 50 µs, MAX].
        assert_eq!(
            c.plan(u64::MAX - MS),
            Plan::Park {
                until_ns: Some(u64::MAX - 50 * US)
            }
        );
        // Inside the window: spin to its end (the budget's end saturates too).
        assert_eq!(
            c.plan(u64::MAX - 40 * US),
            Plan::Spin { until_ns: u64::MAX }
        );
        c.spun(u64::MAX, false);
        assert_eq!(
            c.stats(),
            SpinStats {
                spins: 1,
                hits: 0,
                spent: Duration::from_nanos(u64::MAX)
            }
        );
        // Budget spent: park until the next budget second, which saturates at MAX.
        assert_eq!(
            c.plan(u64::MAX - 30 * US),
            Plan::Park {
                until_ns: Some(u64::MAX)
            }
        );
        // A timer "late" by MAX counts as late by the spin length at most (200 µs): the park before
        // the window ends 200 µs earlier.
        c.timer_returned(0, u64::MAX);
        assert_eq!(c.timer_late_ns, 200 * US);
        assert_eq!(
            c.plan(u64::MAX - 300 * US),
            Plan::Park {
                until_ns: Some(u64::MAX - 250 * US)
            }
        );
        // At MAX the budget second restarts and the window has ended: nothing to wait for.
        assert_eq!(c.plan(u64::MAX), Plan::Park { until_ns: None });
        assert_eq!((c.budget_start_ns, c.spent_ns), (u64::MAX, 0));
        // A stamp at MAX (a 200 µs gap: the cadence breaks) and one going back to 1 (a reset).
        c.observe(&a, u64::MAX);
        let t = c.tracks[0];
        assert_eq!((t.last_ns, t.period_ns, t.stable), (u64::MAX, 200 * US, 0));
        c.observe(&a, 1);
        let t = c.tracks[0];
        assert_eq!((t.last_ns, t.period_ns, t.stable), (1, 0, 0));
    }

    /// The policy as the kernel reports it for the calling thread (`sched_getscheduler(0)`, without the
    /// reset-on-fork flag).
    fn kernel_policy() -> i32 {
        // SAFETY: sched_getscheduler only reads the calling thread's policy (pid 0); no memory is passed.
        let p = unsafe { libc::sched_getscheduler(0) };
        assert!(
            p >= 0,
            "sched_getscheduler: {}",
            std::io::Error::last_os_error()
        );
        p & !libc::SCHED_RESET_ON_FORK
    }

    /// Sets the calling thread's policy; false when the kernel refuses (e.g. no privilege for FIFO).
    fn set_policy(policy: i32, priority: i32) -> bool {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid, initialized sched_param that outlives the call; pid 0 is the
        // calling thread (a test thread of its own, see below).
        unsafe { libc::sched_setscheduler(0, policy, &param) == 0 }
    }

    #[test]
    fn realtime_policy_reads_this_thread() {
        // The harness's own policy, read independently.
        assert_eq!(
            realtime_policy(),
            matches!(kernel_policy(), libc::SCHED_FIFO | libc::SCHED_RR)
        );
        // A thread of its own, so the policy changes touch no other test.
        std::thread::spawn(|| {
            assert!(
                set_policy(libc::SCHED_OTHER, 0),
                "SCHED_OTHER is always allowed"
            );
            assert_eq!(kernel_policy(), libc::SCHED_OTHER);
            assert!(!realtime_policy(), "SCHED_OTHER is not real-time");
            for policy in [libc::SCHED_FIFO, libc::SCHED_RR] {
                if set_policy(policy, 1) {
                    assert_eq!(kernel_policy(), policy);
                    assert!(realtime_policy(), "policy {policy} is real-time");
                } else {
                    eprintln!(
                        "realtime_policy test: cannot set policy {policy} here (no privilege)"
                    );
                }
            }
            assert!(set_policy(libc::SCHED_OTHER, 0));
            assert!(!realtime_policy());
        })
        .join()
        .unwrap();
    }
}
