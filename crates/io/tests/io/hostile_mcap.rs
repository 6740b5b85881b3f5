//! Hostile MCAP files: decompression bombs (a zstd or lz4 chunk that inflates far past the record
//! length limit, or past the size its header claims) and the fuzzer's finds (`fuzz/regressions/log/`),
//! each refused or read in bounded memory. The bombs are generated here, not committed.

use std::io::Write as _;

use robodiag_io::log::{LogError, LogReader, LogReaderOptions};

use crate::peak_alloc::peak_during;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
    out.push(opcode);
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(body);
}

fn string(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// A message record's bytes (opcode, length, body) whose body is `len` bytes long in total: channel
/// 1 (never defined: an orphan), then `len - 22` data bytes, all zero.
fn message_head(len: u64) -> Vec<u8> {
    let mut m = vec![0x05];
    m.extend_from_slice(&len.to_le_bytes());
    m.extend_from_slice(&1u16.to_le_bytes()); // channel id
    m.extend_from_slice(&0u32.to_le_bytes()); // sequence
    m.extend_from_slice(&0u64.to_le_bytes()); // log time
    m.extend_from_slice(&0u64.to_le_bytes()); // publish time
    m
}

/// An MCAP file (layout of <https://mcap.dev/spec>) of a Header, one Chunk with these compressed
/// records claiming `uncompressed_size`, a DataEnd and a Footer; every CRC 0 (not checked).
fn file_with_chunk(compression: &str, uncompressed_size: u64, compressed: &[u8]) -> Vec<u8> {
    let mut f = MAGIC.to_vec();
    let mut header = Vec::new();
    string(&mut header, "");
    string(&mut header, "bomb");
    record(&mut f, 0x01, &header);
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message start time
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message end time
    chunk.extend_from_slice(&uncompressed_size.to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes()); // uncompressed crc: not checked
    string(&mut chunk, compression);
    chunk.extend_from_slice(&(compressed.len() as u64).to_le_bytes());
    chunk.extend_from_slice(compressed);
    record(&mut f, 0x06, &chunk);
    record(&mut f, 0x0F, &0u32.to_le_bytes());
    let mut footer = Vec::new();
    footer.extend_from_slice(&0u64.to_le_bytes());
    footer.extend_from_slice(&0u64.to_le_bytes());
    footer.extend_from_slice(&0u32.to_le_bytes());
    record(&mut f, 0x02, &footer);
    f.extend_from_slice(MAGIC);
    f
}

/// `head` then `zeros` zero bytes, compressed, streaming (never `zeros` bytes in memory).
fn compress(compression: &str, head: &[u8], zeros: u64) -> Vec<u8> {
    fn feed(w: &mut impl std::io::Write, head: &[u8], zeros: u64) {
        w.write_all(head).unwrap();
        let block = vec![0u8; 1 << 20];
        let mut left = zeros;
        while left > 0 {
            let n = left.min(block.len() as u64) as usize;
            w.write_all(&block[..n]).unwrap();
            left -= n as u64;
        }
    }
    match compression {
        "zstd" => {
            let mut e = zstd::Encoder::new(Vec::new(), 3).unwrap();
            feed(&mut e, head, zeros);
            e.finish().unwrap()
        }
        "lz4" => {
            let mut e = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
            feed(&mut e, head, zeros);
            let (out, r) = e.finish();
            r.unwrap();
            out
        }
        other => panic!("{other}"),
    }
}

/// The largest live heap the reader may hold for these few-kilobyte files (its buffers, a chunk's
/// compressed input), far below what any of them inflates to.
const BOUND: usize = 4 << 20;

#[test]
fn a_chunk_inflating_to_one_record_far_over_the_limit_is_refused_before_the_allocation() {
    // zstd: a 1 GiB message of zeros (compressed to a few kB) under the default 64 MiB limit.
    // lz4 (whose ratio is about 250:1): a 64 MiB message under a 1 MiB limit.
    for (compression, len, limit) in [
        (
            "zstd",
            1u64 << 30,
            LogReaderOptions::default().record_length_limit,
        ),
        ("lz4", 64 << 20, 1 << 20),
    ] {
        let head = message_head(len);
        let compressed = compress(compression, &head, len - 22);
        let bytes = file_with_chunk(compression, 9 + len, &compressed);
        assert!(
            bytes.len() < 1 << 20,
            "{compression}: the bomb is {} bytes",
            bytes.len()
        );
        let options = LogReaderOptions {
            record_length_limit: limit,
            ..LogReaderOptions::default()
        };
        let (result, peak) =
            peak_during(|| LogReader::from_bytes_with_options(&bytes, "bomb.mcap", options));
        let err = result.unwrap_err();
        eprintln!(
            "{compression}: {} B file, peak {peak} B: {err}",
            bytes.len()
        );
        match &err {
            LogError::RecordTooLarge {
                len: l,
                limit: lim,
                what,
                ..
            } => {
                assert_eq!((*l, *lim), (len, limit), "{compression}");
                assert_eq!(*what, "a record in the chunk", "{compression}");
            }
            other => panic!("{compression}: {other}"),
        }
        assert!(peak < BOUND, "{compression}: peak {peak} B");
    }
}

#[test]
fn a_chunk_that_inflates_past_its_claimed_size_is_cut_at_the_claim() {
    // The header claims 1 KiB; the compressed stream holds a 1 KiB orphan message, then 1 GiB (zstd)
    // or 64 MiB (lz4) of zeros. The reader decompresses only what the header claims: the rest is
    // never inflated (bounded memory, and the log has no sensor).
    for (compression, zeros) in [("zstd", 1u64 << 30), ("lz4", 64 << 20)] {
        let claim = 1024u64;
        let mut head = message_head(claim - 9);
        head.resize(claim as usize, 0);
        let compressed = compress(compression, &head, zeros);
        let bytes = file_with_chunk(compression, claim, &compressed);
        let (result, peak) = peak_during(|| LogReader::from_bytes(&bytes, "bomb.mcap"));
        eprintln!(
            "{compression}: {} B file, peak {peak} B: {:?}",
            bytes.len(),
            result.as_ref().map(LogReader::message_count)
        );
        assert!(peak < BOUND, "{compression}: peak {peak} B");
        match result {
            Ok(r) => {
                assert!(r.sensors().is_empty(), "{compression}");
                assert!(
                    r.message_count() <= 1,
                    "{compression}: {}",
                    r.message_count()
                );
            }
            Err(e) => assert!(e.to_string().starts_with("bomb.mcap: "), "{e}"),
        }
    }
}

#[test]
fn a_chunk_claiming_more_than_it_holds_is_an_error() {
    // The header claims 1 GiB; the stream holds one 1 KiB record.
    let mut head = message_head(1024 - 9);
    head.resize(1024, 0);
    let compressed = compress("zstd", &head, 0);
    let bytes = file_with_chunk("zstd", 1 << 30, &compressed);
    let (result, peak) = peak_during(|| LogReader::from_bytes(&bytes, "short.mcap"));
    let err = result.unwrap_err();
    assert!(matches!(err, LogError::Mcap { .. }), "{err}");
    assert!(peak < BOUND, "peak {peak} B");
}

#[test]
fn a_chunk_of_many_records_under_the_limit_streams_in_bounded_memory() {
    // 64 records of 1 MiB under a 1 MiB + 64 limit: 64 MiB decompressed from a few kB, read record by
    // record (the memory stays near one record, never near the chunk).
    let rec = 1u64 << 20;
    let mut plain = Vec::new();
    for _ in 0..64 {
        plain.extend(message_head(rec));
        plain.resize(plain.len() + (rec - 22) as usize, 0);
    }
    let mut e = zstd::Encoder::new(Vec::new(), 3).unwrap();
    e.write_all(&plain).unwrap();
    let compressed = e.finish().unwrap();
    let total = plain.len() as u64;
    drop(plain);
    let bytes = file_with_chunk("zstd", total, &compressed);
    let options = LogReaderOptions {
        record_length_limit: (rec + 64) as usize,
        ..LogReaderOptions::default()
    };
    let (result, peak) =
        peak_during(|| LogReader::from_bytes_with_options(&bytes, "many.mcap", options));
    eprintln!("{} B file, {total} B inflated, peak {peak} B", bytes.len());
    let r = result.unwrap();
    assert_eq!(r.message_count(), 64);
    assert!(r.sensors().is_empty());
    assert!(peak < 4 * rec as usize, "peak {peak} B");
}

#[test]
fn a_string_length_prefix_past_its_record_is_refused_before_the_allocation() {
    // Found by `cargo fuzz run log`: a Header whose `library` claims 3.4 GB in a 22-byte record made
    // the mcap crate reserve 3.4 GB before reading it.
    let path = robodiag_testkit_root()
        .join("fuzz/regressions/log/header-string-length-allocates-3gb.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let (result, peak) = peak_during(|| LogReader::from_bytes(&bytes, "fuzz.mcap"));
    let err = result.unwrap_err();
    match &err {
        LogError::BadRecordField {
            field, len, opcode, ..
        } => {
            assert_eq!((*field, *len, *opcode), ("library", 3_486_502_670, 0x01));
        }
        other => panic!("{other}"),
    }
    assert!(
        err.to_string()
            .contains("has a `library` of 3486502670 bytes, but only 14 bytes are left in it"),
        "{err}"
    );
    assert!(peak < 1 << 20, "peak {peak} B");
}

fn robodiag_testkit_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn a_map_entry_read_past_the_maps_length_is_refused_before_the_allocation() {
    // Found by `cargo fuzz run log` (after the first fix): a ROS 2 bag's Channel whose metadata map
    // says 1 byte; the mcap crate reads its first key past that, and the key claims 3.9 GB.
    let path = robodiag_testkit_root()
        .join("fuzz/regressions/log/channel-metadata-key-past-the-map-allocates-3gb.mcap");
    let bytes = std::fs::read(&path).unwrap();
    let (result, peak) = peak_during(|| LogReader::from_bytes(&bytes, "fuzz.mcap"));
    let err = result.unwrap_err();
    match &err {
        LogError::BadRecordField {
            field, len, opcode, ..
        } => assert_eq!((*field, *len, *opcode), ("metadata", 3_894_411_264, 0x04)),
        other => panic!("{other}"),
    }
    assert!(peak < 1 << 20, "peak {peak} B");
}
