//! Feeding an MCAP byte range to the `mcap` crate's sans-IO [`LinearReader`] exactly as much as it
//! asks for, while following the top-level record framing, so that every record and every error can
//! be placed at a byte offset of the file.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::McapError;
use mcap::records::op;
use mcap::sans_io::LinearReader;

use crate::log::LogError;

/// Where a log's bytes come from: a file (opened again for every pass) or bytes held by the caller.
#[derive(Debug, Clone)]
pub(super) enum Source {
    File(PathBuf),
    Bytes(Arc<[u8]>),
}

/// A byte range of a [`Source`], read front to back.
pub(super) enum RangeRead {
    File(std::io::Take<BufReader<File>>),
    Bytes {
        bytes: Arc<[u8]>,
        pos: usize,
        end: usize,
    },
}

/// Read buffer of a file range: large enough that the reader's many small requests (9-byte record
/// headers) do not each become a system call.
const FILE_BUFFER: usize = 64 * 1024;

impl Source {
    /// Opens `[offset, end)` of the source (`end` past the end of the source: to its end).
    pub(super) fn range(&self, path: &Path, offset: u64, end: u64) -> Result<RangeRead, LogError> {
        let io = |problem| LogError::Io {
            path: path.to_path_buf(),
            problem,
        };
        match self {
            Self::File(p) => {
                let mut f = File::open(p).map_err(io)?;
                if offset > 0 {
                    f.seek(SeekFrom::Start(offset)).map_err(io)?;
                }
                let len = end.saturating_sub(offset);
                Ok(RangeRead::File(
                    BufReader::with_capacity(FILE_BUFFER, f).take(len),
                ))
            }
            Self::Bytes(b) => {
                let end = usize::try_from(end).unwrap_or(usize::MAX).min(b.len());
                let pos = usize::try_from(offset).unwrap_or(usize::MAX).min(end);
                Ok(RangeRead::Bytes {
                    bytes: Arc::clone(b),
                    pos,
                    end,
                })
            }
        }
    }
}

impl Read for RangeRead {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Self::File(f) => f.read(buf),
            Self::Bytes { bytes, pos, end } => {
                let n = buf.len().min(*end - *pos);
                buf[..n].copy_from_slice(&bytes[*pos..*pos + n]);
                *pos += n;
                Ok(n)
            }
        }
    }
}

/// Where the framer is in the top-level record structure.
#[derive(Debug, Clone, Copy)]
enum Frame {
    /// Inside the leading magic; bytes left.
    Magic(u64),
    /// Reading a record's opcode and length; bytes of it read so far.
    Header(usize),
    /// Inside a record's body; bytes left.
    Body(u64),
    /// After the footer: the trailing magic, not followed further.
    Tail,
}

/// Follows the top-level framing (magic, then opcode + length + body records) of the bytes given to
/// the reader. It never decides anything: the [`LinearReader`] does the checking; this only says in
/// which top-level record the last byte handed over lies.
#[derive(Debug)]
struct Framer {
    pos: u64,
    frame: Frame,
    header: [u8; 9],
    record_start: u64,
    record_opcode: u8,
}

impl Framer {
    fn advance(&mut self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            match self.frame {
                Frame::Magic(left) => {
                    let n = (bytes.len() as u64).min(left);
                    self.step(&mut bytes, n);
                    self.frame = if left == n {
                        Frame::Header(0)
                    } else {
                        Frame::Magic(left - n)
                    };
                }
                Frame::Header(have) => {
                    if have == 0 {
                        self.record_start = self.pos;
                    }
                    let n = bytes.len().min(9 - have);
                    self.header[have..have + n].copy_from_slice(&bytes[..n]);
                    self.step(&mut bytes, n as u64);
                    if have + n < 9 {
                        self.frame = Frame::Header(have + n);
                        continue;
                    }
                    self.record_opcode = self.header[0];
                    let mut len = [0u8; 8];
                    len.copy_from_slice(&self.header[1..]);
                    self.frame = Frame::Body(u64::from_le_bytes(len));
                    self.end_of_body();
                }
                Frame::Body(left) => {
                    let n = (bytes.len() as u64).min(left);
                    self.step(&mut bytes, n);
                    self.frame = Frame::Body(left - n);
                    self.end_of_body();
                }
                Frame::Tail => {
                    let n = bytes.len() as u64;
                    self.step(&mut bytes, n);
                }
            }
        }
    }

    fn step(&mut self, bytes: &mut &[u8], n: u64) {
        // n <= bytes.len() by construction.
        *bytes = &bytes[usize::try_from(n).unwrap_or(bytes.len())..];
        self.pos += n;
    }

    fn end_of_body(&mut self) {
        if let Frame::Body(0) = self.frame {
            self.frame = if self.record_opcode == op::FOOTER {
                Frame::Tail
            } else {
                Frame::Header(0)
            };
        }
    }
}

