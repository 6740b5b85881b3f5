//! A small reader of MATLAB level-5 MAT-files (`.mat` up to v7; not v7.3, which is HDF5): the real
//! numeric matrices of a file, as `f64` in MATLAB's column-major order.
//!
//! Written here rather than taken from a crate: the one maintained-looking crate (`matfile` 0.5)
//! inflates compressed variables with an unbounded `read_to_end`, so a small file could claim
//! gigabytes; this reader inflates at most [`MatLimits::max_bytes`] and never allocates from a count
//! in the file that the bytes present do not back.
//!
//! The format is MathWorks' "MAT-File Format" (level 5): a 128-byte header (116 bytes of text,
//! 8 bytes of subsystem offset, `u16` version `0x0100`, endian indicator `IM` for little-endian or `MI`
//! for big-endian), then data elements, each an 8-byte tag (`u32` type, `u32` byte count) and its
//! data padded to 8 bytes, or a small element (count in the upper 16 bits of the type word, data in the
//! tag's last 4 bytes). A variable is a `miMATRIX` element (type 14) holding array flags, dimensions,
//! name and the real part (then the imaginary part if complex), possibly wrapped in `miCOMPRESSED`
//! (type 15, a zlib stream of one element). Cell, struct, object, char and sparse arrays, and complex
//! matrices, are skipped.
//!
//! ```
//! use robodiag_sim::import::mat::{read_mat, MatLimits};
//! let bytes = include_bytes!("../../tests/data/manifest/signals.mat");
//! let vars = read_mat(bytes, MatLimits::default()).unwrap();
//! let fs = vars.iter().find(|v| v.name == "fs").unwrap();
//! assert_eq!(fs.data, [1000.0]);
//! ```

use std::io::Read;

/// Size limits of [`read_mat`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MatLimits {
    /// Most bytes one compressed variable may inflate to.
    pub max_bytes: usize,
}

impl Default for MatLimits {
    /// 1 GiB.
    fn default() -> Self {
        Self { max_bytes: 1 << 30 }
    }
}

/// One real numeric matrix of a MAT-file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatVariable {
    /// Variable name.
    pub name: String,
    /// Dimensions, e.g. `[1, 4096]`.
    pub dims: Vec<usize>,
    /// The values, column-major, converted to `f64`.
    pub data: Vec<f64>,
}

impl MatVariable {
    /// Whether it is a vector or scalar: at most one dimension other than 1.
    pub fn is_vector(&self) -> bool {
        self.dims.iter().filter(|&&d| d != 1).count() <= 1
    }
}

/// What is wrong with a MAT-file. Offsets are in the file, or in the inflated variable for
/// compressed ones.
#[derive(Debug, thiserror::Error)]
pub enum MatError {
    /// Shorter than the 128-byte header, or no `IM`/`MI` endian indicator.
    #[error("not a MATLAB level-5 MAT-file (expected a 128-byte header ending in IM or MI)")]
    NotMat,
    /// A version other than 0x0100 (v7.3 files are HDF5 and not read).
    #[error(
        "unsupported MAT-file version {found:#06x} (expected 0x0100; v7.3 HDF5 files are not read)"
    )]
    Version {
        /// The version word.
        found: u16,
    },
    /// An element runs past the end of its container.
    #[error("element at byte {offset} needs {need} bytes, {have} are left")]
    Truncated {
        /// Where the element starts.
        offset: usize,
        /// Bytes it claims.
        need: u64,
        /// Bytes left.
        have: usize,
    },
    /// A compressed variable inflates past [`MatLimits::max_bytes`].
    #[error("compressed variable at byte {offset} inflates past the limit of {limit} bytes")]
    TooLarge {
        /// Where the element starts.
        offset: usize,
        /// The limit.
        limit: usize,
    },
    /// A compressed variable is not a valid zlib stream.
    #[error("compressed variable at byte {offset}: {problem}")]
    Inflate {
        /// Where the element starts.
        offset: usize,
        /// What zlib reported.
        problem: std::io::Error,
    },
    /// A matrix element is malformed.
    #[error("matrix at byte {offset}: {what}")]
    BadMatrix {
        /// Where the element starts.
        offset: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// A matrix's data does not match its dimensions.
    #[error(
        "variable {name:?}: dimensions {dims:?} need {expected} values, the data holds {found}"
    )]
    Count {
        /// The variable.
        name: String,
        /// Its dimensions.
        dims: Vec<usize>,
        /// Values the dimensions need.
        expected: u64,
        /// Values present.
        found: usize,
    },
}

const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
/// Array classes 6 (double) to 15 (uint64) are numeric.
const NUMERIC_CLASSES: std::ops::RangeInclusive<u32> = 6..=15;
const COMPLEX_FLAG: u32 = 0x0800;

#[derive(Clone, Copy)]
struct Endian {
    big: bool,
}

impl Endian {
    fn u32(self, b: &[u8], at: usize) -> u32 {
        let w = [b[at], b[at + 1], b[at + 2], b[at + 3]];
        if self.big {
            u32::from_be_bytes(w)
        } else {
            u32::from_le_bytes(w)
        }
    }
}

