//! The verdict the engine emits for every window, and its JSON line.

use std::fmt::Write as _;

use robodiag_fusion::Rule;

use crate::alarm::AlarmLevel;

/// The largest number of classes a bundle may have; masses are stored in fixed arrays of this size + 1 (Θ).
pub const MAX_CLASSES: usize = 32;
/// Bytes of a component name in a verdict (UTF-8, NUL-padded).
pub const COMPONENT_NAME_LEN: usize = 24;
/// Bundles whose evidence counts a verdict keeps apart (a sensor's own and up to three others; more
/// are counted with the last).
pub const MAX_FUSED_BUNDLES: usize = 4;
/// Bytes of a bundle's name in a verdict (UTF-8, NUL-padded).
pub const BUNDLE_NAME_LEN: usize = 32;

/// One verdict: the fused evidence of a window and the decision taken on it.
///
/// Fixed size, no heap: the worker fills one in place per window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// Index of the sensor in the engine (see [`crate::Engine::sensor_name`]).
    pub sensor: u32,
    /// Index of the window in this sensor's stream, counted from 0 (and from 0 again after a reset).
    pub window: u64,
    /// Timestamp of the window's last frame, in ns (from the samples' timestamps).
    pub t_end_ns: u64,
    /// The decided class, or `None` when undecided.
    pub class_id: Option<u16>,
    /// Number of classes; `masses[..n_classes]` are the singletons, `masses[n_classes]` is Θ.
    pub n_classes: u16,
    /// Fused masses over the classes and Θ.
    pub masses: [f64; MAX_CLASSES + 1],
    /// Belief of the chosen class (of the best class when undecided).
    pub belief: f64,
    /// Plausibility of the chosen class (of the best class when undecided).
    pub plausibility: f64,
    /// Mass left on Θ.
    pub uncertainty: f64,
    /// Conflict K of the combination.
    pub conflict: f64,
    /// The rule that combined the evidences; `None` when there was one evidence (nothing to combine).
    /// JSON and the wire spell `None` as `single`.
    pub rule: Option<Rule>,
    /// Number of evidences fused.
    pub evidences: u32,
    /// Decimation factor applied to this sensor's samples before the pipeline (1 = none).
    pub decimation: u32,
    /// The fusion chose the bundle's healthy class, but the window's features lie beyond the healthy
    /// baseline (`robodiag_models::baseline`): the verdict is undecided instead.
    pub novel: bool,
    /// Components the bundle's taxonomy declares (0: no taxonomy, no component level).
    pub n_components: u8,
    /// The decided component (`inner_race`, `outer_race`, `normal`, …), UTF-8 NUL-padded; all NUL when
    /// undecided (or without a taxonomy). Decided with the class's, or on its own when the fused evidence
    /// is sure of the component but not of the class (which part to replace, not yet how worn).
    pub component_name: [u8; COMPONENT_NAME_LEN],
    /// Belief of the decided component's set of classes (of the best component when undecided).
    pub component_belief: f64,
    /// Plausibility of that set.
    pub component_plausibility: f64,
    /// The physics evidence took part (the sensor's bearing is configured).
    pub physics: bool,
    /// The physics stage's detection statistics over their thresholds, dB, for the inner race, the outer
    /// race, the ball and the cage (positive: detected); meaningful when `physics`.
    pub physics_db: [f64; 4],
    /// The demodulation band the physics stage chose, `[low, high]` Hz.
    pub physics_band_hz: [f64; 2],
    /// The shaft speed the physics stage used (rpm): the speed channel's, or the nominal (configured or
    /// labelled) speed refined to the window's shaft harmonics where they show.
    pub physics_rpm: f64,
    /// The spectral kurtosis of the band the physics stage chose (how impulsive it is: 0 for Gaussian
    /// noise; an impulsive band without defect lines keeps the evidence from calling the window normal).
    pub physics_kurtosis: f64,
    /// The sensor's alarm level after this window ([`crate::alarm`]: the hysteresis over its windows).
    pub alarm: AlarmLevel,
    /// How many of the bundles' evidences took part, when the window fused more than its own bundle's
    /// (0: only its own; see [`Verdict::bundle_evidences`]).
    pub n_bundles: u8,
    /// Evidences fused per bundle (the sensor's own first), the first `n_bundles`.
    pub bundle_counts: [u32; MAX_FUSED_BUNDLES],
    /// The bundles' names (their directories' names), NUL-padded, the first `n_bundles`.
    pub bundle_names: [[u8; BUNDLE_NAME_LEN]; MAX_FUSED_BUNDLES],
}

