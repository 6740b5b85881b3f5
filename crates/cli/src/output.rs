//! What the commands write: standard output through fallible writes (a closed pipe or a full disk is an
//! error that reaches `main`, never a `println!` panic), output paths checked against the inputs and
//! refused when they are symbolic links, inputs read through a size bound, and numbers printed compactly.
//!
//! **A closed pipe ends a command quietly with exit status 0.** When the reader of standard output goes
//! away (`robodiag fuse … | head -c1`), the next write fails with `EPIPE` (Rust ignores `SIGPIPE`, so
//! the process is not killed); [`is_broken_pipe`] recognises that error anywhere in the chain and `main`
//! exits 0 without a message, as ripgrep does. Not 141: that status means "killed by `SIGPIPE`", which
//! this process is not, and under `set -o pipefail` it would fail a pipeline whose reader simply stopped
//! early on purpose. A write to a full disk (`> /dev/full`) is an ordinary error:
//! `robodiag: error: writing to standard output: No space left on device (os error 28)`.

use std::fmt;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, bail};

/// Writes `args` to standard output and flushes (so a full disk is reported here, not lost at exit).
///
/// # Errors
///
/// The write or flush error, with the context "writing to standard output".
pub fn stdout_fmt(args: fmt::Arguments<'_>) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.flush())
        .context("writing to standard output")
}

/// `println!` that returns an error instead of panicking: `outln!("{x}")?`.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::output::stdout_fmt(format_args!("{}\n", format_args!($($arg)*)))
    };
}

/// `print!` that returns an error instead of panicking.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::output::stdout_fmt(format_args!($($arg)*))
    };
}

/// Whether the error (or one of its causes) is a write to a closed pipe.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Reads a text input (JSON, TOML) through [`robodiag_io::limits::read_to_string_limited`]: an endless
/// or huge file ends with an error after at most `max + 1` bytes.
///
/// # Errors
///
/// Unreadable, longer than `max`, or not UTF-8.
pub fn read_text(path: &Path, max: u64) -> anyhow::Result<String> {
    Ok(robodiag_io::limits::read_to_string_limited(path, max)?)
}

/// Checks that `out` may be written: it is not a symbolic link (the link's target would be replaced),
/// and it is none of `inputs`, nor a file that `protected` lists (a bundle's or a feature file's
/// sidecar). Paths are compared after resolving the parent directory, so `./x` and `x` are the same.
///
/// # Errors
///
/// A message naming the output and what it would overwrite.
pub fn check_output(out: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    if let Ok(meta) = std::fs::symlink_metadata(out)
        && meta.file_type().is_symlink()
    {
        bail!(
            "refusing to write {}: it is a symbolic link (an output never follows a link; remove it or \
             choose another path)",
            out.display()
        );
    }
    let resolved = resolve(out);
    for input in inputs {
        if resolved.is_some() && resolve(input) == resolved {
            bail!(
                "refusing to write {}: it is also an input ({}); choose another output path",
                out.display(),
                input.display()
            );
        }
    }
    Ok(())
}

/// Refuses an output `.npy` whose sidecar (`X.npy` → `X.json`) or directory belongs to a model bundle:
/// writing `bundle/bundle.npy` would replace `bundle.json` with a feature sidecar.
///
/// # Errors
///
/// A message naming the bundle file that would be overwritten.
pub fn check_not_in_bundle(out: &Path) -> anyhow::Result<()> {
    let side = out.with_extension("json");
    let in_bundle_dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join("bundle.json").is_file(),
        _ => Path::new("bundle.json").is_file(),
    };
    if side.file_name().is_some_and(|n| n == "bundle.json") || in_bundle_dir {
        bail!(
            "refusing to write {}: its directory is a model bundle (it holds bundle.json), whose files an \
             output must not replace; choose another directory",
            out.display()
        );
    }
    Ok(())
}

/// `path` with its parent directory made canonical (the file itself may not exist yet; an existing
/// file is canonicalised whole, so a hard-to-see alias such as `dir/../x` is caught too).
fn resolve(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = std::fs::canonicalize(path) {
        return Some(p);
    }
    let name = path.file_name()?;
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(parent).ok()?.join(name))
}

/// A number as a message prints it: plainly when it is of ordinary size, else in scientific notation
/// with 6 significant digits (`1.797693e308`, not 309 digits).
pub fn compact(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && (a == 0.0 || (1e-4..1e15).contains(&a)) {
        format!("{x}")
    } else {
        format!("{x:.6e}")
    }
}

/// How verdicts are printed: a compact table for a person at a terminal, JSON lines otherwise.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VerdictFormat {
    /// One aligned row per verdict ([`verdict_row`]), a header first.
    Table,
    /// One JSON object per line.
    Json,
}

