//! `robodiag fuse`: the issue's JSON in, one JSON object out; bad input gives one error line and a
//! non-zero exit.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

const ISSUE_EXAMPLE: &str = r#"{"frame": ["A","B","C"], "evidences": [{"A": 0.5, "B": 0.2, "C": 0.3}, {"B": 0.9, "C": 0.1}, {"A": 0.55, "A,C": 0.35, "B": 0.1}]}"#;

const DENG_FIVE: &str = r#"{"frame": ["A","B","C"], "evidences": [
  {"A": 0.5, "B": 0.2, "C": 0.3}, {"B": 0.9, "C": 0.1},
  {"A": 0.55, "B": 0.1, "A,C": 0.35}, {"A": 0.55, "B": 0.1, "C,A": 0.35}, {"A": 0.6, "B": 0.1, "A,C": 0.3}]}"#;

const ZADEH: &str =
    r#"{"frame": ["A","B","C"], "evidences": [{"A": 0.99, "B": 0.01}, {"C": 0.99, "B": 0.01}]}"#;

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn run(args: &[&str], path: &PathBuf) -> Output {
    Command::new(env!("CARGO_BIN_EXE_robodiag"))
        .arg("fuse")
        .args(args)
        .arg(path)
        .output()
        .unwrap()
}

fn ok_json(args: &[&str], text: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let path = write(&dir, "in.json", text);
    let out = run(args, &path);
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(stdout.lines().count(), 1, "one JSON object: {stdout}");
    serde_json::from_str(&stdout).unwrap()
}

fn error_line(args: &[&str], text: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let path = write(&dir, "bad.json", text);
    let out = run(args, &path);
    assert!(!out.status.success(), "expected failure for {text}");
    assert!(out.stdout.is_empty());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "one error line: {stderr}");
    assert!(stderr.starts_with("robodiag: error: "), "{stderr}");
    assert!(stderr.contains("bad.json"), "names the file: {stderr}");
    stderr
}

fn mass(v: &Value, key: &str) -> f64 {
    v["masses"][key].as_f64().unwrap_or(0.0)
}

#[track_caller]
fn close(got: f64, want: f64) {
    assert!((got - want).abs() < 5e-5, "got {got}, want {want}");
}

#[test]
fn improved_on_the_issue_example() {
    let v = ok_json(&["--rule", "improved"], ISSUE_EXAMPLE);
    assert_eq!(v["rule"], "improved");
    close(mass(&v, "A"), 0.6659);
    assert_eq!(v["decision"], "A");
    assert_eq!(v["evidences"], 3);
    assert_eq!(v["weights"].as_array().unwrap().len(), 3);
    let total: f64 = v["masses"]
        .as_object()
        .unwrap()
        .values()
        .map(|x| x.as_f64().unwrap())
        .sum();
    close(total, 1.0);
}

