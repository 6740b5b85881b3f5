//! ROS 2 topics in: each `[[ros2.input]]` entry's messages (CDR, from the rmw_zenoh data key of its
//! topic) become sample blocks of one sensor, published to the daemon over iceoryx2 by the same
//! [`SamplePublisher`] `robodiag publish` uses.
//!
//! - **Decoding** is robodiag-io's schema-driven decoder ([`robodiag_io::log::ros2`]: the `ros2msg`
//!   parser and the XCDR1/XCDR2 reader, whose layout sources are named there), so a topic decodes
//!   exactly as the same messages in an MCAP log do for `robodiag replay`. `sensor_msgs/msg/Imu` is
//!   built in ([`robodiag_io::log::cdr_imu::IMU_SCHEMA_TEXT`]); any other type needs its definition
//!   in the entry (`definition` or `definition_file`, with the nested types after `MSG: pkg/Type`
//!   separators, as rosbag2 writes them). Primitive numeric fields, nested types and fixed or bounded
//!   arrays are channels; a message that does not decode is refused, counted and logged with the
//!   decoder's reason.
//! - **Channels**: `channels` maps field paths (`linear_acceleration.z`, `data[3]`) to channel names;
//!   without it every numeric field outside the header is a channel, named by its path (at most
//!   [`wire::MAX_CHANNELS`]). The paths are checked against the first message.
//! - **Timing**: the sample rate is the entry's `rate_hz`, else the median step of the first
//!   [`RATE_ESTIMATE_FRAMES`] header stamps. A block's time is its first frame's header stamp (a
//!   type without a header needs `rate_hz`, and is timed by counting frames). A stamp more than 1.5
//!   periods after the previous one, a stamp that goes back, or a jump in the rmw_zenoh attachment's
//!   sequence number is a **gap**: the block so far is sent and the next block's sequence number jumps,
//!   so the daemon resets its windows there, as it does for a gap in iceoryx2 samples. A message type
//!   that carries a block of samples with its own rate ([`Ros2Mode::Block`]) is one block a message.
//! - **Bounds**: a message over `max_message_bytes` is refused before decoding; the decoder checks
//!   every sequence count against the bytes left (so a sequence is at most the message long) and
//!   allocates nothing per count; at most [`robodiag_io::log::ros2::MAX_ROS_CHANNELS`] values a
//!   message; the queue to the iceoryx2 publisher holds `[ros2] input_queue` blocks, and a block that
//!   finds it full is dropped and counted ([`InputStats::dropped`]), reported in the log and on the
//!   fleet key `robodiag/<robot>/bridge`.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use robodiag_edge_daemon::daemon::publish::{BlockOut, SamplePublisher};
use robodiag_edge_daemon::wire;
use robodiag_io::log::ros2::cdr::Decoded;
use robodiag_io::log::ros2::{Ros2ChannelPlan, Ros2Mode, Ros2Refusal};

use crate::config::InputConfig;

/// Header stamps used to estimate the rate when the entry gives none.
pub const RATE_ESTIMATE_FRAMES: usize = 32;
/// A partial block is sent when no message came for this long (the end of a burst reaches the daemon).
pub const IDLE_FLUSH: Duration = Duration::from_millis(200);

/// Why an input cannot go on, or a message was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// The message is larger than `max_message_bytes`.
    #[error("{topic}: message of {len} bytes, at most {max} (max_message_bytes)")]
    TooLarge {
        /// The topic.
        topic: String,
        /// Its length.
        len: usize,
        /// The limit.
        max: usize,
    },
    /// The CDR does not decode by the definition.
    #[error("{topic}: {detail}")]
    Decode {
        /// The topic.
        topic: String,
        /// The decoder's reason.
        detail: String,
    },
    /// The first message shows the entry cannot work (a channel path it lacks, too many channels…).
    #[error("{topic}: {detail}")]
    Unusable {
        /// The topic.
        topic: String,
        /// Why.
        detail: String,
    },
}

/// Counters of one input (shared between the Zenoh callback, the publisher thread and the reports).
#[derive(Debug, Default)]
pub struct InputStats {
    /// Messages received.
    pub messages: AtomicU64,
    /// Messages refused (too large, not decodable, or the input is unusable).
    pub refused: AtomicU64,
    /// Gaps seen (stamps or attachment sequence numbers).
    pub gaps: AtomicU64,
    /// Blocks made.
    pub blocks: AtomicU64,
    /// Blocks dropped because the queue to the iceoryx2 publisher was full.
    pub dropped: AtomicU64,
    /// Blocks sent over iceoryx2.
    pub published: AtomicU64,
    /// Blocks sent that reached no subscriber (no daemon).
    pub unreached: AtomicU64,
}

