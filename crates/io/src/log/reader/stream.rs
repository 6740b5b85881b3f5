//! [`LogBlocks`]: the blocks of a [`LogReader`] in log-time order, decoded one record at a time.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap};

use mcap::records::op;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::feed::Feed;
use super::{Key, Kind, LogReader, RosPlan, block_time, sensor_of_topic};
use crate::log::json_samples;
use crate::log::ros2::cdr::Decoded;
use crate::log::ros2::{Ros2ChannelPlan, Ros2MessageError};
use crate::log::sample_msg;
use crate::log::{LogBlock, LogError};

/// Iterator over the blocks of a log in log-time order (ties in file order), from
/// [`LogReader::blocks`].
///
/// A log in file order is read in one pass, one block held at a time. Otherwise each pass over the
/// file keeps the blocks with the smallest keys not yet given out, up to
/// [`LogReaderOptions::max_held_bytes`](super::LogReaderOptions::max_held_bytes) (or one block if
/// that is larger; plus the block being placed, for a moment), and skips the segments that cannot
/// hold any of them; [`LogBlocks::peak_held_blocks`] and
/// [`LogBlocks::peak_held_bytes`] tell what it held at most.
///
/// ```
/// use robodiag_io::log::{LogReader, LogWriter, LogWriterOptions};
/// let path = std::env::temp_dir().join(format!("logblocks-doc-{}.mcap", std::process::id()));
/// let mut w = LogWriter::create(&path, LogWriterOptions::default()).unwrap();
/// // Two sensors written one after the other over the same second: not in file order.
/// w.write_recording("a", &["x".into()], 1000.0, 0, &[1.0; 1000], 250).unwrap();
/// w.write_recording("b", &["x".into()], 1000.0, 0, &[2.0; 1000], 250).unwrap();
/// w.finish().unwrap();
/// let r = LogReader::open(&path).unwrap();
/// assert!(!r.is_in_file_order());
/// let mut blocks = r.blocks();
/// let order: Vec<(String, u64)> =
///     blocks.by_ref().map(|b| b.map(|b| (b.sensor, b.t_first_ns))).collect::<Result<_, _>>().unwrap();
/// assert_eq!(order[..4], [("a".into(), 0), ("b".into(), 0), ("a".into(), 250_000_000), ("b".into(), 250_000_000)]);
/// assert!(blocks.peak_held_blocks() <= 8);
/// # std::fs::remove_file(&path).ok();
/// ```
pub struct LogBlocks<'r> {
    reader: &'r LogReader,
    /// [`LogReader::blocks_of`]: the sensors chosen.
    only: Option<Only>,
    state: State<'r>,
    gauge: Gauge,
}

/// What the iteration holds, and held at most.
#[derive(Debug, Default)]
struct Gauge {
    blocks: usize,
    bytes: usize,
    peak_blocks: usize,
    peak_bytes: usize,
}

impl Gauge {
    fn hold(&mut self, bytes: usize) {
        self.blocks += 1;
        self.bytes += bytes;
        self.peak_blocks = self.peak_blocks.max(self.blocks);
        self.peak_bytes = self.peak_bytes.max(self.bytes);
    }

    fn release(&mut self, bytes: usize) {
        self.blocks = self.blocks.saturating_sub(1);
        self.bytes = self.bytes.saturating_sub(bytes);
    }
}

enum State<'r> {
    /// One cursor over the whole file, blocks in the order they complete.
    InOrder(Box<Cursor<'r>>),
    /// Passes that each select the next blocks in key order.
    Sorted {
        /// Key of the last block given out.
        after: Option<Key>,
        /// The current pass's blocks, in order.
        ready: std::vec::IntoIter<Held>,
    },
    Done,
}

/// The sensors [`LogReader::blocks_of`] chose, and where their blocks can be.
struct Only {
    names: Vec<String>,
    /// Their channels' message-count slots.
    slots: Vec<usize>,
    /// Segments spanned by their ROS 2 channels' blocks (which may cross segments without a
    /// message of the channel).
    spans: Vec<(usize, usize)>,
}

impl Only {
    fn wants(&self, sensor: &str) -> bool {
        self.names.iter().any(|n| n == sensor)
    }
}

