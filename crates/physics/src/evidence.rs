//! The physics stage's evidence as a Dempster–Shafer mass assignment over the bearing's components.
//!
//! The frame is `{normal, inner_race, outer_race, ball, cage}`; the masses are on the five singletons and on
//! `Θ` (the whole frame, "don't know"), as a plain `[f64; 6]` in [`Component`] order. With the
//! exceedance `e_d = S_d − T_d` of each defect's statistic over its calibrated threshold (dB):
//!
//! - **Support per defect** `b_d = m_fault · (1 − exp(−max(0, e_d) / scale_db))`: 0 at the threshold,
//!   growing with the margin, never above `m_fault` (default 0.9, `scale_db` 3 dB: 3 dB over gives 63 % of
//!   the cap, 9 dB 95 %).
//! - **Fault mass**: the largest support `F = max_d b_d` is shared among the defects in proportion to their
//!   supports, `m_d = F · b_d / Σ b`. One defect over threshold takes `b_d`; two equally over share it
//!   (they conflict, and the split says so instead of adding up to more than either's evidence).
//! - **Normal mass**, only when no defect is over threshold: `m_normal = m_normal_max · (1 − exp(−margin /
//!   scale_db)) · h`, where `margin = min_d (T_d − S_d)` is how far the closest defect is below its
//!   threshold and `h = exp(−max(0, K − healthy_kurtosis))` discounts windows that look impulsive anyway
//!   (the selected band's spectral kurtosis `K` above `healthy_kurtosis`, default 2: an impulsive band
//!   without matching lines is a fault at the wrong speed, another component or a knock — not evidence of
//!   health). `m_normal_max` defaults to 0.6: a window with no lines is weaker evidence of health than
//!   clear lines are of a fault.
//! - **Θ** takes the rest, `1 − Σ`, so the masses sum to 1.
//!
//! **No baseline, no health.** With the white-noise calibration (no healthy windows of this machine were
//! fitted), the absence of defect lines is not evidence of health: measured on the CWRU drive end
//! (`reports/generalization.md`), the 0.014 in outer-race and most ball-fault windows show no family and a
//! *lower* band kurtosis than the healthy record, so a "normal" from the physics alone called about a third
//! of the faults normal. [`EvidenceOptions::for_calibration`] therefore puts no mass on `normal` unless the
//! thresholds were fitted on healthy windows ([`CalibrationSource::Healthy`]) or
//! [`EvidenceOptions::normal_without_baseline`] is set; a line-free window is then `Θ` (undecided), which
//! the learned models' evidence, when there is a bundle, resolves.
//!
//! **The cage family in a frame.** The engine (`robodiag`'s `src/engine.rs`) puts the `cage` mass on the set
//! of the ball's and the cage's classes of the frame it fuses into (the ball's alone when the frame has no
//! cage; Θ when it has neither): lines at the cage rate FTF are what a ball defect shows too, travelling
//! with the cage in and out of the load zone (Randall & Antoni, MSSP 25 (2011), §2.3).
//!
//! Every singleton's mass is in `[0, max(m_fault, m_normal_max)]` (both caps must be below 0.99), each defect's mass is
//! non-decreasing in its own statistic, and `normal` is non-increasing in every statistic.

use serde::{Deserialize, Serialize};

use crate::PhysicsResult;
use crate::calibration::{Calibration, CalibrationSource};
use crate::detect::Defect;

/// The frame's elements and `Θ`, in mass-array order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Component {
    /// No defect.
    Normal,
    /// Inner race.
    InnerRace,
    /// Outer race.
    OuterRace,
    /// Rolling element.
    Ball,
    /// Cage.
    Cage,
    /// The whole frame (ignorance).
    Theta,
}

impl Component {
    /// All, in mass-array order.
    pub const ALL: [Component; 6] = [
        Self::Normal,
        Self::InnerRace,
        Self::OuterRace,
        Self::Ball,
        Self::Cage,
        Self::Theta,
    ];

