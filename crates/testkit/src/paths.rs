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

/// `../shared/data/<sub>` beside the checkout, when it is there (the real recordings are not in the
/// repository; CI without them runs the simulated variants of the tests).
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let p = repo_root().join("../shared/data").join(sub);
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
