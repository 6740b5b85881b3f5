//! Envelope fault-band features at a bearing's characteristic defect frequencies.
//!
//! The geometry and its defect frequencies live in [`robodiag_physics::bearing`] (the physics stage below
//! this crate reads them too) and are re-exported here.

pub use robodiag_physics::bearing::{BearingGeometry, BearingGeometryError, FaultFrequencies};
use serde::{Deserialize, Serialize};

/// The defect frequencies the fault-band features look at, in output order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FaultKind {
    /// Cage (fundamental train) frequency.
    #[serde(rename = "ftf")]
    Ftf,
    /// Outer-race ball pass frequency.
    #[serde(rename = "bpfo")]
    Bpfo,
    /// Inner-race ball pass frequency (with shaft-rate sidebands).
    #[serde(rename = "bpfi")]
    Bpfi,
    /// Ball spin frequency.
    #[serde(rename = "bsf")]
    Bsf,
    /// Twice the ball spin frequency (a ball defect strikes both races once per spin).
    #[serde(rename = "2bsf")]
    Bsf2,
}

impl FaultKind {
    /// All kinds, in feature order.
    pub const ALL: [FaultKind; 5] = [Self::Ftf, Self::Bpfo, Self::Bpfi, Self::Bsf, Self::Bsf2];

    /// The short name used in feature names (`ftf`, `bpfo`, `bpfi`, `bsf`, `2bsf`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Ftf => "ftf",
            Self::Bpfo => "bpfo",
            Self::Bpfi => "bpfi",
            Self::Bsf => "bsf",
            Self::Bsf2 => "2bsf",
        }
    }

    /// This kind's frequency in `f`.
    pub fn frequency(self, f: &FaultFrequencies) -> f64 {
        match self {
            Self::Ftf => f.ftf,
            Self::Bpfo => f.bpfo,
            Self::Bpfi => f.bpfi,
            Self::Bsf => f.bsf,
            Self::Bsf2 => 2.0 * f.bsf,
        }
    }
}

/// How band levels are expressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BandScale {
    /// `10 log10(ratio)` (0 dB = at the broadband level).
    #[default]
    Db,
    /// The plain power ratio (1 = at the broadband level).
    Ratio,
}

/// Options of the fault-band features.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultBandOptions {
    /// Harmonics `1..=H` of each defect frequency.
    pub harmonics: usize,
    /// Band half-width as a fraction of the band's centre frequency (slip and speed error; 0.03 = ±3 %).
    pub relative_halfwidth: f64,
    /// Smallest band half-width, in spectrum bins.
    pub min_halfwidth_bins: f64,
    /// Shaft-rate sidebands `h·BPFI ± k·fr`, `k = 1..=S`, reported as `fb_bpfi_sidebands` (inner-race
    /// defects are amplitude-modulated by the shaft as they rotate through the load zone).
    pub bpfi_sidebands: usize,
    /// Output scale.
    pub scale: BandScale,
}

impl Default for FaultBandOptions {
    /// 3 harmonics, ±3 % bands (at least one bin), one BPFI sideband pair, dB.
    fn default() -> Self {
        Self {
            harmonics: 3,
            relative_halfwidth: 0.03,
            min_halfwidth_bins: 1.0,
            bpfi_sidebands: 1,
            scale: BandScale::Db,
        }
    }
}

