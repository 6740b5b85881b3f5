//! Where tests find the repository, the shared recordings and the built binary.

use std::path::{Path, PathBuf};

/// The repository root (the workspace's directory).
pub fn repo_root() -> PathBuf {
    // crates/testkit → two levels up.
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .and_then(Path::parent)
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf)
}

/// The environment variable that replaces `<repo>/../shared/data` as the root of the shared recordings
/// (e.g. `ROBODIAG_SHARED_DATA=/nonexistent` runs the tests as on a machine without them).
pub const SHARED_DATA_ENV: &str = "ROBODIAG_SHARED_DATA";

/// `<root>/<sub>` when it exists, the root being `$ROBODIAG_SHARED_DATA` when set, else
/// `../shared/data` beside the checkout (the real recordings are not in the repository; without them the
/// tests run on simulated data, and the `*_real_data` tests skip).
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os(SHARED_DATA_ENV)
        .map_or_else(|| repo_root().join("../shared/data"), PathBuf::from);
    let p = root.join(sub);
    p.exists().then_some(p)
}

/// The `robodiag` binary beside the running test or bench (`target/<profile>/deps/x` →
/// `target/<profile>/robodiag`), or `$ROBODIAG_BIN` when set. A package other than `robodiag-cli` has no
/// `CARGO_BIN_EXE_robodiag`; its tests and benches find the binary here.
pub fn robodiag_bin() -> PathBuf {
    if let Some(p) = std::env::var_os("ROBODIAG_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().unwrap_or_default();
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .map_or_else(|| PathBuf::from("target/release"), Path::to_path_buf);
    profile_dir.join("robodiag")
}

/// Polls `done` every few milliseconds until it holds; panics naming `what` once `timeout` has passed
/// (a test's watchdog: wait for a condition, never sleep a fixed time and then assert).
///
/// # Panics
///
/// When `done` still fails after `timeout`.
pub fn wait_for(what: &str, timeout: std::time::Duration, mut done: impl FnMut() -> bool) {
    let deadline = std::time::Instant::now() + timeout;
    while !done() {
        assert!(
            std::time::Instant::now() < deadline,
            "watchdog: {what} within {timeout:?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}
