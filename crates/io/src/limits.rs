//! Bounded reading of whole files: the limits of the files robodiag reads whole (JSON inputs, configs,
//! specs), and [`read_to_string_limited`], which never reads (or allocates) more than its limit and one
//! byte, so an endless input such as `/dev/zero` or a pipe that never closes ends with
//! [`ReadLimitError::TooLarge`] instead of filling memory.
//!
//! The other readers carry their own limits: [`crate::npy::DEFAULT_MAX_NPY_BYTES`],
//! [`crate::log::DEFAULT_RECORD_LENGTH_LIMIT`] (the largest MCAP record, chunk and decompressed
//! chunk), [`crate::log::DEFAULT_MAX_HELD_BYTES`], [`crate::log::DEFAULT_MAX_LOG_SENSORS`]
//! and [`crate::log::DEFAULT_MAX_LOG_CHANNELS`].
//!
//! ```
//! use robodiag_io::limits::{read_to_string_limited, ReadLimitError};
//! let dir = std::env::temp_dir().join(format!("robodiag-limits-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let path = dir.join("x.json");
//! std::fs::write(&path, "0123456789")?;
//! assert_eq!(read_to_string_limited(&path, 10)?, "0123456789");
//! let err = read_to_string_limited(&path, 9).unwrap_err();
//! assert!(matches!(err, ReadLimitError::TooLarge { max: 9, .. }));
//! # std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::io::Read as _;
use std::path::{Path, PathBuf};

/// Default limit of a JSON input read whole (`robodiag fuse`'s evidences, a JSON spec): 64 MiB.
pub const DEFAULT_MAX_JSON_BYTES: u64 = 64 << 20;
/// Default limit of a configuration or pipeline-spec file (TOML): 4 MiB.
pub const DEFAULT_MAX_CONFIG_BYTES: u64 = 4 << 20;

/// A file that could not be read within its limit.
#[derive(Debug, thiserror::Error)]
pub enum ReadLimitError {
    /// Opening or reading failed (the OS error is part of the message, not also a source).
    #[error("cannot read {}: {error}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// Longer than the limit (or endless); at most `max + 1` bytes were read.
    #[error("{} is longer than the limit of {max} bytes for this input", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The limit.
        max: u64,
    },
    /// Not UTF-8 text.
    #[error("{} is not UTF-8 text (byte {valid_up_to})", path.display())]
    NotText {
        /// The file.
        path: PathBuf,
        /// Bytes before the first invalid one.
        valid_up_to: usize,
    },
}

/// Reads `path` whole, at most `max` bytes.
///
/// # Errors
///
/// [`ReadLimitError::Io`], or [`ReadLimitError::TooLarge`] after reading `max + 1` bytes.
pub fn read_limited(path: &Path, max: u64) -> Result<Vec<u8>, ReadLimitError> {
    let io = |error| ReadLimitError::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let hint = file
        .metadata()
        .ok()
        .filter(std::fs::Metadata::is_file)
        .map_or(0, |m| m.len().min(max));
    let mut bytes = Vec::with_capacity(usize::try_from(hint).unwrap_or(0));
    file.take(max.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max {
        return Err(ReadLimitError::TooLarge {
            path: path.to_path_buf(),
            max,
        });
    }
    Ok(bytes)
}

/// [`read_limited`] as UTF-8 text.
///
/// # Errors
///
/// As [`read_limited`], and [`ReadLimitError::NotText`].
pub fn read_to_string_limited(path: &Path, max: u64) -> Result<String, ReadLimitError> {
    String::from_utf8(read_limited(path, max)?).map_err(|e| ReadLimitError::NotText {
        path: path.to_path_buf(),
        valid_up_to: e.utf8_error().valid_up_to(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(unix)]
    #[test]
    fn dev_zero_ends_at_the_limit() {
        let err = read_limited(Path::new("/dev/zero"), 4096).unwrap_err();
        assert!(
            matches!(err, ReadLimitError::TooLarge { max: 4096, .. }),
            "{err}"
        );
        assert_eq!(
            err.to_string(),
            "/dev/zero is longer than the limit of 4096 bytes for this input"
        );
    }

    #[test]
    fn a_missing_file_names_its_path_once() {
        let err = read_limited(Path::new("/nonexistent/x.json"), 10).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.starts_with("cannot read /nonexistent/x.json: "),
            "{msg}"
        );
        assert!(std::error::Error::source(&err).is_none());
    }
}
