//! The bodies of robodiag's fuzz targets, one plain function per target (`publish = false`).
//!
//! `fuzz/` (a cargo-fuzz crate on the nightly toolchain, its own workspace) calls each function from
//! its `fuzz_target!`, and this crate's test `tests/corpus.rs` (stable, in CI) feeds every kept file of
//! `fuzz/corpus/<target>/` and `fuzz/regressions/<target>/` to the same function, so a fuzz finding
//! stays fixed without the fuzzer. Each function takes arbitrary bytes and returns a bounded
//! [`Outcome`]: `Ok` with a count of what it read, or the typed error's message. A panic, an abort,
//! a hang or an allocation beyond the input's limits is the bug the fuzzer looks for.
//!
//! | target | input | entry |
//! |---|---|---|
//! | `log` | an MCAP file | [`log`]: `LogReader::from_bytes`, then every block |
//! | `log_message` | a selector byte, then one message | [`log_message`]: the robodiag sample, JSON sample, `sensor_msgs/Imu` CDR and generic ROS 2 decoders |
//! | `npy` | a `.npy` file | [`npy`]: `NpyArray::from_bytes` |
//! | `bundle` | a model bundle's files ([`split_files`]) | [`bundle`]: `Bundle::load` from a temp dir, then one prediction per model |
//! | `engine_config` | an engine config TOML | [`engine_config`]: `EngineConfig::from_toml_str` |
//! | `pipeline_spec` | a pipeline spec TOML | [`pipeline_spec`]: `PipelineSpec::from_toml_str`, then one window through the planned pipeline |
//! | `fuse` | `robodiag fuse`'s JSON | [`fuse`]: the same shape decoded into `robodiag-fusion` mass functions, every rule combined |
//! | `engine_blocks` | sample blocks ([`engine_blocks`]'s layout) | [`engine_blocks`]: every block pushed into an engine with the physics evidence (no bundle) |

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::spec::PipelineSpec;
use robodiag_fusion::combine::{CombineLimits, Rule, combine_with};
use robodiag_fusion::frame::Frame;
use robodiag_fusion::mass::MassFunction;
use robodiag_io::log::LogReader;
use robodiag_io::log::ros2::Ros2ChannelPlan;
use robodiag_io::log::ros2::cdr::Decoded;
use robodiag_io::npy::NpyArray;
use robodiag_models::Bundle;

/// What one input gave: `Ok(n)` (a count of what was read: frames, values, features, focal sets), or
/// the message of the typed error that refused it.
pub type Outcome = Result<u64, String>;

/// A target's body.
pub type Entry = fn(&[u8]) -> Outcome;

/// The targets, by name (the `fuzz/fuzz_targets/<name>.rs` files and the corpus directories).
pub const TARGETS: &[(&str, Entry)] = &[
    ("log", log),
    ("log_message", log_message),
    ("npy", npy),
    ("bundle", bundle),
    ("engine_config", engine_config),
    ("pipeline_spec", pipeline_spec),
    ("fuse", fuse),
    ("engine_blocks", engine_blocks),
];

