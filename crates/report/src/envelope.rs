//! The squared envelope spectrum of one window with the bearing's defect frequencies marked and the
//! physics stage's detections circled.
//!
//! [`EnvelopeFigure`] is the figure's data: the spectrum (thinned to [`MAX_SPECTRUM_POINTS`], peaks
//! kept), the harmonic lines of FTF, BPFO, BPFI and BSF at the window's shaft speed
//! ([`defect_markers`], straight from [`BearingGeometry::fault_frequencies`]), and per defect the lines the
//! stage found with its statistic over the threshold.

use plotters::prelude::*;
use robodiag_features::bearing::{BearingGeometry, FaultFrequencies};
use robodiag_physics::detect::Defect;
use robodiag_physics::{PhysicsError, PhysicsPlan, PhysicsPlanError, PhysicsResult};

use crate::figure::{FONT, FigureError, PALETTE, svg_colour, svg_string, thin_max};

/// Most spectrum points drawn (the SVG stays small; each kept point is the largest of its run).
pub const MAX_SPECTRUM_POINTS: usize = 1200;

/// Harmonics of each defect frequency marked (BSF up to twice as many: the ball family sits at 2×BSF).
pub const MARKED_HARMONICS: u8 = 3;

/// A defect frequency of the bearing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DefectFrequency {
    /// Fundamental train (cage) frequency.
    Ftf,
    /// Ball pass frequency, outer race.
    Bpfo,
    /// Ball pass frequency, inner race.
    Bpfi,
    /// Ball spin frequency.
    Bsf,
}

impl DefectFrequency {
    /// All four, in drawing order.
    pub const ALL: [Self; 4] = [Self::Ftf, Self::Bpfo, Self::Bpfi, Self::Bsf];

    /// `FTF`, `BPFO`, `BPFI`, `BSF`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ftf => "FTF",
            Self::Bpfo => "BPFO",
            Self::Bpfi => "BPFI",
            Self::Bsf => "BSF",
        }
    }

    /// Its value in `f`.
    pub fn of(self, f: &FaultFrequencies) -> f64 {
        match self {
            Self::Ftf => f.ftf,
            Self::Bpfo => f.bpfo,
            Self::Bpfi => f.bpfi,
            Self::Bsf => f.bsf,
        }
    }

    /// Its colour in the figure (also the colour of the defect it belongs to).
    pub fn colour(self) -> RGBColor {
        match self {
            Self::Ftf => PALETTE[6],
            Self::Bpfo => PALETTE[1],
            Self::Bpfi => PALETTE[0],
            Self::Bsf => PALETTE[3],
        }
    }

    /// The frequency whose family the physics stage searches for `defect`.
    pub fn of_defect(defect: Defect) -> Self {
        match defect {
            Defect::InnerRace => Self::Bpfi,
            Defect::OuterRace => Self::Bpfo,
            Defect::Ball => Self::Bsf,
            Defect::Cage => Self::Ftf,
        }
    }

    fn harmonics(self) -> u8 {
        match self {
            Self::Bsf => 2 * MARKED_HARMONICS,
            _ => MARKED_HARMONICS,
        }
    }
}

/// One marked line: `harmonic × frequency`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DefectMarker {
    /// Which frequency.
    pub kind: DefectFrequency,
    /// The harmonic (1-based).
    pub harmonic: u8,
    /// Where (Hz).
    pub hz: f64,
}

/// The lines of `geometry` at `rpm`: harmonics `1..=3` of FTF, BPFO and BPFI and `1..=6` of BSF, in
/// [`DefectFrequency::ALL`] order, from [`BearingGeometry::fault_frequencies`].
pub fn defect_markers(geometry: &BearingGeometry, rpm: f64) -> Vec<DefectMarker> {
    let f = geometry.fault_frequencies(rpm);
    DefectFrequency::ALL
        .iter()
        .flat_map(|&kind| {
            (1..=kind.harmonics()).map(move |h| DefectMarker {
                kind,
                harmonic: h,
                hz: f64::from(h) * kind.of(&f),
            })
        })
        .collect()
}