/// Whether segment `i` holds messages of channel slot `slot`.
fn segment_has(r: &LogReader, i: usize, slot: usize) -> bool {
    let start = r.segments[i].counts.get(slot).copied().unwrap_or(0);
    let end = match r.segments.get(i + 1) {
        Some(next) => next.counts.get(slot).copied().unwrap_or(0),
        None => r.final_counts.get(slot).copied().unwrap_or(0),
    };
    end > start
}

/// Whether segment `i` can hold a block the iteration gives out at all.
fn may_hold(r: &LogReader, only: Option<&Only>, i: usize) -> bool {
    r.segments[i].keys.is_some()
        && only.is_none_or(|o| {
            o.slots.iter().any(|&s| segment_has(r, i, s))
                || o.spans.iter().any(|&(a, b)| (a..=b).contains(&i))
        })
}

/// A block with its key, ordered by key.
struct Held {
    key: Key,
    bytes: usize,
    block: LogBlock,
}

impl PartialEq for Held {
    fn eq(&self, other: &Self) -> bool {
        self.key == other.key
    }
}
impl Eq for Held {}
impl PartialOrd for Held {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Held {
    fn cmp(&self, other: &Self) -> Ordering {
        self.key.cmp(&other.key)
    }
}

/// Heap bytes a block holds, with its own size: what [`LogReaderOptions::max_held_bytes`] counts.
///
/// [`LogReaderOptions::max_held_bytes`]: super::LogReaderOptions::max_held_bytes
fn block_bytes(b: &LogBlock) -> usize {
    std::mem::size_of::<LogBlock>()
        + b.sensor.len()
        + b.channels
            .iter()
            .map(|c| std::mem::size_of::<String>() + c.len())
            .sum::<usize>()
        + std::mem::size_of_val(b.samples.as_slice())
}

impl<'r> LogBlocks<'r> {
    pub(super) fn new(reader: &'r LogReader, names: Option<Vec<String>>) -> Self {
        let only = names.map(|names| {
            let mut slots = Vec::new();
            let mut spans = Vec::new();
            for id in names
                .iter()
                .filter_map(|n| reader.sensor_channels.get(n))
                .flatten()
            {
                if let Some(slot) = reader.channels.get(id).and_then(|c| c.slot) {
                    slots.push(slot);
                }
                if let Some(plan) = reader.imu.get(id)
                    && let (Some(first), Some(last)) = (plan.groups.first(), plan.groups.last())
                {
                    spans.push((
                        super::segment_of(&reader.segments, first.first_msg),
                        super::segment_of(&reader.segments, last.last_msg),
                    ));
                }
            }
            Only {
                names,
                slots,
                spans,
            }
        });
        let first = (0..reader.segments.len()).find(|&i| may_hold(reader, only.as_ref(), i));
        let state = match first {
            None => State::Done,
            Some(_) if reader.block_count() == 0 => State::Done,
            Some(i) if reader.in_order => State::InOrder(Box::new(Cursor::new(reader, i))),
            Some(_) => State::Sorted {
                after: None,
                ready: Vec::new().into_iter(),
            },
        };
        Self {
            reader,
            only,
            state,
            gauge: Gauge::default(),
        }
    }

    /// Most blocks held at once so far (decoded and not yet given out, the one being given out
    /// included).
    pub fn peak_held_blocks(&self) -> usize {
        self.gauge.peak_blocks
    }

    /// Most bytes of blocks held at once so far, counted as [`LogReaderOptions::max_held_bytes`]
    /// counts them (samples, names and the block itself).
    ///
    /// [`LogReaderOptions::max_held_bytes`]: super::LogReaderOptions::max_held_bytes
    pub fn peak_held_bytes(&self) -> usize {
        self.gauge.peak_bytes
    }

