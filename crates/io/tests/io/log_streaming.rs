//! The streaming reader: blocks in log-time order whatever the file order, within the held-bytes limit
//! and in bounded memory (measured with a peak-tracking allocator); the record length limit.

use std::path::Path;

use robodiag_io::log::sample_msg::decode_sample_message;
use robodiag_io::log::{
    Imu, LogBlock, LogCompression, LogError, LogReader, LogReaderOptions, LogWriter,
    LogWriterOptions, RecordingLabel, RecordingPart,
};

use crate::peak_alloc::peak_during;

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn block(sensor: usize, index: u64, t_first_ns: u64, frames: usize) -> LogBlock {
    LogBlock {
        sensor: format!("s{sensor}"),
        channels: vec!["x".into()],
        sample_rate_hz: 1000.0,
        t_first_ns,
        sequence: index,
        samples: (0..frames)
            .map(|k| (sensor * 1_000_000 + index as usize * 1000 + k) as f32)
            .collect(),
    }
}

fn write(path: &Path, chunk_size: u64, blocks: &[LogBlock]) {
    let mut w = LogWriter::create(
        path,
        LogWriterOptions {
            compression: LogCompression::Zstd,
            chunk_size,
        },
    )
    .unwrap();
    for b in blocks {
        w.write_block(b).unwrap();
    }
    w.finish().unwrap();
}

/// The order of the reader before streaming: every block of the file, stably sorted by log time.
fn reference(bytes: &[u8]) -> Vec<LogBlock> {
    let mut all: Vec<(u64, LogBlock)> = mcap::MessageStream::new(bytes)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.log_time, decode_sample_message(&m.data).unwrap())
        })
        .collect();
    all.sort_by_key(|(t, _)| *t);
    all.into_iter().map(|(_, b)| b).collect()
}

fn options(max_held_bytes: usize, segment_bytes: usize) -> LogReaderOptions {
    LogReaderOptions {
        max_held_bytes,
        segment_bytes,
        ..LogReaderOptions::default()
    }
}

/// Limits from one block per pass and one record per segment to everything held in one segment.
const LIMITS: [(usize, usize); 5] = [
    (1, 0),
    (3000, 700),
    (20_000, 4096),
    (usize::MAX, usize::MAX),
    (16 << 20, 1 << 20),
];

#[test]
fn blocks_come_in_log_time_order_whatever_the_file_order() {
    let dir = tempfile::tempdir().unwrap();
    for seed in 1..=12u64 {
        let mut rng = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let n_sensors = 1 + rng.below(4) as usize;
        let mut blocks = Vec::new();
        for s in 0..n_sensors {
            let start = rng.below(3) * 100_000_000;
            for i in 0..(5 + rng.below(20)) {
                // Equal times across sensors happen (ties keep file order).
                blocks.push(block(
                    s,
                    i,
                    start + i * 100_000_000,
                    20 + rng.below(60) as usize,
                ));
            }
        }
        let pattern = seed % 3;
        match pattern {
            // Sensor after sensor, as the CWRU importer writes.
            0 => {}
            // Interleaved in time order: the file is in order.
            1 => blocks.sort_by_key(|b| b.t_first_ns),
            // Shuffled: not even one sensor is in order.
            _ => {
                for i in (1..blocks.len()).rev() {
                    blocks.swap(i, rng.below(i as u64 + 1) as usize);
                }
            }
        }
        let path = dir.path().join(format!("order-{seed}.mcap"));
        write(&path, 300 + rng.below(2000), &blocks);
        let bytes = std::fs::read(&path).unwrap();
        let expected = reference(&bytes);
        for (max_held, seg) in LIMITS {
            let r =
                LogReader::from_bytes_with_options(&bytes, "order.mcap", options(max_held, seg))
                    .unwrap();
            if pattern == 1 {
                assert!(r.is_in_file_order(), "seed {seed}");
            }
            assert_eq!(r.block_count(), expected.len() as u64);
            let mut it = r.blocks();
            let got: Vec<LogBlock> = it.by_ref().collect::<Result<_, _>>().unwrap();
            assert!(
                got == expected,
                "seed {seed} pattern {pattern} limits {max_held}/{seg}: order differs"
            );
            if r.is_in_file_order() {
                assert_eq!(it.peak_held_blocks(), 1);
            } else {
                let biggest = got.iter().map(|b| 200 + 4 * b.samples.len()).max().unwrap();
                assert!(
                    it.peak_held_bytes() <= max_held.max(biggest).saturating_add(biggest),
                    "seed {seed}: held {} > {max_held}",
                    it.peak_held_bytes()
                );
            }
            for s in 0..n_sensors {
                let name = format!("s{s}");
                let only: Vec<LogBlock> = r.blocks_of(&[&name]).collect::<Result<_, _>>().unwrap();
                let want: Vec<&LogBlock> = expected.iter().filter(|b| b.sensor == name).collect();
                assert!(
                    only.iter().eq(want.iter().copied()),
                    "seed {seed}: blocks_of({name})"
                );
            }
            assert_eq!(r.blocks_of(&["nobody"]).count(), 0);
        }
    }
}