/// Invalid fault-band options or input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultBandError {
    /// Bad options.
    #[error("fault bands: {field} = {value} is invalid ({expected})")]
    Option {
        /// Field name.
        field: &'static str,
        /// The value given.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// Bad spectrum layout.
    #[error(
        "fault bands: the spectrum needs at least 2 bins and a positive finite bin width, got {bins} bins of {df} Hz"
    )]
    Spectrum {
        /// Bins.
        bins: usize,
        /// Bin width.
        df: f64,
    },
    /// The shaft rate is missing, zero, negative or not finite.
    #[error("fault bands: the shaft rate must be positive and finite, got {hz} Hz")]
    ShaftRate {
        /// Shaft rate given (Hz).
        hz: f64,
    },
    /// A buffer has the wrong length.
    #[error("fault bands: {what} needs {expected} values, got {got}")]
    Buffer {
        /// Which buffer.
        what: &'static str,
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// Band energies of a one-sided (envelope) power spectrum around a bearing's defect frequencies.
///
/// For each [`FaultKind`] `f` and harmonic `h`, the band is `h·f ± max(r·h·f, b·df)`. The harmonic's level
/// is the band's energy per bin — the power summed over the band, divided by its bin count — over the
/// **broadband level**, the median power per bin over `[fr / 2, (H + ½)·BPFI + S·fr]` (clipped to the
/// spectrum). So a flat spectrum reads 1 (0 dB), the value does not depend on the band width, and the
/// median ignores the peaks it is compared with.
///
/// Outputs, in order: for each kind (`ftf`, `bpfo`, `bpfi`, `bsf`, `2bsf`) the combined level — the mean
/// of its harmonics' ratios (`fb_<kind>`) — then each harmonic (`fb_<kind>_h<h>`); then
/// `fb_bpfi_sidebands`, the energy per bin of all the shaft-rate sideband bands `h·BPFI ± k·fr` (same
/// widths) over the broadband level; last `fb_broadband_db`, the broadband level itself in dB
/// (`10 log10` of the median power per bin, floor −300 dB). A band with no bin inside the spectrum reads
/// the broadband level (1, 0 dB).
///
/// ```
/// use robodiag_features::bearing::{BearingGeometry, FaultBandOptions, FaultBandPlan};
/// let g = BearingGeometry::new(8, 10.0, 50.0, 0.0).unwrap(); // BPFO 96 Hz at 1800 rpm
/// let plan = FaultBandPlan::new(g, FaultBandOptions::default(), 1001, 1.0).unwrap();
/// let mut power = vec![1.0; 1001];
/// power[96] = 100.0;
/// let mut out = vec![0.0; plan.n_outputs()];
/// let mut scratch = vec![0.0; plan.scratch_len()];
/// plan.process(&power, 30.0, &mut scratch, &mut out).unwrap();
/// let names = plan.feature_names();
/// let bpfo = names.iter().position(|n| n == "fb_bpfo").unwrap();
/// let bpfi = names.iter().position(|n| n == "fb_bpfi").unwrap();
/// assert!(out[bpfo] > 5.0 && out[bpfi].abs() < 1e-9);
/// ```
#[derive(Debug, Clone)]
pub struct FaultBandPlan {
    geometry: BearingGeometry,
    opts: FaultBandOptions,
    n_bins: usize,
    df: f64,
}

impl FaultBandPlan {
    /// Validates the options and the spectrum layout (`n_bins` bins `0, df, 2 df, …`).
    ///
    /// # Errors
    ///
    /// [`FaultBandError::Option`] for zero harmonics or a bad width, [`FaultBandError::Spectrum`].
    pub fn new(
        geometry: BearingGeometry,
        opts: FaultBandOptions,
        n_bins: usize,
        df: f64,
    ) -> Result<Self, FaultBandError> {
        if opts.harmonics == 0 || opts.harmonics > 64 {
            return Err(FaultBandError::Option {
                field: "harmonics",
                value: opts.harmonics as f64,
                expected: "1..=64",
            });
        }
        if !(opts.relative_halfwidth.is_finite() && (0.0..0.5).contains(&opts.relative_halfwidth)) {
            return Err(FaultBandError::Option {
                field: "relative_halfwidth",
                value: opts.relative_halfwidth,
                expected: "in [0, 0.5)",
            });
        }
        if !(opts.min_halfwidth_bins.is_finite() && opts.min_halfwidth_bins >= 0.0) {
            return Err(FaultBandError::Option {
                field: "min_halfwidth_bins",
                value: opts.min_halfwidth_bins,
                expected: ">= 0",
            });
        }
        if opts.bpfi_sidebands > 16 {
            return Err(FaultBandError::Option {
                field: "bpfi_sidebands",
                value: opts.bpfi_sidebands as f64,
                expected: "0..=16",
            });
        }
        if n_bins < 2 || !(df.is_finite() && df > 0.0) {
            return Err(FaultBandError::Spectrum { bins: n_bins, df });
        }
        Ok(Self {
            geometry,
            opts,
            n_bins,
            df,
        })
    }

    /// The bearing.
    pub fn geometry(&self) -> BearingGeometry {
        self.geometry
    }

    /// Number of outputs: `5 (H + 1) + 2`.
    pub fn n_outputs(&self) -> usize {
        FaultKind::ALL.len() * (self.opts.harmonics + 1) + 2
    }

    /// Scratch values [`Self::process`] needs (a copy of the reference range for the median).
    pub fn scratch_len(&self) -> usize {
        self.n_bins
    }

    /// Feature names in output order (allocates).
    pub fn feature_names(&self) -> Vec<String> {
        let mut names = Vec::with_capacity(self.n_outputs());
        for kind in FaultKind::ALL {
            names.push(format!("fb_{}", kind.name()));
            for h in 1..=self.opts.harmonics {
                names.push(format!("fb_{}_h{h}", kind.name()));
            }
        }
        names.push("fb_bpfi_sidebands".to_owned());
        names.push("fb_broadband_db".to_owned());
        names
    }

    /// Sum of power and bin count in `centre ± halfwidth` (bins 1.. only; DC is never a fault).
    fn band(&self, power: &[f64], centre: f64, halfwidth: f64) -> (f64, usize) {
        let lo = ((centre - halfwidth) / self.df).ceil().max(1.0);
        let hi = ((centre + halfwidth) / self.df)
            .floor()
            .min((self.n_bins - 1) as f64);
        if hi < lo {
            return (0.0, 0);
        }
        let (lo, hi) = (lo as usize, hi as usize);
        (power[lo..=hi].iter().sum(), hi - lo + 1)
    }

    /// Computes the features of one power spectrum at shaft rate `shaft_hz`. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`FaultBandError::ShaftRate`], [`FaultBandError::Buffer`] for wrong lengths.
    pub fn process(
        &self,
        power: &[f64],
        shaft_hz: f64,
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<(), FaultBandError> {
        if !(shaft_hz.is_finite() && shaft_hz > 0.0) {
            return Err(FaultBandError::ShaftRate { hz: shaft_hz });
        }
        for (what, expected, got) in [
            ("spectrum", self.n_bins, power.len()),
            ("scratch", self.n_bins, scratch.len()),
            ("output", self.n_outputs(), out.len()),
        ] {
            if expected != got {
                return Err(FaultBandError::Buffer {
                    what,
                    expected,
                    got,
                });
            }
        }
        let f = self.geometry.fault_frequencies(shaft_hz * 60.0);
        let h_max = self.opts.harmonics;
        let sb = self.opts.bpfi_sidebands;
        // Broadband level: median power per bin over the reference range.
        let ref_lo = ((0.5 * f.shaft / self.df).ceil() as usize).max(1);
        let ref_hi_hz = (h_max as f64 + 0.5) * f.bpfi + sb as f64 * f.shaft;
        let ref_hi = ((ref_hi_hz / self.df).floor() as usize).min(self.n_bins - 1);
        let reference = if ref_hi >= ref_lo {
            let m = ref_hi - ref_lo + 1;
            let buf = &mut scratch[..m];
            buf.copy_from_slice(&power[ref_lo..=ref_hi]);
            let mid = m / 2;
            let (_, median, _) = buf.select_nth_unstable_by(mid, f64::total_cmp);
            *median
        } else {
            power[1..].iter().sum::<f64>() / (self.n_bins - 1) as f64
        };
        let tiny = f64::MIN_POSITIVE;
        let scale = |ratio: f64| -> f64 {
            match self.opts.scale {
                BandScale::Ratio => ratio,
                BandScale::Db => 10.0 * ratio.log10(),
            }
        };
        let ratio_of = |sum: f64, count: usize| -> f64 {
            if count == 0 {
                1.0
            } else {
                (sum / count as f64 + tiny) / (reference + tiny)
            }
        };
        let (mut sb_sum, mut sb_count) = (0.0, 0usize);
        let mut o = 0;
        for kind in FaultKind::ALL {
            let base = kind.frequency(&f);
            let combined_slot = o;
            o += 1;
            let mut ratio_sum = 0.0;
            for h in 1..=h_max {
                let centre = h as f64 * base;
                let hw = (self.opts.relative_halfwidth * centre)
                    .max(self.opts.min_halfwidth_bins * self.df);
                let (sum, count) = self.band(power, centre, hw);
                if kind == FaultKind::Bpfi {
                    for k in 1..=sb {
                        for side in [-1.0, 1.0] {
                            let (s, c) = self.band(power, centre + side * k as f64 * f.shaft, hw);
                            sb_sum += s;
                            sb_count += c;
                        }
                    }
                }
                let ratio = ratio_of(sum, count);
                out[o] = scale(ratio);
                o += 1;
                ratio_sum += ratio;
            }
            out[combined_slot] = scale(ratio_sum / h_max as f64);
        }
        out[o] = scale(ratio_of(sb_sum, sb_count));
        out[o + 1] = 10.0 * (reference.max(1e-30)).log10();
        debug_assert_eq!(o + 2, self.n_outputs());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn textbook_example() {
        // reference-values.md §8: 1800 rpm, 8 balls, d 10, D 50, 0° → FTF 12, BPFO 96, BPFI 144, BSF 72 Hz.
        let f = BearingGeometry::new(8, 10.0, 50.0, 0.0)
            .unwrap()
            .fault_frequencies(1800.0);
        for (got, want) in [
            (f.ftf, 12.0),
            (f.bpfo, 96.0),
            (f.bpfi, 144.0),
            (f.bsf, 72.0),
            (f.shaft, 30.0),
        ] {
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
    }

    #[test]
    fn cwru_orders() {
        // reference-values.md §8: BPFI 5.4152, BPFO 3.5848, FTF 0.3983, BSF 2.3567 times shaft speed.
        let o = BearingGeometry::SKF_6205.orders();
        for (got, want) in [
            (o.bpfi, 5.4152),
            (o.bpfo, 3.5848),
            (o.ftf, 0.3983),
            (o.bsf, 2.3567),
        ] {
            assert!((got - want).abs() < 5e-4, "{got} vs {want}");
        }
    }

    #[test]
    fn rejects_bad_geometry() {
        assert!(matches!(
            BearingGeometry::new(0, 1.0, 5.0, 0.0),
            Err(BearingGeometryError::NoBalls { .. })
        ));
        assert!(matches!(
            BearingGeometry::new(8, 5.0, 5.0, 0.0),
            Err(BearingGeometryError::Diameters { .. })
        ));
        assert!(matches!(
            BearingGeometry::new(8, f64::NAN, 5.0, 0.0),
            Err(BearingGeometryError::Diameters { .. })
        ));
        assert!(matches!(
            BearingGeometry::new(8, 1.0, 5.0, 90.0),
            Err(BearingGeometryError::ContactAngle { .. })
        ));
    }
    #[test]
    fn fault_band_peaks_land_in_their_band() {
        let g = BearingGeometry::SKF_6205;
        let fs = 12_000.0;
        let n = 8192;
        let n_bins = n / 2 + 1;
        let df = fs / n as f64;
        let plan = FaultBandPlan::new(g, FaultBandOptions::default(), n_bins, df).unwrap();
        let names = plan.feature_names();
        assert_eq!(names.len(), plan.n_outputs());
        let shaft = 1797.0 / 60.0;
        let freqs = g.fault_frequencies(1797.0);
        for kind in [FaultKind::Bpfo, FaultKind::Bpfi, FaultKind::Bsf2] {
            let mut power = vec![1.0; n_bins];
            for h in 1..=3 {
                let k = (h as f64 * kind.frequency(&freqs) / df).round() as usize;
                power[k] = 50.0;
            }
            let mut out = vec![0.0; plan.n_outputs()];
            let mut scratch = vec![f64::NAN; plan.scratch_len()];
            plan.process(&power, shaft, &mut scratch, &mut out).unwrap();
            let level = |k: FaultKind| {
                out[names
                    .iter()
                    .position(|n| *n == format!("fb_{}", k.name()))
                    .unwrap()]
            };
            let best = [FaultKind::Bpfo, FaultKind::Bpfi, FaultKind::Bsf2]
                .into_iter()
                .max_by(|a, b| level(*a).total_cmp(&level(*b)))
                .unwrap();
            assert_eq!(best, kind, "{out:?}");
            assert!(out[plan.n_outputs() - 1].abs() < 1e-9); // broadband 1 → 0 dB
        }
    }

    #[test]
    fn fault_band_errors() {
        let g = BearingGeometry::SKF_6205;
        let bad = FaultBandOptions {
            harmonics: 0,
            ..Default::default()
        };
        assert!(matches!(
            FaultBandPlan::new(g, bad, 100, 1.0),
            Err(FaultBandError::Option {
                field: "harmonics",
                ..
            })
        ));
        assert!(matches!(
            FaultBandPlan::new(g, FaultBandOptions::default(), 1, 1.0),
            Err(FaultBandError::Spectrum { .. })
        ));
        let plan = FaultBandPlan::new(g, FaultBandOptions::default(), 100, 1.0).unwrap();
        let mut out = vec![0.0; plan.n_outputs()];
        let mut s = vec![0.0; 100];
        assert!(matches!(
            plan.process(&[0.0; 100], f64::NAN, &mut s, &mut out),
            Err(FaultBandError::ShaftRate { .. })
        ));
        assert!(matches!(
            plan.process(&[0.0; 99], 30.0, &mut s, &mut out),
            Err(FaultBandError::Buffer { .. })
        ));
    }
}