    /// One selection pass: the blocks with the smallest keys above `after`, within the byte limit,
    /// sorted.
    fn pass(&mut self, after: Option<Key>) -> Result<Vec<Held>, LogError> {
        let reader = self.reader;
        let only = self.only.as_ref();
        let max_bytes = reader.options.max_held_bytes;
        let mut heap: BinaryHeap<Held> = BinaryHeap::new();
        let mut heap_bytes = 0usize;
        // Every key at or above this was dropped for lack of room.
        let mut ceiling: Option<Key> = None;
        let wanted = |seg: usize, ceiling: Option<Key>| match reader.segments[seg].keys {
            None => false,
            Some((lo, hi)) => {
                after.is_none_or(|a| hi > a)
                    && ceiling.is_none_or(|c| lo < c)
                    && may_hold(reader, only, seg)
            }
        };
        let mut seg = 0;
        while seg < reader.segments.len() {
            if !wanted(seg, ceiling) {
                seg += 1;
                continue;
            }
            let mut cursor = Cursor::new(reader, seg);
            loop {
                let step = cursor.next_block(only, &mut |s| wanted(s, ceiling))?;
                let (key, block) = match step {
                    Step::Block(key, block) => (key, block),
                    Step::Stopped(next) => {
                        seg = next;
                        break;
                    }
                };
                if after.is_some_and(|a| key <= a) || ceiling.is_some_and(|c| key >= c) {
                    continue;
                }
                let bytes = block_bytes(&block);
                // No room, and it would be the first to go: drop it now.
                if heap_bytes + bytes > max_bytes && heap.peek().is_some_and(|top| key > top.key) {
                    ceiling = Some(key);
                    continue;
                }
                heap_bytes += bytes;
                self.gauge.hold(bytes);
                heap.push(Held { key, bytes, block });
                while heap_bytes > max_bytes && heap.len() > 1 {
                    if let Some(top) = heap.pop() {
                        heap_bytes -= top.bytes;
                        self.gauge.release(top.bytes);
                        ceiling = Some(top.key);
                    }
                }
            }
        }
        Ok(heap.into_sorted_vec())
    }
}

impl Iterator for LogBlocks<'_> {
    type Item = Result<LogBlock, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match &mut self.state {
                State::Done => return None,
                State::InOrder(cursor) => {
                    let (reader, only) = (self.reader, self.only.as_ref());
                    match cursor.next_block(only, &mut |s| may_hold(reader, only, s)) {
                        Ok(Step::Block(_, block)) => {
                            let bytes = block_bytes(&block);
                            self.gauge.hold(bytes);
                            self.gauge.release(bytes);
                            return Some(Ok(block));
                        }
                        // Skipped a stretch without the chosen sensors: go on after it.
                        Ok(Step::Stopped(next)) => {
                            self.state = match (next..reader.segments.len())
                                .find(|&i| may_hold(reader, only, i))
                            {
                                Some(i) => State::InOrder(Box::new(Cursor::new(reader, i))),
                                None => State::Done,
                            }
                        }
                        Err(e) => {
                            self.state = State::Done;
                            return Some(Err(e));
                        }
                    }
                }
                State::Sorted { after, ready } => {
                    if let Some(h) = ready.next() {
                        *after = Some(h.key);
                        self.gauge.release(h.bytes);
                        return Some(Ok(h.block));
                    }
                    let after = *after;
                    match self.pass(after) {
                        Ok(batch) if batch.is_empty() => self.state = State::Done,
                        Ok(batch) => {
                            self.state = State::Sorted {
                                after,
                                ready: batch.into_iter(),
                            }
                        }
                        Err(e) => {
                            self.state = State::Done;
                            return Some(Err(e));
                        }
                    }
                }
            }
        }
    }
}

/// What a cursor produced.
enum Step {
    /// A block and its key.
    Block(Key, LogBlock),
    /// The cursor stopped before this segment (the number of segments: at the end).
    Stopped(usize),
}

/// A ROS 2 channel's block (one frame a message) being put together.
struct RosAssembly {
    /// Index of the group holding the channel's next message.
    group: usize,
    /// The current group started in this cursor (else it is skipped: its first messages were
    /// before the cursor's start).
    active: bool,
    frames: u32,
    samples: Vec<f32>,
}

/// The cursor's ROS 2 state: the blocks being put together, the decoder's scratch.
#[derive(Default)]
struct RosScratch {
    imu: HashMap<u16, RosAssembly>,
    decoded: Decoded,
}

/// Decodes blocks from the start of one segment onwards, one record at a time.
struct Cursor<'r> {
    reader: &'r LogReader,
    /// Opened on the first call (errors are reported there).
    feed: Option<Feed>,
    linear: LinearReader,
    start_segment: usize,
    /// Segment the next message belongs to if it is that segment's first.
    next_segment: usize,
    /// File position (over all messages) of the next message.
    next_msg: u64,
    /// Messages so far per usable channel slot.
    counts: Vec<u64>,
    scratch: RosScratch,
    done: bool,
}

