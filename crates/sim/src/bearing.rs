//! Synthetic rolling-element bearing vibration with a localized fault.
//!
//! The model (the classic one of McFadden & Smith, as in Randall & Antoni's envelope-analysis tutorial):
//!
//! ```text
//! x(t) = Σₖ₌₁³ Aₖ sin(2π k f_r t + φₖ)                     shaft harmonics (unbalance, misalignment)
//!      + Σᵢ aᵢ h(t − tᵢ)                                    fault impacts ringing the structure
//!      + σ n(t)                                             white measurement noise
//! h(t) = e^(−ζ ω_n t) sin(ω_d t),  t ≥ 0                    one damped structural resonance
//! ```
//!
//! - Impacts come at the fault's characteristic frequency from the geometry (SKF 6205 by default,
//!   [`BearingGeometry::fault_frequencies`]): BPFO (outer race), BPFI (inner race), 2×BSF (a ball
//!   strikes both races once per spin). Each impact time has a small random jitter
//!   (`jitter` × the period, Gaussian, not cumulative: the mean rate stays exact) for roller slip.
//! - Amplitude: outer race faults sit still in the load zone, so `aᵢ` is constant; an inner race
//!   fault turns with the shaft through the load zone, `aᵢ = a (1 + m cos 2π f_r tᵢ)`; a ball fault
//!   travels with the cage, `aᵢ = a (1 + m cos 2π f_c tᵢ)`; each also varies ±10 % at random.
//! - `a` grows with the defect diameter: `a = 1.0 · (diameter / 0.007 in)`.
//! - `normal` has the shaft harmonics and the noise only.
//!
//! Defaults: 12 kHz, 1797 rpm, resonance 3 kHz with ζ = 0.05, noise σ = 0.05, m = 0.5, jitter 1 %.

use robodiag_features::bearing::BearingGeometry;

use super::SimulateError;
use super::rng::SimRng;

/// Which bearing part is damaged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BearingFault {
    /// No fault.
    Normal,
    /// Inner race.
    Inner,
    /// Rolling element.
    Ball,
    /// Outer race.
    Outer,
}

impl BearingFault {
    /// The fault's name as in the class names (`normal`, `inner`, `ball`, `outer`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Normal => "normal",
            Self::Inner => "inner",
            Self::Ball => "ball",
            Self::Outer => "outer",
        }
    }
}

impl std::str::FromStr for BearingFault {
    type Err = SimulateError;
    fn from_str(s: &str) -> Result<Self, SimulateError> {
        match s {
            "normal" => Ok(Self::Normal),
            "inner" => Ok(Self::Inner),
            "ball" => Ok(Self::Ball),
            "outer" => Ok(Self::Outer),
            _ => Err(SimulateError::UnknownFault {
                kind: "bearing",
                found: s.to_owned(),
                expected: "normal, inner, ball, outer",
            }),
        }
    }
}

/// Options of the bearing simulation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BearingSimOptions {
    /// The fault.
    pub fault: BearingFault,
    /// Defect diameter in inches (sets the impact amplitude; ignored for `Normal`).
    pub diameter_in: f64,
    /// Shaft speed (at the start, with [`Self::rpm_end`]).
    pub rpm: f64,
    /// A linear speed ramp from `rpm` at the start to this at the end (`None`: constant `rpm`). The
    /// shaft angle is integrated, so the shaft harmonics and the impacts stay at constant orders (the
    /// impacts at constant shaft angle, as a real defect's do) while their frequencies sweep.
    pub rpm_end: Option<f64>,
    /// Sample rate.
    pub fs: f64,
    /// Length in seconds.
    pub seconds: f64,
    /// Seed of the generator.
    pub seed: u64,
    /// Bearing geometry.
    pub geometry: BearingGeometry,
    /// Structural resonance in Hz (must be below fs / 2).
    pub resonance_hz: f64,
    /// Damping ratio of the resonance.
    pub damping: f64,
    /// Standard deviation of the white noise.
    pub noise: f64,
    /// Amplitude-modulation depth for inner-race and ball faults.
    pub modulation: f64,
    /// Standard deviation of the impact timing, as a fraction of the impact period.
    pub jitter: f64,
}

impl Default for BearingSimOptions {
    fn default() -> Self {
        Self {
            fault: BearingFault::Normal,
            diameter_in: 0.007,
            rpm: 1797.0,
            rpm_end: None,
            fs: 12_000.0,
            seconds: 10.0,
            seed: 0,
            geometry: BearingGeometry::SKF_6205,
            resonance_hz: 3_000.0,
            damping: 0.05,
            noise: 0.05,
            modulation: 0.5,
            jitter: 0.01,
        }
    }
}

