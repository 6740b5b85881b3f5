//! Alarms: a severity per sensor from its verdicts, with hysteresis, and a `STALE` state for a sensor
//! that went quiet.
//!
//! The levels are ROS 2's (`diagnostic_msgs/msg/DiagnosticStatus`): [`AlarmLevel::Ok`] 0,
//! [`AlarmLevel::Warn`] 1, [`AlarmLevel::Error`] 2, [`AlarmLevel::Stale`] 3.
//!
//! # From a verdict to a level ([`AlarmOptions::observe`])
//!
//! Each window is first mapped to an *observed* level, explicitly and by configuration (`[alarm]`):
//!
//! | the window | observed |
//! |---|---|
//! | failed (its features or inference failed) | `failed` (default `WARN`) |
//! | a fault class decided, or a fault component decided (the class undecided), with belief ≥ `error_min_belief` | `ERROR` |
//! | the same with a lower belief | `WARN` |
//! | a healthy class or component decided (named in `healthy`, default `["normal"]`), conflict ≤ `warn_conflict` and uncertainty ≤ `warn_uncertainty` | `OK` |
//! | a healthy decision with a higher conflict or uncertainty | `WARN` |
//! | undecided (no class, no component; a novel window is undecided) | `undecided` (default `WARN`) |
//!
//! # Hysteresis
//!
//! The sensor's level changes only after a run of windows that disagree with it the same way:
//! [`AlarmOptions::raise`] consecutive windows observed *above* the level raise it (to the lowest level
//! observed in the run: `WARN ERROR ERROR` raises `OK` to `WARN`), [`AlarmOptions::clear`] consecutive
//! windows observed *below* it lower it (to the highest level of the run). A window observed at the
//! current level breaks both runs. Defaults: raise 3, clear 5 (a fault is reported within three windows,
//! and an alarm does not flicker off on a good window or two).
//!
//! # STALE
//!
//! A sensor that produced no window (verdict or failed window) for [`AlarmOptions::stale_after_ns`] of
//! *sample time* is `STALE`. The tracker owns no clock: the engine checks every sensor against each
//! block's timestamp, and a driver that wants wall-clock staleness (the daemon, between blocks) calls
//! [`AlarmTracker::check_stale`] with its own "now" on the samples' clock. A window from a stale sensor
//! restores the level it had before it went stale, and hysteresis resumes from there.
//!
//! Every level change is an [`AlarmEvent`], queued (allocation-free, up to [`MAX_PENDING_EVENTS`];
//! beyond that counted in [`AlarmTracker::dropped_events`]) until the driver drains it with
//! [`AlarmTracker::drain_events`]. Each verdict carries its sensor's level after that window
//! ([`crate::Verdict::alarm`]).
//!
//! ```
//! use robodiag::alarm::{AlarmLevel, AlarmOptions, AlarmTracker};
//!
//! let opts = AlarmOptions { raise: 2, clear: 3, ..AlarmOptions::default() };
//! let mut t = AlarmTracker::new(opts);
//! let ms = 1_000_000;
//! assert_eq!(t.observe(0, 1 * ms, AlarmLevel::Error), AlarmLevel::Ok);
//! assert_eq!(t.observe(0, 2 * ms, AlarmLevel::Error), AlarmLevel::Error); // two windows raise
//! let mut events = Vec::new();
//! t.drain_events(&mut |e| events.push(*e));
//! assert_eq!((events[0].from, events[0].to), (AlarmLevel::Ok, AlarmLevel::Error));
//! ```

use std::fmt;

/// Most level changes queued between two [`AlarmTracker::drain_events`].
pub const MAX_PENDING_EVENTS: usize = 1024;

/// A sensor's severity, with ROS 2 `diagnostic_msgs/DiagnosticStatus` level values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
#[repr(u8)]
pub enum AlarmLevel {
    /// 0: healthy.
    #[default]
    Ok = 0,
    /// 1: something is not right (undecided, conflicting evidence, a failed window, a weak fault).
    Warn = 1,
    /// 2: a fault is diagnosed.
    Error = 2,
    /// 3: no window for `stale_after_s`.
    Stale = 3,
}

impl AlarmLevel {
    /// Every level, in value order.
    pub const ALL: [AlarmLevel; 4] = [
        AlarmLevel::Ok,
        AlarmLevel::Warn,
        AlarmLevel::Error,
        AlarmLevel::Stale,
    ];