/// One data element: its type, data and the offset of the next.
struct Element<'a> {
    kind: u32,
    data: &'a [u8],
    next: usize,
}

fn element(e: Endian, b: &[u8], at: usize) -> Result<Element<'_>, MatError> {
    let have = b.len().saturating_sub(at);
    if have < 8 {
        return Err(MatError::Truncated {
            offset: at,
            need: 8,
            have,
        });
    }
    let word = e.u32(b, at);
    if word >> 16 != 0 {
        // Small element: count in the upper half, data in the tag's last 4 bytes.
        let size = (word >> 16) as usize;
        if size > 4 {
            return Err(MatError::BadMatrix {
                offset: at,
                what: "small data element claims more than 4 bytes",
            });
        }
        return Ok(Element {
            kind: word & 0xffff,
            data: &b[at + 4..at + 4 + size],
            next: at + 8,
        });
    }
    let size = e.u32(b, at + 4) as usize;
    if size > have - 8 {
        return Err(MatError::Truncated {
            offset: at,
            need: size as u64 + 8,
            have,
        });
    }
    let data = &b[at + 8..at + 8 + size];
    // Compressed elements are not padded; the others are, to a multiple of 8 bytes.
    let padded = if word == MI_COMPRESSED {
        size
    } else {
        size.div_ceil(8) * 8
    };
    Ok(Element {
        kind: word,
        data,
        next: (at + 8).saturating_add(padded).min(b.len()),
    })
}

/// Reads every real numeric matrix of the MAT-file `bytes`, in file order.
///
/// # Errors
///
/// [`MatError`]: not a level-5 file, a truncated or malformed element, a compressed variable that
/// inflates past `limits.max_bytes` or is not zlib, data that does not match its dimensions.
pub fn read_mat(bytes: &[u8], limits: MatLimits) -> Result<Vec<MatVariable>, MatError> {
    if bytes.len() < 128 {
        return Err(MatError::NotMat);
    }
    let e = match &bytes[126..128] {
        b"IM" => Endian { big: false },
        b"MI" => Endian { big: true },
        _ => return Err(MatError::NotMat),
    };
    let v = [bytes[124], bytes[125]];
    let version = if e.big {
        u16::from_be_bytes(v)
    } else {
        u16::from_le_bytes(v)
    };
    if version != 0x0100 {
        return Err(MatError::Version { found: version });
    }
    let mut out = Vec::new();
    let mut at = 128;
    while at < bytes.len() {
        let el = element(e, bytes, at)?;
        match el.kind {
            MI_MATRIX => {
                if let Some(v) = matrix(e, el.data, at)? {
                    out.push(v);
                }
            }
            MI_COMPRESSED => {
                let mut inflated = Vec::new();
                flate2::read::ZlibDecoder::new(el.data)
                    .take(limits.max_bytes as u64 + 1)
                    .read_to_end(&mut inflated)
                    .map_err(|problem| MatError::Inflate {
                        offset: at,
                        problem,
                    })?;
                if inflated.len() > limits.max_bytes {
                    return Err(MatError::TooLarge {
                        offset: at,
                        limit: limits.max_bytes,
                    });
                }
                let inner = element(e, &inflated, 0)?;
                if inner.kind == MI_MATRIX
                    && let Some(v) = matrix(e, inner.data, 0)?
                {
                    out.push(v);
                }
            }
            _ => {}
        }
        at = el.next;
    }
    Ok(out)
}

/// A `miMATRIX` element's contents; `None` for arrays that are not real numeric matrices.
fn matrix(e: Endian, b: &[u8], offset: usize) -> Result<Option<MatVariable>, MatError> {
    let bad = |what| MatError::BadMatrix { offset, what };
    if b.is_empty() {
        // An empty miMATRIX element (MATLAB writes these for empty cells).
        return Ok(None);
    }
    let flags = element(e, b, 0)?;
    if flags.kind != MI_UINT32 || flags.data.len() != 8 {
        return Err(bad("array flags are not 8 bytes of miUINT32"));
    }
    let word = e.u32(flags.data, 0);
    let class = word & 0xff;
    if !NUMERIC_CLASSES.contains(&class) || word & COMPLEX_FLAG != 0 {
        return Ok(None);
    }
    let dims_el = element(e, b, flags.next)?;
    if dims_el.kind != MI_INT32 || dims_el.data.len() % 4 != 0 || dims_el.data.len() < 8 {
        return Err(bad("dimensions are not at least two miINT32"));
    }
    let mut dims = Vec::with_capacity(dims_el.data.len() / 4);
    for at in (0..dims_el.data.len()).step_by(4) {
        let d = e.u32(dims_el.data, at) as i32;
        dims.push(usize::try_from(d).map_err(|_| bad("a dimension is negative"))?);
    }
    let name_el = element(e, b, dims_el.next)?;
    if name_el.kind != MI_INT8 {
        return Err(bad("the name is not miINT8"));
    }
    let name = String::from_utf8_lossy(name_el.data).into_owned();
    let real = element(e, b, name_el.next)?;
    let data = numbers(e, real.kind, real.data).ok_or(bad("the real part has no numeric type"))?;
    let expected = dims
        .iter()
        .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64))
        .unwrap_or(u64::MAX);
    if expected != data.len() as u64 {
        return Err(MatError::Count {
            name,
            dims,
            expected,
            found: data.len(),
        });
    }
    Ok(Some(MatVariable { name, dims, data }))
}

