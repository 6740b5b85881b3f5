//! Scoring a replay: [`ReplayTally`] counts verdicts per class, undecided and novel windows, accuracy
//! against the log's labels, fault-type accuracy and the confusion matrix; [`ReplayTally::summary`]
//! renders them, with the run's facts ([`RunFacts`]), as the text and JSON summary of
//! `robodiag replay`.
//!
//! A verdict is given as its class name (`None` when undecided), whether the healthy baseline refused
//! it (`novel`), and the window's label class if the log has one. The fault type of a class is its
//! name up to the first `_` (`inner_0.007` → `inner`).
//!
//! ```
//! use robodiag_io::score::ReplayTally;
//! let mut t = ReplayTally::default();
//! t.add(Some("inner_0.007"), false, Some("inner_0.007")); // right
//! t.add(Some("inner_0.014"), false, Some("inner_0.007")); // wrong size, right fault type
//! t.add(None, true, Some("normal"));                      // undecided: wrong
//! assert_eq!(t.windows(), 3);
//! assert_eq!(t.accuracy(), Some(1.0 / 3.0));
//! assert_eq!(t.fault_type_accuracy(), Some(2.0 / 3.0));
//! assert_eq!(t.confusion_count("inner_0.007", "inner_0.014"), 1);
//! assert_eq!(t.confusion_count("normal", "undecided"), 1);
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

/// The class name counted for an undecided verdict.
pub const UNDECIDED: &str = "undecided";

/// The component a label's `fault` names: `normal`/`healthy` → `normal`, `inner` → `inner_race`,
/// `outer` → `outer_race`, `ball`/`roller` → `ball`, `cage` → `cage`, anything else itself (the same
/// table as `robodiag_train.taxonomy`).
pub fn component_of_fault(fault: &str) -> &str {
    match fault {
        "normal" | "healthy" => "normal",
        "inner" => "inner_race",
        "outer" => "outer_race",
        "ball" | "roller" => "ball",
        "cage" => "cage",
        other => other,
    }
}

/// The component name of healthy windows.
pub const HEALTHY_COMPONENT: &str = "normal";

/// The fault type of a class name: the part before the first `_`.
pub fn fault_type(class: &str) -> &str {
    class.split('_').next().unwrap_or(class)
}

/// Precision, recall and F1 of one class (or an average of them), with its support (labelled windows).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ClassScores {
    /// Of the windows decided this class, the share labelled it (0 when none was decided it).
    pub precision: f64,
    /// Of the windows labelled this class, the share decided it (undecided counts as a miss).
    pub recall: f64,
    /// The harmonic mean of the two (0 when both are 0).
    pub f1: f64,
    /// Windows labelled this class (for an average: all the labelled windows).
    pub support: u64,
}

/// Per-class scores and their macro (unweighted) and support-weighted averages, as scikit-learn's
/// `classification_report(y_true, y_pred, labels=L, zero_division=0)` gives them with `L` the label
/// classes and the decided verdict classes (`undecided` is not a class: it is a miss of its label).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClassReport {
    /// Per class name, sorted.
    pub classes: BTreeMap<String, ClassScores>,
    /// The unweighted mean over the classes.
    pub macro_avg: ClassScores,
    /// The mean weighted by support.
    pub weighted_avg: ClassScores,
}

/// Running counts of a replay's verdicts.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplayTally {
    windows: u64,
    per_class: BTreeMap<String, u64>,
    undecided: u64,
    /// Undecided because the healthy baseline refused a healthy verdict.
    novel: u64,
    labelled: u64,
    correct: u64,
    type_correct: u64,
    /// (label, verdict) → count.
    confusion: BTreeMap<(String, String), u64>,
    errors: BTreeMap<String, u64>,
    /// Component level: windows with a label component, right ones, faults called normal, normals
    /// called faulty.
    component_labelled: u64,
    component_correct: u64,
    faults_called_normal: u64,
    normals_called_faulty: u64,
}

