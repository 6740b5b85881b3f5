//! Where the binary finds its built-in defaults: the bundled model and the demo log.
//!
//! The bundled model is `models/default/` of the robodiag checkout. It is looked up, in order, at
//! `$ROBODIAG_MODEL` (a bundle directory), `./models/default` (the current directory is a checkout), and
//! `models/default` beside the checkout the binary was built in (`target/{debug,release}/robodiag` →
//! two levels up). The demo log is `demo/demo.mcap`, looked up the same way (`$ROBODIAG_DEMO_LOG`).

use std::path::{Path, PathBuf};

/// The bundled model's directory, if one of the documented places has a `bundle.json`.
pub fn default_bundle_dir() -> Option<PathBuf> {
    if let Some(dir) = std::env::var_os("ROBODIAG_MODEL") {
        return Some(PathBuf::from(dir));
    }
    find_in_checkout(Path::new("models/default"), |p| {
        p.join("bundle.json").is_file()
    })
}

/// The bundled demo log, if one of the documented places has it.
pub fn default_demo_log() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ROBODIAG_DEMO_LOG") {
        return Some(PathBuf::from(p));
    }
    find_in_checkout(Path::new("demo/demo.mcap"), |p| p.is_file())
}

/// A clear message for when [`default_bundle_dir`] finds nothing (commands with `--bundle`).
pub const NO_DEFAULT_BUNDLE_DAEMON: &str = "no model bundle given and no bundled model found (looked at \
$ROBODIAG_MODEL, ./models/default and models/default beside the binary's checkout); pass --bundle DIR";

/// A clear message for when [`default_bundle_dir`] finds nothing (commands with `--model`).
pub const NO_DEFAULT_BUNDLE: &str = "no model bundle given and no bundled model found (looked at $ROBODIAG_MODEL, \
./models/default and models/default beside the binary's checkout); pass --model DIR";

fn find_in_checkout(rel: &Path, ok: impl Fn(&Path) -> bool) -> Option<PathBuf> {
    if ok(rel) {
        return Some(rel.to_owned());
    }
    let exe = std::env::current_exe().ok()?;
    // target/<profile>/robodiag → the checkout is two levels above the profile directory.
    let root = exe.parent()?.parent()?.parent()?;
    let p = root.join(rel);
    ok(&p).then_some(p)
}