impl VerdictFormat {
    /// A table when standard output is a terminal and `--json` was not given; JSON lines when asked or
    /// piped (so scripts and `jq` always get JSON).
    pub fn for_stdout(json: bool) -> Self {
        use std::io::IsTerminal as _;
        Self::choose(json, std::io::stdout().is_terminal())
    }

    /// The choice for a given `--json` and whether stdout is a terminal.
    pub fn choose(json: bool, terminal: bool) -> Self {
        if terminal && !json {
            Self::Table
        } else {
            Self::Json
        }
    }
}

/// The header of the verdict table (`labelled`: with the ✓/✗ column of a replay against labels).
pub fn verdict_header(labelled: bool) -> String {
    let mut h = format!(
        "{:>9}  {:<16} {:<14} {:<11} {:>6} {:>6}  {:<5}",
        "time s", "sensor", "class", "component", "belief", "confl", "alarm"
    );
    if labelled {
        h.push_str("  label");
    }
    h
}

/// One row of the verdict table: sample time (s), sensor, class (or `undecided`), component, belief
/// (two decimals: the decision thresholds are tenths), conflict, alarm level, and against a label a
/// ✓ or ✗ with the label.
pub fn verdict_row(
    v: &robodiag::Verdict,
    sensor: &str,
    classes: &[String],
    label: Option<&str>,
) -> String {
    let class = v
        .class_id
        .and_then(|c| classes.get(usize::from(c)))
        .map_or("undecided", String::as_str);
    let component = if v.n_components > 0 {
        v.component().unwrap_or("undecided")
    } else {
        "-"
    };
    let mut row = format!(
        "{:>9.2}  {:<16} {:<14} {:<11} {:>6.2} {:>6.2}  {:<5}",
        v.t_end_ns as f64 / 1e9,
        clip(sensor, 16),
        clip(class, 14),
        clip(component, 11),
        v.belief,
        v.conflict,
        v.alarm.name()
    );
    if let Some(l) = label {
        row.push_str(if l == class { "  ✓ " } else { "  ✗ " });
        row.push_str(l);
    }
    row
}

/// `s` cut to `n` characters, the last one `…` when cut.
fn clip(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_owned()
    } else {
        let mut c: String = s.chars().take(n - 1).collect();
        c.push('…');
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts_are_a_table_at_a_terminal_and_json_otherwise() {
        assert_eq!(VerdictFormat::choose(false, true), VerdictFormat::Table);
        assert_eq!(VerdictFormat::choose(true, true), VerdictFormat::Json);
        assert_eq!(VerdictFormat::choose(false, false), VerdictFormat::Json);
        assert_eq!(VerdictFormat::choose(true, false), VerdictFormat::Json);
        let classes = vec!["normal".to_owned(), "outer_0.007".to_owned()];
        let mut v = robodiag::Verdict {
            t_end_ns: 1_500_000_000,
            class_id: Some(1),
            n_classes: 2,
            belief: 0.96789,
            conflict: 0.1234,
            ..robodiag::Verdict::EMPTY
        };
        let row = verdict_row(&v, "097_DE", &classes, Some("outer_0.007"));
        assert!(row.starts_with("     1.50  097_DE"), "{row}");
        assert!(
            row.contains("outer_0.007") && row.contains(" 0.97 ") && row.contains(" 0.12 "),
            "{row}"
        );
        assert!(row.ends_with("✓ outer_0.007"), "{row}");
        v.class_id = None;
        let row = verdict_row(&v, "a-very-long-sensor-name", &classes, Some("normal"));
        assert!(
            row.contains("undecided") && row.ends_with("✗ normal"),
            "{row}"
        );
        assert!(row.contains("a-very-long-sen…"), "{row}");
        // The header's columns line up with the row's.
        let header = verdict_header(true);
        assert_eq!(header.find("sensor"), row.find("a-very"));
    }

    #[test]
    fn huge_numbers_are_printed_compactly() {
        assert_eq!(compact(f64::MAX), "1.797693e308");
        assert_eq!(compact(1.5), "1.5");
        assert_eq!(compact(0.0), "0");
        assert_eq!(compact(-2.5e-300), "-2.500000e-300");
        assert_eq!(compact(f64::NAN), "NaN");
    }

    #[test]
    fn outputs_equal_to_an_input_or_a_link_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.mcap");
        std::fs::write(&a, b"x").unwrap();
        let same = dir.path().join(".").join("a.mcap");
        let err = check_output(&same, &[&a]).unwrap_err().to_string();
        assert!(err.contains("it is also an input"), "{err}");
        check_output(&dir.path().join("b.mcap"), &[&a]).unwrap();
        #[cfg(unix)]
        {
            let link = dir.path().join("link.jsonl");
            std::os::unix::fs::symlink(dir.path().join("elsewhere"), &link).unwrap();
            let err = check_output(&link, &[]).unwrap_err().to_string();
            assert!(err.contains("symbolic link"), "{err}");
        }
    }
}
