//! The hand-off from the ingest thread to the worker: a lock-free single-producer single-consumer ring
//! of samples plus one of block headers.
//!
//! The ingest thread copies each block's samples into the sample ring, then its header into the header
//! ring; the worker pops a header, then exactly that many samples. When either ring lacks room the block
//! is **dropped and counted** ([`PushOutcome::Dropped`]), and the sensor's next block is marked
//! [`BlockHeader::after_drop`]: its sequence number jumps, so the engine resets that sensor's stream and
//! never splices windows across the hole.
//!
//! Both rings are our lock-free SPSC ring ([`robodiag_ring`]), sized once at start ([`queue`]);
//! nothing here allocates afterwards.

use robodiag_ring::{Consumer, Producer, RingError, ring};

use crate::wire::{self, CHANNEL_NAMES_LEN, NAME_LEN};

/// One block's header, as it travels through the ring.
#[derive(Debug, Clone, Copy)]
pub struct BlockHeader {
    /// Sensor name, NUL-padded.
    pub sensor: [u8; NAME_LEN],
    /// Channel names, comma-joined, NUL-padded (validated with the block).
    pub channel_names: [u8; CHANNEL_NAMES_LEN],
    /// Channels per frame.
    pub n_channels: u16,
    /// Frames.
    pub n_frames: u32,
    /// Sequence number.
    pub sequence: u64,
    /// First frame's timestamp, ns.
    pub t_first_ns: u64,
    /// Publisher's wall clock at send, ns (0: unknown).
    pub t_sent_ns: u64,
    /// Ingest's wall clock at receipt, ns.
    pub t_received_ns: u64,
    /// Ingest's wall clock when its wait returned before this block, ns (0: unknown).
    pub t_woken_ns: u64,
    /// Sample rate, Hz.
    pub sample_rate_hz: f64,
    /// A block of this sensor was dropped just before this one.
    pub after_drop: bool,
}

impl Default for BlockHeader {
    fn default() -> Self {
        Self {
            sensor: [0; NAME_LEN],
            channel_names: [0; CHANNEL_NAMES_LEN],
            n_channels: 0,
            n_frames: 0,
            sequence: 0,
            t_first_ns: 0,
            t_sent_ns: 0,
            t_received_ns: 0,
            t_woken_ns: 0,
            sample_rate_hz: 0.0,
            after_drop: false,
        }
    }
}

impl BlockHeader {
    /// Samples (frames × channels) that follow this header in the sample ring.
    pub fn n_samples(&self) -> usize {
        self.n_frames as usize * usize::from(self.n_channels)
    }
}

/// What [`QueueProducer::push`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PushOutcome {
    /// Queued.
    Queued,
    /// The ring was full: the block was dropped (its frames are counted by the caller).
    Dropped,
}

/// Creates a queue holding up to `sample_capacity` samples (at least one block) and `header_capacity`
/// headers.
///
/// # Errors
///
/// [`RingError`] for a capacity the ring refuses.
pub fn queue(
    sample_capacity: usize,
    header_capacity: usize,
    max_sensors: usize,
) -> Result<(QueueProducer, QueueConsumer), RingError> {
    let sample_capacity = sample_capacity.max(wire::BLOCK_CAPACITY);
    let (mut samples_tx, mut samples_rx) = ring(sample_capacity)?;
    let (mut headers_tx, mut headers_rx) = ring(header_capacity.max(1))?;
    // Touch every page of both rings now. Their memory is mapped lazily, so otherwise the first pass of
    // the ingest thread through the 4 MiB sample ring (87 s at one 12 kHz sensor) takes a page fault
    // every 1024 samples, inside a block's hand-off (measured: 6–26 µs on the development VM).
    let zeros = [0.0f32; 4096];
    while samples_tx.push_slice(&zeros) > 0 {}
    let mut sink = [0.0f32; 4096];
    while samples_rx.pop_slice(&mut sink) > 0 {}
    while headers_tx.push(BlockHeader::default()).is_ok() {}
    while headers_rx.pop().is_ok() {}
    Ok((
        QueueProducer {
            samples: samples_tx,
            headers: headers_tx,
            dropped: Vec::with_capacity(max_sensors),
            sample_capacity,
        },
        QueueConsumer {
            samples: samples_rx,
            headers: headers_rx,
        },
    ))
}

/// The ingest side.
pub struct QueueProducer {
    samples: Producer<f32>,
    headers: Producer<BlockHeader>,
    /// Sensors whose last block was dropped (the next one is marked). Bounded by `max_sensors`.
    dropped: Vec<[u8; NAME_LEN]>,
    sample_capacity: usize,
}

