//! What every figure shares: the SVG canvas, the error, the palette and point thinning.

use plotters::coord::Shift;
use plotters::drawing::DrawingAreaErrorKind;
use plotters::prelude::*;

/// The error of drawing into an SVG string (plotters' SVG backend only fails on I/O, which a string
/// never does; the error is kept so that a change of backend cannot turn into a panic).
pub type DrawError = DrawingAreaErrorKind<std::io::Error>;

/// A figure that could not be drawn.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// plotters refused an element or a layout.
    #[error("drawing the {figure} figure: {source}")]
    Draw {
        /// Which figure.
        figure: &'static str,
        /// plotters' error.
        #[source]
        source: DrawError,
    },
    /// The figure has nothing to draw.
    #[error("the {figure} figure has no {what} to draw")]
    Empty {
        /// Which figure.
        figure: &'static str,
        /// What is missing.
        what: &'static str,
    },
    /// A value the figure cannot place (NaN or infinite where a finite number is needed).
    #[error("the {figure} figure's {what} is {value}; expected a finite number")]
    NotFinite {
        /// Which figure.
        figure: &'static str,
        /// Which value.
        what: &'static str,
        /// The value.
        value: f64,
    },
}

/// The font family of every text (SVG text is drawn by the viewer: no font file is needed).
pub const FONT: &str = "sans-serif";

/// Draws a `width × height` SVG with `draw` on a white background and returns its text (without the
/// attributes that only restate SVG's defaults).
///
/// # Errors
///
/// [`FigureError::Draw`] with `figure` when plotters refuses something.
pub fn svg_string(
    figure: &'static str,
    width: u32,
    height: u32,
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, Shift>) -> Result<(), DrawError>,
) -> Result<String, FigureError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE)
            .and_then(|()| draw(&root))
            .and_then(|()| root.present())
            .map_err(|source| FigureError::Draw { figure, source })?;
    }
    // SVG's defaults (opacity 1, no stroke) written out on every element: dropped, which makes a
    // spectrogram's thousands of cells a third smaller.
    Ok(svg
        .replace(" opacity=\"1\"", "")
        .replace(" stroke=\"none\"", ""))
}

/// Colours that stay apart for the eye (Okabe & Ito's colour-blind-safe palette).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermilion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(120, 120, 120), // grey
    RGBColor(0, 0, 0),       // black
];

/// Right (against a label) verdicts.
pub const RIGHT: RGBColor = RGBColor(0, 158, 115);
/// Wrong verdicts.
pub const WRONG: RGBColor = RGBColor(213, 94, 0);
/// Verdicts without a label.
pub const UNLABELLED: RGBColor = RGBColor(0, 114, 178);
/// Labels.
pub const LABEL: RGBColor = RGBColor(190, 190, 190);

/// The colour of an alarm level (`ok` green, `warn` amber, `error` red, `stale` grey).
pub fn alarm_colour(level: robodiag::AlarmLevel) -> RGBColor {
    match level {
        robodiag::AlarmLevel::Ok => RGBColor(0, 158, 115),
        robodiag::AlarmLevel::Warn => RGBColor(240, 190, 0),
        robodiag::AlarmLevel::Error => RGBColor(200, 30, 30),
        robodiag::AlarmLevel::Stale => RGBColor(150, 150, 150),
    }
}

/// `values` reduced to at most `max` points by keeping, of each run of consecutive values, the largest
/// (a spectrum keeps its peaks): `(index of the kept value, value)`. `max` 0 keeps everything.
pub fn thin_max(values: &[f64], max: usize) -> Vec<(usize, f64)> {
    if max == 0 || values.len() <= max {
        return values.iter().copied().enumerate().collect();
    }
    let per = values.len().div_ceil(max);
    values
        .chunks(per)
        .enumerate()
        .map(|(c, chunk)| {
            let (i, v) =
                chunk
                    .iter()
                    .copied()
                    .enumerate()
                    .fold((0, f64::NEG_INFINITY), |best, (i, v)| {
                        if v > best.1 { (i, v) } else { best }
                    });
            (c * per + i, v)
        })
        .collect()
}

/// A colour map for magnitudes in `[0, 1]` (dark blue through green to yellow, like viridis).
pub fn heat(x: f64) -> RGBColor {
    const STOPS: [(f64, [f64; 3]); 5] = [
        (0.0, [68.0, 1.0, 84.0]),
        (0.25, [59.0, 82.0, 139.0]),
        (0.5, [33.0, 145.0, 140.0]),
        (0.75, [94.0, 201.0, 98.0]),
        (1.0, [253.0, 231.0, 37.0]),
    ];
    let x = if x.is_finite() {
        x.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut k = 0;
    while k + 2 < STOPS.len() && x > STOPS[k + 1].0 {
        k += 1;
    }
    let (a, ca) = STOPS[k];
    let (b, cb) = STOPS[k + 1];
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
    let mix = |i: usize| (ca[i] + t * (cb[i] - ca[i])).round().clamp(0.0, 255.0) as u8;
    RGBColor(mix(0), mix(1), mix(2))
}

/// The SVG colour text of `c` as plotters writes it (`#RRGGBB`).
pub fn svg_colour(c: RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_keeps_the_peaks() {
        let v: Vec<f64> = (0..1000)
            .map(|i| if i == 537 { 9.0 } else { 1.0 })
            .collect();
        let t = thin_max(&v, 100);
        assert_eq!(t.len(), 100);
        assert!(t.contains(&(537, 9.0)), "{:?}", &t[50..56]);
        assert_eq!(thin_max(&v[..10], 100).len(), 10);
    }

    #[test]
    fn the_heat_map_runs_from_dark_to_bright() {
        let lum = |c: RGBColor| u32::from(c.0) + u32::from(c.1) + u32::from(c.2);
        assert!(lum(heat(0.0)) < lum(heat(0.5)) && lum(heat(0.5)) < lum(heat(1.0)));
        assert_eq!(heat(f64::NAN), heat(0.0));
        assert_eq!(svg_colour(RGBColor(0, 114, 178)), "#0072B2");
    }
}