/// The counters of the engine at the end of a run, as the summary reports them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EngineCounters {
    /// Sequence gaps.
    pub gaps: u64,
    /// Non-finite samples.
    pub bad_samples: u64,
    /// Blocks dropped for non-finite samples.
    pub bad_blocks: u64,
    /// Sample-rate changes.
    pub rate_changes: u64,
    /// Stream resets.
    pub resets: u64,
    /// Blocks refused (unusable shape, rate or channel).
    pub refused_blocks: u64,
    /// Blocks of refused sensors.
    pub refused_sensor_blocks: u64,
    /// Windows whose features or inference failed.
    pub failed_windows: u64,
    /// Other members' evidence left out of a window's fusion for its age.
    pub stale_evidence: u64,
}

/// What the summary says about the run besides the verdicts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunFacts {
    /// Blocks replayed.
    pub blocks: usize,
    /// Sensors the engine had.
    pub sensors: usize,
    /// Wall time of the run, s.
    pub elapsed_s: f64,
    /// Signal time replayed (all sensors together), s.
    pub signal_s: f64,
    /// The engine's counters.
    pub engine: EngineCounters,
}

/// The closing summary of a replay: text for the terminal, JSON for `--summary-json`.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplaySummary {
    /// Several lines, no trailing newline.
    pub text: String,
    /// The same as JSON.
    pub json: serde_json::Value,
}

impl ReplayTally {
    /// Counts one verdict: its class (`None`: undecided), whether it is novel (the healthy baseline
    /// refused it), and the window's label class if the log has one.
    pub fn add(&mut self, class: Option<&str>, novel: bool, label: Option<&str>) {
        self.windows += 1;
        if novel {
            self.novel += 1;
        }
        let name = match class {
            Some(name) => name,
            None => {
                self.undecided += 1;
                UNDECIDED
            }
        };
        *self.per_class.entry(name.to_owned()).or_default() += 1;
        if let Some(label) = label {
            self.labelled += 1;
            if name == label {
                self.correct += 1;
            }
            if class.is_some() && fault_type(name) == fault_type(label) {
                self.type_correct += 1;
            }
            *self
                .confusion
                .entry((label.to_owned(), name.to_owned()))
                .or_default() += 1;
        }
    }

    /// Counts one verdict at the component level: its decided component (`None`: undecided) against the
    /// window's label component. A fault window whose class or component is `normal` is a fault called
    /// normal; a healthy window given a faulty component is a normal called faulty.
    pub fn add_component(&mut self, component: Option<&str>, label_component: &str) {
        self.component_labelled += 1;
        if component == Some(label_component) {
            self.component_correct += 1;
        }
        let healthy_label = label_component == HEALTHY_COMPONENT;
        match component {
            Some(c) if c == HEALTHY_COMPONENT && !healthy_label => self.faults_called_normal += 1,
            Some(c) if c != HEALTHY_COMPONENT && healthy_label => self.normals_called_faulty += 1,
            _ => {}
        }
    }

    /// Share of windows with a label component whose decided component is it (undecided counts as
    /// wrong); `None` when no verdict was counted at the component level.
    pub fn component_accuracy(&self) -> Option<f64> {
        (self.component_labelled > 0)
            .then(|| self.component_correct as f64 / self.component_labelled as f64)
    }

    /// Fault windows decided `normal` at the component level.
    pub fn faults_called_normal(&self) -> u64 {
        self.faults_called_normal
    }

    /// Healthy windows given a faulty component.
    pub fn normals_called_faulty(&self) -> u64 {
        self.normals_called_faulty
    }

    /// Counts one failed push, by its message.
    pub fn add_error(&mut self, message: &str) {
        match self.errors.get_mut(message) {
            Some(n) => *n += 1,
            None => {
                self.errors.insert(message.to_owned(), 1);
            }
        }
    }

    /// Verdicts counted.
    pub fn windows(&self) -> u64 {
        self.windows
    }

    /// Verdicts per class name (undecided ones under [`UNDECIDED`]).
    pub fn per_class(&self) -> &BTreeMap<String, u64> {
        &self.per_class
    }

    /// Undecided verdicts.
    pub fn undecided(&self) -> u64 {
        self.undecided
    }

    /// Novel verdicts.
    pub fn novel(&self) -> u64 {
        self.novel
    }

    /// Verdicts of labelled windows.
    pub fn labelled(&self) -> u64 {
        self.labelled
    }