fn imu(i: u64, t_ns: u64) -> Imu {
    Imu {
        stamp_sec: (t_ns / 1_000_000_000) as i32,
        stamp_nanosec: (t_ns % 1_000_000_000) as u32,
        linear_acceleration: [i as f64, -(i as f64), 9.81],
        ..Imu::default()
    }
}

#[test]
fn imu_and_sample_channels_mixed_read_the_same_under_any_limits() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mixed.mcap");
    // Two Imu topics at 100 Hz and 250 Hz (a gap in the second), a robodiag sensor with a block every
    // 50 ms, written in log-time order as a recorder would.
    let mut events: Vec<(u64, u8, u64)> = Vec::new();
    for i in 0..700u64 {
        events.push((1_000_000_000 + i * 10_000_000, 0, i));
    }
    for i in 0..1500u64 {
        let gap = if i >= 900 { 300_000_000 } else { 0 };
        events.push((1_000_000_000 + i * 4_000_000 + gap, 1, i));
    }
    for i in 0..150u64 {
        events.push((1_000_000_000 + i * 50_000_000, 2, i));
    }
    events.sort();
    let mut w = LogWriter::create(
        &path,
        LogWriterOptions {
            compression: LogCompression::Lz4,
            chunk_size: 4096,
        },
    )
    .unwrap();
    for &(t, kind, i) in &events {
        match kind {
            0 => w.write_imu("/imu_a", &imu(i, t), t).unwrap(),
            1 => w.write_imu("/imu_b", &imu(i, t), t).unwrap(),
            _ => w.write_block(&block(0, i, t, 50)).unwrap(),
        }
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // Everything held in one pass over one segment: a plain sort of all blocks.
    let whole =
        LogReader::from_bytes_with_options(&bytes, "m.mcap", options(usize::MAX, usize::MAX))
            .unwrap();
    assert!(!whole.is_in_file_order());
    let expected = whole.read_all_blocks().unwrap();
    assert_eq!(expected.len() as u64, whole.block_count());
    for s in whole.sensors() {
        let mine: Vec<&LogBlock> = expected.iter().filter(|b| b.sensor == s.name).collect();
        assert_eq!(mine.len() as u64, s.blocks, "{}", s.name);
        assert_eq!(
            mine.iter().map(|b| b.frames() as u64).sum::<u64>(),
            s.frames,
            "{}",
            s.name
        );
    }
    // 700 Imu messages in blocks of 256: 256 + 256 + 188.
    let a: Vec<usize> = expected
        .iter()
        .filter(|b| b.sensor == "imu_a")
        .map(LogBlock::frames)
        .collect();
    assert_eq!(a, [256, 256, 188]);
    for (max_held, seg) in LIMITS {
        let r =
            LogReader::from_bytes_with_options(&bytes, "m.mcap", options(max_held, seg)).unwrap();
        let got = r.read_all_blocks().unwrap();
        assert!(got == expected, "limits {max_held}/{seg}");
        for name in ["imu_a", "imu_b", "s0"] {
            let only: Vec<LogBlock> = r.blocks_of(&[name]).collect::<Result<_, _>>().unwrap();
            let want: Vec<&LogBlock> = expected.iter().filter(|b| b.sensor == name).collect();
            assert!(
                only.iter().eq(want.iter().copied()),
                "limits {max_held}/{seg}: blocks_of({name})"
            );
        }
    }
}

/// Four sensors of 1M frames (16 MB of samples), written in order of time (`interleave`) or sensor
/// after sensor.
fn big_log(path: &Path, interleave: bool) -> u64 {
    let frames_per_block = 1000;
    let blocks_per_sensor = 1000u64;
    let mut w = LogWriter::create(path, LogWriterOptions::default()).unwrap();
    let mut order: Vec<(usize, u64)> = Vec::new();
    for s in 0..4 {
        for i in 0..blocks_per_sensor {
            order.push((s, i));
        }
    }
    if interleave {
        order.sort_by_key(|&(s, i)| (i, s));
    }
    for (s, i) in order {
        w.write_block(&block(s, i, i * 1_000_000_000, frames_per_block))
            .unwrap();
    }
    w.finish().unwrap();
    4 * blocks_per_sensor
}