    /// The ROS 2 level byte.
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The level of a ROS 2 level byte (`None` for another value).
    pub fn from_code(code: u8) -> Option<Self> {
        Self::ALL.get(usize::from(code)).copied()
    }

    /// `ok`, `warn`, `error`, `stale` (the JSON spelling).
    pub fn name(self) -> &'static str {
        match self {
            AlarmLevel::Ok => "ok",
            AlarmLevel::Warn => "warn",
            AlarmLevel::Error => "error",
            AlarmLevel::Stale => "stale",
        }
    }

    /// The level of a name as [`Self::name`] spells it (ASCII case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(name))
    }
}

impl fmt::Display for AlarmLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The alarm stage's settings (`[alarm]` in the engine config, see [`crate::config`]).
#[derive(Debug, Clone, PartialEq)]
pub struct AlarmOptions {
    /// Consecutive windows observed above the level that raise it (≥ 1; default 3).
    pub raise: u32,
    /// Consecutive windows observed below the level that lower it (≥ 1; default 5).
    pub clear: u32,
    /// Sample time without a window after which a sensor is `STALE`, ns (default 5 s).
    pub stale_after_ns: u64,
    /// Class or component names that are healthy (default `["normal"]`, the taxonomy's healthy component).
    pub healthy: Vec<String>,
    /// A decided fault with at least this belief (of its class, or of its component when only the
    /// component is decided) is `ERROR`, below it `WARN` (default 0.5).
    pub error_min_belief: f64,
    /// A healthy decision with a conflict above this is `WARN` (default 0.9).
    pub warn_conflict: f64,
    /// A healthy decision with more mass on Θ than this is `WARN` (default 0.5).
    pub warn_uncertainty: f64,
    /// The level of an undecided window (default `WARN`).
    pub undecided: AlarmLevel,
    /// The level of a failed window (default `WARN`).
    pub failed: AlarmLevel,
}

impl Default for AlarmOptions {
    fn default() -> Self {
        Self {
            raise: 3,
            clear: 5,
            stale_after_ns: 5_000_000_000,
            healthy: vec![crate::models::HEALTHY_COMPONENT.to_owned()],
            error_min_belief: 0.5,
            warn_conflict: 0.9,
            warn_uncertainty: 0.5,
            undecided: AlarmLevel::Warn,
            failed: AlarmLevel::Warn,
        }
    }
}

impl AlarmOptions {
    /// The observed level of one verdict (the table in the module docs). `class_name` is the decided
    /// class's name (`None`: undecided).
    pub fn observe(&self, v: &crate::Verdict, class_name: Option<&str>) -> AlarmLevel {
        let healthy = |n: &str| self.healthy.iter().any(|h| h == n);
        let component = v.component();
        let (fault, belief) = match (class_name, component) {
            // The component answers for the class when there is one (a class of the healthy component
            // is healthy whatever its name).
            (Some(c), Some(comp)) => (!(healthy(comp) || healthy(c)), v.belief),
            (Some(c), None) => (!healthy(c), v.belief),
            (None, Some(comp)) => (!healthy(comp), v.component_belief),
            (None, None) => return self.undecided,
        };
        if fault {
            if belief >= self.error_min_belief {
                AlarmLevel::Error
            } else {
                AlarmLevel::Warn
            }
        } else if v.conflict > self.warn_conflict || v.uncertainty > self.warn_uncertainty {
            AlarmLevel::Warn
        } else {
            AlarmLevel::Ok
        }
    }
}

/// One level change of one sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AlarmEvent {
    /// The engine's sensor index ([`crate::Verdict::sensor`]).
    pub sensor: u32,
    /// The level before.
    pub from: AlarmLevel,
    /// The level after.
    pub to: AlarmLevel,
    /// When, ns on the samples' clock (the window's end, the block's time, or the stale check's "now").
    pub t_ns: u64,
}