/// Feeds a [`LinearReader`] from a [`RangeRead`], exactly the bytes it asks for, and knows the
/// top-level record they belong to.
pub(super) struct Feed {
    src: RangeRead,
    framer: Framer,
}

impl Feed {
    /// A feed of `src`, whose first byte is at `offset` in the file; `at_magic`: the range starts
    /// with the file's leading magic (else with a record).
    pub(super) fn new(src: RangeRead, offset: u64, at_magic: bool) -> Self {
        Self {
            src,
            framer: Framer {
                pos: offset,
                frame: if at_magic {
                    Frame::Magic(8)
                } else {
                    Frame::Header(0)
                },
                header: [0; 9],
                record_start: offset,
                record_opcode: 0,
            },
        }
    }

    /// Answers a `ReadRequest(need)`: reads up to `need` bytes (fewer only at the end of the range;
    /// none tells the reader it is at the end).
    pub(super) fn fill(
        &mut self,
        reader: &mut LinearReader,
        need: usize,
        path: &Path,
    ) -> Result<(), LogError> {
        let buf = reader.insert(need);
        let mut n = 0;
        while n < buf.len() {
            match self.src.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(problem) => {
                    return Err(LogError::Io {
                        path: path.to_path_buf(),
                        problem,
                    });
                }
            }
        }
        self.framer.advance(&buf[..n]);
        reader.notify_read(n);
        Ok(())
    }

    /// File offset of the top-level record that holds the last byte handed to the reader: the record
    /// the reader is reading, or the chunk whose records it is yielding.
    pub(super) fn record_start(&self) -> u64 {
        self.framer.record_start
    }

    /// Whether that record is a chunk.
    pub(super) fn in_chunk(&self) -> bool {
        self.framer.record_opcode == op::CHUNK
    }

    /// The error for `problem` met while reading: a [`LogError::RecordTooLarge`] for a record or chunk
    /// over `limit`, else [`LogError::Mcap`].
    pub(super) fn error(&self, path: &Path, problem: McapError, limit: usize) -> LogError {
        let (len, what) = match problem {
            McapError::RecordTooLarge { len, .. } if self.in_chunk() => {
                (len, "a record in the chunk")
            }
            McapError::RecordTooLarge { len, .. } => (len, "the record"),
            McapError::ChunkTooLarge(len) => (len, "the chunk"),
            problem => {
                return LogError::Mcap {
                    path: path.to_path_buf(),
                    problem,
                };
            }
        };
        LogError::RecordTooLarge {
            path: path.to_path_buf(),
            what,
            offset: self.record_start(),
            len,
            limit,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framer_follows_records_across_any_split() {
        // magic, a 3-byte record (opcode 1), an empty record (opcode 0x0F), a footer, trailing magic.
        let mut bytes = b"\x89MCAP0\r\n".to_vec();
        bytes.extend([1u8, 3, 0, 0, 0, 0, 0, 0, 0, b'a', b'b', b'c']);
        bytes.extend([0x0F, 0, 0, 0, 0, 0, 0, 0, 0]);
        bytes.extend([op::FOOTER, 1, 0, 0, 0, 0, 0, 0, 0, 0]);
        bytes.extend(b"\x89MCAP0\r\n");
        for split in 1..bytes.len() {
            let mut f = Framer {
                pos: 0,
                frame: Frame::Magic(8),
                header: [0; 9],
                record_start: 0,
                record_opcode: 0,
            };
            let mut fed = 0usize;
            for piece in bytes.chunks(split) {
                f.advance(piece);
                fed += piece.len();
                // The record holding the last byte fed.
                let expected = match fed - 1 {
                    0..8 => 0,
                    8..20 => 8,
                    20..29 => 20,
                    _ => 29,
                };
                assert_eq!(f.record_start, expected, "split {split}, fed {fed}");
            }
            assert_eq!(f.pos, bytes.len() as u64);
            assert!(matches!(f.frame, Frame::Tail));
        }
    }
}