    /// Share of labelled windows whose class is the label (undecided counts as wrong); `None` without
    /// labels.
    pub fn accuracy(&self) -> Option<f64> {
        (self.labelled > 0).then(|| self.correct as f64 / self.labelled as f64)
    }

    /// Share of labelled windows decided with the label's fault type; `None` without labels.
    pub fn fault_type_accuracy(&self) -> Option<f64> {
        (self.labelled > 0).then(|| self.type_correct as f64 / self.labelled as f64)
    }

    /// Windows labelled `label` that got `verdict`.
    pub fn confusion_count(&self, label: &str, verdict: &str) -> u64 {
        self.confusion
            .get(&(label.to_owned(), verdict.to_owned()))
            .copied()
            .unwrap_or(0)
    }

    /// Precision, recall and F1 per class from the confusion matrix ([`ClassReport`]); `None` without
    /// labels.
    pub fn class_report(&self) -> Option<ClassReport> {
        if self.labelled == 0 {
            return None;
        }
        let (labels, predicted) = self.confusion_axes();
        let names: BTreeSet<&str> = labels
            .iter()
            .chain(predicted.iter().filter(|p| **p != UNDECIDED))
            .copied()
            .collect();
        let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        let mut classes = BTreeMap::new();
        for c in &names {
            let tp = self.confusion_count(c, c);
            let support: u64 = predicted.iter().map(|p| self.confusion_count(c, p)).sum();
            let decided: u64 = labels.iter().map(|l| self.confusion_count(l, c)).sum();
            let (p, r) = (ratio(tp, decided), ratio(tp, support));
            let f1 = if p + r > 0.0 {
                2.0 * p * r / (p + r)
            } else {
                0.0
            };
            classes.insert(
                (*c).to_owned(),
                ClassScores {
                    precision: p,
                    recall: r,
                    f1,
                    support,
                },
            );
        }
        let n = classes.len().max(1) as f64;
        let total: u64 = classes.values().map(|s| s.support).sum();
        let avg = |weight: &dyn Fn(&ClassScores) -> f64, norm: f64| ClassScores {
            precision: classes
                .values()
                .map(|s| weight(s) * s.precision)
                .sum::<f64>()
                / norm,
            recall: classes.values().map(|s| weight(s) * s.recall).sum::<f64>() / norm,
            f1: classes.values().map(|s| weight(s) * s.f1).sum::<f64>() / norm,
            support: total,
        };
        let macro_avg = avg(&|_| 1.0, n);
        let weighted_avg = avg(&|s| s.support as f64, (total.max(1)) as f64);
        Some(ClassReport {
            classes,
            macro_avg,
            weighted_avg,
        })
    }

    /// The confusion matrix's labels (rows, sorted) and verdicts (columns: sorted, `undecided` last).
    pub fn confusion_axes(&self) -> (Vec<&str>, Vec<&str>) {
        let labels: Vec<&str> = self
            .confusion
            .keys()
            .map(|(l, _)| l.as_str())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        let mut predicted: Vec<&str> = self
            .confusion
            .keys()
            .map(|(_, p)| p.as_str())
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect();
        predicted.sort_by_key(|p| (*p == UNDECIDED, *p));
        (labels, predicted)
    }

    /// Failed pushes by message.
    pub fn errors(&self) -> &BTreeMap<String, u64> {
        &self.errors
    }