/// One sensor's alarm state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SensorAlarm {
    /// The current level.
    pub level: AlarmLevel,
    /// The level before it went stale (restored by its next window).
    held: AlarmLevel,
    /// The run of windows observed above the level, and the lowest level in it.
    up: (u32, AlarmLevel),
    /// The run of windows observed below the level, and the highest level in it.
    down: (u32, AlarmLevel),
    /// The last window's time, ns (`None`: none yet; then the first block's time starts the clock).
    last_ns: Option<u64>,
    /// The last time accounted in `time_in_ns`.
    accounted_ns: Option<u64>,
    /// Sample time spent in each level ([`AlarmLevel::code`] order), ns.
    pub time_in_ns: [u64; 4],
    /// Level changes so far.
    pub changes: u64,
}

/// The alarm state of every sensor (see the module docs).
#[derive(Debug, Clone)]
pub struct AlarmTracker {
    options: AlarmOptions,
    sensors: Vec<SensorAlarm>,
    events: Vec<AlarmEvent>,
    dropped: u64,
}

impl AlarmTracker {
    /// A tracker with no sensor yet.
    pub fn new(options: AlarmOptions) -> Self {
        Self {
            options,
            sensors: Vec::new(),
            events: Vec::with_capacity(MAX_PENDING_EVENTS),
            dropped: 0,
        }
    }

    /// The settings.
    pub fn options(&self) -> &AlarmOptions {
        &self.options
    }

    /// Sensor `index`'s state (`None`: it never published).
    pub fn sensor(&self, index: u32) -> Option<&SensorAlarm> {
        self.sensors.get(index as usize)
    }

    /// Sensor `index`'s level (`OK` for a sensor never seen).
    pub fn level(&self, index: u32) -> AlarmLevel {
        self.sensor(index).map_or(AlarmLevel::Ok, |s| s.level)
    }

    /// Every known sensor's state, by index.
    pub fn sensors(&self) -> &[SensorAlarm] {
        &self.sensors
    }

    /// Level changes lost because more than [`MAX_PENDING_EVENTS`] were pending.
    pub fn dropped_events(&self) -> u64 {
        self.dropped
    }

    /// Calls `f` with every level change since the last drain, in order, and forgets them.
    pub fn drain_events(&mut self, f: &mut dyn FnMut(&AlarmEvent)) {
        for e in &self.events {
            f(e);
        }
        self.events.clear();
    }

    fn slot(&mut self, index: u32) -> &mut SensorAlarm {
        let i = index as usize;
        if i >= self.sensors.len() {
            // Once per new sensor (the engine's sensor count is bounded by `max_sensors`).
            self.sensors.resize(i + 1, SensorAlarm::default());
        }
        &mut self.sensors[i]
    }

    /// A block of sensor `index` at `t_ns` (sample clock): starts its stale clock if it has none, then
    /// checks every sensor for staleness at `t_ns`.
    pub fn on_block(&mut self, index: u32, t_ns: u64) {
        let s = self.slot(index);
        if s.last_ns.is_none() {
            s.last_ns = Some(t_ns);
            s.accounted_ns = Some(t_ns);
        }
        self.check_stale(t_ns);
    }

    /// Marks every sensor whose last window is more than `stale_after_ns` before `now_ns` (sample clock)
    /// `STALE`. A sensor whose last window is after `now_ns` (a clock that went back) is left alone.
    pub fn check_stale(&mut self, now_ns: u64) {
        let limit = self.options.stale_after_ns;
        for i in 0..self.sensors.len() {
            let s = &mut self.sensors[i];
            let Some(last) = s.last_ns else { continue };
            if s.level != AlarmLevel::Stale && now_ns > last && now_ns - last > limit {
                account(s, now_ns);
                s.held = s.level;
                let from = s.level;
                s.level = AlarmLevel::Stale;
                s.up = (0, AlarmLevel::Ok);
                s.down = (0, AlarmLevel::Ok);
                s.changes += 1;
                let sensor = u32::try_from(i).unwrap_or(u32::MAX);
                self.push_event(AlarmEvent {
                    sensor,
                    from,
                    to: AlarmLevel::Stale,
                    t_ns: now_ns,
                });
            }
        }
    }

    /// A verdict of sensor `v.sensor`: observes it ([`AlarmOptions::observe`]) and sets `v.alarm` to
    /// the level after it.
    pub fn on_verdict(&mut self, v: &mut crate::Verdict, class_name: Option<&str>) {
        let observed = self.options.observe(v, class_name);
        v.alarm = self.observe(v.sensor, v.t_end_ns, observed);
    }

