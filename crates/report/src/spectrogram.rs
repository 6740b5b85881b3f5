//! A spectrogram of a whole recording in a bounded size: [`SpectrogramBuilder`] takes the samples as
//! they stream and keeps one Hann-windowed FFT of [`NFFT`] samples every `hop` samples, so that a
//! recording of any length gives at most [`MAX_COLUMNS`] columns of [`ROWS`] frequency rows.

use std::sync::Arc;

use plotters::prelude::*;
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};

use crate::figure::{FONT, FigureError, heat, svg_string};

/// Samples per column's FFT.
pub const NFFT: usize = 512;
/// Frequency rows drawn (the `NFFT / 2` bins averaged in groups).
pub const ROWS: usize = 48;
/// Most columns.
pub const MAX_COLUMNS: usize = 100;
/// Colour levels (cells of one level next to each other in time are drawn as one rectangle).
pub const LEVELS: usize = 14;
/// The dynamic range shown below the loudest cell (dB).
pub const RANGE_DB: f64 = 70.0;

/// Builds a spectrogram from streamed samples.
pub struct SpectrogramBuilder {
    fs: f64,
    hop: usize,
    fft: Arc<dyn Fft<f64>>,
    window: Vec<f64>,
    buf: Vec<f64>,
    /// Samples to skip before the next column starts filling.
    skip: usize,
    work: Vec<Complex<f64>>,
    db: Vec<f32>,
    columns: usize,
}

impl std::fmt::Debug for SpectrogramBuilder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpectrogramBuilder")
            .field("fs", &self.fs)
            .field("hop", &self.hop)
            .field("columns", &self.columns)
            .finish_non_exhaustive()
    }
}

impl SpectrogramBuilder {
    /// A builder for a recording of `total_frames` samples at `fs` Hz: a column every
    /// `max(NFFT, total / MAX_COLUMNS)` samples.
    pub fn new(fs: f64, total_frames: u64) -> Self {
        let per = usize::try_from(total_frames / MAX_COLUMNS as u64).unwrap_or(usize::MAX);
        let hop = per.max(NFFT);
        let fft = FftPlanner::new().plan_fft_forward(NFFT);
        let window = (0..NFFT)
            .map(|i| {
                let x = std::f64::consts::TAU * i as f64 / NFFT as f64;
                0.5 - 0.5 * x.cos()
            })
            .collect();
        Self {
            fs,
            hop,
            fft,
            window,
            buf: Vec::with_capacity(NFFT),
            skip: 0,
            work: vec![Complex::default(); NFFT],
            db: Vec::with_capacity(MAX_COLUMNS * ROWS),
            columns: 0,
        }
    }

    /// Takes the next samples (non-finite ones count as 0).
    pub fn push(&mut self, samples: impl IntoIterator<Item = f64>) {
        for x in samples {
            if self.skip > 0 {
                self.skip -= 1;
                continue;
            }
            self.buf.push(if x.is_finite() { x } else { 0.0 });
            if self.buf.len() == NFFT {
                self.column();
                self.buf.clear();
                self.skip = self.hop - NFFT;
            }
        }
    }

    fn column(&mut self) {
        if self.columns >= 4 * MAX_COLUMNS {
            return; // a recording longer than announced: the figure stays bounded
        }
        let mean = self.buf.iter().sum::<f64>() / NFFT as f64;
        for ((w, x), win) in self.work.iter_mut().zip(&self.buf).zip(&self.window) {
            *w = Complex::new((x - mean) * win, 0.0);
        }
        self.fft.process(&mut self.work);
        let half = NFFT / 2;
        for r in 0..ROWS {
            let (lo, hi) = (r * half / ROWS, (r + 1) * half / ROWS);
            let p: f64 = self.work[lo..hi.max(lo + 1)]
                .iter()
                .map(|c| c.norm_sqr())
                .sum::<f64>()
                / (hi - lo).max(1) as f64;
            #[allow(clippy::cast_possible_truncation)]
            self.db.push((10.0 * (p + 1e-30).log10()) as f32);
        }
        self.columns += 1;
    }