impl InputStats {
    /// The counters as JSON.
    pub fn json(&self) -> serde_json::Value {
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        serde_json::json!({
            "messages": g(&self.messages),
            "refused": g(&self.refused),
            "gaps": g(&self.gaps),
            "blocks": g(&self.blocks),
            "dropped": g(&self.dropped),
            "published": g(&self.published),
            "unreached": g(&self.unreached),
        })
    }
}

/// One block made from messages, owned, on its way to the publisher thread.
#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// The input's index.
    pub input: usize,
    /// Channel names.
    pub names: Arc<[String]>,
    /// Rate, Hz.
    pub rate_hz: f64,
    /// Sequence number (a jump is a gap).
    pub sequence: u64,
    /// Time of the first frame, ns.
    pub t_first_ns: u64,
    /// Interleaved samples.
    pub samples: Vec<f32>,
}

/// Turns one input's messages into blocks (sans-IO: the Zenoh callback feeds it, tests too).
#[derive(Debug)]
pub struct InputDecoder {
    index: usize,
    cfg: InputConfig,
    plan: Ros2ChannelPlan,
    scratch: Decoded,
    values: Vec<f32>,
    /// Learnt from the first message: which values are channels, and their names.
    pick: Option<(Vec<usize>, Arc<[String]>)>,
    unusable: Option<InputError>,
    /// The block being filled.
    pending: Vec<f32>,
    pending_frames: usize,
    pending_t0: Option<u64>,
    /// Stamps kept to estimate the rate (before it is known).
    stamps: Vec<u64>,
    rate_hz: Option<f64>,
    last_stamp: Option<u64>,
    last_attachment_seq: Option<i64>,
    /// Frames counted since the start (types without a header).
    clock_frames: u64,
    next_sequence: u64,
    last_arrival: Option<Instant>,
    /// Gaps seen.
    pub gaps: u64,
    /// Blocks made.
    pub blocks: u64,
}

impl InputDecoder {
    /// A decoder for input `index`.
    ///
    /// # Errors
    ///
    /// [`InputError::Unusable`] when the definition does not parse (the config check parses it too).
    pub fn new(index: usize, cfg: InputConfig) -> Result<Self, InputError> {
        let plan = Ros2ChannelPlan::new(&cfg.type_name, &cfg.definition).map_err(|e| {
            InputError::Unusable {
                topic: cfg.topic.clone(),
                detail: e.to_string(),
            }
        })?;
        Ok(Self {
            index,
            rate_hz: cfg.rate_hz,
            cfg,
            plan,
            scratch: Decoded::default(),
            values: Vec::new(),
            pick: None,
            unusable: None,
            pending: Vec::new(),
            pending_frames: 0,
            pending_t0: None,
            stamps: Vec::new(),
            last_stamp: None,
            last_attachment_seq: None,
            clock_frames: 0,
            next_sequence: 0,
            last_arrival: None,
            gaps: 0,
            blocks: 0,
        })
    }

    /// The entry.
    pub fn config(&self) -> &InputConfig {
        &self.cfg
    }

    /// The channel names, once the first message is in.
    pub fn channel_names(&self) -> Option<&[String]> {
        self.pick.as_ref().map(|(_, n)| &n[..])
    }

    /// The rate in use (stated, or estimated once enough stamps came).
    pub fn rate_hz(&self) -> Option<f64> {
        self.rate_hz
    }

    fn unusable(&mut self, detail: String) -> InputError {
        let e = InputError::Unusable {
            topic: self.cfg.topic.clone(),
            detail,
        };
        self.unusable = Some(e.clone());
        e
    }