    /// Index in the mass array.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The component of a defect.
    pub fn of(defect: Defect) -> Self {
        match defect {
            Defect::InnerRace => Self::InnerRace,
            Defect::OuterRace => Self::OuterRace,
            Defect::Ball => Self::Ball,
            Defect::Cage => Self::Cage,
        }
    }

    /// Short name (`normal`, `inner_race`, `outer_race`, `ball`, `cage`, `theta`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Normal => "normal",
            Self::InnerRace => "inner_race",
            Self::OuterRace => "outer_race",
            Self::Ball => "ball",
            Self::Cage => "cage",
            Self::Theta => "theta",
        }
    }
}

/// Parameters of the mapping (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvidenceOptions {
    /// Cap of a defect's mass (`(0, 0.99)`).
    pub max_fault_mass: f64,
    /// Cap of `normal`'s mass (`[0, 0.99)`).
    pub max_normal_mass: f64,
    /// dB over (or under) threshold that gives 63 % of the cap.
    pub scale_db: f64,
    /// Spectral kurtosis above which a window stops looking healthy.
    pub healthy_kurtosis: f64,
    /// Give `normal` mass with the white-noise calibration too (default false: only thresholds fitted on
    /// this machine's healthy windows make a line-free window evidence of health; module docs).
    pub normal_without_baseline: bool,
}

impl Default for EvidenceOptions {
    /// 0.9, 0.6, 3 dB, 2, no normal without a baseline.
    fn default() -> Self {
        Self {
            max_fault_mass: 0.9,
            max_normal_mass: 0.6,
            scale_db: 3.0,
            healthy_kurtosis: 2.0,
            normal_without_baseline: false,
        }
    }
}

/// Bad evidence options.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvidenceError {
    /// An option out of range.
    #[error("evidence: {field} = {value} is invalid; expected {expected}")]
    Option {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
}

impl EvidenceOptions {
    /// The options in force with `calibration`: `max_normal_mass` is 0 when the thresholds are the
    /// white-noise default and [`Self::normal_without_baseline`] is off (module docs).
    pub fn for_calibration(&self, calibration: &Calibration) -> Self {
        let baseline =
            calibration.source == CalibrationSource::Healthy || self.normal_without_baseline;
        Self {
            max_normal_mass: if baseline { self.max_normal_mass } else { 0.0 },
            ..*self
        }
    }

    /// Checks the ranges.
    ///
    /// # Errors
    ///
    /// [`EvidenceError::Option`] naming the first bad option.
    pub fn validate(&self) -> Result<(), EvidenceError> {
        let bad = |field, value, expected| {
            Err(EvidenceError::Option {
                field,
                value,
                expected,
            })
        };
        if !(self.max_fault_mass > 0.0 && self.max_fault_mass < 0.99) {
            return bad("max_fault_mass", self.max_fault_mass, "in (0, 0.99)");
        }
        if !(self.max_normal_mass >= 0.0 && self.max_normal_mass < 0.99) {
            return bad("max_normal_mass", self.max_normal_mass, "in [0, 0.99)");
        }
        if !(self.scale_db.is_finite() && self.scale_db > 0.0) {
            return bad("scale_db", self.scale_db, "finite and > 0");
        }
        if !self.healthy_kurtosis.is_finite() {
            return bad("healthy_kurtosis", self.healthy_kurtosis, "finite");
        }
        Ok(())
    }
}

/// The mass assignment of one window's result (module docs), in [`Component`] order, with the options
/// in force for `calibration` ([`EvidenceOptions::for_calibration`]).
///
/// # Errors
///
/// [`EvidenceError::Option`] from [`EvidenceOptions::validate`].
pub fn evidence_masses(
    result: &PhysicsResult,
    calibration: &Calibration,
    opts: &EvidenceOptions,
) -> Result<[f64; 6], EvidenceError> {
    opts.validate()?;
    Ok(masses_from_exceedances(
        calibration.exceedances(result),
        result.band.kurtosis,
        &opts.for_calibration(calibration),
    ))
}