    /// The figure, titled `title`; `None` when the recording was shorter than one FFT.
    pub fn finish(self, title: impl Into<String>) -> Option<SpectrogramFigure> {
        (self.columns > 0).then(|| SpectrogramFigure {
            title: title.into(),
            column_s: self.hop as f64 / self.fs,
            max_hz: self.fs / 2.0,
            columns: self.columns,
            db: self.db,
        })
    }
}

/// The figure's data: `columns × ROWS` levels in dB, column-major (each column's rows from 0 Hz up).
#[derive(Debug, Clone, PartialEq)]
pub struct SpectrogramFigure {
    /// The title.
    pub title: String,
    /// Seconds between columns.
    pub column_s: f64,
    /// The top of the frequency axis (Nyquist), Hz.
    pub max_hz: f64,
    /// Columns.
    pub columns: usize,
    /// The levels, dB.
    pub db: Vec<f32>,
}

impl SpectrogramFigure {
    /// The figure as SVG (1100 × 330): the levels quantised to [`LEVELS`] colours over [`RANGE_DB`]
    /// below the loudest cell, runs of one colour in time drawn as one rectangle.
    ///
    /// # Errors
    ///
    /// [`FigureError::Empty`] without columns, [`FigureError::Draw`].
    pub fn to_svg(&self) -> Result<String, FigureError> {
        const NAME: &str = "spectrogram";
        if self.columns == 0 || self.db.len() != self.columns * ROWS {
            return Err(FigureError::Empty {
                figure: NAME,
                what: "column",
            });
        }
        let top = self.db.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let level = |db: f32| -> usize {
            let x = (f64::from(db - top) + RANGE_DB) / RANGE_DB;
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let l = (x.clamp(0.0, 1.0) * (LEVELS - 1) as f64).round() as usize;
            l
        };
        let t_end = self.columns as f64 * self.column_s;
        let row_hz = self.max_hz / ROWS as f64;
        svg_string(NAME, 1100, 330, |root| {
            let mut chart = ChartBuilder::on(root)
                .caption(&self.title, (FONT, 16))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..t_end, 0.0..self.max_hz)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("time (s)")
                .y_desc("frequency (Hz)")
                .label_style((FONT, 14))
                .draw()?;
            let mut cells = Vec::new();
            for r in 0..ROWS {
                let mut c = 0;
                while c < self.columns {
                    let l = level(self.db[c * ROWS + r]);
                    let mut end = c + 1;
                    while end < self.columns && level(self.db[end * ROWS + r]) == l {
                        end += 1;
                    }
                    cells.push((c, end, r, l));
                    c = end;
                }
            }
            chart.draw_series(cells.into_iter().map(|(c, end, r, l)| {
                Rectangle::new(
                    [
                        (c as f64 * self.column_s, r as f64 * row_hz),
                        (end as f64 * self.column_s, (r + 1) as f64 * row_hz),
                    ],
                    heat(l as f64 / (LEVELS - 1) as f64).filled(),
                )
            }))?;
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tone_is_a_bright_row_and_the_size_is_bounded() {
        let fs = 12_000.0;
        let n = 10 * 12_000u64;
        let mut b = SpectrogramBuilder::new(fs, n);
        b.push((0..n).map(|i| (std::f64::consts::TAU * 3000.0 * i as f64 / fs).sin()));
        let f = b.finish("tone").unwrap();
        assert!(
            f.columns <= MAX_COLUMNS && f.columns > MAX_COLUMNS / 2,
            "{}",
            f.columns
        );
        // 3 kHz of 6 kHz: the middle row is the loudest of every column.
        for c in 0..f.columns {
            let col = &f.db[c * ROWS..(c + 1) * ROWS];
            let best = (0..ROWS)
                .max_by(|&a, &b| col[a].total_cmp(&col[b]))
                .unwrap();
            assert_eq!(best, ROWS / 2, "column {c}");
        }
        let svg = f.to_svg().unwrap();
        assert!(svg.len() < 400_000, "{} bytes", svg.len());
        assert!(SpectrogramBuilder::new(fs, 10).finish("short").is_none());
    }
}