    /// Learns the channels from the first message.
    fn learn(&mut self, payload: &[u8]) -> Result<(), InputError> {
        let topic = self.cfg.topic.clone();
        match self.plan.learn(payload, &mut self.scratch) {
            Err(e) => {
                return Err(InputError::Decode {
                    topic,
                    detail: e.to_string(),
                });
            }
            Ok(Err(Ros2Refusal::NoNumericFields)) => {
                return Err(
                    self.unusable("the message has no numeric field outside its header".into())
                );
            }
            Ok(Err(Ros2Refusal::TooManyChannels)) => {
                return Err(self.unusable(format!(
                    "the message has more than {} values",
                    robodiag_io::log::ros2::MAX_ROS_CHANNELS
                )));
            }
            Ok(Ok(())) => {}
        }
        let available: Vec<String> = match self.plan.mode {
            Ros2Mode::Frames => self.plan.channels.clone(),
            Ros2Mode::Block { .. } => {
                let m = self.plan.decode(payload, &mut self.scratch).map_err(|e| {
                    InputError::Decode {
                        topic: topic.clone(),
                        detail: e.to_string(),
                    }
                })?;
                self.plan.block_channels(m.block.map_or(1, |b| b.1))
            }
        };
        let (idx, names): (Vec<usize>, Vec<String>) = if self.cfg.channels.is_empty() {
            ((0..available.len()).collect(), available.clone())
        } else {
            let mut idx = Vec::new();
            let mut names = Vec::new();
            for (path, name) in &self.cfg.channels {
                let Some(i) = available.iter().position(|a| a == path) else {
                    let shown: Vec<&str> = available.iter().take(48).map(String::as_str).collect();
                    return Err(self.unusable(format!(
                        "channels: {} has no numeric field {path:?} (it has {}{})",
                        self.cfg.type_name,
                        shown.join(", "),
                        if available.len() > 48 { ", …" } else { "" }
                    )));
                };
                idx.push(i);
                names.push(name.clone());
            }
            (idx, names)
        };
        if names.len() > wire::MAX_CHANNELS {
            return Err(self.unusable(format!(
                "{} channels, at most {} fit a sample block: pick fields with `channels`",
                names.len(),
                wire::MAX_CHANNELS
            )));
        }
        let joined = names.iter().map(String::len).sum::<usize>() + names.len().saturating_sub(1);
        if joined > wire::CHANNEL_NAMES_LEN
            || !names.iter().all(|n| robodiag::channels::valid_name(n))
        {
            return Err(self.unusable(format!(
                "channel names {:?} do not fit a sample block (at most {} bytes joined, no commas): name them with `channels`",
                names.join(","),
                wire::CHANNEL_NAMES_LEN
            )));
        }
        self.pick = Some((idx, names.into()));
        Ok(())
    }

    fn frames_per_block(&self) -> usize {
        let n = self.pick.as_ref().map_or(1, |(i, _)| i.len().max(1));
        self.cfg.block_frames.clamp(1, wire::BLOCK_CAPACITY / n)
    }

    /// Takes one message (its CDR payload and the rmw_zenoh attachment's sequence number, if any);
    /// completed blocks go to `out`.
    ///
    /// # Errors
    ///
    /// [`InputError`]: the message is refused (the input goes on), or the input is unusable (every
    /// later message is refused with the same error).
    pub fn on_message(
        &mut self,
        payload: &[u8],
        attachment_seq: Option<i64>,
        out: &mut dyn FnMut(Block),
    ) -> Result<(), InputError> {
        self.last_arrival = Some(Instant::now());
        if let Some(e) = &self.unusable {
            return Err(e.clone());
        }
        if payload.len() > self.cfg.max_message_bytes {
            return Err(InputError::TooLarge {
                topic: self.cfg.topic.clone(),
                len: payload.len(),
                max: self.cfg.max_message_bytes,
            });
        }
        if self.pick.is_none() {
            self.learn(payload)?;
        }
        let m = self
            .plan
            .decode(payload, &mut self.scratch)
            .map_err(|e| InputError::Decode {
                topic: self.cfg.topic.clone(),
                detail: e.to_string(),
            })?;
        self.values.clear();
        self.plan.push_samples(&self.scratch, &mut self.values);
        let Some((idx, names)) = self.pick.clone() else {
            return Ok(());
        };
        let seq_gap = match (self.last_attachment_seq, attachment_seq) {
            (Some(a), Some(b)) => b != a.wrapping_add(1),
            _ => false,
        };
        if attachment_seq.is_some() {
            self.last_attachment_seq = attachment_seq;
        }
        if let Some((rate, channels)) = m.block {
            return self.on_block_message(m.stamp_ns, rate, channels, &idx, &names, seq_gap, out);
        }
        // Frame mode: one frame a message.
        let stamp = m.stamp_ns;
        let mut gap = seq_gap;
        if let (Some(t), Some(last)) = (stamp, self.last_stamp) {
            let period = self.rate_hz.map(|r| 1e9 / r);
            let back = t <= last;
            let late = period.is_some_and(|p| (t - last.min(t)) as f64 > 1.5 * p);
            gap |= back || late;
        }
        if gap {
            self.stats_gap();
            self.flush(out);
            self.next_sequence += 1; // the jump the daemon sees as a gap (the rate is kept)
        }
        if stamp.is_some() {
            self.last_stamp = stamp;
        }
        let t = stamp.unwrap_or_else(|| {
            // No header: the stated rate counts the frames (a gap by sequence adds its frames).
            let period = 1e9 / self.rate_hz.unwrap_or(1.0);
            (self.clock_frames as f64 * period) as u64
        });
        self.clock_frames += 1;
        if self.pending_frames == 0 {
            self.pending_t0 = Some(t);
        }
        for &i in idx.iter() {
            self.pending
                .push(self.values.get(i).copied().unwrap_or(f32::NAN));
        }
        self.pending_frames += 1;
        if self.rate_hz.is_none() {
            if let Some(t) = stamp {
                self.stamps.push(t);
            }
            if self.stamps.len() >= RATE_ESTIMATE_FRAMES {
                self.rate_hz = robodiag_io::rate::median_positive_step(&self.stamps)
                    .map(|step| 1e9 / step as f64);
                self.stamps.clear();
            }
        }
        if self.pending_frames >= self.frames_per_block() && self.rate_hz.is_some() {
            self.flush(out);
        }
        Ok(())
    }

