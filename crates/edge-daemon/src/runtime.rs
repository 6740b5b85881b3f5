//! Where robodiag keeps its iceoryx2 files, who may use them, and one daemon per service set.
//!
//! - [`runtime_dir`]: the directory robodiag owns: `$ROBODIAG_RUNTIME_DIR`, else
//!   `$XDG_RUNTIME_DIR/robodiag`, else `/tmp/robodiag-<uid>`. iceoryx2's node and service files live
//!   there (its `root-path`), never where an iceoryx2 config file found in the working directory, the
//!   home directory or `/etc` would put them: [`crate::transport::shm::ShmTransport`] builds its
//!   config in code and reads no file.
//! - [`prepare_runtime_dir`]: creates it `0750` (owner: the robodiag user; the group may be given access
//!   by making the directory the group's, e.g. systemd's `RuntimeDirectory=` with `Group=`), or checks
//!   an existing one: a real directory (not a symlink), owned by this user, writable by nobody else. A
//!   directory another user made first is refused with an error naming the path and its owner.
//! - [`InstanceLock`]: an advisory lock (`flock`) on `<dir>/<service>.lock` held while the daemon runs;
//!   a second daemon on the same sample service refuses to start, naming the first one's pid.
//!
//! ```
//! use robodiag_edge_daemon::runtime::{InstanceLock, LockError, prepare_runtime_dir};
//! let dir = std::env::temp_dir().join(format!("robodiag-doc-{}", std::process::id()));
//! prepare_runtime_dir(&dir).unwrap();
//! let first = InstanceLock::acquire(&dir, "doc/robodiag/samples").unwrap();
//! let second = InstanceLock::acquire(&dir, "doc/robodiag/samples");
//! assert!(matches!(second, Err(LockError::Taken { pid: Some(p), .. }) if p == std::process::id()));
//! drop(first);
//! InstanceLock::acquire(&dir, "doc/robodiag/samples").unwrap();
//! # std::fs::remove_dir_all(&dir).unwrap();
//! ```

use std::io::{Read as _, Seek as _, Write as _};
use std::os::unix::fs::{DirBuilderExt as _, MetadataExt as _, OpenOptionsExt as _};
use std::path::{Path, PathBuf};

/// The environment variable naming robodiag's runtime directory.
pub const RUNTIME_DIR_ENV: &str = "ROBODIAG_RUNTIME_DIR";

/// The mode robodiag creates its runtime directory with.
pub const RUNTIME_DIR_MODE: u32 = 0o750;

/// The runtime directory is unusable.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeDirError {
    /// It belongs to another user.
    #[error(
        "the runtime directory {} belongs to {owner} (uid {owner_uid}), not to this user (uid {uid}); \
         remove it or set ${RUNTIME_DIR_ENV} to a directory of this user's",
        path.display()
    )]
    Owner {
        /// The directory.
        path: PathBuf,
        /// Its owner's uid.
        owner_uid: u32,
        /// Its owner's name (from `/etc/passwd`; the uid when not found).
        owner: String,
        /// This process's uid.
        uid: u32,
    },
    /// It is writable by group or others.
    #[error(
        "the runtime directory {} has mode {mode:04o}: others could replace robodiag's files \
         (expected no group or world write bit, e.g. 0750)",
        path.display()
    )]
    Mode {
        /// The directory.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// It exists but is not a directory (a file or a symlink).
    #[error("the runtime directory {} is not a directory (a file or a symlink)", path.display())]
    NotDir {
        /// The path.
        path: PathBuf,
    },
    /// It cannot be created or inspected.
    #[error("the runtime directory {}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// This process's effective uid (the owner of `/proc/self`).
///
/// # Errors
///
/// When `/proc` is not mounted.
pub fn current_uid() -> std::io::Result<u32> {
    std::fs::metadata("/proc/self").map(|m| m.uid())
}

/// The user name of `uid` from `/etc/passwd`, else the number.
pub fn user_name(uid: u32) -> String {
    std::fs::read_to_string("/etc/passwd")
        .ok()
        .and_then(|text| {
            text.lines().find_map(|line| {
                let mut f = line.split(':');
                let name = f.next()?;
                let id = f.nth(1)?.parse::<u32>().ok()?;
                (id == uid).then(|| name.to_owned())
            })
        })
        .unwrap_or_else(|| uid.to_string())
}

/// robodiag's runtime directory (see the module docs for the order).
pub fn runtime_dir() -> PathBuf {
    if let Some(d) = std::env::var_os(RUNTIME_DIR_ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_RUNTIME_DIR").filter(|d| !d.is_empty()) {
        return PathBuf::from(d).join("robodiag");
    }
    let uid = current_uid().unwrap_or(0);
    PathBuf::from(format!("/tmp/robodiag-{uid}"))
}

/// Creates `dir` with [`RUNTIME_DIR_MODE`] (its parents as needed), or checks that an existing one is
/// this user's, a directory and not writable by others.
///
/// # Errors
///
/// [`RuntimeDirError`] naming the path (and the owner when it is another user's).
pub fn prepare_runtime_dir(dir: &Path) -> Result<(), RuntimeDirError> {
    let io = |source| RuntimeDirError::Io {
        path: dir.to_owned(),
        source,
    };
    match std::fs::symlink_metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            std::fs::DirBuilder::new()
                .recursive(true)
                .mode(RUNTIME_DIR_MODE)
                .create(dir)
                .map_err(io)?;
        }
        Err(e) => return Err(io(e)),
        Ok(_) => {}
    }
    let meta = std::fs::symlink_metadata(dir).map_err(io)?;
    if !meta.file_type().is_dir() {
        return Err(RuntimeDirError::NotDir {
            path: dir.to_owned(),
        });
    }
    let uid = current_uid().map_err(io)?;
    if meta.uid() != uid {
        return Err(RuntimeDirError::Owner {
            path: dir.to_owned(),
            owner_uid: meta.uid(),
            owner: user_name(meta.uid()),
            uid,
        });
    }
    let mode = meta.mode() & 0o7777;
    if mode & 0o022 != 0 {
        return Err(RuntimeDirError::Mode {
            path: dir.to_owned(),
            mode,
        });
    }
    Ok(())
}

