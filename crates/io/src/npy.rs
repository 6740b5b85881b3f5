//! Reading and writing `.npy` files (format versions 1.0–3.0): little-endian `f32` and `f64` arrays in C
//! order, of any rank.
//!
//! The format is NumPy's: a magic string, a version, a header length, an ASCII Python-dict header
//! (`descr`, `fortran_order`, `shape`) padded so the data starts on a 64-byte boundary, then the raw values.
//!
//! Reading goes through the `npyz` crate: its Python-literal parser (`py_literal`) reads the header and
//! `npyz` decodes the values; this module checks the header's shape against the bytes present before it
//! reads or allocates anything for the data. Writing stays here: it writes the header NumPy 2 writes
//! (64-byte alignment, where `npyz` aligns to 16), so files written before and after are the same bytes.
//!
//! ```
//! use robodiag_io::npy::{NpyArray, NpyData};
//! let dir = std::env::temp_dir().join(format!("npy-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let path = dir.join("x.npy");
//! let a = NpyArray { shape: vec![2, 3], data: NpyData::F64(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]) };
//! a.write(&path).unwrap();
//! let b = NpyArray::read(&path).unwrap();
//! assert_eq!(a, b);
//! assert_eq!(b.rows_cols().unwrap(), (2, 3));
//! ```

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// What can go wrong reading or writing a `.npy` file. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The shape asks for more data than the limit ([`DEFAULT_MAX_NPY_BYTES`] or the one given to
    /// [`NpyArray::read_with_limit`]); refused before any data is read.
    #[error(
        "{path}: the shape {shape:?} needs {bytes} bytes, more than the limit of {max} for a .npy file"
    )]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The shape in the header.
        shape: Vec<usize>,
        /// The data bytes it needs.
        bytes: u64,
        /// The limit.
        max: u64,
    },
    /// The file does not start with the `.npy` magic string.
    #[error("{path}: not a .npy file (no \\x93NUMPY magic)")]
    NotNpy {
        /// The file.
        path: PathBuf,
    },
    /// The format version is not 1, 2 or 3.
    #[error("{path}: unsupported .npy format version {major}.{minor} (expected 1.0, 2.0 or 3.0)")]
    Version {
        /// The file.
        path: PathBuf,
        /// Major version found.
        major: u8,
        /// Minor version found.
        minor: u8,
    },
    /// The header dict could not be parsed.
    #[error("{path}: malformed .npy header: {what}")]
    Header {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        what: &'static str,
    },
    /// The dtype is not one robodiag reads.
    #[error(
        "{path}: unsupported dtype '{descr}' (expected little-endian float32 '<f4' or float64 '<f8')"
    )]
    Dtype {
        /// The file.
        path: PathBuf,
        /// The `descr` found in the header.
        descr: String,
    },
    /// The array is stored in Fortran order.
    #[error("{path}: Fortran-order arrays are not supported (expected C order)")]
    FortranOrder {
        /// The file.
        path: PathBuf,
    },
    /// The data is shorter or longer than the shape says.
    #[error(
        "{path}: the header's shape {shape:?} needs {expected} bytes of data, the file has {found}"
    )]
    Length {
        /// The file.
        path: PathBuf,
        /// The shape from the header.
        shape: Vec<usize>,
        /// Bytes the shape needs.
        expected: usize,
        /// Bytes present.
        found: usize,
    },
    /// `npyz` could not decode the values of a header this reader accepted.
    #[error("{path}: cannot decode the .npy data: {problem}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// What `npyz` reported.
        problem: std::io::Error,
    },
    /// The array does not have the rank the caller needs.
    #[error("{path}: expected a {expected} array, found shape {shape:?}")]
    Rank {
        /// The file.
        path: PathBuf,
        /// What the caller expected, e.g. "1-D or 2-D".
        expected: &'static str,
        /// The shape found.
        shape: Vec<usize>,
    },
}

/// The values of an array, in C order.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    /// `<f4` values.
    F32(Vec<f32>),
    /// `<f8` values.
    F64(Vec<f64>),
}