#[test]
fn every_rule_on_the_five_evidences() {
    let d = ok_json(&["--rule", "dempster"], DENG_FIVE);
    close(mass(&d, "B"), 0.1404);
    close(mass(&d, "C"), 0.8596);
    assert_eq!(d["decision"], "C");
    assert!(d["weights"].is_null());
    let m = ok_json(&["--rule", "murphy"], DENG_FIVE);
    close(mass(&m, "A"), 0.9688);
    close(mass(&m, "A,C"), 0.0029);
    let g = ok_json(&["--rule", "deng"], DENG_FIVE);
    close(mass(&g, "A"), 0.9869);
    let w: Vec<f64> = g["weights"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    for (got, want) in w.iter().zip([0.2101, 0.0824, 0.2370, 0.2370, 0.2335]) {
        close(*got, want);
    }
    let i = ok_json(&["--rule", "improved"], DENG_FIVE);
    close(mass(&i, "A"), 0.9841);
    assert_eq!(i["decision"], "A");
    let y = ok_json(&["--rule", "yager"], DENG_FIVE);
    assert!(mass(&y, "*") > 0.9);
}

#[test]
fn zadeh_conflict_and_rules() {
    let d = ok_json(&[], ZADEH);
    assert_eq!(d["rule"], "dempster");
    close(d["conflict"].as_f64().unwrap(), 0.9999);
    close(mass(&d, "B"), 1.0);
    // Murphy splits A and C exactly evenly: a tie is undecided.
    let m = ok_json(&["--rule", "murphy"], ZADEH);
    close(mass(&m, "A"), 0.4999);
    assert!(m["decision"].is_null());
    let y = ok_json(&["--rule", "yager"], ZADEH);
    close(mass(&y, "*"), 0.9999);
    let p = ok_json(&["--rule", "pcr5"], ZADEH);
    assert_eq!(p["rule"], "pcr5");
}

#[test]
fn auto_picks_by_conflict() {
    // Two agreeing sources: K = 2 · .99 · .01 = .0198.
    let agree = r#"{"frame": ["A","B","C"], "evidences": [{"A": 0.99, "B": 0.01}, {"A": 0.99, "B": 0.01}]}"#;
    let low = ok_json(&["--auto", "0.95"], agree);
    close(low["conflict"].as_f64().unwrap(), 0.0198);
    assert_eq!(low["rule"], "dempster");
    let high = ok_json(&["--auto", "0.5"], DENG_FIVE);
    assert_eq!(high["rule"], "improved");
    close(mass(&high, "A"), 0.9841);
}

#[test]
fn decision_thresholds() {
    let strict = ok_json(
        &["--rule", "improved", "--min-belief", "0.7"],
        ISSUE_EXAMPLE,
    );
    assert!(strict["decision"].is_null());
    let margin = ok_json(
        &["--rule", "improved", "--min-margin", "0.5"],
        ISSUE_EXAMPLE,
    );
    assert!(margin["decision"].is_null());
    let ok = ok_json(
        &[
            "--rule",
            "improved",
            "--min-belief",
            "0.6",
            "--min-margin",
            "0.3",
        ],
        ISSUE_EXAMPLE,
    );
    assert_eq!(ok["decision"], "A");
    let theta =
        r#"{"frame": ["A","B"], "evidences": [{"A": 0.5, "*": 0.5}, {"A": 0.4, "*": 0.6}]}"#;
    let unsure = ok_json(&["--max-uncertainty", "0.2"], theta);
    assert!(unsure["decision"].is_null());
    close(mass(&unsure, "*"), 0.3);
    let pig = ok_json(&["--pignistic"], theta);
    assert_eq!(pig["decision"], "A");
}

#[test]
fn bad_input_gives_one_clear_error_line() {
    let cases: [(&str, &str); 9] = [
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": 0.5, "B": 0.4}]}"#,
            "sum to 0.9",
        ),
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": 1.2, "B": -0.2}]}"#,
            "negative",
        ),
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": 0.5, "D": 0.5}]}"#,
            "unknown hypothesis \"D\"",
        ),
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": 0.5, "A,C": 0.5}]}"#,
            "unknown hypothesis \"C\"",
        ),
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": 1.0}], "extra": 1}"#,
            "unexpected key",
        ),
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": 0.5, "B": 0.5}"#,
            "malformed JSON",
        ),
        (
            r#"{"frame": ["A","A"], "evidences": [{"A": 1.0}]}"#,
            "appears twice",
        ),
        (r#"{"frame": ["A","B"], "evidences": []}"#, "empty"),
        (
            r#"{"frame": ["A","B"], "evidences": [{"A": "x"}]}"#,
            "must be a number",
        ),
    ];
    for (text, needle) in cases {
        let line = error_line(&[], text);
        assert!(line.contains(needle), "{needle:?} not in {line}");
    }
    // Rules that cannot combine the input.
    let line = error_line(&["--rule", "pcr5"], ISSUE_EXAMPLE);
    assert!(line.contains("exactly 2"), "{line}");
    let line = error_line(
        &[],
        r#"{"frame": ["A","B"], "evidences": [{"A": 1.0}, {"B": 1.0}]}"#,
    );
    assert!(line.contains("total conflict"), "{line}");
}

#[test]
fn bad_arguments_fail() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(&dir, "in.json", ISSUE_EXAMPLE);
    assert!(!run(&["--rule", "bogus"], &path).status.success());
    assert!(!run(&["--min-belief", "1.5"], &path).status.success());
    assert!(!run(&["--auto", "2"], &path).status.success());
    let missing = dir.path().join("missing.json");
    let out = run(&[], &missing);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.json"));
}