/// One defect's result in the window.
#[derive(Debug, Clone, PartialEq)]
pub struct DefectSummary {
    /// The defect.
    pub defect: Defect,
    /// Its statistic over its threshold (dB; positive: detected).
    pub exceedance_db: f64,
    /// The lines found (frequency of the peak, Hz) that stand out of the noise (excess over the noise
    /// maximum above 0 dB), in range and not shared with another family.
    pub found_hz: Vec<f64>,
    /// Whether the detection came from the whole range's envelope rather than the drawn band's
    /// ([`PhysicsResult::from_broadband`]): its lines are then circled on the band's spectrum, where
    /// they may stand lower.
    pub broadband: bool,
}

impl DefectSummary {
    /// Whether the defect is detected (its statistic over its threshold).
    pub fn detected(&self) -> bool {
        self.exceedance_db > 0.0
    }
}

/// The figure's data.
#[derive(Debug, Clone, PartialEq)]
pub struct EnvelopeFigure {
    /// The title (sensor and window time).
    pub title: String,
    /// The spectrum points drawn: `(Hz, amplitude)`, thinned, up to [`EnvelopeFigure::max_hz`].
    pub spectrum: Vec<(f64, f64)>,
    /// The right end of the frequency axis (Hz).
    pub max_hz: f64,
    /// The shaft speed of the markers (rpm).
    pub rpm: f64,
    /// The defect lines inside the axis.
    pub markers: Vec<DefectMarker>,
    /// Per defect, the stage's result.
    pub defects: Vec<DefectSummary>,
    /// The demodulation band of the drawn spectrum `[low, high]` Hz.
    pub band_hz: [f64; 2],
    /// The drawn spectrum is the whole range's envelope (where the strongest detection was found),
    /// not the kurtogram band's.
    pub whole_range: bool,
}