impl<'r> Cursor<'r> {
    fn new(reader: &'r LogReader, segment: usize) -> Self {
        let seg = &reader.segments[segment];
        let mut counts = vec![0; reader.final_counts.len().max(seg.counts.len())];
        counts[..seg.counts.len()].copy_from_slice(&seg.counts);
        Self {
            reader,
            feed: None,
            linear: LinearReader::new_with_options(
                LinearReaderOptions::default()
                    .with_skip_start_magic(true)
                    .with_skip_end_magic(true)
                    .with_record_length_limit(reader.options.record_length_limit)
                    .with_validate_chunk_crcs(true),
            ),
            start_segment: segment,
            next_segment: segment + 1,
            next_msg: seg.first_msg,
            counts,
            scratch: RosScratch::default(),
            done: false,
        }
    }

    /// The next block in the order blocks complete in the file. Before the first message of each
    /// later segment, `keep(segment)` says whether to go on; if not, the cursor stops there.
    fn next_block(
        &mut self,
        only: Option<&Only>,
        keep: &mut dyn FnMut(usize) -> bool,
    ) -> Result<Step, LogError> {
        let r = self.reader;
        let path = r.path.as_path();
        let limit = r.options.record_length_limit;
        if self.done {
            return Ok(Step::Stopped(r.segments.len()));
        }
        if self.feed.is_none() {
            let offset = r.segments[self.start_segment].offset;
            let src = r.source.range(path, offset, r.data_end)?;
            self.feed = Some(Feed::new(src, offset, false));
        }
        let Some(feed) = self.feed.as_mut() else {
            return Ok(Step::Stopped(r.segments.len()));
        };
        while let Some(event) = self.linear.next_event() {
            let (opcode, data) = match event {
                Err(problem) => {
                    self.done = true;
                    return Err(feed.error(path, problem, limit));
                }
                Ok(LinearReadEvent::ReadRequest(need)) => {
                    if let Err(e) = feed.fill(&mut self.linear, need, path) {
                        self.done = true;
                        return Err(e);
                    }
                    continue;
                }
                Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            };
            if opcode != op::MESSAGE {
                continue;
            }
            let msg = self.next_msg;
            if self
                .reader
                .segments
                .get(self.next_segment)
                .is_some_and(|s| s.first_msg == msg)
            {
                let seg = self.next_segment;
                self.next_segment += 1;
                if !keep(seg) {
                    self.done = true;
                    return Ok(Step::Stopped(seg));
                }
            }
            self.next_msg += 1;
            let record = match mcap::parse_record(opcode, data) {
                Ok(mcap::records::Record::Message { header, data }) => (header, data),
                Ok(_) => continue,
                Err(problem) => {
                    self.done = true;
                    return Err(LogError::Mcap {
                        path: path.to_path_buf(),
                        problem,
                    });
                }
            };
            let (header, data) = record;
            match decode(
                r,
                only,
                &mut self.counts,
                &mut self.scratch,
                msg,
                &header,
                &data,
            ) {
                Ok(Some(step)) => return Ok(step),
                Ok(None) => {}
                Err(e) => {
                    self.done = true;
                    return Err(e);
                }
            }
        }
        self.done = true;
        Ok(Step::Stopped(r.segments.len()))
    }
}

