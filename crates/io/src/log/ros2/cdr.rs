//! A schema-driven CDR decoder: any ROS 2 message described by a [`Schema`], without compile-time
//! types.
//!
//! The wire format is XCDR1 as ROS 2 (rmw_fastrtps, rmw_cyclonedds, rosbag2, `mcap_ros2`) writes it: a
//! 4-byte encapsulation header (`00 01 00 00` little-endian, `00 00 00 00` big-endian), then the fields
//! in order, each primitive aligned to its own size counted from just after the header (so at most
//! 8), strings as a `u32` length that counts the terminating NUL followed by the bytes, sequences as a
//! `u32` count followed by the elements, fixed arrays as the elements alone. Plain XCDR2
//! (`00 06` / `00 07`, final types only) aligns to at most 4 and is read too. A `wstring` is read as a
//! `u32` count of 4-byte characters (Fast-CDR 1.x); its text is not kept.
//!
//! The `cdr` and `cdr-encoding` crates decode through serde into types known at compile time, so they
//! do not fit a decoder driven by a schema read from the file; this one is ours.
//!
//! Bounds: every count (sequence, fixed array, string) is checked against the bytes left before the
//! elements are visited (each element of a type takes at least [`Schema::min_size`] bytes), so a
//! hostile count fails at once; nothing is allocated per count, and the outputs grow by at most one
//! value per byte of the message. Nesting is bounded by the schema parser's
//! [`MAX_NESTING`](super::msg::MAX_NESTING).
//!
//! ```
//! use robodiag_io::log::ros2::{cdr::{decode_cdr, Decoded}, msg::parse_ros2msg};
//! let schema = parse_ros2msg("demo/msg/Pair", "uint8 a\nfloat64[] b\n").unwrap();
//! // header; a = 7, 3 bytes padding, the count 1 at offset 4, b[0] = 0.5 at offset 8 (offsets
//! // counted after the header)
//! let mut msg = vec![0, 1, 0, 0, 7, 0, 0, 0, 1, 0, 0, 0];
//! msg.extend_from_slice(&0.5f64.to_le_bytes());
//! let mut out = Decoded::default();
//! decode_cdr(&schema, &msg, &mut out).unwrap();
//! assert_eq!(out.values, [7.0, 0.5]);
//! assert_eq!(out.shape, [1]);
//! assert!(decode_cdr(&schema, &msg[..19], &mut out).is_err());
//! ```

use super::msg::{Arity, FieldType, MessageType, Primitive, Schema};

/// The result of decoding one message, reused between messages (cleared by each decode).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Decoded {
    /// Every numeric (and bool, as 0/1) value in wire order, as `f64` (64-bit integers beyond 2^53
    /// are rounded).
    pub values: Vec<f64>,
    /// The count of every sequence in wire order: two messages with the same shape have the same
    /// values at the same places.
    pub shape: Vec<u32>,
    /// For each field of the root type: the range of `values` it produced.
    pub top: Vec<(usize, usize)>,
}

/// What is wrong with a CDR message. `type_name` and `field` name the field being read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrDecodeError {
    /// Shorter than the 4-byte encapsulation header.
    #[error("CDR message of {len} bytes has no 4-byte encapsulation header")]
    NoHeader {
        /// Message length.
        len: usize,
    },
    /// The encapsulation kind is not plain CDR / XCDR2.
    #[error(
        "unsupported CDR encapsulation {found:#06x} (expected 0x0000, 0x0001, 0x0006 or 0x0007)"
    )]
    Encapsulation {
        /// The encapsulation identifier.
        found: u16,
    },
    /// The message ends early.
    #[error(
        "CDR message truncated: {type_name}.{field} needs {needed} bytes at offset {offset}, the message has {len}"
    )]
    Truncated {
        /// The type holding the field.
        type_name: String,
        /// The field.
        field: String,
        /// Offset (after the encapsulation header).
        offset: usize,
        /// Bytes needed.
        needed: usize,
        /// Message length after the header.
        len: usize,
    },
    /// A count needs more bytes than are left.
    #[error(
        "CDR count {count} of {type_name}.{field} at offset {offset} needs at least {needed} bytes, {remaining} are left"
    )]
    CountTooLarge {
        /// The type holding the field.
        type_name: String,
        /// The field.
        field: String,
        /// Offset of the count (after the header).
        offset: usize,
        /// The count.
        count: u32,
        /// Smallest number of bytes the elements take.
        needed: u64,
        /// Bytes left.
        remaining: usize,
    },
    /// A bounded sequence or string is longer than its bound.
    #[error("CDR count {count} of {type_name}.{field} is over its bound {bound}")]
    OverBound {
        /// The type holding the field.
        type_name: String,
        /// The field.
        field: String,
        /// The count.
        count: u32,
        /// The bound.
        bound: u32,
    },
}

