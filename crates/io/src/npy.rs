//! Reading and writing `.npy` files (format versions 1.0–3.0): little-endian `f32` and `f64` arrays in C
//! order, of any rank.
//!
//! The format is NumPy's: a magic string, a version, a header length, an ASCII Python-dict header
//! (`descr`, `fortran_order`, `shape`) padded so the data starts on a 64-byte boundary, then the raw values.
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

impl NpyArray {
    /// Reads a `.npy` file.
    ///
    /// # Errors
    ///
    /// [`NpyError`] naming the file: unreadable, not `.npy`, a dtype other than `<f4`/`<f8`, Fortran
    /// order, or data that does not match the shape.
    pub fn read(path: impl AsRef<Path>) -> Result<Self, NpyError> {
        let path = path.as_ref();
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(|source| NpyError::Io {
                path: path.to_owned(),
                source,
            })?;
        Self::from_bytes(&bytes, path)
    }

    /// Parses the bytes of a `.npy` file; `path` is used in error messages only.
    ///
    /// # Errors
    ///
    /// As [`NpyArray::read`].
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, NpyError> {
        let p = || path.to_owned();
        if bytes.len() < 10 || &bytes[..6] != MAGIC {
            return Err(NpyError::NotNpy { path: p() });
        }
        let (major, minor) = (bytes[6], bytes[7]);
        let (header_len, start) = match major {
            1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
            2 | 3 => {
                if bytes.len() < 12 {
                    return Err(NpyError::Header {
                        path: p(),
                        what: "file ends inside the header length",
                    });
                }
                let len = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
                (len as usize, 12)
            }
            _ => {
                return Err(NpyError::Version {
                    path: p(),
                    major,
                    minor,
                });
            }
        };
        let data_start = start + header_len;
        if bytes.len() < data_start {
            return Err(NpyError::Header {
                path: p(),
                what: "file ends inside the header",
            });
        }
        let header =
            std::str::from_utf8(&bytes[start..data_start]).map_err(|_| NpyError::Header {
                path: p(),
                what: "header is not text",
            })?;
        let descr = dict_value(header, "descr")
            .and_then(|v| v.strip_prefix('\'').or_else(|| v.strip_prefix('"')))
            .and_then(|v| v.split(['\'', '"']).next())
            .ok_or(NpyError::Header {
                path: p(),
                what: "no 'descr' entry",
            })?;
        let fortran = dict_value(header, "fortran_order").ok_or(NpyError::Header {
            path: p(),
            what: "no 'fortran_order' entry",
        })?;
        if fortran.starts_with("True") {
            return Err(NpyError::FortranOrder { path: p() });
        }
        let shape_text = dict_value(header, "shape")
            .and_then(|v| v.strip_prefix('('))
            .and_then(|v| v.split(')').next())
            .ok_or(NpyError::Header {
                path: p(),
                what: "no 'shape' tuple",
            })?;
        let mut shape = Vec::new();
        for part in shape_text
            .split(',')
            .map(str::trim)
            .filter(|s| !s.is_empty())
        {
            let dim =
                part.trim_end_matches('L')
                    .parse::<usize>()
                    .map_err(|_| NpyError::Header {
                        path: p(),
                        what: "shape entry is not a non-negative integer",
                    })?;
            shape.push(dim);
        }
        let count = shape
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d))
            .ok_or(NpyError::Header {
                path: p(),
                what: "shape overflows",
            })?;
        let payload = &bytes[data_start..];
        let elem = match descr {
            "<f4" => 4,
            "<f8" => 8,
            other => {
                return Err(NpyError::Dtype {
                    path: p(),
                    descr: other.to_owned(),
                });
            }
        };
        let expected = count.checked_mul(elem).ok_or(NpyError::Header {
            path: p(),
            what: "shape overflows",
        })?;
        if payload.len() != expected {
            return Err(NpyError::Length {
                path: p(),
                shape,
                expected,
                found: payload.len(),
            });
        }
        let data = if elem == 4 {
            NpyData::F32(
                payload
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            )
        } else {
            NpyData::F64(
                payload
                    .chunks_exact(8)
                    .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]))
                    .collect(),
            )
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

/// The text after `'key':` in a Python dict literal, trimmed at the front.
fn dict_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let single = format!("'{key}'");
    let double = format!("\"{key}\"");
    let at = header.find(&single).or_else(|| header.find(&double))?;
    let rest = &header[at + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?;
    Some(rest.trim_start())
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
        while (10 + h.len() + 1) % 64 != 0 {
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
}