/// Decodes message `msg` of the file; `Some` when it completes a block.
fn decode(
    r: &LogReader,
    only: Option<&Only>,
    counts: &mut [u64],
    scratch: &mut RosScratch,
    msg: u64,
    header: &mcap::records::MessageHeader,
    data: &[u8],
) -> Result<Option<Step>, LogError> {
    let id = header.channel_id;
    let Some(ch) = r.channels.get(&id) else {
        return Ok(None);
    };
    if msg < ch.defined_at {
        return Ok(None);
    }
    let Some(slot) = ch.slot else {
        return Ok(None);
    };
    let index = counts.get(slot).copied().unwrap_or(0);
    if let Some(c) = counts.get_mut(slot) {
        *c += 1;
    }
    let path = || r.path.clone();
    let block = match ch.kind {
        Kind::Samples => {
            let h = sample_msg::decode_sample_header(data).map_err(|problem| {
                LogError::BadSampleMessage {
                    path: path(),
                    topic: ch.topic.clone(),
                    index,
                    problem,
                }
            })?;
            if only.is_some_and(|o| !o.wants(&h.sensor)) {
                return Ok(None);
            }
            h.into_block(data)
        }
        Kind::Json => json_samples::decode_json_samples(
            data,
            &sensor_of_topic(&ch.topic),
            header.log_time,
            index,
        )
        .map_err(|problem| LogError::BadJsonMessage {
            path: path(),
            topic: ch.topic.clone(),
            index,
            problem,
        })?,
        Kind::Ros2Frames => {
            let (Some(plan), Some(schema)) = (r.imu.get(&id), ch.ros2.as_deref()) else {
                return Ok(None);
            };
            if only.is_some_and(|o| !o.wants(&plan.sensor)) {
                return Ok(None);
            }
            return ros_frame_message(plan, schema, scratch, id, msg, data).map_err(|problem| {
                LogError::BadRosMessage {
                    path: path(),
                    topic: ch.topic.clone(),
                    schema_name: ch.schema_name.clone(),
                    index,
                    problem: Box::new(problem),
                }
            });
        }
        Kind::Ros2Block => {
            let Some(schema) = ch.ros2.as_deref() else {
                return Ok(None);
            };
            let sensor = sensor_of_topic(&ch.topic);
            if only.is_some_and(|o| !o.wants(&sensor)) {
                return Ok(None);
            }
            let bad = |problem| LogError::BadRosMessage {
                path: path(),
                topic: ch.topic.clone(),
                schema_name: ch.schema_name.clone(),
                index,
                problem: Box::new(problem),
            };
            let m = schema.decode(data, &mut scratch.decoded).map_err(bad)?;
            let (rate, c) = m.block.unwrap_or((1.0, 1));
            let mut samples = Vec::with_capacity(m.frames * c);
            schema.push_samples(&scratch.decoded, &mut samples);
            LogBlock {
                sensor,
                channels: schema.block_channels(c),
                sample_rate_hz: rate,
                t_first_ns: block_time(m.stamp_ns, header.log_time),
                sequence: index,
                samples,
            }
        }
        Kind::Skip(_) => return Ok(None),
    };
    if only.is_some_and(|o| !o.wants(&block.sensor)) {
        return Ok(None);
    }
    let key = Key {
        log_time: header.log_time,
        imu: false,
        a: msg,
        b: 0,
    };
    Ok(Some(Step::Block(key, block)))
}

/// Adds ROS 2 message `msg` (one frame) to its channel's block; `Some` when the block is complete.
fn ros_frame_message(
    plan: &RosPlan,
    schema: &Ros2ChannelPlan,
    scratch: &mut RosScratch,
    id: u16,
    msg: u64,
    data: &[u8],
) -> Result<Option<Step>, Ros2MessageError> {
    let RosScratch { imu, decoded } = scratch;
    let a = imu.entry(id).or_insert_with(|| RosAssembly {
        // The first message this cursor sees of the channel: find its group.
        group: plan.groups.partition_point(|g| g.last_msg < msg),
        active: false,
        frames: 0,
        samples: Vec::new(),
    });
    while plan.groups.get(a.group).is_some_and(|g| g.last_msg < msg) {
        a.group += 1;
        a.active = false;
    }
    let Some(g) = plan.groups.get(a.group) else {
        return Ok(None);
    };
    if msg == g.first_msg {
        a.active = true;
        a.frames = 0;
        a.samples.clear();
        a.samples
            .reserve_exact(plan.channels.len() * g.len as usize);
    }
    if a.active {
        schema.decode(data, decoded)?;
        schema.push_samples(decoded, &mut a.samples);
        a.frames += 1;
    }
    if msg != g.last_msg {
        return Ok(None);
    }
    let complete = a.active && a.frames == g.len;
    a.active = false;
    a.group += 1;
    if !complete {
        return Ok(None);
    }
    let block = LogBlock {
        sensor: plan.sensor.clone(),
        channels: plan.channels.clone(),
        sample_rate_hz: g.rate,
        t_first_ns: g.t_first_ns,
        sequence: g.sequence,
        samples: std::mem::take(&mut a.samples),
    };
    let key = Key {
        log_time: g.log_time,
        imu: true,
        a: u64::from(id),
        b: g.sequence,
    };
    Ok(Some(Step::Block(key, block)))
}
