//! `robodiag publish LOG.mcap|X.npy`: a sensor stand-in that publishes recorded samples into shared
//! memory, in real time × `--speed` (`--speed 0`: as fast as the subscriber takes them).
//!
//! - An MCAP log is published block by block in log-time order, every sensor of it (or `--sensor NAME`
//!   only), each block as one [`wire::SampleBlock`] (blocks above the wire capacity are split).
//! - An `.npy` is one sensor: a 1-D array is one channel, a 2-D array is (frames, channels) with at most
//!   [`wire::MAX_CHANNELS`] channels; `--fs HZ` is required, `--sensor` names it (default: the file stem),
//!   `--block` sets the frames per block (default 256).
//!
//! Sequence numbers count up per sensor; a gap in the log stays a gap. With `--loop` every pass after the
//! first starts a new stream (a sequence jump and [`wire::FLAG_STREAM_START`]), so the daemon resets the
//! sensor instead of splicing the end of the recording onto its start.
//!
//! It waits (up to `--wait-subscriber` seconds) for a subscriber before publishing, so nothing is sent
//! into the void, and it honours backpressure: a full subscriber buffer makes it wait up to 2 s per block
//! before counting the block as undelivered. It reports what it sent on stderr, with what may not have
//! arrived: blocks that reached no subscriber (no daemon, or a daemon gone and not yet restarted), and
//! blocks sent while a subscriber was dead (a daemon killed with SIGKILL stays connected until its
//! resources are cleaned up, which this publisher does every 0.5 s: the blocks sent since the previous
//! check are counted as possibly lost to it), besides deliveries refused by a full buffer.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;

use robodiag_edge_daemon::daemon::publish::{BlockOut, SamplePublisher};
use robodiag_edge_daemon::wire;
use robodiag_io::log::{LogBlock, LogError, LogReader};
use robodiag_io::npy::{NpyArray, NpyData};

/// Arguments of `robodiag publish`.
#[derive(Debug, Clone, Args)]
pub struct PublishArgs {
    /// The recording: an MCAP sample log or an `.npy` signal.
    pub input: PathBuf,
    /// Multiple of real time (0: as fast as the subscriber takes them).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Start again at the end, until interrupted.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// MCAP: publish only this sensor. `.npy`: the sensor's name (default: the file stem).
    #[arg(long)]
    pub sensor: Option<String>,
    /// `.npy`: the sample rate in Hz (required for `.npy`).
    #[arg(long)]
    pub fs: Option<f64>,
    /// `.npy`: frames per block.
    #[arg(long, default_value_t = 256)]
    pub block: usize,
    /// Channel names (comma-separated). `.npy`: the names of its columns (default: unnamed). MCAP:
    /// publish only these channels of each sensor, in this order (a sensor without them all is an
    /// error; e.g. `linear_acceleration.z` of a ROS 2 Imu, whose 37 fields do not fit a block).
    #[arg(long, value_delimiter = ',')]
    pub channels: Vec<String>,
    /// Prepended to the default service name.
    #[arg(long)]
    pub prefix: Option<String>,
    /// The sample service (default `<prefix>robodiag/samples`).
    #[arg(long)]
    pub service: Option<String>,
    /// Seconds to wait for a subscriber before publishing anyway (0: do not wait).
    #[arg(long, default_value_t = 10.0)]
    pub wait_subscriber: f64,
    /// Stop after this many blocks (testing: a publisher killed mid-stream is simulated with SIGKILL).
    #[arg(long)]
    pub max_blocks: Option<u64>,
    /// First sequence number of every sensor (a restarted sensor can continue its numbering).
    #[arg(long, default_value_t = 0)]
    pub first_sequence: u64,
}

/// One block to publish, borrowed from a block of the recording.
struct Item<'a> {
    sensor: &'a str,
    n_channels: usize,
    /// Channel names (empty: unnamed).
    names: &'a [String],
    rate: f64,
    t_first_ns: u64,
    /// Sequence in the source (gaps preserved).
    sequence: u64,
    samples: &'a [f32],
}