    fn stats_gap(&mut self) {
        self.gaps += 1;
    }

    #[allow(clippy::too_many_arguments)]
    fn on_block_message(
        &mut self,
        stamp: Option<u64>,
        rate: f64,
        channels: usize,
        idx: &[usize],
        names: &Arc<[String]>,
        gap: bool,
        out: &mut dyn FnMut(Block),
    ) -> Result<(), InputError> {
        let available = channels.max(1);
        let frames = self.values.len() / available;
        if gap {
            self.stats_gap();
            self.next_sequence += 1;
        }
        let t0 = stamp.unwrap_or_else(|| (self.clock_frames as f64 * 1e9 / rate) as u64);
        self.clock_frames += frames as u64;
        let per = self.frames_per_block().max(1);
        for start in (0..frames).step_by(per) {
            let end = (start + per).min(frames);
            let mut samples = Vec::with_capacity((end - start) * idx.len());
            for f in start..end {
                for &i in idx {
                    samples.push(self.values[f * available + i]);
                }
            }
            out(Block {
                input: self.index,
                names: Arc::clone(names),
                rate_hz: rate,
                sequence: self.next_sequence,
                t_first_ns: t0 + (start as f64 * 1e9 / rate) as u64,
                samples,
            });
            self.next_sequence += 1;
            self.blocks += 1;
        }
        Ok(())
    }

    /// Sends the block being filled, if any (its rate: the stated or estimated one, else estimated
    /// from the stamps so far, else none and the frames are dropped as a gap).
    pub fn flush(&mut self, out: &mut dyn FnMut(Block)) {
        if self.pending_frames == 0 {
            return;
        }
        let rate = self.rate_hz.or_else(|| {
            robodiag_io::rate::median_positive_step(&self.stamps).map(|s| 1e9 / s as f64)
        });
        let names = self.pick.as_ref().map(|(_, n)| Arc::clone(n));
        if let (Some(rate), Some(names)) = (rate, names) {
            out(Block {
                input: self.index,
                names,
                rate_hz: rate,
                sequence: self.next_sequence,
                t_first_ns: self.pending_t0.unwrap_or(0),
                samples: std::mem::take(&mut self.pending),
            });
            self.blocks += 1;
        } else {
            self.gaps += 1;
        }
        self.next_sequence += 1;
        self.pending.clear();
        self.pending_frames = 0;
        self.pending_t0 = None;
    }

    /// Flushes a partial block when no message came for [`IDLE_FLUSH`].
    pub fn flush_idle(&mut self, now: Instant, out: &mut dyn FnMut(Block)) {
        if self
            .last_arrival
            .is_some_and(|t| now.saturating_duration_since(t) >= IDLE_FLUSH)
        {
            self.flush(out);
        }
    }
}

/// The sequence number of an rmw_zenoh attachment (its first 8 bytes, `int64` little-endian).
pub fn attachment_sequence(attachment: &[u8]) -> Option<i64> {
    let b: [u8; 8] = attachment.get(..8)?.try_into().ok()?;
    Some(i64::from_le_bytes(b))
}

struct Live {
    decoder: Mutex<InputDecoder>,
    stats: InputStats,
}

impl Live {
    fn take(&self, payload: &[u8], seq: Option<i64>, queue: &SyncSender<Block>) {
        self.stats.messages.fetch_add(1, Ordering::Relaxed);
        let mut d = self.decoder.lock().unwrap_or_else(PoisonError::into_inner);
        let (gaps, blocks) = (d.gaps, d.blocks);
        let r = d.on_message(payload, seq, &mut |b| self.enqueue(queue, b));
        self.account(&d, gaps, blocks);
        if let Err(e) = r {
            let n = self.stats.refused.fetch_add(1, Ordering::Relaxed);
            // The first refusal and then every 1000th: a bad publisher must not flood the log.
            if n.is_multiple_of(1000) {
                tracing::error!(refused = n + 1, "ROS 2 input: {e}");
            }
        }
    }

