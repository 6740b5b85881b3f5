//! Every kept fuzz input, on the stable toolchain: each file of `fuzz/corpus/<target>/` and
//! `fuzz/regressions/<target>/` goes through the same function its fuzz target calls, and must give a
//! bounded result (`Ok`, or a typed error's message of bounded length) without a panic, in bounded time.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::time::{Duration, Instant};

use robodiag_fuzz_entry::{Entry, Outcome, TARGETS};

/// The longest error message accepted: a refusal names a field or a file, it does not echo the input.
const MAX_MESSAGE: usize = 16 * 1024;
/// The longest one input may take here (a debug build; the fuzzer's own timeout is 1 s in release).
const MAX_TIME: Duration = Duration::from_secs(20);

fn files(dir: &Path) -> Vec<std::path::PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<_> = entries
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

fn run(name: &str, f: Entry, path: &Path) -> Outcome {
    let data = std::fs::read(path).unwrap();
    let start = Instant::now();
    let outcome = catch_unwind(AssertUnwindSafe(|| f(&data)))
        .unwrap_or_else(|_| panic!("{name}: {} panicked", path.display()));
    let took = start.elapsed();
    assert!(took < MAX_TIME, "{name}: {} took {took:?}", path.display());
    if let Err(message) = &outcome {
        assert!(
            !message.is_empty() && message.len() <= MAX_MESSAGE,
            "{name}: {}: an error message of {} bytes",
            path.display(),
            message.len()
        );
    }
    outcome
}

#[test]
fn every_kept_fuzz_input_gives_a_bounded_result_without_a_panic() {
    let fuzz = robodiag_testkit::repo_root().join("fuzz");
    for (name, f) in TARGETS {
        let corpus = files(&fuzz.join("corpus").join(name));
        // A corpus keeps inputs the target accepts: at least one must read through to `Ok`, or the
        // target no longer reaches past its first check (a format change broke every seed).
        assert!(!corpus.is_empty(), "fuzz/corpus/{name} is empty");
        let accepted = corpus.iter().filter(|p| run(name, *f, p).is_ok()).count();
        assert!(
            accepted > 0,
            "{name}: no corpus input of {} is accepted",
            corpus.len()
        );
        let regressions = files(&fuzz.join("regressions").join(name));
        for p in &regressions {
            let _ = run(name, *f, p);
        }
        eprintln!(
            "{name}: {} corpus inputs ({accepted} accepted), {} regressions",
            corpus.len(),
            regressions.len()
        );
    }
}

#[test]
fn the_kept_corpus_is_small() {
    let fuzz = robodiag_testkit::repo_root().join("fuzz");
    let mut total = 0u64;
    for sub in ["corpus", "regressions"] {
        for (name, _) in TARGETS {
            for p in files(&fuzz.join(sub).join(name)) {
                let len = std::fs::metadata(&p).unwrap().len();
                assert!(len < 64 * 1024, "{} is {len} bytes", p.display());
                total += len;
            }
        }
    }
    assert!(
        total < 2 * 1024 * 1024,
        "the kept fuzz inputs are {total} bytes"
    );
}

#[test]
fn bundle_files_split_and_join_back() {
    use robodiag_fuzz_entry::{join_files, split_files};
    let joined = join_files(&[("bundle.json", b"{}"), ("m.json", b"[1]"), ("x", b"")]);
    let split = split_files(&joined);
    let names: Vec<&str> = split.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["bundle.json", "m.json", "x"]);
    assert_eq!(split[1].1, b"[1]");
    // Names that are not plain file names are dropped.
    let hostile = join_files(&[("bundle.json", b"{}"), ("../evil", b"1"), (".hidden", b"2")]);
    assert_eq!(split_files(&hostile).len(), 1);
}

#[test]
fn engine_blocks_reaches_verdicts_and_survives_hostile_blocks() {
    let dir = robodiag_testkit::repo_root().join("fuzz/corpus/engine_blocks");
    let read = |name: &str| std::fs::read(dir.join(name)).unwrap();
    // 24 blocks of 1024 frames at 12 kHz: physics windows of 8192 samples, so verdicts.
    let steady = robodiag_fuzz_entry::engine_blocks(&read("steady-12k.bin")).unwrap();
    assert!(steady >= 2, "{steady} verdicts");
    // Rates of 0, NaN and 1e300 are refused block by block, not the end of the input.
    assert!(robodiag_fuzz_entry::engine_blocks(&read("bad-rates.bin")).is_ok());
    // Nothing at all is no verdict.
    assert_eq!(robodiag_fuzz_entry::engine_blocks(&[]), Ok(0));
}