impl Verdict {
    /// A verdict with every mass zero; the worker overwrites every field.
    pub const EMPTY: Verdict = Verdict {
        sensor: 0,
        window: 0,
        t_end_ns: 0,
        class_id: None,
        n_classes: 0,
        masses: [0.0; MAX_CLASSES + 1],
        belief: 0.0,
        plausibility: 0.0,
        uncertainty: 0.0,
        conflict: 0.0,
        rule: None,
        evidences: 0,
        decimation: 1,
        novel: false,
        n_components: 0,
        component_name: [0; COMPONENT_NAME_LEN],
        component_belief: 0.0,
        component_plausibility: 0.0,
        physics: false,
        physics_db: [0.0; 4],
        physics_band_hz: [0.0; 2],
        physics_rpm: 0.0,
        physics_kurtosis: 0.0,
        alarm: AlarmLevel::Ok,
        n_bundles: 0,
        bundle_counts: [0; MAX_FUSED_BUNDLES],
        bundle_names: [[0; BUNDLE_NAME_LEN]; MAX_FUSED_BUNDLES],
    };

    /// Records how many evidences of each bundle were fused (`names[i]` gave `counts[i]`; at most
    /// [`MAX_FUSED_BUNDLES`], names truncated at a character boundary to fit).
    pub fn set_bundle_evidences(&mut self, names: &[&str], counts: &[u32]) {
        let n = names.len().min(counts.len()).min(MAX_FUSED_BUNDLES);
        self.n_bundles = u8::try_from(n).unwrap_or(0);
        for i in 0..n {
            let name = names[i];
            let mut end = name.len().min(BUNDLE_NAME_LEN);
            while !name.is_char_boundary(end) {
                end -= 1;
            }
            self.bundle_names[i] = [0; BUNDLE_NAME_LEN];
            self.bundle_names[i][..end].copy_from_slice(&name.as_bytes()[..end]);
            self.bundle_counts[i] = counts[i];
        }
    }

    /// The evidences fused per bundle, `(name, count)`, the sensor's own bundle first; empty when the
    /// window fused only its own bundle's evidence.
    pub fn bundle_evidences(&self) -> impl Iterator<Item = (&str, u32)> {
        (0..usize::from(self.n_bundles).min(MAX_FUSED_BUNDLES)).map(|i| {
            let b = &self.bundle_names[i];
            let end = b.iter().position(|&c| c == 0).unwrap_or(BUNDLE_NAME_LEN);
            (
                std::str::from_utf8(&b[..end]).unwrap_or("?"),
                self.bundle_counts[i],
            )
        })
    }

    /// The masses over the classes and Θ (Θ last).
    pub fn masses(&self) -> &[f64] {
        &self.masses[..=usize::from(self.n_classes)]
    }

    /// The decided component's name (`None`: undecided, or no taxonomy).
    pub fn component(&self) -> Option<&str> {
        let end = self
            .component_name
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(COMPONENT_NAME_LEN);
        if end == 0 {
            return None;
        }
        std::str::from_utf8(&self.component_name[..end]).ok()
    }

    /// Sets the decided component's name (truncated at a character boundary to fit).
    pub fn set_component(&mut self, name: Option<&str>) {
        self.component_name = [0; COMPONENT_NAME_LEN];
        if let Some(name) = name {
            let mut end = name.len().min(COMPONENT_NAME_LEN);
            while !name.is_char_boundary(end) {
                end -= 1;
            }
            self.component_name[..end].copy_from_slice(&name.as_bytes()[..end]);
        }
    }