#[test]
fn an_out_of_order_log_much_larger_than_the_held_limit_streams_in_bounded_memory() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big-sequential.mcap");
    let n = big_log(&path, false);
    let limit = 256 * 1024;
    let (r, open_peak) = peak_during(|| {
        LogReader::open_with_options(
            &path,
            LogReaderOptions {
                max_held_bytes: limit,
                ..LogReaderOptions::default()
            },
        )
        .unwrap()
    });
    assert!(!r.is_in_file_order());
    let ((count, frames, held_bytes, held_blocks), peak) = peak_during(|| {
        let mut it = r.blocks();
        let (mut count, mut frames) = (0u64, 0u64);
        let mut last = (0u64, String::new());
        for b in it.by_ref() {
            let b = b.unwrap();
            assert!((b.t_first_ns, b.sensor.clone()) >= last, "out of order");
            last = (b.t_first_ns, b.sensor.clone());
            count += 1;
            frames += b.frames() as u64;
        }
        (count, frames, it.peak_held_bytes(), it.peak_held_blocks())
    });
    assert_eq!(count, n);
    assert_eq!(frames, n * 1000);
    let decoded = frames as usize * 4;
    eprintln!(
        "out of order: {decoded} sample bytes; open peak {open_peak} B; blocks peak {peak} B, \
         {held_blocks} blocks / {held_bytes} B held"
    );
    // One block is 4 kB: the limit holds about 60 of them.
    assert!(held_bytes <= limit + 4200, "{held_bytes}");
    assert!(held_blocks < 70, "{held_blocks}");
    // The whole decoded log is 16 MB; the reader's buffers (a record, a chunk's decompressor, the
    // file buffer) and the held blocks stay far below.
    assert!(peak < 4 << 20, "blocks peak {peak}");
    assert!(open_peak < 2 << 20, "open peak {open_peak}");
}

/// Two sensors recorded together (as CWRU's drive-end and fan-end channels), written with
/// `write_recordings`: the file is in log-time order, streams holding one block, and each sensor's
/// blocks carry its samples in order; one after the other with `write_recording`, the same blocks
/// are out of file order.
#[test]
fn recordings_written_together_are_in_file_order() {
    let dir = tempfile::tempdir().unwrap();
    let channels = ["x".to_owned()];
    let a: Vec<f32> = (0..1000).map(|i| i as f32).collect();
    let b: Vec<f32> = (0..900).map(|i| -(i as f32)).collect();
    let parts = [
        RecordingPart {
            sensor: "a",
            channels: &channels,
            samples: &a,
        },
        RecordingPart {
            sensor: "b",
            channels: &channels,
            samples: &b,
        },
    ];
    let together = dir.path().join("together.mcap");
    let mut w = LogWriter::create(&together, LogWriterOptions::default()).unwrap();
    assert_eq!(w.write_recordings(&parts, 1000.0, 5, 128).unwrap(), 8 + 8);
    w.finish().unwrap();
    let r = LogReader::open(&together).unwrap();
    assert!(r.is_in_file_order());
    let mut it = r.blocks();
    let blocks: Vec<LogBlock> = it.by_ref().collect::<Result<_, _>>().unwrap();
    assert_eq!(it.peak_held_blocks(), 1);
    for (name, want) in [("a", &a), ("b", &b)] {
        let mine: Vec<&LogBlock> = blocks.iter().filter(|x| x.sensor == name).collect();
        let got: Vec<f32> = mine
            .iter()
            .flat_map(|x| x.samples.iter().copied())
            .collect();
        assert_eq!(&got, want, "{name}");
        for (k, x) in mine.iter().enumerate() {
            assert_eq!(x.sequence, k as u64);
            assert_eq!(x.t_first_ns, 5 + k as u64 * 128_000_000);
        }
    }
    let apart = dir.path().join("apart.mcap");
    let mut w = LogWriter::create(&apart, LogWriterOptions::default()).unwrap();
    for p in &parts {
        w.write_recording(p.sensor, p.channels, 1000.0, 5, p.samples, 128)
            .unwrap();
    }
    w.finish().unwrap();
    assert!(!LogReader::open(&apart).unwrap().is_in_file_order());
}

#[test]
fn an_in_order_log_streams_one_block_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big-interleaved.mcap");
    let n = big_log(&path, true);
    let r = LogReader::open(&path).unwrap();
    assert!(r.is_in_file_order());
    let ((count, held_blocks), peak) = peak_during(|| {
        let mut it = r.blocks();
        let mut count = 0u64;
        for b in it.by_ref() {
            b.unwrap();
            count += 1;
        }
        (count, it.peak_held_blocks())
    });
    eprintln!("in order: blocks peak {peak} B, {held_blocks} block held");
    assert_eq!(count, n);
    assert_eq!(held_blocks, 1);
    assert!(peak < 3 << 20, "blocks peak {peak}");
}

