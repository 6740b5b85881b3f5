//! The `robodiag` binary: parse, install the logger, validate, dispatch; map the result to an exit code.
//!
//! Logging: every command logs through `tracing` to stderr (stdout carries results: verdict lines,
//! summaries, JSON). `--log-format text|json` (or `$ROBODIAG_LOG_FORMAT`) picks the look, `$ROBODIAG_LOG`
//! or `$RUST_LOG` the level (default `info`). The text format is the CLI's own line,
//! `robodiag daemon: listening on …` / `robodiag daemon: warning: overrun … sensor=joint3`, without
//! timestamps; json is one object per line. A failure is always the one line `robodiag: error: …`.

use std::io::IsTerminal as _;
use std::process::ExitCode;

use clap::Parser as _;
use robodiag_cli::cli::{Cli, LogFormat};
use robodiag_edge_daemon::daemon::REPORT_TARGET;
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::format::Writer;
use tracing_subscriber::fmt::{FmtContext, FormatEvent, FormatFields};
use tracing_subscriber::registry::LookupSpan;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = cli
        .log_format()
        .and_then(init_logging)
        .and_then(|()| robodiag_cli::cli::dispatch(cli.command));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader of standard output went away: end quietly (see `robodiag_cli::output`).
        Err(err) if robodiag_cli::output::is_broken_pipe(&err) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("robodiag: error: {}", error_line(&err));
            ExitCode::FAILURE
        }
    }
}