/// The recording: an `.npy`'s blocks in memory, or an MCAP log whose blocks stream from the file on
/// every pass (never held whole).
enum Recording {
    /// The blocks, and whether `--channels` named the columns (else they go unnamed).
    Npy(Vec<LogBlock>, bool),
    Log {
        reader: Box<LogReader>,
        sensor: Option<String>,
    },
}

impl Recording {
    /// Whether the channels go out with their names.
    fn named(&self) -> bool {
        match self {
            Self::Npy(_, named) => *named,
            Self::Log { .. } => true,
        }
    }

    /// A block as it is published: an MCAP block with only the `--channels` chosen.
    fn select<'b>(
        &self,
        b: Cow<'b, LogBlock>,
        chosen: &[String],
    ) -> anyhow::Result<Cow<'b, LogBlock>> {
        match self {
            Self::Npy(..) => Ok(b),
            Self::Log { .. } => select_channels(b, chosen),
        }
    }

    /// The blocks in log-time order, every sensor or the chosen one.
    fn blocks(&self) -> Box<dyn Iterator<Item = Result<Cow<'_, LogBlock>, LogError>> + '_> {
        match self {
            Self::Npy(blocks, _) => Box::new(blocks.iter().map(|b| Ok(Cow::Borrowed(b)))),
            Self::Log {
                reader,
                sensor: Some(s),
            } => Box::new(reader.blocks_of(&[s]).map(|b| b.map(Cow::Owned))),
            Self::Log {
                reader,
                sensor: None,
            } => Box::new(reader.blocks().map(|b| b.map(Cow::Owned))),
        }
    }
}

fn load(args: &PublishArgs) -> anyhow::Result<Recording> {
    let ext = args
        .input
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if ext == "npy" {
        load_npy(args)
    } else {
        let reader = LogReader::open(&args.input)?;
        let blocks: u64 = reader
            .sensors()
            .iter()
            .filter(|s| args.sensor.as_deref().is_none_or(|n| n == s.name))
            .map(|s| s.blocks)
            .sum();
        if blocks == 0 {
            bail!(
                "{}: no sample blocks{}",
                args.input.display(),
                args.sensor
                    .as_deref()
                    .map(|s| format!(" of sensor {s:?}"))
                    .unwrap_or_default()
            );
        }
        Ok(Recording::Log {
            reader: Box::new(reader),
            sensor: args.sensor.clone(),
        })
    }
}

fn load_npy(args: &PublishArgs) -> anyhow::Result<Recording> {
    let Some(fs) = args.fs else {
        bail!(
            "{}: an .npy has no sample rate; pass --fs HZ",
            args.input.display()
        );
    };
    if !(fs.is_finite() && fs > 0.0) {
        bail!("--fs must be a finite rate > 0, got {fs}");
    }
    let a = NpyArray::read_1d_or_2d(&args.input)?;
    let (frames, channels) = match a.shape.as_slice() {
        [n] => (*n, 1),
        [r, c] => (*r, *c),
        _ => bail!("{}: expected a 1-D or 2-D array", args.input.display()),
    };
    if !(1..=wire::MAX_CHANNELS).contains(&channels) {
        bail!(
            "{}: shape {:?} has {channels} channels (columns); at most {} fit a sample block",
            args.input.display(),
            a.shape,
            wire::MAX_CHANNELS
        );
    }
    let data: Vec<f32> = match &a.data {
        NpyData::F32(v) => v.clone(),
        NpyData::F64(v) => v.iter().map(|&x| x as f32).collect(),
    };
    let sensor = match &args.sensor {
        Some(s) => s.clone(),
        None => stem(&args.input),
    };
    let per_block = args.block.clamp(1, wire::BLOCK_CAPACITY / channels);
    let named = !args.channels.is_empty();
    let names: Vec<String> = if !named {
        (0..channels).map(|c| format!("ch{c}")).collect()
    } else if args.channels.len() == channels {
        args.channels.clone()
    } else {
        bail!(
            "--channels names {} channels, {} has {channels}",
            args.channels.len(),
            args.input.display()
        );
    };
    let mut blocks = Vec::new();
    for (i, chunk) in data.chunks(per_block * channels).enumerate() {
        let t = (i * per_block) as f64 * 1e9 / fs;
        blocks.push(LogBlock {
            sensor: sensor.clone(),
            channels: names.clone(),
            sample_rate_hz: fs,
            t_first_ns: t as u64,
            sequence: i as u64,
            samples: chunk.to_vec(),
        });
    }
    if frames == 0 {
        bail!("{}: the array is empty", args.input.display());
    }
    Ok(Recording::Npy(blocks, named))
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("sensor")
        .to_owned()
}