#[test]
fn a_record_over_the_limit_is_one_error_naming_the_file_the_offset_and_the_limit() {
    let dir = tempfile::tempdir().unwrap();
    for compression in [
        LogCompression::Zstd,
        LogCompression::Lz4,
        LogCompression::None,
    ] {
        let path = dir.path().join(format!("long-{compression}.mcap"));
        let mut w = LogWriter::create(
            &path,
            LogWriterOptions {
                compression,
                ..LogWriterOptions::default()
            },
        )
        .unwrap();
        w.write_block(&block(0, 0, 0, 100)).unwrap();
        // 2000 frames: an 8 kB message.
        w.write_block(&block(0, 1, 100_000_000, 2000)).unwrap();
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let options = LogReaderOptions {
            record_length_limit: 4096,
            ..LogReaderOptions::default()
        };
        let err = LogReader::open_with_options(&path, options).unwrap_err();
        let text = err.to_string();
        let LogError::RecordTooLarge {
            path: p,
            what,
            offset,
            len,
            limit,
        } = err
        else {
            panic!("{compression}: {text}");
        };
        assert_eq!(p, path);
        assert_eq!(limit, 4096);
        assert!(len > 8000, "{len}");
        assert_eq!(what, "a record in the chunk");
        // The offset is the chunk's: its opcode is there.
        assert_eq!(bytes[offset as usize], 0x06, "{compression}");
        for needle in [
            path.to_str().unwrap(),
            "4096 bytes",
            &format!("at byte {offset}"),
        ] {
            assert!(text.contains(needle), "{text} lacks {needle}");
        }
        assert!(!text.contains('\n'));
        // The same limit from memory.
        let err = LogReader::from_bytes_with_options(&bytes, "mem.mcap", options).unwrap_err();
        assert!(err.to_string().starts_with("mem.mcap: "), "{err}");
    }
    // A record outside any chunk: a label of 10 kB.
    let path = dir.path().join("label.mcap");
    let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
    let mut label = RecordingLabel::normal("t");
    label.extra.insert("notes".into(), "n".repeat(10_000));
    w.set_label("s0", &label).unwrap();
    w.write_block(&block(0, 0, 0, 100)).unwrap();
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let err = LogReader::open_with_options(
        &path,
        LogReaderOptions {
            record_length_limit: 4096,
            ..LogReaderOptions::default()
        },
    )
    .unwrap_err();
    let LogError::RecordTooLarge { what, offset, .. } = &err else {
        panic!("{err}");
    };
    assert_eq!(*what, "the record");
    assert_eq!(bytes[*offset as usize], 0x0C, "{err}"); // a Metadata record
    assert!(LogReader::open(&path).is_ok());
}

#[test]
fn chunks_longer_than_the_limit_read_record_by_record() {
    let dir = tempfile::tempdir().unwrap();
    for compression in [
        LogCompression::Zstd,
        LogCompression::Lz4,
        LogCompression::None,
    ] {
        let path = dir.path().join(format!("bigchunk-{compression}.mcap"));
        let mut w = LogWriter::create(
            &path,
            LogWriterOptions {
                compression,
                chunk_size: 4 << 20,
            },
        )
        .unwrap();
        let blocks: Vec<LogBlock> = (0..2000).map(|i| block(0, i, i * 1_000_000, 256)).collect();
        for b in &blocks {
            w.write_block(b).unwrap();
        }
        w.finish().unwrap();
        // A 2 MB chunk under a 64 kB record limit: decompressed record by record.
        let r = LogReader::open_with_options(
            &path,
            LogReaderOptions {
                record_length_limit: 64 * 1024,
                ..LogReaderOptions::default()
            },
        )
        .unwrap_or_else(|e| panic!("{compression}: {e}"));
        assert!(r.read_all_blocks().unwrap() == blocks, "{compression}");
    }
}

#[test]
fn a_file_changed_after_open_is_one_error_item_then_the_end() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("shrinks.mcap");
    let blocks: Vec<LogBlock> = (0..400).map(|i| block(0, i, i * 1_000_000, 256)).collect();
    write(&path, 8192, &blocks);
    let r = LogReader::open(&path).unwrap();
    let len = std::fs::metadata(&path).unwrap().len();
    let f = std::fs::OpenOptions::new().write(true).open(&path).unwrap();
    f.set_len(len / 2).unwrap();
    drop(f);
    let items: Vec<Result<LogBlock, LogError>> = r.blocks().collect();
    assert!(items.len() < blocks.len());
    let (last, good) = items.split_last().unwrap();
    assert!(good.iter().all(Result::is_ok));
    let err = last.as_ref().unwrap_err();
    assert!(err.to_string().contains("shrinks.mcap"), "{err}");
    std::fs::remove_file(&path).unwrap();
    let err = r.blocks().next().unwrap().unwrap_err();
    assert!(matches!(err, LogError::Io { .. }), "{err}");
}
