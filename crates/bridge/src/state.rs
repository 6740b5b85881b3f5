//! One alarm state per sensor, fed by verdicts as JSON lines (the line `robodiag replay --print` and
//! `robodiag listen` print: [`robodiag::Verdict::write_json`]) and by the daemon's health reports (whose
//! alarm table carries `STALE`, decided by the daemon when a sensor went quiet).
//!
//! The levels are the engine's ([`robodiag::alarm`]): the bridge does not recompute them, so the
//! network sees exactly what the daemon and replay decided.

use std::collections::BTreeMap;

use robodiag::AlarmLevel;
use serde_json::Value;

use crate::cdr::{DiagnosticArray, DiagnosticStatus, KeyValue};

/// Most sensors the bridge keeps a state for (beyond: their verdicts are counted and dropped).
pub const MAX_SENSORS: usize = 4096;
/// The longest line read (a verdict line is about a kilobyte).
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// Why a line was not taken.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// Not a JSON object.
    #[error("not a JSON object: {0}")]
    NotJson(String),
    /// A JSON object without the verdict's fields.
    #[error("not a verdict: no {field:?} field")]
    NotVerdict {
        /// The missing field.
        field: &'static str,
    },
    /// An `alarm` that is not `ok`, `warn`, `error` or `stale`.
    #[error("unknown alarm level {0:?}")]
    Level(String),
    /// Longer than [`MAX_LINE_BYTES`].
    #[error("line of {0} bytes, at most {MAX_LINE_BYTES}")]
    TooLong(usize),
    /// [`MAX_SENSORS`] reached.
    #[error("more than {MAX_SENSORS} sensors")]
    TooManySensors,
}

/// One sensor's state.
#[derive(Debug, Clone)]
pub struct SensorState {
    /// The alarm level.
    pub level: AlarmLevel,
    /// The latest verdict (`Null` before the first one, when the state came from a health report).
    pub verdict: Value,
    /// Level changes seen by the bridge.
    pub changes: u64,
}

/// A level change the bridge saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LevelChange {
    /// The sensor.
    pub sensor: String,
    /// Before (`None`: the sensor's first message).
    pub from: Option<AlarmLevel>,
    /// After.
    pub to: AlarmLevel,
}

/// Every sensor's state (see the module docs).
#[derive(Debug, Clone, Default)]
pub struct BridgeState {
    sensors: BTreeMap<String, SensorState>,
    /// Lines that were not verdicts, and verdicts dropped for [`MAX_SENSORS`].
    pub refused: u64,
    /// The daemon's reload count in its last health report.
    reloads: Option<u64>,
}

impl BridgeState {
    /// The sensors, by name.
    pub fn sensors(&self) -> &BTreeMap<String, SensorState> {
        &self.sensors
    }

    fn set(
        &mut self,
        sensor: &str,
        level: AlarmLevel,
        verdict: Option<Value>,
    ) -> Result<Option<LevelChange>, LineError> {
        if !self.sensors.contains_key(sensor) && self.sensors.len() >= MAX_SENSORS {
            self.refused += 1;
            return Err(LineError::TooManySensors);
        }
        let s = self
            .sensors
            .entry(sensor.to_owned())
            .or_insert_with(|| SensorState {
                level,
                verdict: Value::Null,
                changes: 0,
            });
        let first = s.verdict.is_null() && s.changes == 0 && verdict.is_some();
        let from = s.level;
        if let Some(v) = verdict {
            s.verdict = v;
        }
        if from != level {
            s.level = level;
            s.changes += 1;
            return Ok(Some(LevelChange {
                sensor: sensor.to_owned(),
                from: Some(from),
                to: level,
            }));
        }
        Ok(first.then(|| LevelChange {
            sensor: sensor.to_owned(),
            from: None,
            to: level,
        }))
    }

    /// Takes one verdict line; returns the sensor's name and its level change, if any (a sensor's first
    /// verdict is a change from nothing).
    ///
    /// # Errors
    ///
    /// [`LineError`] for a line that is not a verdict (counted in [`Self::refused`]).
    pub fn on_verdict_line(
        &mut self,
        line: &str,
    ) -> Result<(String, Option<LevelChange>), LineError> {
        let r = self.parse_and_set(line);
        if r.is_err() {
            self.refused += 1;
        }
        r
    }