struct Reader<'a> {
    body: &'a [u8],
    pos: usize,
    little: bool,
    max_align: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(
        &mut self,
        t: &MessageType,
        f: &str,
    ) -> Result<[u8; N], CdrDecodeError> {
        let a = N.min(self.max_align);
        let start = self.pos.div_ceil(a) * a;
        let end = start.checked_add(N);
        match end.and_then(|e| self.body.get(start..e)) {
            Some(b) => {
                self.pos = start + N;
                let mut out = [0u8; N];
                out.copy_from_slice(b);
                if self.little != cfg!(target_endian = "little") {
                    out.reverse();
                }
                Ok(out)
            }
            None => Err(CdrDecodeError::Truncated {
                type_name: t.name.clone(),
                field: f.to_owned(),
                offset: start,
                needed: N,
                len: self.body.len(),
            }),
        }
    }

    fn count(&mut self, t: &MessageType, f: &str, elem_min: usize) -> Result<u32, CdrDecodeError> {
        let at = self.pos.div_ceil(4) * 4;
        let n = u32::from_ne_bytes(self.take::<4>(t, f)?);
        self.check_room(t, f, at, n, elem_min)?;
        Ok(n)
    }

    fn check_room(
        &self,
        t: &MessageType,
        f: &str,
        at: usize,
        n: u32,
        elem_min: usize,
    ) -> Result<(), CdrDecodeError> {
        let needed = u64::from(n) * elem_min as u64;
        let remaining = self.body.len().saturating_sub(self.pos);
        if needed > remaining as u64 {
            return Err(CdrDecodeError::CountTooLarge {
                type_name: t.name.clone(),
                field: f.to_owned(),
                offset: at,
                count: n,
                needed,
                remaining,
            });
        }
        Ok(())
    }

    fn skip(&mut self, n: usize) {
        self.pos += n;
    }
}

/// Names of the values [`decode_cdr_named`] produces.
struct Namer<'n> {
    path: String,
    out: &'n mut Vec<String>,
}

/// Decodes `data` (one whole CDR message with its encapsulation header) as the root type of
/// `schema` into `out`.
///
/// # Errors
///
/// [`CdrDecodeError`]: no header, an unknown encapsulation, truncation, a count larger than the
/// bytes left or over its bound.
pub fn decode_cdr(schema: &Schema, data: &[u8], out: &mut Decoded) -> Result<(), CdrDecodeError> {
    decode_inner(schema, data, out, None)
}

/// [`decode_cdr`], also naming every value by its field path into `names` (cleared first):
/// `linear_acceleration.z`, `data[3]`, `a[2].b`. Allocates one string a value.
///
/// # Errors
///
/// As [`decode_cdr`].
pub fn decode_cdr_named(
    schema: &Schema,
    data: &[u8],
    out: &mut Decoded,
    names: &mut Vec<String>,
) -> Result<(), CdrDecodeError> {
    names.clear();
    let mut namer = Namer {
        path: String::new(),
        out: names,
    };
    decode_inner(schema, data, out, Some(&mut namer))
}

fn decode_inner(
    schema: &Schema,
    data: &[u8],
    out: &mut Decoded,
    mut names: Option<&mut Namer<'_>>,
) -> Result<(), CdrDecodeError> {
    out.values.clear();
    out.shape.clear();
    out.top.clear();
    if data.len() < 4 {
        return Err(CdrDecodeError::NoHeader { len: data.len() });
    }
    let kind = u16::from_be_bytes([data[0], data[1]]);
    let (little, max_align) = match kind {
        0x0000 => (false, 8),
        0x0001 => (true, 8),
        0x0006 => (false, 4),
        0x0007 => (true, 4),
        found => return Err(CdrDecodeError::Encapsulation { found }),
    };
    let mut r = Reader {
        body: &data[4..],
        pos: 0,
        little,
        max_align,
    };
    let root = schema.root();
    for f in &root.fields {
        let start = out.values.len();
        field(schema, root, f, &mut r, out, names.as_deref_mut())?;
        out.top.push((start, out.values.len()));
    }
    Ok(())
}

