//! `robodiag simulate --kind bearing|soft-actuator --fault F --seconds S --seed N --out LOG.mcap`:
//! a deterministic synthetic log with a known fault (models in [`robodiag_sim`]).
//!
//! - `bearing`: one sensor `sim_DE` with one channel `DE` at `--fs` (default 12 kHz), `--rpm`
//!   (default 1797), SKF 6205 geometry; `--fault normal|inner|ball|outer`, `--severity` the defect
//!   diameter in inches (default 0.007; class `inner_0.007` etc.).
//! - `soft-actuator`: one sensor `actuator` with channels `vibration` (output force) and `inductance`
//!   at 512 Hz; `--fault F0|F1|F2|F3`, `--severity` a scale in (0, 2] (default 1).
//!
//! The label (class, fault, rpm for bearings, source `sim:<kind>:seed=<N>`) is written into the log.
//! The same arguments give the same bytes.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::{Args, ValueEnum};

use robodiag_io::log::{
    DEFAULT_BLOCK_FRAMES, LogCompression, LogWriter, LogWriterOptions, RecordingLabel,
};
use robodiag_sim::bearing::{
    BearingFault, BearingSimOptions, simulate_bearing, simulate_speed_rpm, simulate_tacho,
};
use robodiag_sim::soft_actuator::{
    SOFT_ACTUATOR_FS, SoftActuatorFault, SoftActuatorSimOptions, simulate_soft_actuator,
};

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SimKind {
    /// A rolling-element bearing (vibration).
    Bearing,
    /// A pneumatic soft actuator (force and inductance).
    SoftActuator,
}

/// Arguments of `robodiag simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// What to simulate.
    #[arg(long, value_enum)]
    pub kind: SimKind,
    /// The fault: normal|inner|ball|outer (bearing) or F0|F1|F2|F3 (soft actuator).
    #[arg(long)]
    pub fault: String,
    /// Length in seconds.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Seed of the generator.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The MCAP log to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Shaft speed (bearing only; the start of the ramp with `--rpm-end`).
    #[arg(long)]
    pub rpm: Option<f64>,
    /// Bearing: ramp the shaft speed linearly from `--rpm` to this over the recording, and write the
    /// speed as a second channel `speed_rpm` (as a tachometer or a joint's encoder velocity would).
    #[arg(long)]
    pub rpm_end: Option<f64>,
    /// Bearing: write a tachometer pulse train with this many pulses per revolution as a second
    /// channel `tacho` (instead of `speed_rpm`).
    #[arg(long, value_name = "PULSES_PER_REV")]
    pub tacho: Option<usize>,
    /// Sample rate (default 12000 for bearing, 512 for soft actuator).
    #[arg(long)]
    pub fs: Option<f64>,
    /// Bearing: defect diameter in inches (default 0.007). Soft actuator: severity scale (default 1).
    #[arg(long)]
    pub severity: Option<f64>,
    /// Bearing: the structural resonance the impacts ring, in Hz, below fs / 2 (default 3000, or fs / 4
    /// when that is lower: 1000 Hz at 4 kHz).
    #[arg(long, value_name = "HZ")]
    pub resonance: Option<f64>,
    /// Chunk compression: zstd, lz4 or none.
    #[arg(long, default_value = "zstd")]
    pub compression: String,
    /// Frames per sample message.
    #[arg(long, default_value_t = DEFAULT_BLOCK_FRAMES)]
    pub block_frames: usize,
}

