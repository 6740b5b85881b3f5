//! Content ids of recordings: the SHA-256 of a sensor's samples in a log, so a bundle can say which
//! recordings it was fitted on and a replay can tell, whatever file the samples were copied into
//! (re-compressed, re-imported, merged with others), which of its windows the models have seen.
//!
//! The hash is over the sensor's blocks in log-time order (what [`crate::log::LogReader::blocks`]
//! yields), each sample as `f32` little-endian, interleaved as stored. `robodiag features` writes it
//! per row (`recording_sha256`), `robodiag-train` keeps it in the bundle's `trained_on`, and
//! `robodiag replay` computes it while it streams.
//!
//! ```
//! use robodiag_io::recording::RecordingHashes;
//! let mut h = RecordingHashes::default();
//! h.update("arm", &[1.0, 2.0]);
//! h.update("arm", &[3.0]);
//! let mut one = RecordingHashes::default();
//! one.update("arm", &[1.0, 2.0, 3.0]);
//! assert_eq!(h.finish()["arm"], one.finish()["arm"]); // block boundaries do not matter
//! ```

use std::collections::BTreeMap;

use sha2::{Digest, Sha256};

/// Running SHA-256 per sensor.
#[derive(Debug, Clone, Default)]
pub struct RecordingHashes {
    per_sensor: BTreeMap<String, Sha256>,
    bytes: Vec<u8>,
}

impl RecordingHashes {
    /// Adds a block's samples of `sensor`.
    pub fn update(&mut self, sensor: &str, samples: &[f32]) {
        self.bytes.clear();
        self.bytes.reserve(samples.len() * 4);
        for s in samples {
            self.bytes.extend_from_slice(&s.to_le_bytes());
        }
        match self.per_sensor.get_mut(sensor) {
            Some(h) => h.update(&self.bytes),
            None => {
                let mut h = Sha256::new();
                h.update(&self.bytes);
                self.per_sensor.insert(sensor.to_owned(), h);
            }
        }
    }

    /// The hex digest of every sensor seen.
    pub fn finish(self) -> BTreeMap<String, String> {
        self.per_sensor
            .into_iter()
            .map(|(s, h)| (s, hex(&h.finalize())))
            .collect()
    }
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    use std::fmt::Write as _;
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        let _ = write!(s, "{b:02x}");
    }
    s
}

/// The SHA-256 of a whole file, streamed (hex).
///
/// # Errors
///
/// The I/O error of opening or reading it.
pub fn file_sha256(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::Read as _;
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(hex(&h.finalize()))
}
