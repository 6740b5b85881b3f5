//! Synthetic pneumatic soft bending actuator (the rig of the VMD–MPE–cloud–BO-RF paper, shared
//! `papers/vmd-mpe-cloud-borf-soft-actuators.txt`): an asymmetric corrugated bellows with metal coils
//! wound round it, driven by an electro-pneumatic proportional valve in 1 kPa steps, a force sensor at
//! the tip (the "vibration" / output-force signal) and the coils' inductance (deformation), both
//! sampled at 512 Hz.
//!
//! ## Model (per sample, dt = 1/512 s)
//!
//! - **Command**: a staircase pressure ramp, +1 kPa every 0.25 s from 0 to 40 kPa, then vented to 0
//!   for 2 s, repeated.
//! - **Chamber pressure** `p`, first-order pneumatics with a fill time constant and a leak:
//!   `dp/dt = (p_cmd − p)/τ_fill − p/τ_leak`.
//! - **Bending** `θ = θ_max (1 − e^(−g p / p₀))` (stiffening at large deflection), `g` the share of
//!   the bellows that bends.
//! - **Output force** `F`: the tip pushes on the force sensor; the tip is a lightly damped second-order
//!   system (natural frequency `f_n`, ζ = 0.12) driven by `k_F g p`, so every 1 kPa step rings. A small
//!   pump/valve vibration at 50 Hz, and white sensor noise, are added.
//! - **Inductance** `L = L₀ − ΔL θ/θ_max` (µH): bending pulls the coil turns apart and lowers their
//!   mutual inductance; plus white noise.
//!
//! ## Faults, and what each changes
//!
//! | class | physical fault | model change | effect on the signals |
//! |---|---|---|---|
//! | `F0_normal` | — | τ_fill 0.15 s, no leak, g = 1, f_n 9 Hz | reference |
//! | `F1_front_blockage` | the front (tip) chambers are blocked and do not inflate | smaller active volume: τ_fill 0.08 s; g = 0.55; shorter free length: f_n 13 Hz | less force and less inductance swing, faster, stiffer step responses |
//! | `F2_root_leakage` | the bond at the root leaks | τ_leak 0.6 s: the pressure settles lower and sags between steps; a leak jet adds broadband hiss ∝ √p to the force | lower, drooping force and deformation; more high-frequency noise growing with pressure |
//! | `F3_mid_rupture` | a middle bellows ruptures | τ_leak 0.3 s; g = 0.8 (the torn fold bulges instead of bending); the torn membrane flutters at ~31 Hz with random amplitude ∝ p; the local bulge adds a slow random wander ∝ p to the inductance | much lower force; a flutter line in the force spectrum; irregular inductance |
//!
//! The parameters are plausible for a ~10 cm silicone/TPU actuator, not fitted to the paper's data
//! (which is not public).

use super::SimulateError;
use super::rng::SimRng;

/// Sample rate of the rig.
pub const SOFT_ACTUATOR_FS: f64 = 512.0;

/// The paper's four conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SoftActuatorFault {
    /// F0.
    Normal,
    /// F1.
    FrontBlockage,
    /// F2.
    RootLeakage,
    /// F3.
    MidRupture,
}

impl SoftActuatorFault {
    /// The class name (`F0_normal`, …).
    pub fn class(self) -> &'static str {
        match self {
            Self::Normal => "F0_normal",
            Self::FrontBlockage => "F1_front_blockage",
            Self::RootLeakage => "F2_root_leakage",
            Self::MidRupture => "F3_mid_rupture",
        }
    }

    /// The fault name without the code (`normal`, `front_blockage`, …).
    pub fn fault(self) -> &'static str {
        &self.class()[3..]
    }
}

impl std::str::FromStr for SoftActuatorFault {
    type Err = SimulateError;
    fn from_str(s: &str) -> Result<Self, SimulateError> {
        for f in [
            Self::Normal,
            Self::FrontBlockage,
            Self::RootLeakage,
            Self::MidRupture,
        ] {
            if s == f.class() || s == &f.class()[..2] || s == f.fault() {
                return Ok(f);
            }
        }
        Err(SimulateError::UnknownFault {
            kind: "soft-actuator",
            found: s.to_owned(),
            expected: "F0, F1, F2, F3 (or F0_normal, F1_front_blockage, F2_root_leakage, F3_mid_rupture)",
        })
    }
}

/// Options of the soft-actuator simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftActuatorSimOptions {
    /// The condition.
    pub fault: SoftActuatorFault,
    /// Sample rate (512 Hz on the rig).
    pub fs: f64,
    /// Length in seconds.
    pub seconds: f64,
    /// Seed of the generator.
    pub seed: u64,
    /// Fault severity scale in (0, 2]: 1 is the table's values; smaller moves the fault parameters
    /// toward normal.
    pub severity: f64,
}

impl Default for SoftActuatorSimOptions {
    fn default() -> Self {
        Self {
            fault: SoftActuatorFault::Normal,
            fs: SOFT_ACTUATOR_FS,
            seconds: 20.0,
            seed: 0,
            severity: 1.0,
        }
    }
}