fn refused(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// An MCAP log: learnt with the default limits, then every block streamed (the frames counted).
///
/// # Errors
///
/// The reader's [`robodiag_io::log::LogError`], at open or from the first block that fails.
pub fn log(data: &[u8]) -> Outcome {
    let reader = LogReader::from_bytes(data, "fuzz.mcap").map_err(refused)?;
    let mut frames = 0u64;
    for block in reader.blocks() {
        let block = block.map_err(refused)?;
        frames += block.frames() as u64;
    }
    // The per-sensor path as well: the first sensor alone.
    if let Some(first) = reader.sensors().first() {
        for block in reader.blocks_of(&[first.name.as_str()]) {
            block.map_err(refused)?;
        }
    }
    Ok(frames)
}

/// One message, decoded by the decoder the first byte selects (modulo 4):
/// 0 a robodiag sample message, 1 a JSON sample message, 2 a `sensor_msgs/msg/Imu` in CDR, 3 a
/// generic ROS 2 message: the schema's name up to the first `\n`, its `ros2msg` text up to the
/// first NUL byte, then the CDR payload (learnt, then decoded, as the reader does for a channel's
/// first message).
///
/// # Errors
///
/// The decoder's error.
pub fn log_message(data: &[u8]) -> Outcome {
    let Some((&selector, rest)) = data.split_first() else {
        return Err("empty input".into());
    };
    match selector % 4 {
        0 => robodiag_io::log::sample_msg::decode_sample_message(rest)
            .map(|b| b.samples.len() as u64)
            .map_err(refused),
        1 => robodiag_io::log::json_samples::decode_json_samples(rest, "fuzz", 0, 0)
            .map(|b| b.samples.len() as u64)
            .map_err(refused),
        2 => robodiag_io::log::cdr_imu::decode_imu(rest)
            .map(|imu| u64::from(imu.stamp_ns().is_some()))
            .map_err(refused),
        _ => {
            let nl = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
            let name = std::str::from_utf8(&rest[..nl]).map_err(refused)?;
            let rest = rest.get(nl + 1..).unwrap_or_default();
            let nul = rest.iter().position(|&b| b == 0).unwrap_or(rest.len());
            let text = std::str::from_utf8(&rest[..nul]).map_err(refused)?;
            let payload = rest.get(nul + 1..).unwrap_or_default();
            let mut plan = Ros2ChannelPlan::new(name, text).map_err(refused)?;
            let mut scratch = Decoded::default();
            plan.learn(payload, &mut scratch)
                .map_err(refused)?
                .map_err(|r| format!("{r:?}"))?;
            let msg = plan.decode(payload, &mut scratch).map_err(refused)?;
            let mut out = Vec::new();
            plan.push_samples(&scratch, &mut out);
            let channels = msg.block.map_or(1, |(_, c)| c);
            let _names = plan.block_channels(channels);
            Ok(out.len() as u64)
        }
    }
}

/// A `.npy` file: parsed whole (the data bounded by the file's own length), its values read.
///
/// # Errors
///
/// The reader's [`robodiag_io::npy::NpyError`].
pub fn npy(data: &[u8]) -> Outcome {
    let array = NpyArray::from_bytes(data, Path::new("fuzz.npy")).map_err(refused)?;
    let values = array.data.to_f64();
    let expected = array
        .shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d));
    if expected != Some(values.len()) {
        return Err(format!(
            "{} values for shape {:?}",
            values.len(),
            array.shape
        ));
    }
    let _ = array.rows_cols();
    Ok(values.len() as u64)
}

/// Splits a fuzz input into named files: the first file is `bundle.json`, up to the first NUL byte;
/// each further NUL-separated part is `name\ncontent`. A part whose name is not a plain file name
/// (`[A-Za-z0-9._-]`, 1 to 64 characters, not starting with `.`) is dropped.
pub fn split_files(data: &[u8]) -> Vec<(String, &[u8])> {
    let mut parts = data.split(|&b| b == 0);
    let mut files = vec![("bundle.json".to_owned(), parts.next().unwrap_or_default())];
    for part in parts {
        let nl = part.iter().position(|&b| b == b'\n').unwrap_or(part.len());
        let Ok(name) = std::str::from_utf8(&part[..nl]) else {
            continue;
        };
        let plain = (1..=64).contains(&name.len())
            && !name.starts_with('.')
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"._-".contains(&b));
        if plain && files.iter().all(|(n, _)| n != name) {
            files.push((name.to_owned(), part.get(nl + 1..).unwrap_or_default()));
        }
    }
    files
}

/// The inverse of [`split_files`], for writing seeds: `bundle.json`'s bytes first, then `\0name\ncontent`.
pub fn join_files(files: &[(&str, &[u8])]) -> Vec<u8> {
    let mut out = Vec::new();
    for (i, (name, content)) in files.iter().enumerate() {
        if i > 0 {
            out.push(0);
            out.extend_from_slice(name.as_bytes());
            out.push(b'\n');
        }
        out.extend_from_slice(content);
    }
    out
}