    fn parse_and_set(&mut self, line: &str) -> Result<(String, Option<LevelChange>), LineError> {
        if line.len() > MAX_LINE_BYTES {
            return Err(LineError::TooLong(line.len()));
        }
        let v: Value = serde_json::from_str(line).map_err(|e| LineError::NotJson(e.to_string()))?;
        if !v.is_object() {
            return Err(LineError::NotJson("not an object".to_owned()));
        }
        let sensor = v["sensor"]
            .as_str()
            .ok_or(LineError::NotVerdict { field: "sensor" })?
            .to_owned();
        if v.get("window").is_none() {
            return Err(LineError::NotVerdict { field: "window" });
        }
        let name = v["alarm"]
            .as_str()
            .ok_or(LineError::NotVerdict { field: "alarm" })?;
        let level = AlarmLevel::from_name(name).ok_or_else(|| LineError::Level(name.to_owned()))?;
        let change = self.set(&sensor, level, Some(v))?;
        Ok((sensor, change))
    }

    /// Every sensor back to `OK` (the daemon reloaded its bundle: a new bundle's verdicts earn their own
    /// levels, the old bundle's `ERROR` is not carried over); returns the changes.
    pub fn reset_levels(&mut self) -> Vec<LevelChange> {
        let mut changes = Vec::new();
        for (name, s) in &mut self.sensors {
            if s.level != AlarmLevel::Ok {
                changes.push(LevelChange {
                    sensor: name.clone(),
                    from: Some(s.level),
                    to: AlarmLevel::Ok,
                });
                s.level = AlarmLevel::Ok;
                s.changes += 1;
            }
        }
        changes
    }

    /// Takes a health report's alarm table (`{"alarms": {"<sensor>": {"level": "stale", …}}}`).
    pub fn on_health(&mut self, health: &Value) -> Vec<LevelChange> {
        let mut changes = Vec::new();
        // A reload since the last report: every level restarts at OK, as the daemon's do.
        if let Some(r) = health["reloads"].as_u64() {
            if self.reloads.is_some_and(|before| r > before) {
                changes = self.reset_levels();
            }
            self.reloads = Some(r);
        }
        if let Some(alarms) = health["alarms"].as_object() {
            for (sensor, a) in alarms {
                if let Some(level) = a["level"].as_str().and_then(AlarmLevel::from_name)
                    && let Ok(Some(c)) = self.set(sensor, level, None)
                    && c.from.is_some()
                {
                    changes.push(c);
                }
            }
        }
        changes
    }

    /// The `/diagnostics` message: one status per sensor, stamped `stamp_ns` (ns since the Unix epoch).
    pub fn diagnostic_array(&self, robot: &str, stamp_ns: u64) -> DiagnosticArray {
        DiagnosticArray {
            sec: i32::try_from(stamp_ns / 1_000_000_000).unwrap_or(i32::MAX),
            nanosec: (stamp_ns % 1_000_000_000) as u32,
            frame_id: String::new(),
            status: self
                .sensors
                .iter()
                .map(|(name, s)| status(robot, name, s))
                .collect(),
        }
    }

    /// The current state as one JSON object (the fleet queryable's answer).
    pub fn state_json(&self, robot: &str) -> Value {
        let sensors: serde_json::Map<String, Value> = self
            .sensors
            .iter()
            .map(|(n, s)| {
                (
                    n.clone(),
                    serde_json::json!({"level": s.level.name(), "changes": s.changes, "verdict": s.verdict}),
                )
            })
            .collect();
        serde_json::json!({"robot": robot, "sensors": sensors})
    }
}