struct Params {
    tau_fill: f64,
    tau_leak: f64,
    g: f64,
    fn_hz: f64,
    hiss: f64,
    flutter: f64,
    wander: f64,
}

fn params(fault: SoftActuatorFault, s: f64) -> Params {
    let lerp = |normal: f64, faulty: f64| normal + s * (faulty - normal);
    let mut p = Params {
        tau_fill: 0.15,
        tau_leak: f64::INFINITY,
        g: 1.0,
        fn_hz: 9.0,
        hiss: 0.0,
        flutter: 0.0,
        wander: 0.0,
    };
    match fault {
        SoftActuatorFault::Normal => {}
        SoftActuatorFault::FrontBlockage => {
            p.tau_fill = lerp(0.15, 0.08);
            p.g = lerp(1.0, 0.55);
            p.fn_hz = lerp(9.0, 13.0);
        }
        SoftActuatorFault::RootLeakage => {
            p.tau_leak = 0.6 / s;
            p.hiss = 0.02 * s;
        }
        SoftActuatorFault::MidRupture => {
            p.tau_leak = 0.3 / s;
            p.g = lerp(1.0, 0.8);
            p.flutter = 0.004 * s;
            p.wander = 0.01 * s;
        }
    }
    p
}

/// Simulates the two channels, interleaved: `[force₀, inductance₀, force₁, inductance₁, …]`, force in
/// N, inductance in µH. Allocates the output.
///
/// # Errors
///
/// [`SimulateError::BadOption`] for a bad rate, length or severity.
pub fn simulate_soft_actuator(o: &SoftActuatorSimOptions) -> Result<Vec<f32>, SimulateError> {
    let bad = |name, value, expected| SimulateError::BadOption {
        name,
        value,
        expected,
    };
    if !(o.fs.is_finite() && o.fs >= 64.0) {
        return Err(bad("fs", o.fs, ">= 64 Hz"));
    }
    if !(o.seconds.is_finite() && o.seconds > 0.0 && o.seconds * o.fs <= 1e9) {
        return Err(bad("seconds", o.seconds, "> 0 and at most 1e9 samples"));
    }
    if !(o.severity.is_finite() && o.severity > 0.0 && o.severity <= 2.0) {
        return Err(bad("severity", o.severity, "in (0, 2]"));
    }
    let p = params(o.fault, o.severity);
    let n = (o.seconds * o.fs).round() as usize;
    let dt = 1.0 / o.fs;
    let tau = std::f64::consts::TAU;
    let mut rng = SimRng::new(o.seed);
    let (theta_max, p0, k_f, l0, dl) = (1.4, 25.0, 0.05, 12.0, 1.5);
    let (step_s, steps, vent_s) = (0.25, 40.0, 2.0);
    let cycle = step_s * steps + vent_s;
    let phase0 = rng.uniform() * tau;
    let wn = tau * p.fn_hz;
    let zeta = 0.12;
    let (mut pr, mut y, mut v) = (0.0f64, 0.0f64, 0.0f64);
    let (mut flutter_amp, mut wander) = (0.0f64, 0.0f64);
    let mut out = Vec::with_capacity(2 * n);
    for i in 0..n {
        let t = i as f64 * dt;
        let tc = t % cycle;
        let p_cmd = if tc < step_s * steps {
            ((tc / step_s).floor() + 1.0).min(steps)
        } else {
            0.0
        };
        // Pneumatics, explicit Euler (dt / tau_fill <= 0.2 for fs >= 64 Hz: stable).
        let dp = (p_cmd - pr) / p.tau_fill - pr / p.tau_leak;
        pr = (pr + dt * dp).max(0.0);
        let drive = k_f * p.g * pr;
        // Tip dynamics, semi-implicit Euler.
        let acc = wn * wn * (drive - y) - 2.0 * zeta * wn * v;
        v += dt * acc;
        y += dt * v;
        let mut force = y + 0.002 * (tau * 50.0 * t + phase0).sin() + 0.003 * rng.normal();
        if p.hiss > 0.0 {
            force += p.hiss * pr.max(0.0).sqrt() / 6.3 * rng.normal();
        }
        if p.flutter > 0.0 {
            // Random amplitude (a slowly varying AR(1) envelope) times a 31 Hz carrier.
            flutter_amp = 0.98 * flutter_amp + 0.2 * rng.normal();
            force += p.flutter * pr * flutter_amp.abs() * (tau * 31.0 * t).sin();
        }
        let theta = theta_max * (1.0 - (-p.g * pr / p0).exp());
        if p.wander > 0.0 {
            wander = 0.995 * wander + 0.1 * rng.normal();
        }
        let inductance =
            l0 - dl * theta / theta_max + p.wander * pr / 40.0 * wander + 0.004 * rng.normal();
        out.push(force as f32);
        out.push(inductance as f32);
    }
    Ok(out)
}