/// One clear line: what went wrong, with its causes joined by ": ". A cause whose text the line already
/// holds is not repeated (an error that names its source in its own message also returns it from
/// `source()`, so that callers can match on the type).
fn error_line(err: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in err.chain() {
        let text = cause.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

/// The variables read for the log filter, first set wins.
const FILTER_ENV: [&str; 2] = ["ROBODIAG_LOG", "RUST_LOG"];

/// The daemon's reports (final health, latency breakdown) are results that scripts read: kept at
/// `info` whatever the filter says, unless it names their target itself.
fn report_directive() -> String {
    format!("{REPORT_TARGET}=info")
}

/// Installs the global `tracing` subscriber: the filter from the environment, the format asked for.
fn init_logging(format: LogFormat) -> anyhow::Result<()> {
    let (filter, bad_filter) = log_filter();
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let installed = match format {
        LogFormat::Text => builder
            .with_ansi(std::io::stderr().is_terminal())
            .event_format(CliFormat)
            .try_init(),
        LogFormat::Json => builder
            .json()
            .flatten_event(true)
            .with_current_span(false)
            .with_span_list(false)
            .try_init(),
    };
    installed.map_err(|e| anyhow::anyhow!("cannot install the logger: {e}"))?;
    if let Some((var, value, error)) = bad_filter {
        tracing::warn!("${var}={value:?} is not a log filter ({error}); logging at info");
    }
    Ok(())
}

/// The filter from `$ROBODIAG_LOG` or `$RUST_LOG` (default `info`), plus [`report_directive`]; a filter
/// that does not parse gives `info` and the reason, to be logged.
fn log_filter() -> (EnvFilter, Option<(&'static str, String, String)>) {
    let set = FILTER_ENV.iter().find_map(|&var| {
        std::env::var(var)
            .ok()
            .filter(|v| !v.trim().is_empty())
            .map(|v| (var, v))
    });
    let (spec, bad) = match set {
        None => ("info".to_owned(), None),
        Some((var, value)) => match EnvFilter::try_new(&value) {
            Ok(_) => (value, None),
            Err(e) => ("info".to_owned(), Some((var, value, e.to_string()))),
        },
    };
    let spec = if spec.contains(REPORT_TARGET) {
        spec
    } else {
        format!("{spec},{}", report_directive())
    };
    (
        EnvFilter::try_new(&spec).unwrap_or_else(|_| EnvFilter::new("info")),
        bad,
    )
}

/// The text format: `<who>: <message> key=value…`, with `warning: ` / `error: ` / `debug: ` / `trace: `
/// after `<who>` for levels other than info (the style of the CLI's error line). `<who>` is the command
/// that logs: `robodiag daemon` for the daemon (its library and its command), `robodiag publish`,
/// `robodiag listen`, else `robodiag`.
struct CliFormat;

/// Who logs, from the event's target (a module path).
fn who(target: &str) -> &'static str {
    const BY_TARGET: [(&str, &str); 5] = [
        ("robodiag_edge_daemon", "robodiag daemon"),
        (REPORT_TARGET, "robodiag daemon"),
        ("robodiag_cli::commands::daemon", "robodiag daemon"),
        ("robodiag_cli::commands::publish", "robodiag publish"),
        ("robodiag_cli::commands::listen", "robodiag listen"),
    ];
    BY_TARGET
        .iter()
        .find(|(prefix, _)| target.starts_with(prefix))
        .map_or("robodiag", |&(_, who)| who)
}

impl<S, N> FormatEvent<S, N> for CliFormat
where
    S: Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: Writer<'_>,
        event: &Event<'_>,
    ) -> std::fmt::Result {
        let meta = event.metadata();
        write!(writer, "{}: ", who(meta.target()))?;
        let level = *meta.level();
        let (label, color) = match level {
            Level::ERROR => ("error", "1;31"),
            Level::WARN => ("warning", "1;33"),
            Level::INFO => ("", ""),
            Level::DEBUG => ("debug", "34"),
            Level::TRACE => ("trace", "35"),
        };
        if !label.is_empty() {
            if writer.has_ansi_escapes() {
                write!(writer, "\x1b[{color}m{label}\x1b[0m: ")?;
            } else {
                write!(writer, "{label}: ")?;
            }
        }
        ctx.format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Debug, thiserror::Error)]
    #[error("inner problem")]
    struct Inner;

    #[derive(Debug, thiserror::Error)]
    #[error("outer: {source}")]
    struct Outer {
        #[source]
        source: Inner,
    }

    #[test]
    fn the_error_line_names_each_cause_once() {
        let err = anyhow::Error::new(Outer { source: Inner }).context("replaying x.mcap");
        assert_eq!(error_line(&err), "replaying x.mcap: outer: inner problem");
        let err = anyhow::anyhow!("first").context("second");
        assert_eq!(error_line(&err), "second: first");
    }

    /// Log lines captured in memory.
    #[derive(Clone, Default)]
    struct Captured(Arc<Mutex<Vec<u8>>>);

    impl std::io::Write for Captured {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Captured {
        fn text(&self) -> String {
            String::from_utf8(self.0.lock().unwrap().clone()).unwrap()
        }
    }

    fn capture(format: LogFormat, f: impl FnOnce()) -> String {
        let out = Captured::default();
        let w = out.clone();
        let builder = tracing_subscriber::fmt()
            .with_env_filter(EnvFilter::new("debug"))
            .with_writer(move || w.clone())
            .with_ansi(false);
        match format {
            LogFormat::Text => {
                tracing::subscriber::with_default(builder.event_format(CliFormat).finish(), f)
            }
            LogFormat::Json => tracing::subscriber::with_default(
                builder
                    .json()
                    .flatten_event(true)
                    .with_current_span(false)
                    .with_span_list(false)
                    .finish(),
                f,
            ),
        }
        out.text()
    }

    #[test]
    fn text_lines_say_who_and_the_level_like_the_error_line() {
        let text = capture(LogFormat::Text, || {
            tracing::info!(target: "robodiag_edge_daemon::daemon", "listening on {:?}", "x/robodiag/samples");
            tracing::warn!(target: "robodiag_edge_daemon::daemon", sensor = "joint3", total = 2, "overrun");
            tracing::info!(target: "robodiag::daemon::report", "final health {{\"final\":true}}");
            tracing::warn!(target: "robodiag_cli::commands::features", "skipping s");
            tracing::error!(target: "robodiag_cli::commands::publish", "gone");
            tracing::debug!(target: "robodiag_cli::commands::listen", n = 1, "detail");
        });
        assert_eq!(
            text,
            "robodiag daemon: listening on \"x/robodiag/samples\"\n\
             robodiag daemon: warning: overrun sensor=\"joint3\" total=2\n\
             robodiag daemon: final health {\"final\":true}\n\
             robodiag: warning: skipping s\n\
             robodiag publish: error: gone\n\
             robodiag listen: debug: detail n=1\n"
        );
    }

    #[test]
    fn json_lines_are_one_object_each() {
        let text = capture(LogFormat::Json, || {
            tracing::warn!(target: "robodiag_edge_daemon::daemon", sensor = "joint3", total = 2, "overrun");
            tracing::info!(target: "robodiag::daemon::report", "final health {{\"final\":true}}");
        });
        let lines: Vec<serde_json::Value> = text
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect();
        assert_eq!(lines.len(), 2, "{text}");
        assert_eq!(lines[0]["level"], "WARN");
        assert_eq!(lines[0]["message"], "overrun");
        assert_eq!(lines[0]["sensor"], "joint3");
        assert_eq!(lines[0]["total"], 2);
        assert_eq!(lines[0]["target"], "robodiag_edge_daemon::daemon");
        assert_eq!(lines[1]["message"], "final health {\"final\":true}");
    }

    #[test]
    fn reports_pass_any_level_filter() {
        let out = Captured::default();
        let w = out.clone();
        let filter = EnvFilter::new(format!("warn,{}", report_directive()));
        let sub = tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_writer(move || w.clone())
            .with_ansi(false)
            .event_format(CliFormat)
            .finish();
        tracing::subscriber::with_default(sub, || {
            tracing::info!(target: "robodiag_edge_daemon::daemon", "hidden");
            tracing::info!(target: "robodiag::daemon::report", "final health {{}}");
        });
        assert_eq!(out.text(), "robodiag daemon: final health {}\n");
    }
}
