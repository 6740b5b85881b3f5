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
//! maps and arrays by a `u32` length in bytes. A map is walked as the `mcap` crate 0.26 reads it
//! (`records.rs`, `parse_string_map`, `parse_int_map`): entries are read from the record while fewer
//! than the map's length in bytes have been consumed, so an entry may run past the map's stated end
//! (a second fuzz find: a Channel whose metadata map is 1 byte long and whose first key, read past
//! it, claims 3.9 GB).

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
    /// A `u32` byte length, then entries of this many bytes (no length prefix inside).
    FixedMap(usize),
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
        op::MESSAGE_INDEX => &[U16, FixedMap(16)],
        op::CHUNK_INDEX => &[
            U64,
            U64,
            U64,
            U64,
            FixedMap(10),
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
        op::STATISTICS => &[U64, U16, U32, U32, U32, U32, U64, U64, FixedMap(10)],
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
            F::FixedMap(entry) => c.map_entries(|c| c.skip(entry).map(Ok)),
            F::StrMap(name) => c.map_entries(|c| {
                // A key, then a value, each a prefixed string read from the record.
                match c.prefixed(4, name)? {
                    Ok(_) => c.prefixed(4, name).map(|r| r.map(drop)),
                    Err(e) => Some(Err(e)),
                }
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

impl Cursor<'_> {
    /// A map: its `u32` length in bytes, then `entry` while fewer bytes than that were consumed
    /// (entries are read from the record, as the `mcap` crate does, not from the map's bytes only).
    fn map_entries(
        &mut self,
        mut entry: impl FnMut(&mut Self) -> Option<Result<(), FieldTooLong>>,
    ) -> Option<Result<(), FieldTooLong>> {
        let len = self.len_prefix(4)?;
        let start = self.0.len() as u64;
        while start - (self.0.len() as u64) < len {
            match entry(self)? {
                Ok(()) => {}
                Err(e) => return Some(Err(e)),
            }
        }
        Some(Ok(()))
    }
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

    #[test]
    fn a_map_entry_read_past_the_maps_stated_length_is_checked_too() {
        // The second fuzz find: a Channel whose metadata map says 1 byte, then a key (read by the
        // mcap crate past the map's end) claiming 0xE820_0000 bytes.
        let mut channel = vec![1, 0, 1, 0];
        channel.extend(string(b"/t"));
        channel.extend(string(b"cdr"));
        channel.extend_from_slice(&1u32.to_le_bytes());
        channel.extend_from_slice(&0xE820_0000_u32.to_le_bytes());
        channel.extend_from_slice(b"offered_qos_profiles");
        let e = check(op::CHANNEL, &channel).unwrap_err();
        assert_eq!((e.field, e.len, e.available), ("metadata", 0xE820_0000, 20));
        // Entries of a fixed-size map: a Statistics record whose counts map runs short is left to
        // the mcap crate (no prefix inside to allocate from).
        let mut stats = vec![0u8; 8 + 2 + 4 * 4 + 8 + 8];
        stats.extend_from_slice(&30u32.to_le_bytes());
        stats.extend_from_slice(&[0; 12]);
        assert_eq!(check(op::STATISTICS, &stats), Ok(()));
    }
}
