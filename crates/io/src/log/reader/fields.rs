//! The length prefixes inside one MCAP record, checked against the record's own length before the
//! `mcap` crate parses it.
//!
//! `mcap::parse_record` (through `binrw`) reserves a string's or byte array's length prefix before it
//! reads the bytes: a 20-byte Header record whose profile claims 3.4 GB made the reader allocate
//! 3.4 GB (found by `cargo fuzz run log`; an abort where overcommit is off). A field can never be
//! longer than what is left of its record, so every prefix is checked here first.
//!
//! The layouts are those of the MCAP specification (<https://mcap.dev/spec>, "Records"): strings and
//! byte arrays prefixed by a `u32` length (the chunk's records and an attachment's data by a `u64`),
//! maps and arrays by a `u32` length in bytes.

use mcap::records::op;

/// A length prefix longer than the rest of its record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct FieldTooLong {
    /// The field's name in the specification.
    pub field: &'static str,
    /// The length it claims.
    pub len: u64,
    /// Bytes left in the record after the prefix.
    pub available: u64,
}

#[derive(Clone, Copy)]
enum F {
    U8,
    U16,
    U32,
    U64,
    /// A `u32`-prefixed string or byte array.
    Str(&'static str),
    /// A `u64`-prefixed byte array.
    Bytes64(&'static str),
    /// A `u32` byte length, then entries of `string → string`.
    StrMap(&'static str),
    /// A `u32` byte length, then fixed-size entries.
    FixedMap(&'static str),
    /// The rest of the record.
    Rest,
}

fn layout(opcode: u8) -> &'static [F] {
    use F::*;
    match opcode {
        op::HEADER => &[Str("profile"), Str("library")],
        op::SCHEMA => &[U16, Str("name"), Str("encoding"), Str("data")],
        op::CHANNEL => &[
            U16,
            U16,
            Str("topic"),
            Str("message_encoding"),
            StrMap("metadata"),
        ],
        op::CHUNK => &[U64, U64, U64, U32, Str("compression"), Bytes64("records")],
        op::MESSAGE_INDEX => &[U16, FixedMap("records")],
        op::CHUNK_INDEX => &[
            U64,
            U64,
            U64,
            U64,
            FixedMap("message_index_offsets"),
            U64,
            Str("compression"),
            U64,
            U64,
        ],
        op::ATTACHMENT => &[
            U64,
            U64,
            Str("name"),
            Str("media_type"),
            Bytes64("data"),
            U32,
        ],
        op::ATTACHMENT_INDEX => &[U64, U64, U64, U64, U64, Str("name"), Str("media_type")],
        op::STATISTICS => &[
            U64,
            U16,
            U32,
            U32,
            U32,
            U32,
            U64,
            U64,
            FixedMap("channel_message_counts"),
        ],
        op::METADATA => &[Str("name"), StrMap("metadata")],
        op::METADATA_INDEX => &[U64, U64, Str("name")],
        op::SUMMARY_OFFSET => &[U8, U64, U64],
        // Message, Footer, DataEnd: fixed fields and the rest; unknown opcodes are not parsed.
        _ => &[Rest],
    }
}

/// A cursor over a record's bytes. A fixed field cut short ends the walk (`None`): the `mcap` crate
/// reports that itself, without a large allocation.
struct Cursor<'a>(&'a [u8]);

impl Cursor<'_> {
    fn skip(&mut self, n: usize) -> Option<()> {
        self.0 = self.0.get(n..)?;
        Some(())
    }

    fn len_prefix(&mut self, width: usize) -> Option<u64> {
        let (head, rest) = self.0.split_at_checked(width)?;
        self.0 = rest;
        let mut b = [0u8; 8];
        b[..width].copy_from_slice(head);
        Some(u64::from_le_bytes(b))
    }

    /// A prefixed field: its length checked against the rest, then skipped.
    fn prefixed(
        &mut self,
        width: usize,
        field: &'static str,
    ) -> Option<Result<&[u8], FieldTooLong>> {
        let len = self.len_prefix(width)?;
        let available = self.0.len() as u64;
        if len > available {
            return Some(Err(FieldTooLong {
                field,
                len,
                available,
            }));
        }
        let (field_bytes, rest) = self.0.split_at(len as usize);
        self.0 = rest;
        Some(Ok(field_bytes))
    }
}

/// Checks every length prefix of a record of `opcode` against the bytes left in `data`.
pub(super) fn check(opcode: u8, data: &[u8]) -> Result<(), FieldTooLong> {
    let mut c = Cursor(data);
    for f in layout(opcode) {
        let step = match *f {
            F::U8 => c.skip(1).map(Ok),
            F::U16 => c.skip(2).map(Ok),
            F::U32 => c.skip(4).map(Ok),
            F::U64 => c.skip(8).map(Ok),
            F::Str(name) => c.prefixed(4, name).map(|r| r.map(drop)),
            F::Bytes64(name) => c.prefixed(8, name).map(|r| r.map(drop)),
            F::FixedMap(name) => c.prefixed(4, name).map(|r| r.map(drop)),
            F::StrMap(name) => c.prefixed(4, name).map(|r| {
                let mut m = Cursor(r?);
                // Each key and value is a prefixed string inside the map's bytes.
                while !m.0.is_empty() {
                    match m.prefixed(4, name) {
                        Some(Ok(_)) => {}
                        Some(Err(e)) => return Err(e),
                        None => break,
                    }
                }
                Ok(())
            }),
            F::Rest => return Ok(()),
        };
        match step {
            Some(Ok(())) => {}
            Some(Err(e)) => return Err(e),
            None => return Ok(()),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn string(s: &[u8]) -> Vec<u8> {
        let mut v = (s.len() as u32).to_le_bytes().to_vec();
        v.extend_from_slice(s);
        v
    }

    #[test]
    fn well_formed_records_pass() {
        let mut header = string(b"ros2");
        header.extend(string(b"robodiag"));
        assert_eq!(check(op::HEADER, &header), Ok(()));
        let mut channel = vec![1, 0, 2, 0];
        channel.extend(string(b"/imu"));
        channel.extend(string(b"cdr"));
        let mut map = string(b"k");
        map.extend(string(b"v"));
        channel.extend(string(&map));
        assert_eq!(check(op::CHANNEL, &channel), Ok(()));
        // A fixed field cut short is left to the mcap crate.
        assert_eq!(check(op::SUMMARY_OFFSET, &[1, 2]), Ok(()));
        assert_eq!(check(op::MESSAGE, &[0xff; 3]), Ok(()));
    }

    #[test]
    fn a_prefix_longer_than_the_record_is_refused_naming_the_field() {
        // The fuzzer's Header: a profile of 0xCFCFCF0E bytes in a 20-byte record.
        let mut header = 0xCFCF_CF0E_u32.to_le_bytes().to_vec();
        header.extend_from_slice(&[0xcf; 16]);
        assert_eq!(
            check(op::HEADER, &header),
            Err(FieldTooLong {
                field: "profile",
                len: 0xCFCF_CF0E,
                available: 16
            })
        );
        // A metadata value inside a map that is itself within the record.
        let mut map = string(b"k");
        map.extend_from_slice(&100u32.to_le_bytes());
        map.extend_from_slice(b"v");
        let mut metadata = string(b"robodiag.label");
        metadata.extend(string(&map));
        let e = check(op::METADATA, &metadata).unwrap_err();
        assert_eq!((e.field, e.len, e.available), ("metadata", 100, 1));
        // An attachment's u64 data length.
        let mut att = vec![0u8; 16];
        att.extend(string(b"a"));
        att.extend(string(b"b"));
        att.extend_from_slice(&u64::MAX.to_le_bytes());
        att.extend_from_slice(&[0; 4]);
        assert_eq!(check(op::ATTACHMENT, &att).unwrap_err().field, "data");
    }
}