    /// Appends this verdict as one JSON line (no newline) to `out`, in DESIGN.md's field order:
    /// `sensor, window, t_end_ns, class, class_id, belief, plausibility, uncertainty, conflict, rule, evidences`,
    /// then `masses` (an object by class name, `"*"` for Θ), `component`, `component_belief` and
    /// `component_plausibility` when the bundle has a taxonomy, `physics` (each defect's detection
    /// statistic over its threshold in dB, and the demodulation band) when the physics evidence took
    /// part, `decimation` when it is not 1, `novel` when
    /// true, `alarm` (the sensor's level after this window: `ok`, `warn`, `error`, `stale`), `latency_us`
    /// when given and `label` when given.
    pub fn write_json(
        &self,
        sensor_name: &str,
        class_names: &[String],
        latency_us: Option<f64>,
        label: Option<&str>,
        out: &mut String,
    ) {
        out.push('{');
        let _ = write!(out, "\"sensor\":{}", json_str(sensor_name));
        let _ = write!(
            out,
            ",\"window\":{},\"t_end_ns\":{}",
            self.window, self.t_end_ns
        );
        match self.class_id {
            Some(id) => {
                let name = class_names.get(usize::from(id)).map_or("?", String::as_str);
                let _ = write!(out, ",\"class\":{},\"class_id\":{id}", json_str(name));
            }
            None => out.push_str(",\"class\":\"undecided\",\"class_id\":null"),
        }
        let _ = write!(
            out,
            ",\"belief\":{},\"plausibility\":{},\"uncertainty\":{},\"conflict\":{},\"rule\":\"{}\",\"evidences\":{}",
            json_f64(self.belief),
            json_f64(self.plausibility),
            json_f64(self.uncertainty),
            json_f64(self.conflict),
            self.rule.map_or("single", Rule::name),
            self.evidences
        );
        out.push_str(",\"masses\":{");
        for (i, m) in self.masses().iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let name = if i == usize::from(self.n_classes) {
                "*"
            } else {
                class_names.get(i).map_or("?", String::as_str)
            };
            let _ = write!(out, "{}:{}", json_str(name), json_f64(*m));
        }
        out.push('}');
        if self.n_components > 0 {
            let _ = write!(
                out,
                ",\"component\":{},\"component_belief\":{},\"component_plausibility\":{}",
                json_str(self.component().unwrap_or("undecided")),
                json_f64(self.component_belief),
                json_f64(self.component_plausibility)
            );
        }
        if self.physics {
            let [i, o, b, c] = self
                .physics_db
                .map(|x| json_f64((x * 100.0).round() / 100.0));
            let [lo, hi] = self.physics_band_hz.map(|x| json_f64(x.round()));
            let rpm = json_f64((self.physics_rpm * 10.0).round() / 10.0);
            let kurtosis = json_f64((self.physics_kurtosis * 100.0).round() / 100.0);
            let _ = write!(
                out,
                ",\"physics\":{{\"inner_race_db\":{i},\"outer_race_db\":{o},\"ball_db\":{b},\"cage_db\":{c},\"band_hz\":[{lo},{hi}],\"rpm\":{rpm},\"band_kurtosis\":{kurtosis}}}"
            );
        }
        if self.n_bundles > 0 {
            out.push_str(",\"bundles\":{");
            for (i, (name, n)) in self.bundle_evidences().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                let _ = write!(out, "{}:{n}", json_str(name));
            }
            out.push('}');
        }
        if self.decimation != 1 {
            let _ = write!(out, ",\"decimation\":{}", self.decimation);
        }
        if self.novel {
            out.push_str(",\"novel\":true");
        }
        let _ = write!(out, ",\"alarm\":\"{}\"", self.alarm.name());
        if let Some(l) = latency_us {
            let _ = write!(
                out,
                ",\"latency_us\":{}",
                json_f64((l * 10.0).round() / 10.0)
            );
        }
        if let Some(label) = label {
            let _ = write!(out, ",\"label\":{}", json_str(label));
        }
        out.push('}');
    }
}

fn json_f64(x: f64) -> String {
    if x.is_finite() {
        // Shortest round-trip representation: bit-identical when parsed back.
        format!("{x:?}")
    } else {
        "null".to_owned()
    }
}

fn json_str(s: &str) -> String {
    serde_json::to_string(s).unwrap_or_else(|_| "\"?\"".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_line_has_design_fields_and_parses() {
        let mut v = Verdict::EMPTY;
        v.n_classes = 2;
        v.masses[0] = 0.9;
        v.masses[1] = 0.05;
        v.masses[2] = 0.05;
        v.class_id = Some(0);
        v.belief = 0.9;
        v.plausibility = 0.95;
        v.uncertainty = 0.05;
        v.window = 7;
        let classes = vec!["normal".to_owned(), "inner_0.007".to_owned()];
        let mut s = String::new();
        v.write_json("joint3", &classes, Some(12.34), Some("normal"), &mut s);
        let j: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(j["sensor"], "joint3");
        assert_eq!(j["class"], "normal");
        assert_eq!(j["class_id"], 0);
        assert_eq!(j["window"], 7);
        assert_eq!(j["masses"]["*"], 0.05);
        assert_eq!(j["latency_us"], 12.3);
        assert_eq!(j["label"], "normal");
        assert_eq!(j["alarm"], "ok");
        v.class_id = None;
        s.clear();
        v.write_json("joint3", &classes, None, None, &mut s);
        let j: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(j["class"], "undecided");
        assert!(j["class_id"].is_null());
        assert!(j.get("latency_us").is_none());
    }
}