fn message(
    schema: &Schema,
    t: usize,
    r: &mut Reader<'_>,
    out: &mut Decoded,
    mut names: Option<&mut Namer<'_>>,
) -> Result<(), CdrDecodeError> {
    let ty = &schema.types[t];
    for f in &ty.fields {
        field(schema, ty, f, r, out, names.as_deref_mut())?;
    }
    Ok(())
}

fn field(
    schema: &Schema,
    ty: &MessageType,
    f: &super::msg::Field,
    r: &mut Reader<'_>,
    out: &mut Decoded,
    mut names: Option<&mut Namer<'_>>,
) -> Result<(), CdrDecodeError> {
    let elem_min = match f.ty {
        FieldType::Primitive(p) => p.size(),
        FieldType::Message(i) => schema.min_size[i],
    };
    let (n, many) = match f.arity {
        Arity::Single => (1, false),
        Arity::Fixed(n) => {
            r.check_room(ty, &f.name, r.pos, n, elem_min)?;
            (n, true)
        }
        Arity::Bounded(bound) => {
            let n = r.count(ty, &f.name, elem_min)?;
            if n > bound {
                return Err(CdrDecodeError::OverBound {
                    type_name: ty.name.clone(),
                    field: f.name.clone(),
                    count: n,
                    bound,
                });
            }
            out.shape.push(n);
            (n, true)
        }
        Arity::Unbounded => {
            let n = r.count(ty, &f.name, elem_min)?;
            out.shape.push(n);
            (n, true)
        }
    };
    let base_len = names.as_ref().map_or(0, |nm| nm.path.len());
    if let Some(nm) = names.as_deref_mut()
        && !f.name.is_empty()
    {
        if !nm.path.is_empty() {
            nm.path.push('.');
        }
        nm.path.push_str(&f.name);
    }
    let field_len = names.as_ref().map_or(0, |nm| nm.path.len());
    for i in 0..n {
        if many && let Some(nm) = names.as_deref_mut() {
            nm.path.truncate(field_len);
            use std::fmt::Write;
            let _ = write!(nm.path, "[{i}]");
        }
        match f.ty {
            FieldType::Message(t) => message(schema, t, r, out, names.as_deref_mut())?,
            FieldType::Primitive(p) => {
                if let Some(v) = primitive(p, ty, f, r)? {
                    if f.name.is_empty() {
                        // The placeholder byte of an empty message: not a value.
                        continue;
                    }
                    out.values.push(v);
                    if let Some(nm) = names.as_deref_mut() {
                        nm.out.push(nm.path.clone());
                    }
                }
            }
        }
    }
    if let Some(nm) = names {
        nm.path.truncate(base_len);
    }
    Ok(())
}

/// Reads one primitive; `None` for strings (skipped).
fn primitive(
    p: Primitive,
    ty: &MessageType,
    f: &super::msg::Field,
    r: &mut Reader<'_>,
) -> Result<Option<f64>, CdrDecodeError> {
    let name = f.name.as_str();
    Ok(Some(match p {
        Primitive::Bool | Primitive::Byte | Primitive::Char | Primitive::U8 => {
            f64::from(r.take::<1>(ty, name)?[0])
        }
        Primitive::I8 => f64::from(r.take::<1>(ty, name)?[0] as i8),
        Primitive::I16 => f64::from(i16::from_ne_bytes(r.take(ty, name)?)),
        Primitive::U16 => f64::from(u16::from_ne_bytes(r.take(ty, name)?)),
        Primitive::I32 => f64::from(i32::from_ne_bytes(r.take(ty, name)?)),
        Primitive::U32 => f64::from(u32::from_ne_bytes(r.take(ty, name)?)),
        Primitive::I64 => i64::from_ne_bytes(r.take(ty, name)?) as f64,
        Primitive::U64 => u64::from_ne_bytes(r.take(ty, name)?) as f64,
        Primitive::F32 => f64::from(f32::from_ne_bytes(r.take(ty, name)?)),
        Primitive::F64 => f64::from_ne_bytes(r.take(ty, name)?),
        Primitive::String | Primitive::WString => {
            let unit = if p == Primitive::String { 1 } else { 4 };
            let n = r.count(ty, name, unit)?;
            if let Some(bound) = f.string_bound {
                // The length counts the NUL of a `string`.
                let chars = if p == Primitive::String {
                    n.saturating_sub(1)
                } else {
                    n
                };
                if chars > bound {
                    return Err(CdrDecodeError::OverBound {
                        type_name: ty.name.clone(),
                        field: f.name.clone(),
                        count: chars,
                        bound,
                    });
                }
            }
            r.skip(n as usize * unit);
            return Ok(None);
        }
    }))
}