/// A second daemon on the same services, or a lock file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the lock.
    #[error(
        "another robodiag daemon{} is running on service {service:?} (it holds {}); stop it first, or give \
         this one other services (--prefix)",
        match pid { Some(p) => format!(" (pid {p})"), None => String::new() },
        path.display()
    )]
    Taken {
        /// The sample service.
        service: String,
        /// The lock file.
        path: PathBuf,
        /// The holder's pid, as it wrote it in the file.
        pid: Option<u32>,
    },
    /// The lock file cannot be opened or locked.
    #[error("the daemon's lock file {}: {source}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
}

/// An advisory lock held while the daemon runs. Dropping it removes the file (while still locked) and
/// releases the lock; a process that dies releases it too (the file then stays, with its pid, and the
/// next daemon takes it over).
#[derive(Debug)]
pub struct InstanceLock {
    file: std::fs::File,
    path: PathBuf,
}

impl InstanceLock {
    /// The lock file of `service` in `dir`: the service name with `/` replaced by `_`, plus `.lock`.
    pub fn path_for(dir: &Path, service: &str) -> PathBuf {
        let name: String = service
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '.' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        dir.join(format!("{name}.lock"))
    }

    /// Takes the lock of `service` in `dir` (the file created `0640`, never through a symlink) and
    /// writes this process's pid into it.
    ///
    /// # Errors
    ///
    /// [`LockError::Taken`] with the holder's pid when another process holds it, [`LockError::Io`].
    pub fn acquire(dir: &Path, service: &str) -> Result<Self, LockError> {
        let path = Self::path_for(dir, service);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        // A holder that exits removes the file while still holding the lock; a file locked here that
        // is no longer the one at `path` was removed meanwhile: open the new one and try again.
        for _ in 0..16 {
            let mut file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .mode(0o640)
                .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
                .open(&path)
                .map_err(io)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    return Err(LockError::Taken {
                        service: service.to_owned(),
                        path,
                        pid: text.trim().parse().ok(),
                    });
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
            }
            let held = file.metadata().map_err(io)?;
            match std::fs::symlink_metadata(&path) {
                Ok(now) if now.ino() == held.ino() && now.dev() == held.dev() => {}
                _ => continue,
            }
            file.set_len(0).map_err(io)?;
            file.rewind().map_err(io)?;
            writeln!(file, "{}", std::process::id()).map_err(io)?;
            return Ok(Self { file, path });
        }
        Err(io(std::io::Error::other(
            "the lock file kept being replaced while locking it",
        )))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for InstanceLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt as _;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("robodiag-rt-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_new_runtime_dir_is_made_0750_and_accepted_again() {
        let d = tmp("new");
        prepare_runtime_dir(&d).unwrap();
        let mode = std::fs::metadata(&d).unwrap().permissions().mode() & 0o7777;
        assert_eq!(mode & 0o027, 0, "mode {mode:o}");
        prepare_runtime_dir(&d).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_world_writable_or_symlinked_runtime_dir_is_refused() {
        let d = tmp("mode");
        std::fs::create_dir(&d).unwrap();
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = prepare_runtime_dir(&d).unwrap_err();
        assert!(
            matches!(e, RuntimeDirError::Mode { mode: 0o777, .. }),
            "{e}"
        );
        assert!(e.to_string().contains(&d.display().to_string()));
        let link = tmp("link");
        std::os::unix::fs::symlink(&d, &link).unwrap();
        assert!(matches!(
            prepare_runtime_dir(&link),
            Err(RuntimeDirError::NotDir { .. })
        ));
        std::fs::remove_file(&link).unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_runtime_dir_of_another_user_is_refused_naming_the_owner() {
        if current_uid().unwrap() != 0 {
            return; // chown needs root
        }
        let d = tmp("owner");
        std::fs::create_dir(&d).unwrap();
        std::os::unix::fs::chown(&d, Some(65534), None).unwrap();
        let e = prepare_runtime_dir(&d).unwrap_err();
        assert!(
            matches!(
                &e,
                RuntimeDirError::Owner {
                    owner_uid: 65534,
                    uid: 0,
                    ..
                }
            ),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains("uid 65534") && msg.contains(&d.display().to_string()),
            "{msg}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_lock_names_the_holder_and_is_free_again_after_drop() {
        let d = tmp("lock");
        prepare_runtime_dir(&d).unwrap();
        let a = InstanceLock::acquire(&d, "x/robodiag/samples").unwrap();
        assert_eq!(
            a.path().file_name().unwrap().to_str().unwrap(),
            "x_robodiag_samples.lock"
        );
        let e = InstanceLock::acquire(&d, "x/robodiag/samples").unwrap_err();
        assert!(matches!(&e, LockError::Taken { pid: Some(p), .. } if *p == std::process::id()));
        assert!(
            e.to_string()
                .contains(&format!("pid {}", std::process::id()))
        );
        // Other services are not affected.
        let _b = InstanceLock::acquire(&d, "y/robodiag/samples").unwrap();
        drop(a);
        let _a = InstanceLock::acquire(&d, "x/robodiag/samples").unwrap();
        std::fs::remove_dir_all(&d).unwrap();
    }
}