    /// A failed window of sensor `index` at `t_ns`: observed at [`AlarmOptions::failed`].
    pub fn on_failed_window(&mut self, index: u32, t_ns: u64) -> AlarmLevel {
        let failed = self.options.failed;
        self.observe(index, t_ns, failed)
    }

    /// One window of sensor `index`, ending at `t_ns`, observed at `observed`: applies the hysteresis and
    /// returns the sensor's level after it.
    pub fn observe(&mut self, index: u32, t_ns: u64, observed: AlarmLevel) -> AlarmLevel {
        let (raise, clear) = (self.options.raise.max(1), self.options.clear.max(1));
        let s = self.slot(index);
        account(s, t_ns);
        s.last_ns = Some(t_ns);
        let before = s.level;
        if s.level == AlarmLevel::Stale {
            s.level = s.held;
        }
        let observed = observed.min(AlarmLevel::Error);
        if observed > s.level {
            s.down.0 = 0;
            s.up = if s.up.0 == 0 {
                (1, observed)
            } else {
                (s.up.0 + 1, s.up.1.min(observed))
            };
            if s.up.0 >= raise {
                s.level = s.up.1;
                s.up.0 = 0;
            }
        } else if observed < s.level {
            s.up.0 = 0;
            s.down = if s.down.0 == 0 {
                (1, observed)
            } else {
                (s.down.0 + 1, s.down.1.max(observed))
            };
            if s.down.0 >= clear {
                s.level = s.down.1;
                s.down.0 = 0;
            }
        } else {
            s.up.0 = 0;
            s.down.0 = 0;
        }
        let after = s.level;
        if after != before {
            s.changes += 1;
            self.push_event(AlarmEvent {
                sensor: index,
                from: before,
                to: after,
                t_ns,
            });
        }
        after
    }

    fn push_event(&mut self, e: AlarmEvent) {
        if self.events.len() < MAX_PENDING_EVENTS {
            self.events.push(e);
        } else {
            self.dropped += 1;
        }
    }
}

