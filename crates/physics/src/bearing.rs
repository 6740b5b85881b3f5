//! Rolling-element bearing geometry and its characteristic defect frequencies (re-exported by
//! `robodiag_features::bearing`, whose fault-band features and defect-statistics block read it).
//!
//! With shaft rate `fr = rpm / 60`, `k = (d / D) cos θ` (ball diameter `d`, pitch diameter `D`, contact
//! angle `θ`) and `n` rolling elements:
//!
//! | frequency | formula |
//! |---|---|
//! | FTF (cage) | `½ fr (1 − k)` |
//! | BPFO (outer race) | `½ n fr (1 − k)` |
//! | BPFI (inner race) | `½ n fr (1 + k)` |
//! | BSF (ball spin) | `(D / 2d) fr (1 − k²)` |
//!
//! These are the textbook kinematic formulas (e.g. Randall & Antoni, "Rolling element bearing diagnostics
//! — a tutorial", MSSP 25 (2011)); slip makes real frequencies 1–2 % lower.
//!
//! ```
//! use robodiag_physics::bearing::BearingGeometry;
//! let g = BearingGeometry::new(8, 10.0, 50.0, 0.0).unwrap();
//! let f = g.fault_frequencies(1800.0);
//! assert!((f.bpfo - 96.0).abs() < 1e-9 && (f.bpfi - 144.0).abs() < 1e-9);
//! assert!((f.ftf - 12.0).abs() < 1e-9 && (f.bsf - 72.0).abs() < 1e-9);
//! ```

use serde::{Deserialize, Serialize};

/// Invalid bearing geometry.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BearingGeometryError {
    /// No rolling elements.
    #[error("bearing geometry: the number of rolling elements must be at least 1, got {balls}")]
    NoBalls {
        /// The count given.
        balls: u32,
    },
    /// A diameter is not a positive finite number, or the ball does not fit the pitch circle.
    #[error(
        "bearing geometry: need 0 < ball diameter ({ball_diameter}) < pitch diameter ({pitch_diameter}), both finite"
    )]
    Diameters {
        /// Ball diameter given.
        ball_diameter: f64,
        /// Pitch diameter given.
        pitch_diameter: f64,
    },
    /// The contact angle is outside [0°, 90°).
    #[error("bearing geometry: contact angle must be in [0, 90) degrees, got {degrees}")]
    ContactAngle {
        /// The angle given, in degrees.
        degrees: f64,
    },
}

/// The geometry of a rolling-element bearing. Diameters in any one unit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BearingGeometry {
    /// Number of rolling elements.
    pub balls: u32,
    /// Rolling-element diameter `d`.
    pub ball_diameter: f64,
    /// Pitch diameter `D`.
    pub pitch_diameter: f64,
    /// Contact angle `θ` in degrees.
    pub contact_angle_deg: f64,
}

/// Characteristic defect frequencies in Hz at one shaft speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultFrequencies {
    /// Shaft rotation frequency.
    pub shaft: f64,
    /// Fundamental train (cage) frequency.
    pub ftf: f64,
    /// Ball pass frequency, outer race.
    pub bpfo: f64,
    /// Ball pass frequency, inner race.
    pub bpfi: f64,
    /// Ball spin frequency.
    pub bsf: f64,
}

impl BearingGeometry {
    /// The SKF 6205-2RS JEM deep-groove ball bearing at the drive end of the CWRU test rig: 9 balls,
    /// d = 0.3126 in, D = 1.537 in, 0° contact (CWRU Bearing Data Center bearing specifications).
    pub const SKF_6205: BearingGeometry = BearingGeometry {
        balls: 9,
        ball_diameter: 0.3126,
        pitch_diameter: 1.537,
        contact_angle_deg: 0.0,
    };

    /// Checks and builds a geometry.
    ///
    /// # Errors
    ///
    /// [`BearingGeometryError`] when there are no balls, the diameters are not `0 < d < D`, or the
    /// contact angle is outside [0°, 90°).
    pub fn new(
        balls: u32,
        ball_diameter: f64,
        pitch_diameter: f64,
        contact_angle_deg: f64,
    ) -> Result<Self, BearingGeometryError> {
        let g = Self {
            balls,
            ball_diameter,
            pitch_diameter,
            contact_angle_deg,
        };
        g.validate()?;
        Ok(g)
    }

    /// Checks a geometry (for one that came from a file).
    ///
    /// # Errors
    ///
    /// As [`BearingGeometry::new`].
    pub fn validate(&self) -> Result<(), BearingGeometryError> {
        if self.balls == 0 {
            return Err(BearingGeometryError::NoBalls { balls: self.balls });
        }
        let (d, pd) = (self.ball_diameter, self.pitch_diameter);
        if !(d.is_finite() && pd.is_finite() && d > 0.0 && d < pd) {
            return Err(BearingGeometryError::Diameters {
                ball_diameter: d,
                pitch_diameter: pd,
            });
        }
        let a = self.contact_angle_deg;
        if !(a.is_finite() && (0.0..90.0).contains(&a)) {
            return Err(BearingGeometryError::ContactAngle { degrees: a });
        }
        Ok(())
    }

    /// The defect frequencies as multiples of the shaft frequency (shaft = 1).
    pub fn orders(&self) -> FaultFrequencies {
        self.fault_frequencies(60.0)
    }

    /// The defect frequencies in Hz at `rpm` shaft revolutions per minute.
    pub fn fault_frequencies(&self, rpm: f64) -> FaultFrequencies {
        let fr = rpm / 60.0;
        let k =
            self.ball_diameter / self.pitch_diameter * self.contact_angle_deg.to_radians().cos();
        let n = f64::from(self.balls);
        FaultFrequencies {
            shaft: fr,
            ftf: 0.5 * fr * (1.0 - k),
            bpfo: 0.5 * n * fr * (1.0 - k),
            bpfi: 0.5 * n * fr * (1.0 + k),
            bsf: self.pitch_diameter / (2.0 * self.ball_diameter) * fr * (1.0 - k * k),
        }
    }
}