/// A directory removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new() -> std::io::Result<Self> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir =
            std::env::temp_dir().join(format!("robodiag-fuzz-bundle-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A model bundle: the files of [`split_files`] written into a fresh temp dir, loaded with the
/// default limits, then each model asked for one prediction (zero features).
///
/// # Errors
///
/// The loader's [`robodiag_models::BundleError`], or a prediction's error.
///
/// # Panics
///
/// When the temp dir cannot be written (not the input's fault).
pub fn bundle(data: &[u8]) -> Outcome {
    let dir = TempDir::new().expect("a temp dir for the bundle");
    for (name, content) in split_files(data) {
        std::fs::write(dir.0.join(name), content).expect("write a bundle file");
    }
    let bundle = Bundle::load(&dir.0).map_err(refused)?;
    let features = vec![0.0; bundle.n_features()];
    let mut predicted = 0u64;
    for m in bundle.models() {
        let mut scratch = vec![0.0; m.model.predict_scratch_len()];
        let mut out = vec![0.0; m.model.n_classes()];
        m.model
            .predict_into(&features, &mut scratch, &mut out)
            .map_err(refused)?;
        predicted += out.len() as u64;
    }
    let _ = bundle.check_pipeline(&bundle.pipeline().hash);
    Ok(predicted)
}

/// An engine (and daemon) config TOML, parsed and validated (relative bundle paths resolve against a
/// directory that does not exist; nothing is loaded).
///
/// # Errors
///
/// The [`robodiag::ConfigError`] naming the field, or the input not being UTF-8.
pub fn engine_config(data: &[u8]) -> Outcome {
    let text = std::str::from_utf8(data).map_err(refused)?;
    let config =
        robodiag::EngineConfig::from_toml_str(text, Path::new("/nonexistent/robodiag-fuzz"))
            .map_err(refused)?;
    Ok(format!("{config:?}").len() as u64)
}

/// The largest window [`pipeline_spec`] runs through the planned pipeline (a bigger one is only
/// parsed and validated, which is what bounds it): keeps one execution short.
pub const SPEC_RUN_MAX_WINDOW: usize = 8192;

/// A pipeline spec TOML, parsed and validated; a spec of at most [`SPEC_RUN_MAX_WINDOW`] samples and 4
/// channels is then planned and one window of a seeded signal (1800 rpm) goes through it.
///
/// # Errors
///
/// The [`robodiag_features::spec::SpecError`] or the window's
/// [`robodiag_features::extractor::FeatureError`].
pub fn pipeline_spec(data: &[u8]) -> Outcome {
    let text = std::str::from_utf8(data).map_err(refused)?;
    let spec = PipelineSpec::from_toml_str(text).map_err(refused)?;
    let names = spec.feature_names();
    if spec.window > SPEC_RUN_MAX_WINDOW || spec.channels.len() > 4 {
        return Ok(names.len() as u64);
    }
    let rate = spec.sample_rate_hz.unwrap_or(12_000.0);
    let mut extractor = FeatureExtractor::new(&spec, rate).map_err(refused)?;
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let signal: Vec<Vec<f64>> = (0..spec.channels.len())
        .map(|c| {
            (0..spec.window)
                .map(|i| {
                    state ^= state << 13;
                    state ^= state >> 7;
                    state ^= state << 17;
                    let noise = (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                    (i as f64 * 0.05 * (c + 1) as f64).sin() + 0.1 * noise
                })
                .collect()
        })
        .collect();
    let channels: Vec<&[f64]> = signal.iter().map(Vec::as_slice).collect();
    let mut out = vec![0.0; extractor.n_features()];
    extractor
        .process_window(&channels, &WindowContext { rpm: Some(1800.0) }, &mut out)
        .map_err(refused)?;
    Ok(out.len() as u64)
}

/// The most combination work [`fuse`] allows one rule (a lower bound than the default, so one
/// execution stays short; the default's own bound is tested in `robodiag-fusion`).
pub const FUSE_MAX_COST: u64 = 1 << 20;

/// `robodiag fuse`'s input shape, `{"frame": [names], "evidences": [{"A": m, "A,B": m, "*": m}]}`,
/// decoded with `robodiag-fusion`'s own parsers (`Frame::new`, `Frame::parse_set`,
/// `MassFunction::new`), then combined by every rule under [`FUSE_MAX_COST`].
///
/// # Errors
///
/// The first malformed part; an input every rule refuses.
pub fn fuse(data: &[u8]) -> Outcome {
    use serde_json::Value;
    let value: Value = serde_json::from_slice(data).map_err(refused)?;
    let Some(names) = value.get("frame").and_then(Value::as_array) else {
        return Err("\"frame\" must be an array".into());
    };
    let names: Vec<String> = names
        .iter()
        .map(|n| {
            n.as_str()
                .map(str::to_owned)
                .ok_or("frame names are strings")
        })
        .collect::<Result<_, _>>()?;
    let frame = Frame::new(names).map_err(refused)?;
    let Some(evidences) = value.get("evidences").and_then(Value::as_array) else {
        return Err("\"evidences\" must be an array".into());
    };
    let limits = CombineLimits {
        max_cost: FUSE_MAX_COST,
        ..CombineLimits::default()
    };
    if evidences.len() > limits.max_evidences {
        return Err(format!("{} evidences", evidences.len()));
    }
    let mut masses = Vec::with_capacity(evidences.len());
    for ev in evidences {
        let Some(entries) = ev.as_object() else {
            return Err("an evidence is an object".into());
        };
        if entries.len() > limits.max_focal_elements {
            return Err(format!("{} focal elements", entries.len()));
        }
        let mut focal = Vec::with_capacity(entries.len());
        for (key, mass) in entries {
            let set = frame.parse_set(key).map_err(refused)?;
            let mass = mass.as_f64().ok_or("masses are numbers")?;
            focal.push((set, mass));
        }
        masses.push(MassFunction::new(frame.len(), focal).map_err(refused)?);
    }
    let mut combined = 0u64;
    let mut last_error = None;
    for rule in Rule::ALL {
        match combine_with(rule, &masses, &limits) {
            Ok(fusion) => combined += format!("{fusion:?}").len() as u64,
            Err(e) => last_error = Some(e.to_string()),
        }
    }
    match (combined, last_error) {
        (0, Some(e)) => Err(e),
        (n, _) => Ok(n),
    }
}

/// Most blocks one [`engine_blocks`] input is read as (keeps one execution short).
pub const ENGINE_MAX_BLOCKS: usize = 64;

/// Most frames of one [`engine_blocks`] block.
pub const ENGINE_MAX_FRAMES: usize = 4096;

/// The engine fed arbitrary sample blocks: a physics-only engine (the SKF 6205 at 1772 rpm, channels
/// `vibration` and `speed_rpm`, any sensor name), then up to [`ENGINE_MAX_BLOCKS`] blocks, each read as
/// a header of 8 bytes — sensor (`b0 % 4`), channels (`1 + b1 % 3`), rate (`b2`: 12 kHz, 48 kHz, 51.2 kHz,
/// 8 kHz, 12 000.5 Hz, 0, NaN, 1e300 or `b2 · 500` Hz), a sequence step (`b3`: 0 repeats, 1 follows, more
/// skips), flags (`b4`: bit 0 a time jump of `b4` block lengths, bit 1 the samples follow in the input as
/// little-endian `f32`s — NaN and inf included, as many as it still holds, a tone after that — else a
/// tone, bit 2 a NaN in the tone), frames (`u16` from `b5..b7`, at most [`ENGINE_MAX_FRAMES`]) and a
/// channel-names selector (`b7`). Refused blocks are the engine's typed errors; they do not end the
/// input. Returns the verdicts made.
///
/// # Errors
///
/// Never for a block (refusals are counted); only if the engine cannot be built.
pub fn engine_blocks(data: &[u8]) -> Outcome {
    let config = robodiag::EngineConfig::from_toml_str(
        "[default_sensor]\nbearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }\nrpm = 1772\n",
        Path::new("/nonexistent/robodiag-fuzz"),
    )
    .map_err(refused)?;
    let mut engine = robodiag::Engine::new(&config).map_err(refused)?;
    let mut verdicts = 0u64;
    let mut rest = data;
    let mut sequences = [0u64; 4];
    let mut times = [0u64; 4];
    let mut samples: Vec<f32> = Vec::new();
    for _ in 0..ENGINE_MAX_BLOCKS {
        let Some((head, tail)) = rest.split_first_chunk::<8>() else {
            break;
        };
        rest = tail;
        let sensor = usize::from(head[0] % 4);
        let n_channels = 1 + usize::from(head[1] % 3);
        let rate = match head[2] {
            0 => 12_000.0,
            1 => 48_000.0,
            2 => 51_200.0,
            3 => 8_000.0,
            4 => 12_000.5,
            5 => 0.0,
            6 => f64::NAN,
            7 => 1e300,
            b => f64::from(b) * 500.0,
        };
        sequences[sensor] = sequences[sensor].wrapping_add(u64::from(head[3]));
        let frames = usize::from(u16::from_le_bytes([head[5], head[6]])).min(ENGINE_MAX_FRAMES);
        let names = match head[7] % 4 {
            0 => "",
            1 => "vibration",
            2 => "vibration,speed_rpm",
            _ => "x,,vibration",
        };
        let want = frames * n_channels;
        let take = if head[4] & 2 != 0 {
            (rest.len() / 4).min(want)
        } else {
            0
        };
        samples.clear();
        samples.extend(
            rest[..take * 4]
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        );
        rest = &rest[take * 4..];
        // The rest a tone (short inputs still fill windows).
        samples.extend((take..want).map(|i| (i as f32 * 0.3).sin()));
        if head[4] & 4 != 0
            && let Some(v) = samples.get_mut(want / 2)
        {
            *v = f32::NAN;
        }
        let t_first_ns = times[sensor];
        let step = if rate.is_finite() && rate > 0.0 {
            (frames as f64 / rate * 1e9).min(1e15) as u64
        } else {
            1
        };
        times[sensor] = if head[4] & 1 == 0 {
            t_first_ns.saturating_add(step)
        } else {
            t_first_ns.saturating_add(step.saturating_mul(u64::from(head[4])))
        };
        let name = ["s0", "s1", "s2", "s3"][sensor];
        let block = robodiag::stream::SampleBlockRef {
            sensor: name,
            n_channels,
            sample_rate_hz: rate,
            t_first_ns,
            sequence: sequences[sensor],
            channel_names: names,
            samples: &samples,
        };
        let _ = engine.push(&block, &mut |_| verdicts += 1);
    }
    Ok(verdicts)
}