/// Adds the time since the last accounted instant to the current level's total.
fn account(s: &mut SensorAlarm, t_ns: u64) {
    if let Some(a) = s.accounted_ns
        && t_ns > a
    {
        let i = usize::from(s.level.code());
        s.time_in_ns[i] = s.time_in_ns[i].saturating_add(t_ns - a);
    }
    if s.accounted_ns.is_none_or(|a| t_ns > a) {
        s.accounted_ns = Some(t_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use AlarmLevel::{Error, Ok as Fine, Stale, Warn};

    const MS: u64 = 1_000_000;

    fn tracker(raise: u32, clear: u32) -> AlarmTracker {
        AlarmTracker::new(AlarmOptions {
            raise,
            clear,
            stale_after_ns: 1000 * MS,
            ..AlarmOptions::default()
        })
    }

    fn run(t: &mut AlarmTracker, seq: &[AlarmLevel]) -> Vec<AlarmLevel> {
        let start = t.sensor(0).and_then(|s| s.last_ns).unwrap_or(0);
        seq.iter()
            .enumerate()
            .map(|(i, &l)| t.observe(0, start + (i as u64 + 1) * 100 * MS, l))
            .collect()
    }

    #[test]
    fn raising_takes_exactly_raise_windows_and_clearing_clear_windows() {
        for raise in 1..=4u32 {
            for clear in 1..=6u32 {
                let mut t = tracker(raise, clear);
                let up = run(&mut t, &vec![Error; raise as usize]);
                assert!(up[..raise as usize - 1].iter().all(|&l| l == Fine));
                assert_eq!(up[raise as usize - 1], Error, "raise {raise}");
                let down = run(&mut t, &vec![Fine; clear as usize]);
                assert!(down[..clear as usize - 1].iter().all(|&l| l == Error));
                assert_eq!(down[clear as usize - 1], Fine, "clear {clear}");
                assert_eq!(t.sensor(0).unwrap().changes, 2);
                let mut events = Vec::new();
                t.drain_events(&mut |e| events.push((e.from, e.to)));
                assert_eq!(events, [(Fine, Error), (Error, Fine)]);
            }
        }
    }

    #[test]
    fn a_window_at_the_level_breaks_the_run() {
        let mut t = tracker(3, 5);
        let levels = run(&mut t, &[Error, Error, Fine, Error, Error, Error]);
        assert_eq!(levels, [Fine, Fine, Fine, Fine, Fine, Error]);
        // Four good windows and a bad one: still ERROR; then five good ones clear it.
        let levels = run(
            &mut t,
            &[Fine, Fine, Fine, Fine, Error, Fine, Fine, Fine, Fine],
        );
        assert!(levels.iter().all(|&l| l == Error));
        assert_eq!(run(&mut t, &[Fine]), [Fine]);
    }

    #[test]
    fn a_mixed_run_raises_to_its_lowest_level_and_clears_to_its_highest() {
        let mut t = tracker(3, 3);
        assert_eq!(run(&mut t, &[Warn, Error, Error]), [Fine, Fine, Warn]);
        assert_eq!(run(&mut t, &[Error, Error, Error]), [Warn, Warn, Error]);
        assert_eq!(run(&mut t, &[Fine, Warn, Fine]), [Error, Error, Warn]);
    }

    #[test]
    fn stale_after_the_timeout_and_back_to_the_held_level() {
        let mut t = tracker(1, 1);
        t.on_block(0, 0);
        t.observe(0, 100 * MS, Error);
        // 1000 ms after the last window is not yet more than the timeout.
        t.on_block(1, 1100 * MS);
        assert_eq!(t.level(0), Error);
        t.on_block(1, 1100 * MS + 1);
        assert_eq!(t.level(0), Stale);
        // Sensor 1 started its clock at 1100 ms: not stale.
        assert_eq!(t.level(1), Fine);
        // A clock that goes back leaves it alone; check_stale again changes nothing.
        t.check_stale(5 * MS);
        t.check_stale(3000 * MS);
        assert_eq!(t.level(1), Stale);
        let mut events = Vec::new();
        t.drain_events(&mut |e| events.push((e.sensor, e.from, e.to, e.t_ns)));
        assert_eq!(
            events,
            [
                (0, Fine, Error, 100 * MS),
                (0, Error, Stale, 1100 * MS + 1),
                (1, Fine, Stale, 3000 * MS)
            ]
        );
        // The next window restores ERROR (the held level), hysteresis going on from there.
        assert_eq!(t.observe(0, 3100 * MS, Error), Error);
        let s = t.sensor(0).unwrap();
        assert_eq!(s.time_in_ns[usize::from(Error.code())], 1000 * MS + 1);
        assert_eq!(s.time_in_ns[usize::from(Stale.code())], 2000 * MS - 1);
        assert_eq!(s.time_in_ns[0], 100 * MS);
    }

    #[test]
    fn the_mapping_from_a_verdict() {
        let o = AlarmOptions::default();
        let mut v = crate::Verdict::EMPTY;
        v.belief = 0.9;
        assert_eq!(o.observe(&v, None), Warn, "undecided");
        assert_eq!(o.observe(&v, Some("normal")), Fine);
        assert_eq!(o.observe(&v, Some("outer_0.014")), Error);
        v.belief = 0.3;
        assert_eq!(o.observe(&v, Some("outer_0.014")), Warn, "a weak fault");
        v.set_component(Some("outer_race"));
        v.component_belief = 0.8;
        assert_eq!(o.observe(&v, None), Error, "the component decided alone");
        v.set_component(Some("normal"));
        assert_eq!(o.observe(&v, Some("whatever")), Fine);
        v.conflict = 0.95;
        assert_eq!(o.observe(&v, Some("normal")), Warn, "high conflict");
        v.conflict = 0.0;
        v.uncertainty = 0.6;
        assert_eq!(o.observe(&v, Some("normal")), Warn, "high uncertainty");
        let o = AlarmOptions {
            undecided: Fine,
            ..AlarmOptions::default()
        };
        assert_eq!(o.observe(&crate::Verdict::EMPTY, None), Fine);
    }

    #[test]
    fn events_beyond_the_queue_are_counted() {
        let mut t = tracker(1, 1);
        for i in 0..(MAX_PENDING_EVENTS as u64 + 10) {
            t.observe(0, i, if i % 2 == 0 { Error } else { Fine });
        }
        assert_eq!(t.dropped_events(), 10);
        let mut n = 0;
        t.drain_events(&mut |_| n += 1);
        assert_eq!(n, MAX_PENDING_EVENTS);
    }
}