impl QueueProducer {
    /// Queues a validated block (see [`wire::SampleBlock::validate`]), or drops it when the rings are full.
    /// `t_woken_ns` is when the ingest's wait returned, `t_received_ns` when it took this block.
    pub fn push(
        &mut self,
        block: &wire::SampleBlock,
        t_woken_ns: u64,
        t_received_ns: u64,
    ) -> PushOutcome {
        let n = block.n_frames as usize * usize::from(block.n_channels);
        debug_assert!(n <= wire::BLOCK_CAPACITY);
        if self.headers.slots() == 0 || self.samples.slots() < n {
            if !self.dropped.contains(&block.sensor) && self.dropped.len() < self.dropped.capacity()
            {
                self.dropped.push(block.sensor);
            }
            return PushOutcome::Dropped;
        }
        let after_drop = match self.dropped.iter().position(|s| *s == block.sensor) {
            Some(i) => {
                self.dropped.swap_remove(i);
                true
            }
            None => false,
        };
        // Room for all `n` was checked above and only this thread pushes.
        let pushed = self.samples.push_slice(&block.samples[..n]);
        debug_assert_eq!(pushed, n);
        let header = BlockHeader {
            sensor: block.sensor,
            channel_names: block.channel_names,
            n_channels: block.n_channels,
            n_frames: block.n_frames,
            sequence: block.sequence,
            t_first_ns: block.t_first_ns,
            t_sent_ns: block.t_sent_ns,
            t_received_ns,
            t_woken_ns,
            sample_rate_hz: block.sample_rate_hz,
            after_drop,
        };
        // Cannot fail: the header slot was checked above and only this thread pushes.
        let _ = self.headers.push(header);
        PushOutcome::Queued
    }

    /// Samples queued now.
    pub fn fill(&mut self) -> usize {
        self.sample_capacity - self.samples.slots()
    }

    /// The sample ring's capacity.
    pub fn capacity(&self) -> usize {
        self.sample_capacity
    }
}

/// The worker side.
pub struct QueueConsumer {
    samples: Consumer<f32>,
    headers: Consumer<BlockHeader>,
}

impl QueueConsumer {
    /// Pops the next block into `out` (at least [`wire::BLOCK_CAPACITY`] long); returns its header and
    /// the filled part of `out`.
    pub fn pop<'a>(&mut self, out: &'a mut [f32]) -> Option<(BlockHeader, &'a [f32])> {
        let header = self.headers.pop().ok()?;
        let n = header.n_samples();
        debug_assert!(n <= out.len());
        // The samples were pushed before the header, so they are there.
        let filled = &mut out[..n];
        let popped = self.samples.pop_slice(filled);
        debug_assert_eq!(popped, n);
        Some((header, &filled[..popped]))
    }

    /// True when nothing is queued.
    pub fn is_empty(&mut self) -> bool {
        self.headers.slots() == 0
    }

    /// True when the producer is gone (ingest finished).
    pub fn is_abandoned(&self) -> bool {
        self.headers.is_abandoned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(name: &str, seq: u64, frames: usize) -> wire::SampleBlock {
        let mut b = wire::SampleBlock::default();
        b.set_header(name, 1, 100.0, seq, 0).unwrap();
        for (i, s) in b.samples_mut(frames).unwrap().iter_mut().enumerate() {
            *s = (seq * 1000 + i as u64) as f32;
        }
        b
    }

    #[test]
    fn overrun_drops_whole_blocks_and_marks_the_next() {
        let (mut tx, mut rx) = queue(wire::BLOCK_CAPACITY, 16, 4).unwrap();
        let mut out = vec![0.0; wire::BLOCK_CAPACITY];
        assert_eq!(tx.push(&block("a", 0, 3000), 0, 0), PushOutcome::Queued);
        assert_eq!(tx.push(&block("a", 1, 3000), 0, 0), PushOutcome::Dropped);
        assert_eq!(tx.fill(), 3000);
        let (h, s) = rx.pop(&mut out).unwrap();
        assert_eq!((h.sequence, h.after_drop, s.len()), (0, false, 3000));
        assert_eq!(s[2999], 2999.0);
        assert_eq!(tx.push(&block("a", 2, 10), 0, 0), PushOutcome::Queued);
        assert_eq!(tx.push(&block("a", 3, 10), 0, 0), PushOutcome::Queued);
        let (h, s) = rx.pop(&mut out).unwrap();
        assert_eq!((h.sequence, h.after_drop), (2, true));
        assert_eq!(s[0], 2000.0);
        let (h, _) = rx.pop(&mut out).unwrap();
        assert_eq!((h.sequence, h.after_drop), (3, false));
        assert!(rx.pop(&mut out).is_none());
        drop(tx);
        assert!(rx.is_abandoned());
    }

    /// The rings are resident from the start (every page touched), so the ingest thread takes no page
    /// faults in its first pass through them; and they start empty. (Meaningful in release builds, which
    /// is how CI runs the tests: a debug build happens to write the fresh buffer when it is made.)
    #[test]
    fn the_rings_are_touched_at_creation_and_start_empty() {
        const SAMPLES: usize = 16 << 20; // 64 MiB
        let before = crate::daemon::health::rss_bytes();
        let (mut tx, mut rx) = queue(SAMPLES, 1024, 4).unwrap();
        let grown = crate::daemon::health::rss_bytes().saturating_sub(before);
        assert!(
            grown >= (SAMPLES * 4) as u64 * 7 / 8,
            "RSS grew by {grown} bytes for a {} byte ring",
            SAMPLES * 4
        );
        assert_eq!(tx.fill(), 0);
        assert!(rx.is_empty());
        let mut out = vec![0.0; wire::BLOCK_CAPACITY];
        assert_eq!(tx.push(&block("a", 0, 7), 0, 0), PushOutcome::Queued);
        let (h, s) = rx.pop(&mut out).unwrap();
        assert_eq!(
            (h.sequence, h.after_drop, s.len(), s[6]),
            (0, false, 7, 6.0)
        );
        assert!(rx.pop(&mut out).is_none());
    }
}