impl BearingSimOptions {
    /// The impact rate of the fault in Hz (0 for `Normal`).
    pub fn impact_rate_hz(&self) -> f64 {
        let f = self.geometry.fault_frequencies(self.rpm);
        match self.fault {
            BearingFault::Normal => 0.0,
            BearingFault::Inner => f.bpfi,
            BearingFault::Ball => 2.0 * f.bsf,
            BearingFault::Outer => f.bpfo,
        }
    }

    /// Checks the options.
    ///
    /// # Errors
    ///
    /// [`SimulateError::BadOption`] naming the first bad option.
    pub fn validate(&self) -> Result<(), SimulateError> {
        let check = |name: &'static str, v: f64, ok: bool, expected: &'static str| {
            if ok && v.is_finite() {
                Ok(())
            } else {
                Err(SimulateError::BadOption {
                    name,
                    value: v,
                    expected,
                })
            }
        };
        check("fs", self.fs, self.fs >= 1000.0, ">= 1000 Hz")?;
        check(
            "seconds",
            self.seconds,
            self.seconds > 0.0 && self.seconds * self.fs <= 1e9,
            "> 0 and at most 1e9 samples",
        )?;
        check(
            "rpm",
            self.rpm,
            self.rpm > 0.0 && self.rpm <= 60_000.0,
            "in (0, 60000]",
        )?;
        if let Some(end) = self.rpm_end {
            check(
                "rpm-end",
                end,
                end > 0.0 && end <= 60_000.0,
                "in (0, 60000]",
            )?;
        }
        check(
            "resonance",
            self.resonance_hz,
            self.resonance_hz > 0.0 && self.resonance_hz < self.fs / 2.0,
            "in (0, fs/2)",
        )?;
        check(
            "damping",
            self.damping,
            self.damping > 0.0 && self.damping < 1.0,
            "in (0, 1)",
        )?;
        check("noise", self.noise, self.noise >= 0.0, ">= 0")?;
        check(
            "modulation",
            self.modulation,
            (0.0..=1.0).contains(&self.modulation),
            "in [0, 1]",
        )?;
        check(
            "jitter",
            self.jitter,
            (0.0..0.2).contains(&self.jitter),
            "in [0, 0.2)",
        )?;
        check(
            "severity",
            self.diameter_in,
            self.diameter_in > 0.0 && self.diameter_in < 1.0,
            "a diameter in (0, 1) in",
        )?;
        self.geometry
            .validate()
            .map_err(|_| SimulateError::BadOption {
                name: "geometry",
                value: self.geometry.ball_diameter,
                expected: "a valid bearing geometry",
            })
    }
}

/// The shaft speed (rpm) at every sample of [`simulate_bearing`]'s output: `rpm`, or the linear ramp to
/// `rpm_end` (a speed channel for the signal, as a tachometer or a joint's encoder velocity gives it).
/// Allocates the output.
///
/// # Errors
///
/// [`BearingSimOptions::validate`]'s errors.
pub fn simulate_speed_rpm(o: &BearingSimOptions) -> Result<Vec<f32>, SimulateError> {
    o.validate()?;
    let n = (o.seconds * o.fs).round() as usize;
    let end = o.rpm_end.unwrap_or(o.rpm);
    let span = (n.max(2) - 1) as f64;
    Ok((0..n)
        .map(|i| (o.rpm + (end - o.rpm) * i as f64 / span) as f32)
        .collect())
}

/// A tachometer's pulse train for [`simulate_bearing`]'s output: `pulses_per_rev` pulses per shaft
/// revolution (1 for the first half of each pulse period in shaft angle, 0 for the second), following
/// the speed ramp when there is one. Allocates the output.
///
/// # Errors
///
/// [`BearingSimOptions::validate`]'s errors; [`SimulateError::BadOption`] for `pulses_per_rev` 0 or
/// above 1024.
pub fn simulate_tacho(
    o: &BearingSimOptions,
    pulses_per_rev: usize,
) -> Result<Vec<f32>, SimulateError> {
    o.validate()?;
    if !(1..=1024).contains(&pulses_per_rev) {
        return Err(SimulateError::BadOption {
            name: "tacho pulses per revolution",
            value: pulses_per_rev as f64,
            expected: "1 ..= 1024",
        });
    }
    let n = (o.seconds * o.fs).round() as usize;
    let fr0 = o.rpm / 60.0;
    let fr1 = o.rpm_end.map_or(fr0, |r| r / 60.0);
    let duration = n as f64 / o.fs;
    let slope = (fr1 - fr0) / duration.max(f64::MIN_POSITIVE);
    Ok((0..n)
        .map(|i| {
            let t = i as f64 / o.fs;
            let theta = fr0 * t + 0.5 * slope * t * t;
            if (theta * pulses_per_rev as f64).fract() < 0.5 {
                1.0
            } else {
                0.0
            }
        })
        .collect())
}