    fn account(&self, d: &InputDecoder, gaps: u64, blocks: u64) {
        self.stats.gaps.fetch_add(d.gaps - gaps, Ordering::Relaxed);
        self.stats
            .blocks
            .fetch_add(d.blocks - blocks, Ordering::Relaxed);
    }

    fn enqueue(&self, queue: &SyncSender<Block>, b: Block) {
        match queue.try_send(b) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                let n = self.stats.dropped.fetch_add(1, Ordering::Relaxed);
                if n.is_multiple_of(100) {
                    tracing::warn!(
                        dropped = n + 1,
                        "ROS 2 input: the queue to the daemon is full, a block was dropped"
                    );
                }
            }
            Err(TrySendError::Disconnected(_)) => {
                self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    fn flush_idle(&self, now: Instant, queue: &SyncSender<Block>) {
        let mut d = self.decoder.lock().unwrap_or_else(PoisonError::into_inner);
        let (gaps, blocks) = (d.gaps, d.blocks);
        d.flush_idle(now, &mut |b| self.enqueue(queue, b));
        self.account(&d, gaps, blocks);
    }
}

/// The running inputs: one Zenoh subscriber per entry, and the thread that publishes their blocks to
/// the daemon. Dropping it undeclares the subscribers and ends the thread.
pub struct Inputs {
    live: Arc<Vec<Live>>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    queue: Option<SyncSender<Block>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _tokens: Vec<zenoh::liveliness::LivelinessToken>,
    thread: Option<std::thread::JoinHandle<()>>,
    /// The topics and their data key expressions.
    pub keys: Vec<(String, String)>,
}

impl std::fmt::Debug for Inputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Inputs")
            .field("keys", &self.keys)
            .finish_non_exhaustive()
    }
}

/// `pkg/msg/Type` as DDS names it: `pkg::msg::dds_::Type_`.
pub fn dds_type_name(type_name: &str) -> String {
    match type_name.rsplit_once('/') {
        Some((pkg, ty)) => format!("{}::dds_::{ty}_", pkg.replace('/', "::")),
        None => format!("{type_name}_"),
    }
}

