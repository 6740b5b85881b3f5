//! The `robodiag` binary: parse, validate, dispatch; map the result to an exit code.

use std::process::ExitCode;

fn main() -> ExitCode {
    match robodiag_cli::cli::run(std::env::args_os()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            // One clear line: what went wrong, with its causes joined by ": ".
            eprintln!("robodiag: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