/// Simulates the bearing signal. Allocates the output.
///
/// # Errors
///
/// [`BearingSimOptions::validate`]'s errors.
pub fn simulate_bearing(o: &BearingSimOptions) -> Result<Vec<f32>, SimulateError> {
    o.validate()?;
    let n = (o.seconds * o.fs).round() as usize;
    let mut rng = SimRng::new(o.seed);
    let freqs = o.geometry.fault_frequencies(o.rpm);
    let fr0 = freqs.shaft;
    let fr1 = o.rpm_end.map_or(fr0, |r| r / 60.0);
    let duration = n as f64 / o.fs;
    // Shaft angle in revolutions: θ(t) = fr0 t + (fr1 − fr0) t² / (2 T).
    let slope = (fr1 - fr0) / duration.max(f64::MIN_POSITIVE);
    let angle = move |t: f64| fr0 * t + 0.5 * slope * t * t;
    // The time at which the shaft reaches angle `a` (the root of θ(t) = a with θ increasing).
    let time_at = move |a: f64| {
        if slope.abs() < 1e-12 {
            a / fr0
        } else {
            (-fr0 + (fr0 * fr0 + 2.0 * slope * a).max(0.0).sqrt()) / slope
        }
    };
    let dt = 1.0 / o.fs;
    let tau = std::f64::consts::TAU;
    let phases: [f64; 3] = std::array::from_fn(|_| tau * rng.uniform());
    let amps = [0.05, 0.02, 0.01];
    let mut x: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 * dt;
            let theta = angle(t);
            let mut v = 0.0;
            for k in 0..3 {
                v += amps[k] * (tau * (k + 1) as f64 * theta + phases[k]).sin();
            }
            v + o.noise * rng.normal()
        })
        .collect();

    let rate = o.impact_rate_hz();
    if rate > 0.0 {
        let a = o.diameter_in / 0.007;
        let wn = tau * o.resonance_hz;
        let decay = o.damping * wn;
        let wd = wn * (1.0 - o.damping * o.damping).sqrt();
        // Ring until the envelope is below e^-10.
        let ring = ((10.0 / decay) * o.fs).ceil() as usize;
        // Impacts per shaft revolution (the fault's order), and the cage's order for ball faults.
        let order = rate / fr0;
        let cage_order = freqs.ftf / fr0;
        let total = angle(duration);
        let offset = rng.uniform();
        let period = 1.0 / rate;
        let mut k = 0u64;
        loop {
            // Impact k at shaft angle (k + offset + jitter) / order: slip jitters the angle, not the
            // mean rate. At constant speed the same instant in time, computed as it always was.
            let z = rng.normal();
            let (a_k, t_i) = if o.rpm_end.is_none() {
                let t = offset * period + k as f64 * period + o.jitter * period * z;
                (t * fr0, t)
            } else {
                let a = (offset + k as f64 + o.jitter * z) / order;
                (a, time_at(a.max(0.0)))
            };
            k += 1;
            if a_k >= total {
                break;
            }
            let t_i = t_i.max(0.0);
            let theta = angle(t_i);
            let modulation = match o.fault {
                BearingFault::Inner => 1.0 + o.modulation * (tau * theta).cos(),
                BearingFault::Ball => 1.0 + o.modulation * (tau * cage_order * theta).cos(),
                BearingFault::Outer | BearingFault::Normal => 1.0,
            };
            let amp = a * modulation * (1.0 + 0.1 * (2.0 * rng.uniform() - 1.0));
            let first = (t_i * o.fs).ceil() as usize;
            for (j, v) in x.iter_mut().enumerate().skip(first).take(ring) {
                let t = j as f64 * dt - t_i;
                *v += amp * (-decay * t).exp() * (wd * t).sin();
            }
        }
    }
    Ok(x.into_iter().map(|v| v as f32).collect())
}