/// `outer_race` → `outer race`.
fn human(name: &str) -> String {
    name.replace('_', " ")
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// A sensor's `DiagnosticStatus`.
pub fn status(robot: &str, sensor: &str, s: &SensorState) -> DiagnosticStatus {
    let v = &s.verdict;
    let class = v["class"].as_str();
    let component = v["component"].as_str().filter(|c| *c != "undecided");
    let belief = num(&v["belief"]);
    let message = if s.level == AlarmLevel::Stale {
        "no window for the alarm timeout (stale)".to_owned()
    } else if v.is_null() {
        s.level.name().to_owned()
    } else {
        let what = match (class, component) {
            (Some(c), Some(comp))
                if c != "undecided" && comp != robodiag::models::HEALTHY_COMPONENT =>
            {
                format!("{} defect ({c})", human(comp))
            }
            (Some("undecided") | None, Some(comp))
                if comp != robodiag::models::HEALTHY_COMPONENT =>
            {
                format!("{} defect", human(comp))
            }
            (Some(c), _) => human(c),
            (None, _) => "undecided".to_owned(),
        };
        let b = if class == Some("undecided") && component.is_some() {
            num(&v["component_belief"])
        } else {
            belief
        };
        match b {
            Some(b) => format!("{what}, belief {b:.2}"),
            None => what,
        }
    };
    let mut values = Vec::new();
    let mut kv = |k: &str, val: String| {
        values.push(KeyValue {
            key: k.to_owned(),
            value: val,
        })
    };
    kv("alarm", s.level.name().to_owned());
    if !v.is_null() {
        for key in [
            "class",
            "class_id",
            "component",
            "belief",
            "plausibility",
            "conflict",
            "uncertainty",
            "evidences",
            "rule",
            "window",
            "t_end_ns",
            "component_belief",
            "novel",
            "latency_us",
        ] {
            match &v[key] {
                Value::Null => {}
                Value::String(x) => kv(key, x.clone()),
                other => kv(key, other.to_string()),
            }
        }
        if let Some(p) = v["physics"].as_object() {
            for (k, x) in p {
                kv(&format!("physics.{k}"), x.to_string());
            }
        }
    }
    DiagnosticStatus {
        level: s.level.code(),
        name: format!("robodiag: {sensor}"),
        message,
        hardware_id: format!("{robot}/{sensor}"),
        values,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINE: &str = r#"{"sensor":"joint3","window":7,"t_end_ns":5,"class":"outer_0.014","class_id":8,"belief":0.97,"plausibility":0.99,"uncertainty":0.01,"conflict":0.12,"rule":"improved","evidences":3,"masses":{},"component":"outer_race","component_belief":0.98,"component_plausibility":1.0,"physics":{"inner_race_db":-3.0,"outer_race_db":9.5,"ball_db":-1.0,"cage_db":-2.0,"band_hz":[2000,4000]},"alarm":"error"}"#;

    #[test]
    fn a_verdict_makes_a_status_with_its_values() {
        let mut s = BridgeState::default();
        let (sensor, change) = s.on_verdict_line(LINE).unwrap();
        assert_eq!(sensor, "joint3");
        assert_eq!(change.unwrap().to, AlarmLevel::Error);
        // The same level again: no change.
        assert_eq!(s.on_verdict_line(LINE).unwrap().1, None);
        let a = s.diagnostic_array("r1", 1_500_000_000);
        assert_eq!((a.sec, a.nanosec), (1, 500_000_000));
        let st = &a.status[0];
        assert_eq!(st.level, 2);
        assert_eq!(st.name, "robodiag: joint3");
        assert_eq!(st.hardware_id, "r1/joint3");
        assert_eq!(st.message, "outer race defect (outer_0.014), belief 0.97");
        let get = |k: &str| {
            st.values
                .iter()
                .find(|kv| kv.key == k)
                .map(|kv| kv.value.as_str())
        };
        assert_eq!(get("class"), Some("outer_0.014"));
        assert_eq!(get("evidences"), Some("3"));
        assert_eq!(get("physics.outer_race_db"), Some("9.5"));
        assert_eq!(get("alarm"), Some("error"));
    }

    #[test]
    fn health_reports_bring_stale_and_bad_lines_are_refused() {
        let mut s = BridgeState::default();
        s.on_verdict_line(LINE).unwrap();
        let h: Value =
            serde_json::from_str(r#"{"alarms":{"joint3":{"level":"stale","changes":3}}}"#).unwrap();
        let c = s.on_health(&h);
        assert_eq!(c.len(), 1);
        assert_eq!(
            (c[0].from, c[0].to),
            (Some(AlarmLevel::Error), AlarmLevel::Stale)
        );
        assert_eq!(s.diagnostic_array("r", 0).status[0].level, 3);
        for bad in [
            "robodiag replay summary",
            "[1]",
            r#"{"sensor":"a"}"#,
            r#"{"sensor":"a","window":1,"alarm":"loud"}"#,
        ] {
            assert!(s.on_verdict_line(bad).is_err(), "{bad}");
        }
        assert_eq!(s.refused, 4);
        assert!(s.on_verdict_line(&"x".repeat(MAX_LINE_BYTES + 1)).is_err());
    }

    #[test]
    fn a_daemon_reload_resets_every_level_to_ok() {
        let mut s = BridgeState::default();
        s.on_verdict_line(LINE).unwrap();
        let h = |r: u64| -> Value {
            serde_json::from_str(&format!(r#"{{"reloads":{r},"alarms":{{}}}}"#)).unwrap()
        };
        assert!(
            s.on_health(&h(0)).is_empty(),
            "the first report only sets the count"
        );
        assert!(s.on_health(&h(0)).is_empty());
        assert_eq!(s.sensors()["joint3"].level, AlarmLevel::Error);
        let c = s.on_health(&h(1));
        assert_eq!(c.len(), 1);
        assert_eq!(
            (c[0].from, c[0].to),
            (Some(AlarmLevel::Error), AlarmLevel::Ok)
        );
        assert_eq!(s.diagnostic_array("r", 0).status[0].level, 0);
        // The new bundle's verdicts raise their own levels again.
        assert_eq!(
            s.on_verdict_line(LINE).unwrap().1.unwrap().to,
            AlarmLevel::Error
        );
        assert!(
            s.on_health(&h(1)).is_empty(),
            "no second reset without a second reload"
        );
    }
}