impl Inputs {
    /// Declares the subscribers (and their rmw_zenoh liveliness tokens when the type hash is known)
    /// and starts the publisher thread on the daemon's sample service (`<prefix>robodiag/samples`).
    ///
    /// # Errors
    ///
    /// [`crate::BridgeError`]: a definition that does not parse, Zenoh, or the shared-memory service.
    pub fn start(
        session: &zenoh::Session,
        cfg: &crate::config::BridgeConfig,
        prefix: Option<&str>,
    ) -> Result<Self, crate::BridgeError> {
        use zenoh::Wait as _;
        let mut live = Vec::new();
        for (i, c) in cfg.inputs.iter().enumerate() {
            let decoder = InputDecoder::new(i, c.clone())
                .map_err(|e| crate::BridgeError::Input(e.to_string()))?;
            live.push(Live {
                decoder: Mutex::new(decoder),
                stats: InputStats::default(),
            });
        }
        let live = Arc::new(live);
        let (tx, rx) = std::sync::mpsc::sync_channel::<Block>(cfg.input_queue);
        // The publisher is opened here, so a service that cannot be opened fails the start.
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let prefix = prefix.map(str::to_owned);
        let for_thread = Arc::clone(&live);
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let stop_thread = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("robodiag-bridge-in".into())
            .spawn(move || {
                publish_thread(prefix.as_deref(), &rx, &for_thread, &stop_thread, &ready_tx);
            })
            .map_err(|e| crate::BridgeError::Input(format!("spawn the input thread: {e}")))?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(crate::BridgeError::Transport(e)),
            Err(_) => return Err(crate::BridgeError::Input("the input thread ended".into())),
        }
        let zid = session.zid().to_string();
        let mut subscribers = Vec::new();
        let mut tokens = Vec::new();
        let mut keys = Vec::new();
        for (i, c) in cfg.inputs.iter().enumerate() {
            let dds = dds_type_name(&c.type_name);
            let key = crate::ros2::topic_key(
                cfg.domain_id,
                &c.topic,
                &dds,
                c.type_hash.as_deref().unwrap_or("*"),
            );
            let lv = Arc::clone(&live);
            let q = tx.clone();
            let sub = session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let payload = sample.payload().to_bytes();
                    let seq = sample
                        .attachment()
                        .and_then(|a| attachment_sequence(&a.to_bytes()));
                    lv[i].take(&payload, seq, &q);
                })
                .wait()
                .map_err(crate::zerr("declare a ROS 2 input subscriber"))?;
            subscribers.push(sub);
            let token_hash = c
                .type_hash
                .as_deref()
                .or((c.type_name == robodiag_io::log::cdr_imu::IMU_SCHEMA_NAME)
                    .then_some(crate::ros2::IMU_TYPE_HASH));
            if let Some(hash) = token_hash {
                let entity = 100 + u32::try_from(i).unwrap_or(0);
                let t = crate::ros2::subscriber_token(
                    cfg.domain_id,
                    &zid,
                    0,
                    entity,
                    &cfg.namespace,
                    &c.topic,
                    &dds,
                    hash,
                );
                tokens.push(
                    session
                        .liveliness()
                        .declare_token(t)
                        .wait()
                        .map_err(crate::zerr("declare a liveliness token"))?,
                );
            }
            keys.push((c.topic.clone(), key));
        }
        Ok(Self {
            live,
            stop,
            queue: Some(tx),
            _subscribers: subscribers,
            _tokens: tokens,
            thread: Some(thread),
            keys,
        })
    }

    /// Sends partial blocks of inputs that went quiet ([`IDLE_FLUSH`]); call it on every tick.
    pub fn tick(&self) {
        if let Some(q) = &self.queue {
            let now = Instant::now();
            for l in self.live.iter() {
                l.flush_idle(now, q);
            }
        }
    }

    /// Every input's counters, by topic.
    pub fn stats_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        for l in self.live.iter() {
            let d = l.decoder.lock().unwrap_or_else(PoisonError::into_inner);
            let mut s = l.stats.json();
            s["sensor"] = d.config().sensor.clone().into();
            s["rate_hz"] = d.rate_hz().into();
            m.insert(d.config().topic.clone(), s);
        }
        serde_json::Value::Object(m)
    }

    /// Blocks dropped for a full queue, over every input.
    pub fn dropped(&self) -> u64 {
        self.live
            .iter()
            .map(|l| l.stats.dropped.load(Ordering::Relaxed))
            .sum()
    }

    /// Flushes what is pending, waits (up to `timeout`) until the publisher thread sent everything
    /// queued, and stops it.
    pub fn finish(mut self, timeout: Duration) -> serde_json::Value {
        self._subscribers.clear();
        if let Some(q) = &self.queue {
            for l in self.live.iter() {
                let mut d = l.decoder.lock().unwrap_or_else(PoisonError::into_inner);
                let (gaps, blocks) = (d.gaps, d.blocks);
                d.flush(&mut |b| l.enqueue(q, b));
                l.account(&d, gaps, blocks);
            }
        }
        self.queue = None;
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let deadline = Instant::now() + timeout;
            while !t.is_finished() && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(10));
            }
            if t.is_finished() {
                let _ = t.join();
            }
        }
        self.stats_json()
    }
}