    /// The summary of a run with these counts.
    pub fn summary(&self, run: &RunFacts) -> ReplaySummary {
        let mut t = String::new();
        let elapsed_s = run.elapsed_s;
        let wps = self.windows as f64 / elapsed_s.max(1e-9);
        let rtf = run.signal_s / elapsed_s.max(1e-9);
        let _ = writeln!(
            t,
            "replay: {} blocks, {} sensors, {} windows in {elapsed_s:.3} s ({wps:.0} windows/s, {rtf:.0}x real time)",
            run.blocks, run.sensors, self.windows
        );
        let _ = writeln!(t, "verdicts per class:");
        for (c, n) in &self.per_class {
            let _ = writeln!(t, "  {c:<14} {n}");
        }
        if self.novel > 0 {
            let _ = writeln!(
                t,
                "undecided: {} ({} of them healthy verdicts refused by the healthy baseline: features far from healthy vibration)",
                self.undecided, self.novel
            );
        } else {
            let _ = writeln!(t, "undecided: {}", self.undecided);
        }
        let accuracy = self.accuracy();
        let type_accuracy = self.fault_type_accuracy();
        if let (Some(a), Some(ta)) = (accuracy, type_accuracy) {
            let _ = writeln!(
                t,
                "accuracy: {:.2} % of {} labelled windows (undecided counted wrong); fault type: {:.2} %",
                100.0 * a,
                self.labelled,
                100.0 * ta
            );
            let (labels, predicted) = self.confusion_axes();
            let _ = writeln!(t, "confusion (rows: label, columns: verdict):");
            let _ = write!(t, "  {:<12}", "");
            for p in &predicted {
                let _ = write!(t, " {p:>11}");
            }
            let _ = writeln!(t);
            for l in &labels {
                let _ = write!(t, "  {l:<12}");
                for p in &predicted {
                    let _ = write!(t, " {:>11}", self.confusion_count(l, p));
                }
                let _ = writeln!(t);
            }
            if let Some(r) = self.class_report() {
                let width = r.classes.keys().map(String::len).max().unwrap_or(0).max(12);
                let _ = writeln!(
                    t,
                    "  {:<width$} {:>9} {:>9} {:>9} {:>9}",
                    "class", "precision", "recall", "f1", "support"
                );
                let rows = r.classes.iter().map(|(c, s)| (c.as_str(), s)).chain([
                    ("macro avg", &r.macro_avg),
                    ("weighted avg", &r.weighted_avg),
                ]);
                for (c, s) in rows {
                    let _ = writeln!(
                        t,
                        "  {c:<width$} {:>9.3} {:>9.3} {:>9.3} {:>9}",
                        s.precision, s.recall, s.f1, s.support
                    );
                }
            }
        } else {
            let _ = writeln!(t, "accuracy: not scored (the log carries no labels)");
        }
        if let Some(a) = self.component_accuracy() {
            let _ = writeln!(
                t,
                "component: {:.2} % of {} labelled windows (undecided counted wrong); faults called normal: {}; normals called faulty: {}",
                100.0 * a,
                self.component_labelled,
                self.faults_called_normal,
                self.normals_called_faulty
            );
        }
        let h = run.engine;
        let _ = write!(
            t,
            "engine: {} gaps, {} bad samples in {} dropped blocks, {} rate changes, {} resets, {} refused blocks, {} failed windows",
            h.gaps,
            h.bad_samples,
            h.bad_blocks,
            h.rate_changes,
            h.resets,
            h.refused_blocks + h.refused_sensor_blocks,
            h.failed_windows
        );
        if h.stale_evidence > 0 {
            let _ = write!(t, ", {} member evidences too old to fuse", h.stale_evidence);
        }
        for (e, n) in &self.errors {
            let _ = write!(t, "\nerror ({n}x): {e}");
        }
        let confusion: Vec<serde_json::Value> = self
            .confusion
            .iter()
            .map(|((l, p), n)| serde_json::json!({"label": l, "verdict": p, "count": n}))
            .collect();
        let json = serde_json::json!({
            "blocks": run.blocks,
            "sensors": run.sensors,
            "windows": self.windows,
            "per_class": self.per_class,
            "undecided": self.undecided,
            "novel": self.novel,
            "labelled": self.labelled,
            "accuracy": accuracy,
            "fault_type_accuracy": type_accuracy,
            "component_accuracy": self.component_accuracy(),
            "component_labelled": self.component_labelled,
            "faults_called_normal": self.faults_called_normal,
            "normals_called_faulty": self.normals_called_faulty,
            "confusion": confusion,
            "class_report": self.class_report(),
            "elapsed_s": elapsed_s,
            "signal_s": run.signal_s,
            "windows_per_s": wps,
            "real_time_factor": rtf,
            "engine": {
                "gaps": h.gaps, "bad_samples": h.bad_samples, "bad_blocks": h.bad_blocks,
                "rate_changes": h.rate_changes, "resets": h.resets,
                "refused_blocks": h.refused_blocks, "refused_sensor_blocks": h.refused_sensor_blocks,
                "failed_windows": h.failed_windows, "stale_evidence": h.stale_evidence,
            },
            "errors": self.errors,
        });
        ReplaySummary { text: t, json }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 10 windows of three labels: the counts, accuracy, fault type and the matrix by hand.
    fn sample() -> ReplayTally {
        let mut t = ReplayTally::default();
        let verdicts: [(Option<&str>, bool, &str); 10] = [
            (Some("normal"), false, "normal"),
            (Some("normal"), false, "normal"),
            (None, true, "normal"),
            (Some("inner_0.007"), false, "inner_0.007"),
            (Some("inner_0.014"), false, "inner_0.007"),
            (Some("outer_0.007"), false, "inner_0.007"),
            (None, false, "inner_0.007"),
            (Some("ball_0.021"), false, "ball_0.021"),
            (Some("ball_0.021"), false, "ball_0.021"),
            (Some("normal"), false, "ball_0.021"),
        ];
        for (class, novel, label) in verdicts {
            t.add(class, novel, Some(label));
        }
        t
    }

    #[test]
    fn counts_accuracy_and_fault_type() {
        let t = sample();
        assert_eq!(t.windows(), 10);
        assert_eq!(t.labelled(), 10);
        assert_eq!(t.undecided(), 2);
        assert_eq!(t.novel(), 1);
        assert_eq!(t.per_class()["normal"], 3);
        assert_eq!(t.per_class()[UNDECIDED], 2);
        assert_eq!(t.per_class()["ball_0.021"], 2);
        assert_eq!(t.per_class().values().sum::<u64>(), 10);
        // Right: 2 normal + 1 inner_0.007 + 2 ball_0.021.
        assert_eq!(t.accuracy(), Some(0.5));
        // Right fault type: those 5 and inner_0.014 for inner_0.007; undecided never counts.
        assert_eq!(t.fault_type_accuracy(), Some(0.6));
        assert_eq!(fault_type("inner_0.007"), "inner");
        assert_eq!(fault_type("normal"), "normal");
    }

    #[test]
    fn class_report_is_scikit_learns() {
        // y_true a a a b b c, y_pred a a b b undecided a: scikit-learn (labels a, b, c, zero_division
        // 0) gives a: p 2/3 r 2/3; b: p 1/2 r 1/2; c: p 0 r 0.
        let mut t = ReplayTally::default();
        for (pred, label) in [
            (Some("a"), "a"),
            (Some("a"), "a"),
            (Some("b"), "a"),
            (Some("b"), "b"),
            (None, "b"),
            (Some("a"), "c"),
        ] {
            t.add(pred, false, Some(label));
        }
        let r = t.class_report().unwrap();
        assert_eq!(r.classes.keys().collect::<Vec<_>>(), ["a", "b", "c"]);
        let close = |x: f64, y: f64| (x - y).abs() < 1e-12;
        let a = r.classes["a"];
        assert!(close(a.precision, 2.0 / 3.0) && close(a.recall, 2.0 / 3.0) && a.support == 3);
        let b = r.classes["b"];
        assert!(close(b.precision, 0.5) && close(b.recall, 0.5) && close(b.f1, 0.5));
        let c = r.classes["c"];
        assert!(c.precision == 0.0 && c.recall == 0.0 && c.f1 == 0.0 && c.support == 1);
        assert!(close(r.macro_avg.recall, (2.0 / 3.0 + 0.5) / 3.0));
        assert!(close(r.weighted_avg.recall, (2.0 + 1.0) / 6.0));
        assert_eq!(r.macro_avg.support, 6);
        let s = t.summary(&RunFacts::default());
        assert!(s.text.contains("macro avg"), "{}", s.text);
        assert!(
            s.json["class_report"]["classes"]["b"]["f1"]
                .as_f64()
                .is_some()
        );
        // No labels, no report.
        let mut u = ReplayTally::default();
        u.add(Some("a"), false, None);
        assert!(u.class_report().is_none());
        assert!(u.summary(&RunFacts::default()).json["class_report"].is_null());
    }

    #[test]
    fn confusion_matrix() {
        let t = sample();
        let (labels, predicted) = t.confusion_axes();
        assert_eq!(labels, ["ball_0.021", "inner_0.007", "normal"]);
        // Sorted, undecided last.
        assert_eq!(
            predicted,
            [
                "ball_0.021",
                "inner_0.007",
                "inner_0.014",
                "normal",
                "outer_0.007",
                UNDECIDED
            ]
        );
        let row =
            |l: &str| -> Vec<u64> { predicted.iter().map(|p| t.confusion_count(l, p)).collect() };
        assert_eq!(row("normal"), [0, 0, 0, 2, 0, 1]);
        assert_eq!(row("inner_0.007"), [0, 1, 1, 0, 1, 1]);
        assert_eq!(row("ball_0.021"), [2, 0, 0, 1, 0, 0]);
        assert_eq!(t.confusion_count("normal", "ball_0.021"), 0);
    }

    #[test]
    fn unlabelled_windows_are_counted_not_scored() {
        let mut t = ReplayTally::default();
        t.add(Some("normal"), false, None);
        t.add(None, false, None);
        assert_eq!((t.windows(), t.labelled(), t.undecided()), (2, 0, 1));
        assert_eq!(t.accuracy(), None);
        assert_eq!(t.fault_type_accuracy(), None);
        assert_eq!(t.confusion_axes(), (vec![], vec![]));
        let s = t.summary(&RunFacts {
            blocks: 3,
            sensors: 1,
            elapsed_s: 2.0,
            signal_s: 4.0,
            engine: EngineCounters::default(),
        });
        assert!(
            s.text
                .contains("accuracy: not scored (the log carries no labels)")
        );
        assert!(s.text.starts_with(
            "replay: 3 blocks, 1 sensors, 2 windows in 2.000 s (1 windows/s, 2x real time)"
        ));
        assert_eq!(s.json["accuracy"], serde_json::Value::Null);
        assert_eq!(s.json["per_class"]["undecided"], 1);
    }

    #[test]
    fn summary_text_and_json() {
        let mut t = sample();
        t.add_error("sensor x: bad block");
        t.add_error("sensor x: bad block");
        let s = t.summary(&RunFacts {
            blocks: 40,
            sensors: 3,
            elapsed_s: 0.5,
            signal_s: 10.0,
            engine: EngineCounters {
                gaps: 1,
                refused_blocks: 2,
                refused_sensor_blocks: 3,
                ..EngineCounters::default()
            },
        });
        let lines: Vec<&str> = s.text.lines().collect();
        assert_eq!(
            lines[0],
            "replay: 40 blocks, 3 sensors, 10 windows in 0.500 s (20 windows/s, 20x real time)"
        );
        assert!(lines.contains(&"  normal         3"));
        assert!(lines.contains(
            &"undecided: 2 (1 of them healthy verdicts refused by the healthy baseline: features far from healthy vibration)"
        ));
        assert!(lines.contains(
            &"accuracy: 50.00 % of 10 labelled windows (undecided counted wrong); fault type: 60.00 %"
        ));
        assert!(
            lines.contains(&"  normal                 0           0           0           2           0           1"),
            "{}",
            s.text
        );
        assert!(s.text.contains("5 refused blocks"));
        assert!(s.text.ends_with("\nerror (2x): sensor x: bad block"));
        assert_eq!(s.json["accuracy"], 0.5);
        assert_eq!(s.json["fault_type_accuracy"], 0.6);
        assert_eq!(s.json["windows_per_s"], 20.0);
        assert_eq!(s.json["errors"]["sensor x: bad block"], 2);
        assert_eq!(s.json["engine"]["refused_sensor_blocks"], 3);
        let confusion = s.json["confusion"].as_array().unwrap();
        assert_eq!(confusion.len(), 8);
        assert!(confusion.contains(
            &serde_json::json!({"label": "inner_0.007", "verdict": "undecided", "count": 1})
        ));
    }

    #[test]
    fn component_level_counts() {
        let mut t = ReplayTally::default();
        t.add_component(Some("outer_race"), "outer_race");
        t.add_component(Some("normal"), "inner_race");
        t.add_component(None, "ball");
        t.add_component(Some("ball"), "normal");
        assert_eq!(t.component_accuracy(), Some(0.25));
        assert_eq!(
            (t.faults_called_normal(), t.normals_called_faulty()),
            (1, 1)
        );
        assert_eq!(component_of_fault("inner"), "inner_race");
        assert_eq!(component_of_fault("gearbox"), "gearbox");
    }
}