/// The mapping on exceedances (dB, [`Defect::ALL`] order) and the band's kurtosis; options assumed valid.
pub fn masses_from_exceedances(
    exceed: [f64; 4],
    kurtosis: f64,
    opts: &EvidenceOptions,
) -> [f64; 6] {
    let mut m = [0.0; 6];
    let support = exceed.map(|e| opts.max_fault_mass * (1.0 - (-e.max(0.0) / opts.scale_db).exp()));
    let total: f64 = support.iter().sum();
    if total > 0.0 {
        let top = support.iter().copied().fold(0.0, f64::max);
        for (d, b) in support.iter().enumerate() {
            m[1 + d] = top * b / total;
        }
    } else {
        let margin = exceed.iter().map(|e| -e).fold(f64::INFINITY, f64::min);
        let k = if kurtosis.is_finite() {
            kurtosis
        } else {
            f64::INFINITY
        };
        let h = (-(k - opts.healthy_kurtosis).max(0.0)).exp();
        m[0] = opts.max_normal_mass * (1.0 - (-margin.max(0.0) / opts.scale_db).exp()) * h;
    }
    let used: f64 = m[..5].iter().sum();
    m[5] = (1.0 - used).max(0.0);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masses_are_bounded_sum_to_one_and_are_monotone() {
        let o = EvidenceOptions::default();
        let mut last_outer = 0.0;
        let mut last_normal = 1.0;
        for i in -40..=200 {
            let e = f64::from(i) * 0.25;
            let m = masses_from_exceedances([-3.0, e, -2.0, -5.0], 0.5, &o);
            assert!((m.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{m:?}");
            assert!(m[..5].iter().all(|&v| (0.0..0.99).contains(&v)), "{m:?}");
            assert!((0.0..=1.0).contains(&m[5]));
            assert!(m[2] >= last_outer && m[0] <= last_normal, "{e}: {m:?}");
            last_outer = m[2];
            last_normal = m[0];
        }
        // Far over: close to the cap, never at 0.99.
        let m = masses_from_exceedances([-3.0, 1e9, -2.0, -5.0], 0.5, &o);
        assert!((m[2] - 0.9).abs() < 1e-9);
        // Two defects equally over share the top support.
        let m = masses_from_exceedances([6.0, 6.0, -1.0, -1.0], 0.5, &o);
        assert!(
            (m[1] - m[2]).abs() < 1e-12
                && (m[1] + m[2] - 0.9 * (1.0 - (-2.0f64).exp())).abs() < 1e-12
        );
        // Healthy-looking: normal; impulsive without lines: mostly Θ.
        let calm = masses_from_exceedances([-10.0; 4], 0.5, &o);
        let knock = masses_from_exceedances([-10.0; 4], 8.0, &o);
        assert!(
            calm[0] > 0.5 && knock[0] < 0.01 && knock[5] > 0.99,
            "{calm:?} {knock:?}"
        );
        // Without a baseline a calm window is Θ, unless asked; a detection is unchanged.
        let white = Calibration::white_noise_default();
        let healthy = Calibration {
            source: CalibrationSource::Healthy,
            ..white
        };
        let no_base = o.for_calibration(&white);
        assert_eq!(no_base.max_normal_mass, 0.0);
        assert_eq!(o.for_calibration(&healthy), o);
        let asked = EvidenceOptions {
            normal_without_baseline: true,
            ..o
        };
        assert_eq!(asked.for_calibration(&white).max_normal_mass, 0.6);
        let calm_white = masses_from_exceedances([-10.0; 4], 0.5, &no_base);
        assert!(calm_white[0] == 0.0 && (calm_white[5] - 1.0).abs() < 1e-12);
        assert_eq!(
            masses_from_exceedances([6.0, -1.0, -1.0, -1.0], 0.5, &no_base),
            masses_from_exceedances([6.0, -1.0, -1.0, -1.0], 0.5, &o)
        );
        assert!(matches!(
            EvidenceOptions {
                max_fault_mass: 0.995,
                ..o
            }
            .validate(),
            Err(EvidenceError::Option { .. })
        ));
    }
}