impl NpyData {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            NpyData::F32(v) => v.len(),
            NpyData::F64(v) => v.len(),
        }
    }

    /// True when there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values as `f64` (a copy; exact for `f32`).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            NpyData::F32(v) => v.iter().map(|&x| f64::from(x)).collect(),
            NpyData::F64(v) => v.clone(),
        }
    }

    /// The values as `f32` (a copy; rounds `f64`).
    pub fn to_f32(&self) -> Vec<f32> {
        match self {
            NpyData::F32(v) => v.clone(),
            #[allow(clippy::cast_possible_truncation)]
            NpyData::F64(v) => v.iter().map(|&x| x as f32).collect(),
        }
    }

    /// True for `f64` data.
    pub fn is_f64(&self) -> bool {
        matches!(self, NpyData::F64(_))
    }
}

/// An array read from or to be written to a `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// The shape; empty for a scalar.
    pub shape: Vec<usize>,
    /// The values in C order; their count is the product of `shape`.
    pub data: NpyData,
}

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// Longest header accepted (a robodiag array's header is under 128 bytes; NumPy's reader stops at
/// 10000 by default).
pub const MAX_HEADER_LEN: usize = 1 << 16;

/// Default limit on the data of a `.npy` file read by [`NpyArray::read`]: 4 GiB (half a billion `f64`).
pub const DEFAULT_MAX_NPY_BYTES: u64 = 4 << 30;

/// Deepest bracket nesting accepted in a header (plain dtypes need 2; a structured dtype, which is
/// refused anyway, 4). `py_literal`'s parser backtracks exponentially in the depth of unclosed
/// brackets: 13 took more than 15 s (found by `cargo fuzz run npy`), so the bound is kept tight.
const MAX_HEADER_NESTING: usize = 4;