impl Drop for Inputs {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn publish_thread(
    prefix: Option<&str>,
    rx: &Receiver<Block>,
    live: &[Live],
    stop: &std::sync::atomic::AtomicBool,
    ready: &std::sync::mpsc::Sender<Result<(), robodiag_edge_daemon::transport::TransportError>>,
) {
    let mut publisher = match SamplePublisher::open("robodiag-bridge-in", prefix, None) {
        Ok(p) => {
            let _ = ready.send(Ok(()));
            p
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let sensors: Vec<String> = live
        .iter()
        .map(|l| {
            l.decoder
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .config()
                .sensor
                .clone()
        })
        .collect();
    loop {
        // After `stop`, what is queued is still sent; then the thread ends.
        let b = match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(b) => b,
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) if !stop.load(Ordering::Relaxed) => {
                continue;
            }
            Err(_) => break,
        };
        let n_channels = b.names.len();
        let r = publisher.send(&BlockOut {
            sensor: &sensors[b.input],
            n_channels,
            names: &b.names,
            rate_hz: b.rate_hz,
            sequence: b.sequence,
            t_first_ns: b.t_first_ns,
            flags: 0,
            sensor_id: u32::try_from(b.input).unwrap_or(u32::MAX),
            samples: &b.samples,
        });
        let stats = &live[b.input].stats;
        match r {
            Ok(reached) => {
                stats.published.fetch_add(1, Ordering::Relaxed);
                if reached == 0 {
                    stats.unreached.fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(e) => {
                stats.refused.fetch_add(1, Ordering::Relaxed);
                tracing::error!("ROS 2 input: publishing a block failed: {e}");
            }
        }
    }
    let r = publisher.finish();
    tracing::info!(
        "ROS 2 inputs: {} blocks ({} frames) to {:?}; {} reached no daemon, {} undelivered",
        r.sent,
        r.frames,
        publisher.service(),
        r.unreached,
        r.undelivered
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::BridgeConfig;
    use robodiag_io::log::cdr_imu::{Imu, encode_imu};

    fn imu_input(extra: &str) -> InputConfig {
        let c = BridgeConfig::from_toml_str(&format!(
            "[[ros2.input]]\ntopic = \"/imu\"\ntype = \"sensor_msgs/msg/Imu\"\nsensor = \"j3\"\nblock_frames = 8\n{extra}\n[ros2.input.channels]\nlinear_acceleration.z = \"vibration\"\nangular_velocity.x = \"gyro\"\n"
        ))
        .unwrap();
        c.inputs[0].clone()
    }

    fn imu(t_ns: u64, z: f64) -> Vec<u8> {
        let mut out = Vec::new();
        encode_imu(
            &Imu {
                stamp_sec: (t_ns / 1_000_000_000) as i32,
                stamp_nanosec: (t_ns % 1_000_000_000) as u32,
                frame_id: "imu_link".into(),
                angular_velocity: [-z, 0.0, 0.0],
                linear_acceleration: [0.0, 0.0, z],
                ..Imu::default()
            },
            &mut out,
        );
        out
    }

    fn feed(d: &mut InputDecoder, msgs: impl IntoIterator<Item = (u64, f64)>) -> Vec<Block> {
        let mut out = Vec::new();
        for (i, (t, z)) in msgs.into_iter().enumerate() {
            d.on_message(&imu(t, z), Some(i as i64), &mut |b| out.push(b))
                .unwrap();
        }
        out
    }

    #[test]
    fn imu_fields_become_named_channels_in_blocks_at_the_stated_rate() {
        let mut d = InputDecoder::new(0, imu_input("rate_hz = 1000.0")).unwrap();
        let t0 = 5_000_000_000u64;
        let blocks = feed(&mut d, (0..20).map(|i| (t0 + i * 1_000_000, i as f64)));
        // Sorted by field path: angular_velocity.x, then linear_acceleration.z.
        assert_eq!(d.channel_names().unwrap(), ["gyro", "vibration"]);
        assert_eq!(
            blocks.len(),
            2,
            "20 frames in blocks of 8: two full, 4 pending"
        );
        assert_eq!(blocks[0].sequence, 0);
        assert_eq!(blocks[1].sequence, 1);
        assert_eq!(blocks[0].t_first_ns, t0);
        assert_eq!(blocks[1].t_first_ns, t0 + 8_000_000);
        assert_eq!(blocks[0].rate_hz, 1000.0);
        assert_eq!(&blocks[0].samples[..4], &[-0.0, 0.0, -1.0, 1.0]);
        let mut rest = Vec::new();
        d.flush(&mut |b| rest.push(b));
        assert_eq!(rest.len(), 1);
        assert_eq!(rest[0].samples.len(), 4 * 2);
        assert_eq!(rest[0].sequence, 2);
    }

    #[test]
    fn the_rate_is_estimated_from_the_stamps_and_gaps_jump_the_sequence() {
        let mut d = InputDecoder::new(0, imu_input("")).unwrap();
        let period = 400_000u64; // 2.5 kHz
        let mut msgs: Vec<(u64, f64)> = (0..40).map(|i| (i * period, 0.5)).collect();
        // 10 messages lost: the stamps jump by 11 periods.
        msgs.extend((50..66).map(|i| (i * period, 0.5)));
        let mut out = Vec::new();
        for (i, (t, z)) in msgs.iter().enumerate() {
            // The attachment sequence jumps with the stamps.
            let seq = if i < 40 { i as i64 } else { i as i64 + 10 };
            d.on_message(&imu(*t, *z), Some(seq), &mut |b| out.push(b))
                .unwrap();
        }
        d.flush(&mut |b| out.push(b));
        assert_eq!(d.gaps, 1, "one gap, counted once");
        assert_eq!(
            d.rate_hz(),
            Some(2500.0),
            "estimated once, kept across the gap"
        );
        assert!(
            out.iter().all(|b| (b.rate_hz - 2500.0).abs() < 1e-6),
            "{:?}",
            out.iter().map(|b| b.rate_hz).collect::<Vec<_>>()
        );
        let after = out
            .iter()
            .position(|b| b.t_first_ns == 50 * period)
            .unwrap();
        assert_eq!(
            out[after].sequence,
            out[after - 1].sequence + 2,
            "the block after the gap jumps one sequence number"
        );
        let frames: usize = out.iter().map(|b| b.samples.len() / 2).sum();
        assert_eq!(frames, 56, "every frame that came is sent");
    }

    #[test]
    fn bad_messages_are_refused_and_a_missing_field_makes_the_input_unusable() {
        let mut d =
            InputDecoder::new(0, imu_input("rate_hz = 100.0\nmax_message_bytes = 400")).unwrap();
        let mut out = Vec::new();
        let good = imu(0, 1.0);
        let e = d
            .on_message(&good[..good.len() - 3], None, &mut |b| out.push(b))
            .unwrap_err();
        assert!(matches!(e, InputError::Decode { .. }), "{e}");
        let big = vec![0u8; 401];
        let e = d.on_message(&big, None, &mut |b| out.push(b)).unwrap_err();
        assert!(e.to_string().contains("at most 400"), "{e}");
        d.on_message(&good, None, &mut |b| out.push(b)).unwrap();
        // A big-endian header is another encapsulation the decoder reads; garbage is refused.
        let e = d
            .on_message(&[9, 9, 0, 0, 1, 2], None, &mut |b| out.push(b))
            .unwrap_err();
        assert!(e.to_string().contains("encapsulation"), "{e}");

        let c = BridgeConfig::from_toml_str(
            "[[ros2.input]]\ntopic = \"/imu\"\ntype = \"sensor_msgs/msg/Imu\"\nsensor = \"j3\"\nrate_hz = 10.0\n[ros2.input.channels]\n\"linear_acceleration.w\" = \"v\"\n",
        )
        .unwrap();
        let mut d = InputDecoder::new(0, c.inputs[0].clone()).unwrap();
        let e = d.on_message(&good, None, &mut |b| out.push(b)).unwrap_err();
        assert!(
            e.to_string()
                .contains("no numeric field \"linear_acceleration.w\""),
            "{e}"
        );
        assert!(
            e.to_string().contains("linear_acceleration.z"),
            "names what it has: {e}"
        );
        // Unusable stays unusable.
        assert_eq!(
            d.on_message(&good, None, &mut |b| out.push(b)).unwrap_err(),
            e
        );
        // Every field of an Imu (37) is more than a block holds.
        let c = BridgeConfig::from_toml_str(
            "[[ros2.input]]\ntopic = \"/imu\"\ntype = \"sensor_msgs/msg/Imu\"\nsensor = \"j3\"\n",
        )
        .unwrap();
        let mut d = InputDecoder::new(0, c.inputs[0].clone()).unwrap();
        let e = d.on_message(&good, None, &mut |b| out.push(b)).unwrap_err();
        assert!(e.to_string().contains("pick fields with `channels`"), "{e}");
    }

    #[test]
    fn a_message_type_given_by_its_definition() {
        // A wrench with a fixed array and a nested type, no header: the stated rate counts frames.
        let c = BridgeConfig::from_toml_str(
            "[[ros2.input]]\ntopic = \"/ft\"\ntype = \"demo/msg/Ft\"\nsensor = \"wrist\"\nrate_hz = 500.0\nblock_frames = 2\n\
             definition = \"\"\"\nuint8 id\ndemo/Vec3 force\nfloat32[2] extra\n================\nMSG: demo/Vec3\nfloat64 x\nfloat64 y\nfloat64 z\n\"\"\"\n",
        )
        .unwrap();
        let mut d = InputDecoder::new(0, c.inputs[0].clone()).unwrap();
        let msg = |k: f64| {
            let mut m = vec![0, 1, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0];
            for v in [k, 2.0 * k, 3.0 * k] {
                m.extend_from_slice(&v.to_le_bytes());
            }
            for v in [0.5f32, -0.5] {
                m.extend_from_slice(&v.to_le_bytes());
            }
            m
        };
        let mut out = Vec::new();
        for k in 0..4 {
            d.on_message(&msg(f64::from(k)), None, &mut |b| out.push(b))
                .unwrap();
        }
        assert_eq!(
            d.channel_names().unwrap(),
            [
                "id", "force.x", "force.y", "force.z", "extra[0]", "extra[1]"
            ]
        );
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].t_first_ns, 4_000_000, "frame 2 at 500 Hz");
        assert_eq!(&out[1].samples[..6], &[7.0, 2.0, 4.0, 6.0, 0.5, -0.5]);
    }

    #[test]
    fn dds_names_and_the_attachment_sequence() {
        assert_eq!(
            dds_type_name("sensor_msgs/msg/Imu"),
            "sensor_msgs::msg::dds_::Imu_"
        );
        let a = crate::ros2::attachment(42, 7, &[0; 16]);
        assert_eq!(attachment_sequence(&a), Some(42));
        assert_eq!(attachment_sequence(&a[..7]), None);
    }
}