/// Picks `--channels` of an MCAP block, in that order (no selection: the block as it is).
///
/// # Errors
///
/// The block lacks a chosen channel.
fn select_channels<'b>(
    b: Cow<'b, LogBlock>,
    chosen: &[String],
) -> anyhow::Result<Cow<'b, LogBlock>> {
    if chosen.is_empty() || b.channels == chosen {
        return Ok(b);
    }
    let idx: Vec<usize> = chosen
        .iter()
        .map(|c| {
            b.channels.iter().position(|n| n == c).with_context(|| {
                format!(
                    "--channels: sensor {:?} has no channel {c:?} (it has {})",
                    b.sensor,
                    b.channels.join(", ")
                )
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let n = b.channels.len();
    let samples = b
        .samples
        .chunks_exact(n)
        .flat_map(|frame| idx.iter().map(move |&i| frame[i]))
        .collect();
    Ok(Cow::Owned(LogBlock {
        sensor: b.sensor.clone(),
        channels: chosen.to_vec(),
        sample_rate_hz: b.sample_rate_hz,
        t_first_ns: b.t_first_ns,
        sequence: b.sequence,
        samples,
    }))
}

/// Splits a source block above the wire capacity; keeps gaps in the source's sequence numbers.
fn items(b: &LogBlock, named: bool) -> impl Iterator<Item = Item<'_>> {
    let n_channels = b.channels.len();
    let per = (wire::BLOCK_CAPACITY / n_channels.max(1)).max(1);
    b.samples
        .chunks((per * n_channels).max(1))
        .enumerate()
        .map(move |(k, chunk)| Item {
            sensor: &b.sensor,
            n_channels,
            names: if named { &b.channels } else { &[] },
            rate: b.sample_rate_hz,
            t_first_ns: b.t_first_ns + ((k * per) as f64 * 1e9 / b.sample_rate_hz) as u64,
            sequence: b.sequence,
            samples: chunk,
        })
}

/// Per-sensor output numbering.
struct SensorSeq {
    name: String,
    last_source: Option<u64>,
    next: u64,
}

/// Runs `robodiag publish`.
///
/// # Errors
///
/// An unreadable input, a bad `--fs`/`--speed`, a sensor name that does not fit, a transport failure.
pub fn run(args: PublishArgs) -> anyhow::Result<()> {
    if !(args.speed.is_finite() && args.speed >= 0.0) {
        bail!("--speed must be a finite number ≥ 0, got {}", args.speed);
    }
    let rec = load(&args)?;
    // A first pass checks every block and finds the recording's time span; the blocks stream again
    // for every publishing pass.
    let mut t0: Option<u64> = None;
    let mut t_end: Option<u64> = None;
    for block in rec.blocks() {
        let block = rec.select(block?, &args.channels)?;
        for it in items(&block, rec.named()) {
            let mut b = [0u8; wire::NAME_LEN];
            wire::encode_name(it.sensor, &mut b)
                .with_context(|| format!("sensor {:?}", it.sensor))?;
            if !(1..=wire::MAX_CHANNELS).contains(&it.n_channels) {
                bail!(
                    "sensor {:?} has {} channels; at most {} fit a sample block",
                    it.sensor,
                    it.n_channels,
                    wire::MAX_CHANNELS
                );
            }
            let joined =
                it.names.iter().map(String::len).sum::<usize>() + it.names.len().saturating_sub(1);
            if joined > wire::CHANNEL_NAMES_LEN {
                bail!(
                    "sensor {:?}: its channel names take {joined} bytes joined, at most {} fit a sample block; pick channels with --channels",
                    it.sensor,
                    wire::CHANNEL_NAMES_LEN
                );
            }
            let end =
                it.t_first_ns + ((it.samples.len() / it.n_channels) as f64 * 1e9 / it.rate) as u64;
            t0 = Some(t0.map_or(it.t_first_ns, |t| t.min(it.t_first_ns)));
            t_end = Some(t_end.map_or(end, |t| t.max(end)));
        }
    }
    let t0 = t0.unwrap_or(0);
    let t_end = t_end.unwrap_or(t0);
    let mut publisher = SamplePublisher::open(
        "robodiag-publish",
        args.prefix.as_deref(),
        args.service.as_deref(),
    )?;
    let service = publisher.service().to_owned();
    if args.wait_subscriber > 0.0
        && !publisher.wait_for_subscriber(Duration::from_secs_f64(args.wait_subscriber.min(3600.0)))
    {
        tracing::warn!(
            "no subscriber on {service:?} after {} s; publishing anyway",
            args.wait_subscriber
        );
    }
    let mut seqs: Vec<SensorSeq> = Vec::new();
    let pass_ns = t_end.saturating_sub(t0).max(1);
    let start = Instant::now();
    let mut pass = 0u64;
    'outer: loop {
        for block in rec.blocks() {
            let block = rec.select(block?, &args.channels)?;
            for it in items(&block, rec.named()) {
                if args
                    .max_blocks
                    .is_some_and(|m| publisher.report().sent >= m)
                {
                    break 'outer;
                }
                let signal_ns = (pass * pass_ns + it.t_first_ns.saturating_sub(t0)) as f64;
                if args.speed > 0.0 {
                    let due = start + Duration::from_secs_f64(signal_ns / 1e9 / args.speed);
                    let now = Instant::now();
                    if due > now {
                        std::thread::sleep(due - now);
                    }
                }
                let idx = match seqs.iter().position(|s| s.name == it.sensor) {
                    Some(i) => i,
                    None => {
                        seqs.push(SensorSeq {
                            name: it.sensor.to_owned(),
                            last_source: None,
                            next: args.first_sequence,
                        });
                        seqs.len() - 1
                    }
                };
                let s = &mut seqs[idx];
                let mut flags = 0;
                match s.last_source {
                    // Split parts share the source number; a jump in the source is kept as a jump.
                    Some(last) if it.sequence > last + 1 => s.next += it.sequence - last - 1,
                    None if pass > 0 => {
                        s.next += 1;
                        flags |= wire::FLAG_STREAM_START;
                    }
                    _ => {}
                }
                s.last_source = Some(it.sequence);
                let sequence = s.next;
                s.next += 1;
                publisher.send(&BlockOut {
                    sensor: it.sensor,
                    n_channels: it.n_channels,
                    names: it.names,
                    rate_hz: it.rate,
                    sequence,
                    t_first_ns: it.t_first_ns + pass * pass_ns,
                    flags,
                    sensor_id: idx as u32,
                    samples: it.samples,
                })?;
            }
        }
        if !args.repeat {
            break;
        }
        pass += 1;
        for s in &mut seqs {
            s.last_source = None;
        }
    }
    let r = publisher.finish();
    let secs = start.elapsed().as_secs_f64();
    tracing::info!(
        "{} blocks ({} frames) of {} sensor(s) to {service:?} in {secs:.2} s; {} \
         reached no subscriber (no daemon running), up to {} sent to a subscriber that died; {} \
         deliveries undelivered (subscriber buffer full for 2 s)",
        r.sent,
        r.frames,
        seqs.len(),
        r.unreached,
        r.maybe_lost,
        r.undelivered
    );
    if r.unreached > 0 || r.maybe_lost > 0 {
        tracing::warn!(
            "{} of {} block(s) may not have reached a daemon",
            r.unreached + r.maybe_lost,
            r.sent
        );
    }
    Ok(())
}