/// Reads into `buf` until it is full or the input ends; returns the bytes read.
fn read_up_to(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

/// The bracket nesting depth of `text` (quotes not considered: a guard, not a parser).
fn nesting(text: &str) -> usize {
    let (mut depth, mut max) = (0usize, 0usize);
    for b in text.bytes() {
        match b {
            b'(' | b'[' | b'{' => {
                depth += 1;
                max = max.max(depth);
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    max
}

/// What the header dict says, checked.
struct Header {
    descr: String,
    fortran_order: bool,
    shape: Vec<usize>,
}

/// Interprets the header text, parsed as a Python literal by `py_literal` (the parser `npyz` uses).
fn parse_header(text: &str, path: &Path) -> Result<Header, NpyError> {
    use py_literal::Value;
    let bad = |what| NpyError::Header {
        path: path.to_owned(),
        what,
    };
    if nesting(text) > MAX_HEADER_NESTING {
        return Err(bad("header nests brackets too deeply"));
    }
    let value: Value = text
        .trim_end_matches(['\n', ' ', '\0'])
        .parse()
        .map_err(|_| bad("header is not a Python literal"))?;
    let Value::Dict(entries) = value else {
        return Err(bad("header is not a dict"));
    };
    let get = |key: &str| {
        entries
            .iter()
            .find(|(k, _)| matches!(k, Value::String(s) if s == key))
            .map(|(_, v)| v)
    };
    let descr = match get("descr") {
        Some(Value::String(s)) => s.clone(),
        // A structured dtype (a list of fields) is not one robodiag reads.
        Some(other) => {
            return Err(NpyError::Dtype {
                path: path.to_owned(),
                descr: other.to_string(),
            });
        }
        None => return Err(bad("no 'descr' entry")),
    };
    let fortran_order = match get("fortran_order") {
        Some(Value::Boolean(b)) => *b,
        _ => return Err(bad("no 'fortran_order' entry")),
    };
    let dims = match get("shape") {
        Some(Value::Tuple(dims)) => dims,
        _ => return Err(bad("no 'shape' tuple")),
    };
    let mut shape = Vec::with_capacity(dims.len());
    for d in dims {
        let dim = match d {
            Value::Integer(i) => usize::try_from(i).ok(),
            _ => None,
        }
        .ok_or(bad("shape entry is not a non-negative integer"))?;
        shape.push(dim);
    }
    Ok(Header {
        descr,
        fortran_order,
        shape,
    })
}

impl NpyArray {
    /// Reads a `.npy` file.
    ///
    /// The header is read first: the data is read only once the header is valid, and only as much
    /// of it as the shape needs (a regular file's length is checked against the shape before any
    /// data is read), so neither a huge shape nor an endless input (`/dev/zero`, a pipe) makes it
    /// allocate or read without bound.
    ///
    /// # Errors
    ///
    /// [`NpyError`] naming the file: unreadable, not `.npy`, a dtype other than `<f4`/`<f8`, Fortran
    /// order, or data that does not match the shape.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, NpyError> {
        Self::read_with_limit(path, DEFAULT_MAX_NPY_BYTES)
    }

    /// [`NpyArray::read`] with a limit of `max_bytes` on the data (the shape is checked against it
    /// before any data is read).
    ///
    /// # Errors
    ///
    /// As [`NpyArray::read`], and [`NpyError::TooLarge`].
    pub fn read_with_limit(path: impl AsRef<Path>, max_bytes: u64) -> Result<Self, NpyError> {
        let path = path.as_ref();
        let io = |source| NpyError::Io {
            path: path.to_owned(),
            source,
        };
        let file = std::fs::File::open(path).map_err(io)?;
        let len = file
            .metadata()
            .ok()
            .filter(std::fs::Metadata::is_file)
            .map(|m| m.len());
        Self::from_reader(std::io::BufReader::new(file), len, path, max_bytes)
    }

    /// Parses the bytes of a `.npy` file; `path` is used in error messages only.
    ///
    /// # Errors
    ///
    /// As [`NpyArray::read`].
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, NpyError> {
        Self::from_reader(bytes, Some(bytes.len() as u64), path, DEFAULT_MAX_NPY_BYTES)
    }

    /// Reads a `.npy` array from `r`, whose total length is `len` if known.
    fn from_reader(
        mut r: impl Read,
        len: Option<u64>,
        path: &Path,
        max_bytes: u64,
    ) -> Result<Self, NpyError> {
        let p = || path.to_owned();
        let io = |source| NpyError::Io { path: p(), source };
        let mut pre = [0u8; 12];
        if read_up_to(&mut r, &mut pre[..10]).map_err(io)? < 10 || &pre[..6] != MAGIC {
            return Err(NpyError::NotNpy { path: p() });
        }
        let (major, minor) = (pre[6], pre[7]);
        let (header_len, start) = match major {
            1 => (usize::from(u16::from_le_bytes([pre[8], pre[9]])), 10),
            2 | 3 => {
                if read_up_to(&mut r, &mut pre[10..12]).map_err(io)? < 2 {
                    return Err(NpyError::Header {
                        path: p(),
                        what: "file ends inside the header length",
                    });
                }
                let len = u32::from_le_bytes([pre[8], pre[9], pre[10], pre[11]]);
                (usize::try_from(len).unwrap_or(usize::MAX), 12)
            }
            _ => {
                return Err(NpyError::Version {
                    path: p(),
                    major,
                    minor,
                });
            }
        };
        let ends_inside = NpyError::Header {
            path: p(),
            what: "file ends inside the header",
        };
        if len.is_some_and(|len| len < (start + header_len.min(MAX_HEADER_LEN + 1)) as u64) {
            return Err(ends_inside);
        }
        if header_len > MAX_HEADER_LEN {
            return Err(NpyError::Header {
                path: p(),
                what: "header longer than 65536 bytes",
            });
        }
        let mut prefix = Vec::with_capacity(start + header_len);
        prefix.extend_from_slice(&pre[..start]);
        (&mut r)
            .take(header_len as u64)
            .read_to_end(&mut prefix)
            .map_err(io)?;
        if prefix.len() < start + header_len {
            return Err(ends_inside);
        }
        let text = std::str::from_utf8(&prefix[start..]).map_err(|_| NpyError::Header {
            path: p(),
            what: "header is not text",
        })?;
        let header = parse_header(text, path)?;
        if header.fortran_order {
            return Err(NpyError::FortranOrder { path: p() });
        }
        let shape = header.shape;
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or(NpyError::Header {
                path: p(),
                what: "shape overflows",
            })?;
        let elem = match header.descr.as_str() {
            "<f4" => 4,
            "<f8" => 8,
            _ => {
                return Err(NpyError::Dtype {
                    path: p(),
                    descr: header.descr,
                });
            }
        };
        let expected = count.checked_mul(elem).ok_or(NpyError::Header {
            path: p(),
            what: "shape overflows",
        })?;
        // Against the file's length before reading: a huge shape allocates nothing.
        if let Some(len) = len {
            let found = usize::try_from(len - (start + header_len) as u64).unwrap_or(usize::MAX);
            if found != expected {
                return Err(NpyError::Length {
                    path: p(),
                    shape,
                    expected,
                    found,
                });
            }
        }
        if expected as u64 > max_bytes {
            return Err(NpyError::TooLarge {
                path: p(),
                shape,
                bytes: expected as u64,
                max: max_bytes,
            });
        }
        // The data, at most one byte more than the shape needs (to tell a longer stream).
        let mut payload = Vec::new();
        (&mut r)
            .take(expected as u64 + 1)
            .read_to_end(&mut payload)
            .map_err(io)?;
        if payload.len() != expected {
            return Err(NpyError::Length {
                path: p(),
                shape,
                expected,
                found: payload.len(),
            });
        }
        // The header again through `npyz`, which decodes the values.
        let decode = |problem| NpyError::Decode { path: p(), problem };
        let npy_header = npyz::NpyHeader::from_reader(&prefix[..]).map_err(decode)?;
        let file = npyz::NpyFile::with_header(npy_header, &payload[..]);
        let data = if elem == 4 {
            NpyData::F32(file.into_vec::<f32>().map_err(decode)?)
        } else {
            NpyData::F64(file.into_vec::<f64>().map_err(decode)?)
        };
        Ok(Self { shape, data })
    }

    /// The array's (rows, columns): a 1-D array is one row, a 2-D array is itself.
    ///
    /// # Errors
    ///
    /// [`NpyError::Rank`] for any other rank (the path in the error is empty; use
    /// [`NpyArray::read_1d_or_2d`] to get it filled in).
    pub fn rows_cols(&self) -> Result<(usize, usize), NpyError> {
        match self.shape.as_slice() {
            [n] => Ok((1, *n)),
            [r, c] => Ok((*r, *c)),
            _ => Err(NpyError::Rank {
                path: PathBuf::new(),
                expected: "1-D or 2-D",
                shape: self.shape.clone(),
            }),
        }
    }

    /// Reads a file that must hold a 1-D or 2-D array.
    ///
    /// # Errors
    ///
    /// As [`NpyArray::read`], plus [`NpyError::Rank`].
    pub fn read_1d_or_2d(path: impl AsRef<Path>) -> Result<Self, NpyError> {
        let path = path.as_ref();
        let a = Self::read(path)?;
        if a.shape.len() == 1 || a.shape.len() == 2 {
            Ok(a)
        } else {
            Err(NpyError::Rank {
                path: path.to_owned(),
                expected: "1-D or 2-D",
                shape: a.shape,
            })
        }
    }

    /// The bytes of this array as a version 1.0 `.npy` file.
    ///
    /// # Panics
    ///
    /// If the number of values does not match the shape (a programming error, not bad input).
    pub fn to_bytes(&self) -> Vec<u8> {
        let count: usize = self.shape.iter().product();
        assert_eq!(count, self.data.len(), "npy: values do not match the shape");
        let descr = if self.data.is_f64() { "<f8" } else { "<f4" };
        let shape = match self.shape.as_slice() {
            [n] => format!("({n},)"),
            dims => format!(
                "({})",
                dims.iter()
                    .map(ToString::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        let mut header =
            format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
        let unpadded = 10 + header.len() + 1;
        let pad = (64 - unpadded % 64) % 64;
        header.extend(std::iter::repeat_n(' ', pad));
        header.push('\n');
        let mut out = Vec::with_capacity(10 + header.len() + self.data.len() * 8);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&[1, 0]);
        let header_len = u16::try_from(header.len()).expect("npy header fits in u16");
        out.extend_from_slice(&header_len.to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        match &self.data {
            NpyData::F32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
            NpyData::F64(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_le_bytes())),
        }
        out
    }

    /// Writes this array to `path` as a version 1.0 `.npy` file.
    ///
    /// # Errors
    ///
    /// [`NpyError::Io`] when the file cannot be written.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), NpyError> {
        let path = path.as_ref();
        std::fs::File::create(path)
            .and_then(|mut f| f.write_all(&self.to_bytes()))
            .map_err(|source| NpyError::Io {
                path: path.to_owned(),
                source,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roundtrip(a: &NpyArray) -> NpyArray {
        NpyArray::from_bytes(&a.to_bytes(), Path::new("mem.npy")).unwrap()
    }

    #[test]
    fn roundtrip_f32_f64_ranks() {
        let a = NpyArray {
            shape: vec![5],
            data: NpyData::F32(vec![1.0, -2.5, f32::MIN_POSITIVE, 3.0e8, 0.0]),
        };
        assert_eq!(roundtrip(&a), a);
        let b = NpyArray {
            shape: vec![2, 2],
            data: NpyData::F64(vec![1.0, 2.0, 3.0, std::f64::consts::PI]),
        };
        assert_eq!(roundtrip(&b), b);
        let c = NpyArray {
            shape: vec![0, 3],
            data: NpyData::F64(vec![]),
        };
        assert_eq!(roundtrip(&c), c);
        let bytes = b.to_bytes();
        assert_eq!(
            (bytes.len() - 32) % 64,
            0,
            "data must start on a 64-byte boundary"
        );
    }

    #[test]
    fn reads_numpy_written_header() {
        // The exact header NumPy 2 writes for np.save('x.npy', np.arange(3, dtype='<f4')).
        let mut bytes = Vec::new();
        bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
        let mut h = String::from("{'descr': '<f4', 'fortran_order': False, 'shape': (3,), }");
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        bytes.extend_from_slice(&u16::try_from(h.len()).unwrap().to_le_bytes());
        bytes.extend_from_slice(h.as_bytes());
        for x in [0.0f32, 1.0, 2.0] {
            bytes.extend_from_slice(&x.to_le_bytes());
        }
        let a = NpyArray::from_bytes(&bytes, Path::new("x.npy")).unwrap();
        assert_eq!(a.shape, vec![3]);
        assert_eq!(a.data, NpyData::F32(vec![0.0, 1.0, 2.0]));
    }

    #[test]
    fn bad_input_is_named() {
        let good = NpyArray {
            shape: vec![4],
            data: NpyData::F32(vec![1.0; 4]),
        }
        .to_bytes();
        let p = Path::new("bad.npy");
        let err = NpyArray::from_bytes(&good[..good.len() - 3], p).unwrap_err();
        assert!(
            matches!(
                err,
                NpyError::Length {
                    expected: 16,
                    found: 13,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().starts_with("bad.npy: "));
        let replace = |from: &[u8], to: &[u8]| -> Vec<u8> {
            let at = good.windows(from.len()).position(|w| w == from).unwrap();
            let mut b = good.clone();
            b[at..at + to.len()].copy_from_slice(to);
            b
        };
        let err = NpyArray::from_bytes(&replace(b"<f4", b"<i4"), p).unwrap_err();
        assert!(matches!(err, NpyError::Dtype { .. }), "{err}");
        let err = NpyArray::from_bytes(b"hello world", p).unwrap_err();
        assert!(matches!(err, NpyError::NotNpy { .. }));
        let err = NpyArray::from_bytes(&replace(b"False", b"True "), p).unwrap_err();
        assert!(matches!(err, NpyError::FortranOrder { .. }));
        let err = NpyArray::from_bytes(&good[..20], p).unwrap_err();
        assert!(matches!(err, NpyError::Header { .. }), "{err}");
    }

    /// A version 1.0 `.npy` prefix with this header dict (padded as NumPy pads it).
    fn prefix(dict: &str) -> Vec<u8> {
        let mut h = dict.to_owned();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend_from_slice(&u16::try_from(h.len()).unwrap().to_le_bytes());
        bytes.extend_from_slice(h.as_bytes());
        bytes
    }

    #[test]
    fn huge_shapes_are_refused_before_any_allocation() {
        let p = Path::new("huge.npy");
        for shape in [
            "(1099511627776,)",
            "(4294967296, 4294967296)",
            "(18446744073709551615, 2)",
        ] {
            let mut bytes = prefix(&format!(
                "{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}"
            ));
            bytes.extend_from_slice(&[0; 64]);
            let err = NpyArray::from_bytes(&bytes, p).unwrap_err();
            assert!(
                matches!(
                    err,
                    NpyError::Length { found: 64, .. }
                        | NpyError::Header {
                            what: "shape overflows",
                            ..
                        }
                ),
                "{shape}: {err}"
            );
            // The same from an input of unknown length: refused by the size limit before any data is
            // read.
            let err =
                NpyArray::from_reader(&bytes[..], None, p, DEFAULT_MAX_NPY_BYTES).unwrap_err();
            assert!(
                matches!(
                    err,
                    NpyError::TooLarge { .. }
                        | NpyError::Header {
                            what: "shape overflows",
                            ..
                        }
                ),
                "{shape}: {err}"
            );
        }
        // A negative or non-integer dimension.
        for shape in ["(-1,)", "(2.5,)", "('a',)", "[3]"] {
            let bytes = prefix(&format!(
                "{{'descr': '<f4', 'fortran_order': False, 'shape': {shape}, }}"
            ));
            let err = NpyArray::from_bytes(&bytes, p).unwrap_err();
            assert!(matches!(err, NpyError::Header { .. }), "{shape}: {err}");
        }
    }

    #[test]
    fn endless_inputs_are_not_read_forever() {
        let p = Path::new("endless.npy");
        // Not a .npy at all: the magic is checked after 10 bytes.
        let err =
            NpyArray::from_reader(std::io::repeat(0), None, p, DEFAULT_MAX_NPY_BYTES).unwrap_err();
        assert!(matches!(err, NpyError::NotNpy { .. }), "{err}");
        // A valid header, then more data than the shape: read one byte past it, then stop.
        let head = prefix("{'descr': '<f8', 'fortran_order': False, 'shape': (4,), }");
        let err = NpyArray::from_reader(
            std::io::Read::chain(&head[..], std::io::repeat(0)),
            None,
            p,
            DEFAULT_MAX_NPY_BYTES,
        )
        .unwrap_err();
        assert!(
            matches!(
                err,
                NpyError::Length {
                    expected: 32,
                    found: 33,
                    ..
                }
            ),
            "{err}"
        );
        // A valid header with a huge shape on an endless stream: refused by the limit before any data
        // is read (so `/dev/zero` behind a valid header cannot fill memory).
        let head = prefix("{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }");
        let err = NpyArray::from_reader(
            std::io::Read::chain(&head[..], std::io::repeat(0)),
            None,
            p,
            1 << 20,
        )
        .unwrap_err();
        assert!(
            matches!(
                err,
                NpyError::TooLarge {
                    bytes: 8_000_000_000_000,
                    max: 1048576,
                    ..
                }
            ),
            "{err}"
        );
        assert!(
            err.to_string().contains("more than the limit of 1048576"),
            "{err}"
        );
        #[cfg(unix)]
        {
            let err = NpyArray::read("/dev/zero").unwrap_err();
            assert!(matches!(err, NpyError::NotNpy { .. }), "{err}");
            assert!(err.to_string().starts_with("/dev/zero: "));
        }
    }

    #[test]
    fn hostile_headers_are_errors() {
        let p = Path::new("hostile.npy");
        // Deep nesting, a header longer than the limit (version 2), not a dict, a structured dtype.
        let deep = format!(
            "{{'descr': {}'<f4'{}, 'fortran_order': False, 'shape': (1,), }}",
            "[".repeat(20_000),
            "]".repeat(20_000)
        );
        let mut v1 = b"\x93NUMPY\x01\x00".to_vec();
        v1.extend_from_slice(&u16::try_from(deep.len()).unwrap().to_le_bytes());
        v1.extend_from_slice(deep.as_bytes());
        let err = NpyArray::from_bytes(&v1, p).unwrap_err();
        assert!(matches!(err, NpyError::Header { .. }), "{err}");
        let mut v2 = b"\x93NUMPY\x02\x00".to_vec();
        v2.extend_from_slice(&u32::MAX.to_le_bytes());
        v2.extend_from_slice(&[b' '; 100]);
        let err = NpyArray::from_bytes(&v2, p).unwrap_err();
        assert!(matches!(err, NpyError::Header { .. }), "{err}");
        let err = NpyArray::from_reader(&v2[..], None, p, DEFAULT_MAX_NPY_BYTES).unwrap_err();
        assert!(matches!(err, NpyError::Header { .. }), "{err}");
        for dict in [
            "[1, 2, 3]",
            "{'descr': '<f4', 'shape': (1,), }",
            "{'descr': '<f4', 'fortran_order': False, }",
            "{'fortran_order': False, 'shape': (1,), }",
            "{'descr': '<f4', 'fortran_order': False, 'shape': (1,) ",
        ] {
            let mut bytes = prefix(dict);
            bytes.extend_from_slice(&[0; 4]);
            let err = NpyArray::from_bytes(&bytes, p).unwrap_err();
            assert!(matches!(err, NpyError::Header { .. }), "{dict}: {err}");
            assert!(
                err.to_string()
                    .starts_with("hostile.npy: malformed .npy header: ")
            );
        }
        let mut bytes =
            prefix("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (1,), }");
        bytes.extend_from_slice(&[0; 4]);
        let err = NpyArray::from_bytes(&bytes, p).unwrap_err();
        assert!(matches!(err, NpyError::Dtype { .. }), "{err}");
        let err = NpyArray::from_bytes(b"\x93NUMPY\x07\x00\x10\x00", p).unwrap_err();
        assert!(matches!(err, NpyError::Version { major: 7, .. }), "{err}");
    }

    #[test]
    fn versions_2_and_3_read() {
        let a = NpyArray {
            shape: vec![3, 2],
            data: NpyData::F32(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]),
        };
        let v1 = a.to_bytes();
        let header = &v1[10..];
        for major in [2u8, 3] {
            let mut b = vec![0x93, b'N', b'U', b'M', b'P', b'Y', major, 0];
            let hlen = u16::from_le_bytes([v1[8], v1[9]]) as u32;
            b.extend_from_slice(&hlen.to_le_bytes());
            b.extend_from_slice(header);
            assert_eq!(NpyArray::from_bytes(&b, Path::new("v.npy")).unwrap(), a);
        }
    }

    #[test]
    fn deeply_nested_unclosed_brackets_in_a_header_are_refused_before_the_parser_backtracks() {
        // The fuzzer's input (fuzz/regressions/npy/): 13 unclosed braces in a 118-byte header made
        // py_literal's parser run for more than 15 s.
        let bytes = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(
            "../../fuzz/regressions/npy/header-unclosed-braces-backtracks-exponentially.npy",
        ))
        .unwrap();
        let err = NpyArray::from_bytes(&bytes, Path::new("f.npy")).unwrap_err();
        assert!(
            err.to_string().contains("nests brackets too deeply"),
            "{err}"
        );
        // At the bound, the same shape of header still goes to the parser and is refused by it
        // (quickly: 2 unclosed levels, 4 deep).
        let text = "{'descr': '<f4', 'fortran_order': False, {{'shape': (0,), }";
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(text.len() as u16).to_le_bytes());
        b.extend_from_slice(text.as_bytes());
        let start = std::time::Instant::now();
        let err = NpyArray::from_bytes(&b, Path::new("f.npy")).unwrap_err();
        eprintln!("depth 4: {:?}: {err}", start.elapsed());
        assert!(err.to_string().contains("not a Python literal"), "{err}");
    }
}