/// Why a window's envelope figure could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum EnvelopeError {
    /// The whole-range plan was refused.
    #[error(transparent)]
    Plan(#[from] PhysicsPlanError),
    /// The stage refused the window.
    #[error(transparent)]
    Process(#[from] PhysicsError),
}

impl EnvelopeFigure {
    /// The figure of one window's physics `result` for `geometry`, with the detection thresholds
    /// `thresholds_db` ([`Defect::ALL`] order): the markers at the speed the stage used
    /// (`result.fr_hz`), the axis up to 1.15 times the highest marker within Nyquist.
    pub fn from_result(
        title: impl Into<String>,
        geometry: &BearingGeometry,
        result: &PhysicsResult,
        thresholds_db: [f64; 4],
    ) -> Self {
        Self::from_results(title, geometry, result, None, thresholds_db)
    }

    /// The figure of window `x`, whose physics `result` `plan` computed: the spectrum drawn is the one
    /// the strongest defect (the largest statistic over its threshold) was found in — the kurtogram
    /// band's, or the whole range's ([`robodiag_physics::KurtogramOptions::broadband`]), which is then
    /// recomputed with the plan's options at level 0 and at the speed `result` used.
    ///
    /// # Errors
    ///
    /// [`EnvelopeError`] when the whole-range plan or its run is refused.
    pub fn for_window(
        title: impl Into<String>,
        plan: &PhysicsPlan,
        x: &[f64],
        geometry: &BearingGeometry,
        result: &PhysicsResult,
        thresholds_db: [f64; 4],
    ) -> Result<Self, EnvelopeError> {
        let strongest = Defect::ALL
            .iter()
            .copied()
            .max_by(|a, b| {
                let e = |d: &Defect| result.detection(*d).statistic_db - thresholds_db[d.index()];
                e(a).total_cmp(&e(b))
            })
            .unwrap_or(Defect::OuterRace);
        if !result.from_broadband[strongest.index()] {
            return Ok(Self::from_result(title, geometry, result, thresholds_db));
        }
        let mut o = *plan.options();
        o.kurtogram.max_level = 0;
        o.kurtogram.broadband = false;
        o.speed = robodiag_physics::speed::SpeedSearch::default();
        let wide = PhysicsPlan::new(o, plan.window_len(), plan.sample_rate_hz())?;
        let (mut scratch, mut out) = (wide.make_scratch(), wide.make_result());
        wide.process(x, result.fr_hz, geometry, &mut scratch, &mut out)?;
        let mut fig = Self::from_results(title, geometry, result, Some(&out), thresholds_db);
        // The range the whole-range envelope covers (the plan's), not level 0's nominal band.
        let k = o.kurtogram;
        let hi = k
            .band_hi_hz
            .unwrap_or(k.band_hi_nyquist_fraction * plan.sample_rate_hz() / 2.0);
        fig.band_hz = [k.band_lo_hz, hi];
        Ok(fig)
    }

    /// The figure of `result`'s detections over the spectrum of `spectrum` (`None`: `result`'s own).
    pub fn from_results(
        title: impl Into<String>,
        geometry: &BearingGeometry,
        result: &PhysicsResult,
        spectrum: Option<&PhysicsResult>,
        thresholds_db: [f64; 4],
    ) -> Self {
        let rpm = result.fr_hz * 60.0;
        let whole_range = spectrum.is_some();
        let drawn = spectrum.unwrap_or(result);
        let ses = drawn.ses();
        let df = drawn.ses_bin_hz;
        let nyquist = df * ses.len().saturating_sub(1) as f64;
        let all = defect_markers(geometry, rpm);
        let top = all.iter().map(|m| m.hz).fold(0.0, f64::max);
        let max_hz = (1.15 * top).min(nyquist).max(df);
        let markers: Vec<DefectMarker> = all.into_iter().filter(|m| m.hz <= max_hz).collect();
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let last = ((max_hz / df).floor() as usize).min(ses.len().saturating_sub(1));
        let shown = &ses[..=last];
        let spectrum = thin_max(shown, MAX_SPECTRUM_POINTS)
            .into_iter()
            .map(|(k, v)| (k as f64 * df, v))
            .collect();
        let defects = Defect::ALL
            .iter()
            .map(|&d| {
                let det = result.detection(d);
                DefectSummary {
                    defect: d,
                    exceedance_db: det.statistic_db - thresholds_db[d.index()],
                    found_hz: det
                        .lines()
                        .iter()
                        .filter(|l| l.in_range && !l.shared && l.excess_db > 0.0)
                        .map(|l| l.found_hz)
                        .collect(),
                    broadband: result.from_broadband[d.index()],
                }
            })
            .collect();
        let lo = drawn.band.centre_hz - drawn.band.bandwidth_hz / 2.0;
        Self {
            title: title.into(),
            spectrum,
            max_hz,
            rpm,
            markers,
            defects,
            band_hz: [lo.max(0.0), lo.max(0.0) + drawn.band.bandwidth_hz],
            whole_range,
        }
    }

    /// The amplitude at `hz` in the drawn spectrum (the nearest point's).
    fn amplitude_at(&self, hz: f64) -> f64 {
        self.spectrum
            .iter()
            .min_by(|a, b| (a.0 - hz).abs().total_cmp(&(b.0 - hz).abs()))
            .map_or(0.0, |p| p.1)
    }

    /// The figure as SVG (1100 × 380): the spectrum in black, each marker a vertical line in its
    /// frequency's colour (the first harmonic labelled with its name and value), each detected
    /// defect's found lines circled in its colour.
    ///
    /// # Errors
    ///
    /// [`FigureError::Empty`] without spectrum points, [`FigureError::NotFinite`] for a non-finite
    /// amplitude, [`FigureError::Draw`].
    pub fn to_svg(&self) -> Result<String, FigureError> {
        const NAME: &str = "envelope spectrum";
        if self.spectrum.is_empty() {
            return Err(FigureError::Empty {
                figure: NAME,
                what: "spectrum point",
            });
        }
        if let Some(bad) = self.spectrum.iter().find(|p| !p.1.is_finite()) {
            return Err(FigureError::NotFinite {
                figure: NAME,
                what: "amplitude",
                value: bad.1,
            });
        }
        let ymax = self.spectrum.iter().map(|p| p.1).fold(0.0, f64::max);
        let ymax = if ymax > 0.0 { ymax * 1.12 } else { 1.0 };
        svg_string(NAME, 1100, 380, |root| {
            let mut chart = ChartBuilder::on(root)
                .caption(&self.title, (FONT, 17))
                .margin(10)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..self.max_hz, 0.0..ymax)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("frequency (Hz)")
                .y_desc("squared envelope amplitude")
                .label_style((FONT, 15))
                .y_label_formatter(&|v| format!("{v:.1e}"))
                .draw()?;
            for m in &self.markers {
                let style = m
                    .kind
                    .colour()
                    .stroke_width(if m.harmonic == 1 { 2 } else { 1 });
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(m.hz, 0.0), (m.hz, ymax)],
                    style,
                )))?;
            }
            chart.draw_series(LineSeries::new(
                self.spectrum.iter().copied(),
                BLACK.stroke_width(1),
            ))?;
            // The first harmonic of each frequency named, staggered so that close ones stay legible.
            for (row, kind) in DefectFrequency::ALL.iter().enumerate() {
                if let Some(m) = self
                    .markers
                    .iter()
                    .find(|m| m.kind == *kind && m.harmonic == 1)
                {
                    let y = ymax * (0.97 - 0.07 * row as f64);
                    chart.draw_series(std::iter::once(Text::new(
                        format!(" {} {:.1} Hz", kind.name(), m.hz),
                        (m.hz, y),
                        (FONT, 15).into_font().color(&kind.colour()),
                    )))?;
                }
            }
            for d in self.defects.iter().filter(|d| d.detected()) {
                let colour = DefectFrequency::of_defect(d.defect).colour();
                chart.draw_series(d.found_hz.iter().filter(|hz| **hz <= self.max_hz).map(
                    |&hz| Circle::new((hz, self.amplitude_at(hz)), 6, colour.stroke_width(2)),
                ))?;
            }
            Ok(())
        })
    }

    /// One line per defect for the caption: its statistic over the threshold and whether it is detected.
    pub fn caption(&self) -> String {
        let parts: Vec<String> = self
            .defects
            .iter()
            .map(|d| {
                format!(
                    "{} {:+.1} dB{}",
                    d.defect.name(),
                    d.exceedance_db,
                    match (d.detected(), d.broadband) {
                        (true, true) => " (detected, in the whole-range envelope)",
                        (true, false) => " (detected)",
                        _ => "",
                    }
                )
            })
            .collect();
        format!(
            "shaft {:.1} rpm; {} {:.0}–{:.0} Hz; statistic over threshold: {}",
            self.rpm,
            if self.whole_range {
                "the whole range's envelope (where the strongest detection was found),"
            } else {
                "the kurtogram's demodulation band"
            },
            self.band_hz[0],
            self.band_hz[1],
            parts.join(", ")
        )
    }
}