/// Runs `robodiag simulate`.
///
/// # Errors
///
/// A bad option, or a failing write; one line naming the option or the file.
pub fn run(args: SimulateArgs) -> anyhow::Result<()> {
    let compression: LogCompression = args.compression.parse()?;
    let source = format!(
        "sim:{}:seed={}",
        args.kind
            .to_possible_value()
            .map(|v| v.get_name().to_owned())
            .unwrap_or_default(),
        args.seed
    );
    let (sensor, channels, fs, samples, label) = match args.kind {
        SimKind::Bearing => {
            let fault: BearingFault = args.fault.parse()?;
            let d = BearingSimOptions::default();
            let fs = args.fs.unwrap_or(d.fs);
            let o = BearingSimOptions {
                fault,
                diameter_in: args.severity.unwrap_or(d.diameter_in),
                rpm: args.rpm.unwrap_or(d.rpm),
                rpm_end: args.rpm_end,
                fs,
                resonance_hz: args.resonance.unwrap_or(d.resonance_hz.min(fs / 4.0)),
                seconds: args.seconds,
                seed: args.seed,
                ..d
            };
            let samples = simulate_bearing(&o)?;
            let normal = fault == BearingFault::Normal;
            let label = RecordingLabel {
                class: if normal {
                    "normal".into()
                } else {
                    format!("{}_{:.3}", fault.name(), o.diameter_in)
                },
                fault: fault.name().into(),
                diameter_in: (!normal).then_some(o.diameter_in),
                load_hp: None,
                rpm: Some(o.rpm),
                source,
                extra: BTreeMap::from([
                    ("model".to_owned(), "bearing".to_owned()),
                    (
                        "impact_rate_hz".to_owned(),
                        format!("{}", o.impact_rate_hz()),
                    ),
                    ("resonance_hz".to_owned(), format!("{}", o.resonance_hz)),
                ])
                .into_iter()
                .chain(o.rpm_end.map(|e| ("rpm_end".to_owned(), format!("{e}"))))
                .collect(),
                group: None,
            };
            let second = match (args.tacho, o.rpm_end) {
                (Some(ppr), _) => Some(("tacho", simulate_tacho(&o, ppr)?)),
                (None, Some(_)) => Some(("speed_rpm", simulate_speed_rpm(&o)?)),
                (None, None) => None,
            };
            match second {
                None => ("sim_DE", vec!["DE".to_owned()], o.fs, samples, label),
                Some((name, speed)) => {
                    // Frames of (vibration, speed or pulses).
                    let frames = samples
                        .iter()
                        .zip(&speed)
                        .flat_map(|(&x, &s)| [x, s])
                        .collect();
                    let channels = vec!["DE".to_owned(), name.to_owned()];
                    ("sim_DE", channels, o.fs, frames, label)
                }
            }
        }
        SimKind::SoftActuator => {
            let fault: SoftActuatorFault = args.fault.parse()?;
            if args.rpm.is_some()
                || args.rpm_end.is_some()
                || args.tacho.is_some()
                || args.resonance.is_some()
            {
                anyhow::bail!(
                    "--rpm, --rpm-end, --tacho and --resonance apply to --kind bearing only"
                );
            }
            let o = SoftActuatorSimOptions {
                fault,
                fs: args.fs.unwrap_or(SOFT_ACTUATOR_FS),
                seconds: args.seconds,
                seed: args.seed,
                severity: args.severity.unwrap_or(1.0),
            };
            let samples = simulate_soft_actuator(&o)?;
            let label = RecordingLabel {
                class: fault.class().into(),
                fault: fault.fault().into(),
                diameter_in: None,
                load_hp: None,
                rpm: None,
                source,
                extra: BTreeMap::from([
                    ("model".to_owned(), "soft-actuator".to_owned()),
                    ("severity".to_owned(), format!("{}", o.severity)),
                ]),
                group: None,
            };
            (
                "actuator",
                vec!["vibration".to_owned(), "inductance".to_owned()],
                o.fs,
                samples,
                label,
            )
        }
    };
    crate::output::check_output(&args.out, &[])?;
    let mut w = LogWriter::create(
        &args.out,
        LogWriterOptions {
            compression,
            ..LogWriterOptions::default()
        },
    )?;
    w.set_label(sensor, &label)?;
    w.write_recording(sensor, &channels, fs, 0, &samples, args.block_frames)?;
    w.finish()?;
    tracing::info!(
        "wrote {} s of {} ({}) to {}",
        args.seconds,
        sensor,
        label.class,
        args.out.display()
    );
    Ok(())
}