/// The values of a numeric data element as `f64` (its length bounds the allocation).
fn numbers(e: Endian, kind: u32, b: &[u8]) -> Option<Vec<f64>> {
    fn conv<const N: usize>(b: &[u8], f: impl Fn([u8; N]) -> f64) -> Vec<f64> {
        b.chunks_exact(N)
            .map(|c| {
                let mut w = [0u8; N];
                w.copy_from_slice(c);
                f(w)
            })
            .collect()
    }
    let big = e.big;
    macro_rules! num {
        ($t:ty, $n:literal) => {
            conv::<$n>(b, |w| {
                (if big {
                    <$t>::from_be_bytes(w)
                } else {
                    <$t>::from_le_bytes(w)
                }) as f64
            })
        };
    }
    Some(match kind {
        MI_INT8 => num!(i8, 1),
        MI_UINT8 => num!(u8, 1),
        MI_INT16 => num!(i16, 2),
        MI_UINT16 => num!(u16, 2),
        MI_INT32 => num!(i32, 4),
        MI_UINT32 => num!(u32, 4),
        MI_SINGLE => num!(f32, 4),
        MI_DOUBLE => num!(f64, 8),
        MI_INT64 => num!(i64, 8),
        MI_UINT64 => num!(u64, 8),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The values `make_mat.py` writes.
    fn expected(name: &str) -> Vec<f64> {
        match name {
            "vib" => (0..64).map(|i| (f64::from(i) * 0.1).sin()).collect(),
            "cur" => (0..64).map(|i| f64::from(i * 100 - 3000)).collect(),
            "fs" => vec![1000.0],
            "grid" => (0..6).map(f64::from).collect(),
            _ => unreachable!(),
        }
    }

    fn check(bytes: &[u8]) {
        let vars = read_mat(bytes, MatLimits::default()).unwrap();
        let names: Vec<&str> = vars.iter().map(|v| v.name.as_str()).collect();
        // `label` (a char array) and `z` (complex) are skipped.
        assert_eq!(names, ["cur", "fs", "grid", "vib"]);
        for v in &vars {
            let want = expected(&v.name);
            assert_eq!(v.data.len(), want.len(), "{}", v.name);
            // NumPy's sin and Rust's may differ in the last bit.
            for (a, b) in v.data.iter().zip(&want) {
                assert!((a - b).abs() <= 1e-15, "{}: {a} vs {b}", v.name);
            }
        }
        let grid = vars.iter().find(|v| v.name == "grid").unwrap();
        assert_eq!(grid.dims, [2, 3]);
        assert!(!grid.is_vector());
        assert_eq!(vars[0].dims, [64, 1]);
        assert!(vars[0].is_vector());
    }

    #[test]
    fn reads_scipy_savemat_plain_and_compressed() {
        check(include_bytes!("../../tests/data/manifest/signals.mat"));
        check(include_bytes!("../../tests/data/manifest/signals_z.mat"));
    }

    #[test]
    fn refuses_damage_without_allocating_from_counts() {
        let good = include_bytes!("../../tests/data/manifest/signals.mat");
        assert!(matches!(
            read_mat(&good[..100], MatLimits::default()),
            Err(MatError::NotMat)
        ));
        let cut = &good[..good.len() - 20];
        assert!(matches!(
            read_mat(cut, MatLimits::default()),
            Err(MatError::Truncated { .. })
        ));
        // A tag claiming 4 GiB: an error, not an allocation.
        let mut huge = good[..128].to_vec();
        huge.extend_from_slice(&MI_MATRIX.to_le_bytes());
        huge.extend_from_slice(&u32::MAX.to_le_bytes());
        huge.extend_from_slice(&[0; 16]);
        assert!(matches!(
            read_mat(&huge, MatLimits::default()),
            Err(MatError::Truncated { need, .. }) if need == u64::from(u32::MAX) + 8
        ));
        let mut v73 = good[..128].to_vec();
        v73[124..126].copy_from_slice(&0x0200u16.to_le_bytes());
        assert!(matches!(
            read_mat(&v73, MatLimits::default()),
            Err(MatError::Version { found: 0x0200 })
        ));
        // A compressed variable over the inflate limit.
        let z = include_bytes!("../../tests/data/manifest/signals_z.mat");
        assert!(matches!(
            read_mat(z, MatLimits { max_bytes: 64 }),
            Err(MatError::TooLarge { limit: 64, .. })
        ));
    }
}