/// The vertical lines of colour `colour` in `svg` (the `x` of each `polyline` with two points of one
/// `x`), in document order — what a test reads back.
pub fn vertical_lines(svg: &str, colour: RGBColor) -> Vec<i64> {
    let stroke = format!("stroke=\"{}\"", svg_colour(colour));
    svg.split("<polyline")
        .skip(1)
        .filter(|e| e.split("/>").next().is_some_and(|e| e.contains(&stroke)))
        .filter_map(|e| {
            let points = e.split("points=\"").nth(1)?.split('"').next()?;
            let xs: Vec<i64> = points
                .split_whitespace()
                .filter_map(|p| p.split(',').next()?.parse().ok())
                .collect();
            (xs.len() == 2 && xs[0] == xs[1]).then_some(xs[0])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_markers_are_the_bearings_defect_frequencies() {
        let g = BearingGeometry::SKF_6205;
        let f = g.fault_frequencies(1797.0);
        let m = defect_markers(&g, 1797.0);
        assert_eq!(m.len(), 3 + 3 + 3 + 6);
        let bpfo: Vec<f64> = m
            .iter()
            .filter(|m| m.kind == DefectFrequency::Bpfo)
            .map(|m| m.hz)
            .collect();
        assert_eq!(bpfo, vec![f.bpfo, 2.0 * f.bpfo, 3.0 * f.bpfo]);
        // 2 × BSF is the ball family's carrier.
        assert!(
            m.iter()
                .any(|m| m.kind == DefectFrequency::Bsf && m.hz == 2.0 * f.bsf)
        );
    }
}
