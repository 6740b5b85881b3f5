//! robodiag's physics stage: which bearing component is damaged, from envelope analysis at the bearing's
//! defect frequencies — no training on the machine's operating condition.
//!
//! The stage follows the condition-monitoring procedure of Randall & Antoni ("Rolling element bearing
//! diagnostics — a tutorial", MSSP 25 (2011)), one window at a time:
//!
//! 1. **Pre-whitening** ([`Prewhitening::Cepstral`]): `x_cpw = IFFT(X / |X|)` (Borghesani et al., MSSP 36
//!    (2013); Randall, "cepstral pre-whitening"). Every bin gets unit magnitude, so the discrete shaft, gear
//!    and electrical lines lose the dominance they have in the raw spectrum, while the phase — which is
//!    what makes a train of impacts impulsive — is kept. DC is dropped. Alternatives:
//!    [`Prewhitening::Ar`] (the residual of a linear-prediction model), [`Prewhitening::SelectionOnly`]
//!    (cepstral pre-whitening for the band selection, the SES of the raw band) and [`Prewhitening::None`].
//!    A strictly periodic impact train is itself a set of discrete lines and would be whitened away; real
//!    bearing impacts jitter (slip) and survive.
//! 2. **Band selection by spectral kurtosis**: Antoni's fast kurtogram on the 1/3-binary tree, with ideal
//!    FFT-grid bands ([`kurtogram`], [`KurtogramOptions`]): the band with the largest kurtosis of
//!    its complex envelope, among the bands inside `[band_lo_hz, band_hi_hz]` that are at least as wide as
//!    the highest defect line searched (an envelope only holds modulation frequencies up to its band's
//!    width).
//! 3. **The squared envelope spectrum** (SES) of the whitened window in that band (below), and, with
//!    [`KurtogramOptions::broadband`] (the default), of the whole range too (Smith & Randall's benchmark
//!    method, MSSP 64–65 (2015)): each defect keeps the larger of its two statistics, so a knock or
//!    electrical noise that wins the kurtogram elsewhere cannot hide a defect's lines.
//! 4. **Defect families** ([`detect`]): each defect's harmonics and sidebands searched in the SES within
//!    ±2 %, each measured against a local median floor, combined into one statistic in dB; a line another
//!    defect's carrier also claims is left out ([`detect`], "Shared lines").
//! 5. [`calibration::Calibration`] turns the statistics into exceedances over a threshold with a stated
//!    false-alarm rate, and [`evidence::evidence_masses`] into a Dempster–Shafer mass assignment.
//!
//! [`order::OrderResampler`] resamples a window to constant shaft angle when the speed varies within it.
//!
//! # The squared envelope spectrum
//!
//! With `W` the spectrum of the window (whitened, except with [`Prewhitening::None`] and
//! [`Prewhitening::SelectionOnly`]), `z = IFFT(2 W · 1_band)` (the analytic signal of the
//! band, the inverse FFT including `1/n`), `e = |z|²` and `E = FFT(e − mean e)`, the SES is single-sided
//! and in amplitude units: `SES[k] = 2 |E[k]| / n` for `0 < k < n/2`, `SES[n/2] = |E[n/2]| / n`,
//! `SES[0] = 0`, and `SES[k] = 0` for `k >= nb`, the band's number of bins (the squared envelope of `nb`
//! bins has no modulation there); bin `k` at `k · fs / n` Hz. A component `a cos(2π f t)` of the squared
//! envelope reads `a` at `f`. Only ratios of SES values are used downstream, so the scale is immaterial; with whitening the
//! band's bins all have modulus 1 and the SES does not depend on the signal's level.
//!
//! # Example
//!
//! ```
//! use robodiag_physics::bearing::BearingGeometry;
//! use robodiag_physics::{PhysicsOptions, PhysicsPlan};
//! use robodiag_physics::detect::Defect;
//!
//! // Outer-race impacts ringing a 3 kHz resonance, on a noisy 12 kHz window. The impact times jitter by
//! // 1 % of the period (roller slip): a strictly periodic train would be a set of discrete lines, which
//! // the pre-whitening removes on purpose.
//! let (fs, n, fr) = (12_000.0, 8192, 1797.0 / 60.0);
//! let g = BearingGeometry::SKF_6205;
//! let period = 1.0 / g.fault_frequencies(fr * 60.0).bpfo;
//! let mut s = 7u64;
//! let mut uniform = move || {
//!     s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
//!     ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
//! };
//! let mut x: Vec<f64> = (0..n).map(|i| {
//!     let t = i as f64 / fs;
//!     0.3 * uniform() + 0.5 * (std::f64::consts::TAU * fr * t).sin()
//! }).collect();
//! let mut k = 0.0;
//! while k * period < n as f64 / fs {
//!     let t0 = (k + 0.035 * uniform()) * period; // ±1 % standard deviation
//!     for (i, v) in x.iter_mut().enumerate() {
//!         let dt = i as f64 / fs - t0;
//!         if (0.0..0.01).contains(&dt) {
//!             *v += (-600.0 * dt).exp() * (std::f64::consts::TAU * 3000.0 * dt).sin();
//!         }
//!     }
//!     k += 1.0;
//! }
//! let plan = PhysicsPlan::new(PhysicsOptions::default(), n, fs)?;
//! let mut scratch = plan.make_scratch();
//! let mut result = plan.make_result();
//! plan.process(&x, fr, &g, &mut scratch, &mut result)?;
//! let outer = result.detection(Defect::OuterRace);
//! assert!(outer.statistic_db > 10.0, "{outer:?}");
//! assert!(result.detection(Defect::InnerRace).statistic_db < outer.statistic_db / 2.0);
//! assert!((result.band.centre_hz - 3000.0).abs() < result.band.bandwidth_hz);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::sync::Arc;

use realfft::RealToComplex;
use rustfft::Fft;
use rustfft::num_complex::Complex;
use serde::{Deserialize, Serialize};

use crate::bearing::{BearingGeometry, BearingGeometryError, FaultFrequencies};
use robodiag_dsp::Real;
use robodiag_dsp::fft::FftPlanners;
use robodiag_dsp::real::{first_non_finite, magnitude};

pub mod bearing;
pub mod calibration;
pub mod detect;
pub mod evidence;
pub mod kurtogram;
pub mod order;
pub mod speed;
mod vector;

use detect::{Defect, DefectDetection, DetectionOptions, MAX_HARMONICS};
use kurtogram::Level;

/// Smallest window the stage accepts.
pub const MIN_WINDOW: usize = 64;

/// The pre-whitening applied before band selection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Prewhitening {
    /// Cepstral pre-whitening `X / |X|` for the band selection and the SES (the default).
    #[default]
    Cepstral,
    /// Cepstral pre-whitening for the band selection only; the SES is taken of the raw (not whitened)
    /// band. The kurtogram is not steered by discrete components, while the SES keeps the resonance's
    /// own weighting of the bins, which holds more of the impacts' energy than the flat whitened band when
    /// the impacts dominate the band.
    SelectionOnly,
    /// The residual of an autoregressive (linear-prediction) model of the window, `order` coefficients
    /// (`1 ..= 256`, at most `n / 4`): `W = X · A`, `A` the spectrum of the prediction-error filter `1, a₁, …,
    /// a_p` from the Levinson–Durbin recursion on the window's (circular, biased) autocorrelation
    /// `r = IFFT(|X|²) / n`. The filter is applied in the frequency domain, i.e. circularly. It removes
    /// what the window's recent past predicts — the discrete components and the resonances' colouring —
    /// and keeps the unpredictable impacts (Randall & Antoni 2011, §3.1; Sawalhi & Randall's AR-based
    /// pre-whitening). Used for the band selection and the SES.
    Ar {
        /// Model order `p`.
        order: usize,
    },
    /// None: the raw spectrum (DC dropped).
    None,
}

/// Options of the spectral-kurtosis band selection.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KurtogramOptions {
    /// Deepest level: bands down to `fs / 2^(max_level + 1)` wide (`0 ..= 10`).
    pub max_level: usize,
    /// Levels whose bands would hold fewer bins than this are not planned (at least 2).
    pub min_band_bins: usize,
    /// Bins below this frequency are removed from every band (where the shaft and defect harmonics live).
    pub band_lo_hz: f64,
    /// Bins above this frequency are removed from every band; `None` = `band_hi_nyquist_fraction` of
    /// Nyquist.
    pub band_hi_hz: Option<f64>,
    /// The upper edge when `band_hi_hz` is `None`, as a fraction of Nyquist (`(0, 1]`). Recorders' anti-alias
    /// filters roll off in the last 10–20 % below Nyquist; the pre-whitening would lift whatever is left
    /// there (converter noise, glitches) to the level of the rest of the spectrum, and a single glitch has a
    /// very large kurtosis.
    pub band_hi_nyquist_fraction: f64,
    /// A band is a candidate only if its width is at least this factor times the highest defect line
    /// searched (inner, outer and ball families), and at least half its bins lie in the range.
    pub min_bandwidth_factor: f64,
    /// Also take the SES of the whole range (Smith & Randall's "benchmark method": the envelope of the
    /// pre-whitened signal without band selection) and keep, per defect, the larger of its statistic and
    /// the kurtogram band's. The kurtogram picks the most impulsive band, which is the defect's only when
    /// the defect's impacts are the most impulsive thing in the window: a knock, a glitch or electrical
    /// noise in another band steals it, and the defect's lines then stand out only in the broad band. The
    /// null distribution of the maximum of two statistics is a little wider, which the calibration
    /// (fitted or the white-noise default) accounts for.
    pub broadband: bool,
}

impl Default for KurtogramOptions {
    /// Levels 0 to 6 (down to 1/64 of Nyquist), bands of at least 8 bins, range 500 Hz to 0.85 Nyquist,
    /// bandwidth at least the highest line, the broad band searched too.
    fn default() -> Self {
        Self {
            max_level: 6,
            min_band_bins: 8,
            band_lo_hz: 500.0,
            band_hi_hz: None,
            band_hi_nyquist_fraction: 0.85,
            min_bandwidth_factor: 1.0,
            broadband: true,
        }
    }
}

/// Options of the stage.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsOptions {
    /// Pre-whitening.
    pub prewhiten: Prewhitening,
    /// Band selection.
    pub kurtogram: KurtogramOptions,
    /// Line search and statistic.
    pub detection: DetectionOptions,
    /// The shaft speed refined from the window's shaft harmonics ([`speed`]; off by default).
    pub speed: speed::SpeedSearch,
}

impl PhysicsOptions {
    /// The options robodiag's engine runs the stage with (and a pipeline's `defect-statistics` block):
    /// the defaults, but kurtogram bands from 1 kHz up (below, the shaft and defect harmonics themselves
    /// would win the kurtogram) and the given speed taken as a nominal one, refined to the window's shaft
    /// harmonics ([`speed::SpeedSearch::nominal`]).
    pub fn nominal_speed() -> Self {
        let mut o = Self::default();
        o.kurtogram.band_lo_hz = 1000.0;
        o.speed = speed::SpeedSearch::nominal();
        o
    }
}

/// Invalid options or window layout, from [`PhysicsPlan::new`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicsPlanError {
    /// The window is shorter than [`MIN_WINDOW`].
    #[error("physics stage: window of {len} samples is too short; expected at least {min}")]
    WindowTooShort {
        /// Length given.
        len: usize,
        /// Smallest length.
        min: usize,
    },
    /// The sample rate is not positive and finite.
    #[error("physics stage: sample rate must be positive and finite, got {hz} Hz")]
    SampleRate {
        /// Rate given.
        hz: f64,
    },
    /// An option is out of range.
    #[error("physics stage: option {field} = {value} is invalid; expected {expected}")]
    Option {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
}

/// Bad input to [`PhysicsPlan::process`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PhysicsError {
    /// A buffer (window, scratch, result) does not fit the plan.
    #[error("physics stage: {what} has length {got}; expected {expected}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// Length the plan needs.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A NaN or infinite sample.
    #[error("physics stage: sample {index} is NaN or infinite; expected finite samples")]
    NonFinite {
        /// First bad sample.
        index: usize,
    },
    /// The shaft rate is zero, negative or not finite.
    #[error("physics stage: shaft rate must be positive and finite, got {hz} Hz")]
    ShaftRate {
        /// Rate given.
        hz: f64,
    },
    /// The bearing geometry is invalid.
    #[error("physics stage: {0}")]
    Geometry(#[from] BearingGeometryError),
}

/// The band the kurtogram chose.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SelectedBand {
    /// Centre frequency (Hz).
    pub centre_hz: f64,
    /// Nominal width `fs / (2 nb)` (Hz).
    pub bandwidth_hz: f64,
    /// Antoni's level (0, 1, 1.6, 2, 2.6, …).
    pub level: f64,
    /// Band index within the level.
    pub index: usize,
    /// Spectral kurtosis of the band's complex envelope.
    pub kurtosis: f64,
    /// False when no band met the width and range conditions and the whole range (level 0) was used.
    pub candidate: bool,
}

/// The stage's result for one window. Made by [`PhysicsPlan::make_result`], filled by
/// [`PhysicsPlan::process`].
#[derive(Debug, Clone)]
pub struct PhysicsResult {
    /// Shaft rate used (Hz): the nominal one, or the refined one ([`PhysicsOptions::speed`]).
    pub fr_hz: f64,
    /// The nominal shaft rate given to [`PhysicsPlan::process`] (Hz).
    pub fr_nominal_hz: f64,
    /// The refined rate's comb score (dB, [`speed`]) when the refinement moved the rate; `None` when the
    /// nominal rate was used.
    pub speed_score_db: Option<f64>,
    /// The defect frequencies at `fr_hz`.
    pub frequencies: FaultFrequencies,
    /// The band the SES was taken in.
    pub band: SelectedBand,
    /// Per defect, in [`Defect::ALL`] order.
    pub detections: [DefectDetection; 4],
    /// Per defect, whether its detection came from the whole range's SES
    /// ([`KurtogramOptions::broadband`]) rather than the kurtogram band's.
    pub from_broadband: [bool; 4],
    /// Per defect, whether its detection came from the mean SES of the last windows
    /// ([`PhysicsPlan::average`]).
    pub from_average: [bool; 4],
    /// The windows in that mean (0 when [`PhysicsPlan::average`] did not run or had one window).
    pub averaged_windows: usize,
    /// SES bin width (Hz).
    pub ses_bin_hz: f64,
    ses: Vec<f64>,
    kurtogram: Vec<f64>,
}

impl PhysicsResult {
    /// The detection of `defect`.
    pub fn detection(&self, defect: Defect) -> &DefectDetection {
        &self.detections[defect.index()]
    }

    /// The four statistics in [`Defect::ALL`] order.
    pub fn statistics(&self) -> [f64; 4] {
        self.detections.map(|d| d.statistic_db)
    }

    /// The squared envelope spectrum (crate docs) of the kurtogram's band, `n / 2 + 1` bins of
    /// [`Self::ses_bin_hz`] (the detections marked in [`Self::from_broadband`] come from the whole range's).
    pub fn ses(&self) -> &[f64] {
        &self.ses
    }

    /// The kurtogram, level by level (see [`PhysicsPlan::kurtogram_layout`]); NaN for the bands that were
    /// not candidates and so not computed.
    pub fn kurtogram(&self) -> &[f64] {
        &self.kurtogram
    }
}

/// The mean SES power of a stream's last windows (module docs of [`detect`], "Averaged spectra"); made by
/// [`PhysicsPlan::make_average`], fed by [`PhysicsPlan::average`]. It holds the whole range's SES of each
/// window (the same band every window, so the same scale), at most `windows` of them, and restarts when
/// the shaft rate moves by more than half the line search's tolerance (the lines would smear) or on
/// [`SesAverage::clear`] (a gap in the stream).
#[derive(Debug, Clone)]
pub struct SesAverage {
    /// `windows` rows of `len` SES powers, a ring.
    rows: Vec<f64>,
    bins: usize,
    windows: usize,
    filled: usize,
    next: usize,
    /// The shaft rate of the first window in the mean (Hz).
    fr_hz: f64,
    /// The mean's amplitude, `len` bins.
    mean: Vec<f64>,
}

impl SesAverage {
    /// Forgets every window (call on a gap or restart of the stream).
    pub fn clear(&mut self) {
        self.filled = 0;
        self.next = 0;
    }

    /// Windows in the mean now.
    pub fn len(&self) -> usize {
        self.filled
    }

    /// Whether no window is in the mean.
    pub fn is_empty(&self) -> bool {
        self.filled == 0
    }

    /// The most windows it averages.
    pub fn capacity(&self) -> usize {
        self.windows
    }

    /// The mean SES (amplitude, `n / 2 + 1` bins of [`PhysicsResult::ses_bin_hz`]) after the last
    /// [`PhysicsPlan::average`]. Where the stage took a window's whole-range SES from the kurtogram's
    /// level-0 band (the engine's options: the range from 1 kHz to 0.85 Nyquist at 8192 samples), only
    /// the bins up to `n / 2 − nb` (`nb` the range's bins; 1.9 kHz for CWRU at 12 kHz) are computed,
    /// which hold every line the detection reads; the bins above are 0.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }
}

/// The most windows a [`SesAverage`] takes.
pub const MAX_AVERAGED_WINDOWS: usize = 64;

/// Working buffers of [`PhysicsPlan::process`]; made by [`PhysicsPlan::make_scratch`].
#[derive(Debug, Clone)]
pub struct PhysicsScratch {
    /// `n / 2 + 1` bins: the window's spectrum, whitened; then the SES's transform.
    spec: Vec<Complex<f64>>,
    /// `n / 2 + 1` bins: the raw spectrum ([`Prewhitening::SelectionOnly`]) or the prediction-error
    /// filter's ([`Prewhitening::Ar`]).
    raw: Vec<Complex<f64>>,
    /// `2 (p + 1)` reals: autocorrelation and Levinson–Durbin work ([`Prewhitening::Ar`]).
    ar: Vec<f64>,
    /// `n` values: band envelopes, then the analytic signal.
    buf: Vec<Complex<f64>>,
    /// `n` reals.
    real: Vec<f64>,
    /// FFT scratch.
    fft: Vec<Complex<f64>>,
    /// Median buffer.
    floor: Vec<f64>,
    /// `n / 2 + 1` reals: the whole range's SES ([`KurtogramOptions::broadband`]).
    ses_alt: Vec<f64>,
    /// The squared envelope of the kurtogram's level-0 band (the whole range), `n / 2` reals when the
    /// plan reuses it for the whole range's SES ([`RangeReuse`]), else none.
    env: Vec<f64>,
    /// Whether `env` holds this window's.
    env_done: bool,
    /// Whether the last window's `ses_alt` holds the whole range's SES (false when the band was the whole
    /// range, or the option is off).
    broadband_done: bool,
}

/// The planned stage for windows of one length and sample rate (see the crate docs).
#[derive(Clone)]
pub struct PhysicsPlan {
    opts: PhysicsOptions,
    n: usize,
    fs: f64,
    forward: Arc<dyn RealToComplex<f64>>,
    inverse: Arc<dyn Fft<f64>>,
    levels: Vec<Level>,
    /// The zoomed SES transforms shorter than the window, by increasing length
    /// ([`PhysicsPlan::squared_envelope_spectrum`]).
    zooms: Vec<Zoom>,
    /// The whole range's SES from the kurtogram's level-0 envelope, where the plan allows it.
    range_reuse: Option<RangeReuse>,
    n_bands_total: usize,
    fft_scratch: usize,
    /// Kept bins `keep.0 ..= keep.1` (the frequency range).
    keep: (usize, usize),
}

/// One length `m` of the zoomed squared envelope spectrum: the `m`-point inverse transform of a band
/// shifted to baseband and the `m`-point real transform of its squared envelope.
#[derive(Clone)]
struct Zoom {
    m: usize,
    inverse: Arc<dyn Fft<f64>>,
    forward: Arc<dyn RealToComplex<f64>>,
}

/// The whole range's SES at low modulation frequencies from the kurtogram's level-0 band, which holds the
/// same bins (the whole range) in an `m = n / 2`-point inverse transform: that is the zoom of
/// [`PhysicsPlan::squared_envelope_spectrum`] with `m < 2 nb − 1`, whose lags `k` and `k − m` fold
/// together, but only lags `k > m − nb` have a partner (`|k − m| < nb`). So bins `0 ..= m − nb` are exact
/// and the stage takes them when every line the detection reads, at up to `1 + 2 tolerance` times the
/// window's defect frequencies (the spread of a steady mean's windows), lies below; the bins above are
/// set to 0.
#[derive(Clone)]
struct RangeReuse {
    m: usize,
    forward: Arc<dyn RealToComplex<f64>>,
    /// The highest exact bin, `min(m − nb, m / 2)`.
    exact_bins: usize,
}

/// The smallest `2^a 3^b` (`a >= 1`, lengths rustfft's AVX code transforms fastest) that is at least `len`.
fn zoom_len(len: usize) -> usize {
    let mut best = usize::MAX;
    let mut p3 = 1usize;
    while p3 < best {
        let mut m = 2 * p3;
        while m < len {
            m *= 2;
        }
        best = best.min(m);
        p3 = p3.saturating_mul(3);
    }
    best
}

impl std::fmt::Debug for PhysicsPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhysicsPlan")
            .field("opts", &self.opts)
            .field("n", &self.n)
            .field("fs", &self.fs)
            .field("levels", &self.levels.len())
            .finish_non_exhaustive()
    }
}

fn option(field: &'static str, value: f64, expected: &'static str) -> PhysicsPlanError {
    PhysicsPlanError::Option {
        field,
        value,
        expected,
    }
}

fn check_speed_search(sp: &speed::SpeedSearch) -> Result<(), PhysicsPlanError> {
    if !(sp.range.is_finite() && (0.0..=0.2).contains(&sp.range)) {
        return Err(option("speed.range", sp.range, "in [0, 0.2]"));
    }
    if !(1..=16).contains(&sp.harmonics) {
        return Err(option("speed.harmonics", sp.harmonics as f64, "1..=16"));
    }
    if !sp.min_prominence_db.is_finite() {
        return Err(option(
            "speed.min_prominence_db",
            sp.min_prominence_db,
            "finite",
        ));
    }
    Ok(())
}

impl PhysicsPlan {
    /// Plans the stage for `window_len` samples at `sample_rate_hz`.
    ///
    /// # Errors
    ///
    /// [`PhysicsPlanError::WindowTooShort`] below [`MIN_WINDOW`], [`PhysicsPlanError::SampleRate`],
    /// [`PhysicsPlanError::Option`] for an option out of its documented range.
    pub fn new(
        options: PhysicsOptions,
        window_len: usize,
        sample_rate_hz: f64,
    ) -> Result<Self, PhysicsPlanError> {
        Self::with_planners(options, window_len, sample_rate_hz, &mut FftPlanners::new())
    }

    /// [`PhysicsPlan::new`] with FFT plans shared through `planners`.
    ///
    /// # Errors
    ///
    /// As [`PhysicsPlan::new`].
    pub fn with_planners(
        options: PhysicsOptions,
        window_len: usize,
        sample_rate_hz: f64,
        planners: &mut FftPlanners,
    ) -> Result<Self, PhysicsPlanError> {
        let n = window_len;
        if n < MIN_WINDOW {
            return Err(PhysicsPlanError::WindowTooShort {
                len: n,
                min: MIN_WINDOW,
            });
        }
        let fs = sample_rate_hz;
        if !(fs.is_finite() && fs > 0.0) {
            return Err(PhysicsPlanError::SampleRate { hz: fs });
        }
        let k = options.kurtogram;
        let d = options.detection;
        if k.max_level > 10 {
            return Err(option("kurtogram.max_level", k.max_level as f64, "0..=10"));
        }
        if k.min_band_bins < 2 {
            return Err(option(
                "kurtogram.min_band_bins",
                k.min_band_bins as f64,
                ">= 2",
            ));
        }
        let nyquist = fs / 2.0;
        let f = k.band_hi_nyquist_fraction;
        if !(f.is_finite() && f > 0.0 && f <= 1.0) {
            return Err(option("kurtogram.band_hi_nyquist_fraction", f, "in (0, 1]"));
        }
        let hi = k.band_hi_hz.unwrap_or(f * nyquist);
        if !(k.band_lo_hz.is_finite() && k.band_lo_hz >= 0.0 && k.band_lo_hz < nyquist) {
            return Err(option(
                "kurtogram.band_lo_hz",
                k.band_lo_hz,
                "in [0, fs / 2)",
            ));
        }
        if !(hi.is_finite() && hi > k.band_lo_hz && hi <= nyquist) {
            return Err(option(
                "kurtogram.band_hi_hz",
                hi,
                "in (band_lo_hz, fs / 2]",
            ));
        }
        if !(k.min_bandwidth_factor.is_finite() && k.min_bandwidth_factor >= 0.0) {
            return Err(option(
                "kurtogram.min_bandwidth_factor",
                k.min_bandwidth_factor,
                ">= 0",
            ));
        }
        if let Prewhitening::Ar { order } = options.prewhiten
            && !(1..=256).contains(&order)
        {
            return Err(option("prewhiten.ar.order", order as f64, "1..=256"));
        }
        if let Prewhitening::Ar { order } = options.prewhiten
            && 4 * order > n
        {
            return Err(option(
                "prewhiten.ar.order",
                order as f64,
                "at most a quarter of the window",
            ));
        }
        if d.harmonics == 0 || d.harmonics > MAX_HARMONICS {
            return Err(option("detection.harmonics", d.harmonics as f64, "1..=5"));
        }
        if !(d.tolerance.is_finite() && (0.0..0.2).contains(&d.tolerance)) {
            return Err(option("detection.tolerance", d.tolerance, "in [0, 0.2)"));
        }
        if !(d.min_tolerance_bins.is_finite() && d.min_tolerance_bins >= 0.0) {
            return Err(option(
                "detection.min_tolerance_bins",
                d.min_tolerance_bins,
                ">= 0",
            ));
        }
        if !(d.floor_width.is_finite() && d.floor_width > d.tolerance && d.floor_width < 0.5) {
            return Err(option(
                "detection.floor_width",
                d.floor_width,
                "in (tolerance, 0.5)",
            ));
        }
        if !(d.min_floor_bins.is_finite() && d.min_floor_bins >= d.min_tolerance_bins + 4.0) {
            return Err(option(
                "detection.min_floor_bins",
                d.min_floor_bins,
                ">= min_tolerance_bins + 4",
            ));
        }
        check_speed_search(&options.speed)?;
        let df = fs / n as f64;
        let half = n / 2;
        let keep = (
            ((k.band_lo_hz / df).ceil() as usize).max(1),
            ((hi / df).floor() as usize).min(half),
        );
        if keep.0 > keep.1 {
            return Err(option(
                "kurtogram.band_hi_hz",
                hi,
                "a range holding at least one FFT bin",
            ));
        }
        let forward = planners.real_forward(n);
        let inverse = planners.complex_inverse(n);
        let levels = kurtogram::plan_levels(n, k.max_level, k.min_band_bins, planners);
        let n_bands_total = levels.iter().map(|l| l.n_bands).sum();
        // A band of `nb` bins has a squared envelope whose spectrum spans lags `|k| < nb`: an `m`-point
        // transform with `m >= 2 nb - 1` holds it without aliasing. One length per level (its bands
        // clipped to the range) and one for the whole range; those not shorter than the window use the
        // window's own transforms.
        let range_bins = keep.1 - keep.0 + 1;
        let mut lens: Vec<usize> = levels
            .iter()
            .map(|l| l.bins.min(range_bins))
            .chain([range_bins])
            .map(|nb| zoom_len(2 * nb - 1))
            .filter(|&m| m < n)
            .collect();
        lens.sort_unstable();
        lens.dedup();
        let zooms: Vec<Zoom> = lens
            .into_iter()
            .map(|m| Zoom {
                m,
                inverse: planners.complex_inverse(m),
                forward: planners.real_forward(m),
            })
            .collect();
        let range_zoom = zoom_len(2 * range_bins - 1);
        let range_reuse = match levels.first() {
            Some(l0)
                if l0.n_bands == 1
                    && keep.1 < l0.bins
                    && l0.bins > range_bins
                    && l0.bins < range_zoom.min(n)
                    && k.broadband
                    && options.prewhiten != Prewhitening::SelectionOnly =>
            {
                Some(RangeReuse {
                    m: l0.bins,
                    forward: planners.real_forward(l0.bins),
                    exact_bins: (l0.bins - range_bins).min(l0.bins / 2),
                })
            }
            _ => None,
        };
        let fft_scratch = levels
            .iter()
            .map(|l| l.inverse.get_inplace_scratch_len())
            .chain(range_reuse.iter().map(|r| r.forward.get_scratch_len()))
            .chain(zooms.iter().flat_map(|z| {
                [
                    z.inverse.get_inplace_scratch_len(),
                    z.forward.get_scratch_len(),
                ]
            }))
            .chain([forward.get_scratch_len(), inverse.get_inplace_scratch_len()])
            .max()
            .unwrap_or(0);
        Ok(Self {
            opts: options,
            n,
            fs,
            forward,
            inverse,
            levels,
            zooms,
            range_reuse,
            n_bands_total,
            fft_scratch,
            keep,
        })
    }

    /// Replaces the shaft-speed refinement ([`PhysicsOptions::speed`]), e.g. to turn it off once the speed
    /// comes from a measurement instead of a nominal figure.
    ///
    /// # Errors
    ///
    /// [`PhysicsPlanError::Option`] for options out of range (the plan is left as it was).
    pub fn set_speed_search(&mut self, search: speed::SpeedSearch) -> Result<(), PhysicsPlanError> {
        check_speed_search(&search)?;
        self.opts.speed = search;
        Ok(())
    }

    /// The options.
    pub fn options(&self) -> &PhysicsOptions {
        &self.opts
    }

    /// Window length.
    pub fn window_len(&self) -> usize {
        self.n
    }

    /// Sample rate (Hz).
    pub fn sample_rate_hz(&self) -> f64 {
        self.fs
    }

    /// SES length, `n / 2 + 1`.
    pub fn ses_len(&self) -> usize {
        self.n / 2 + 1
    }

    /// SES bin width `fs / n` (Hz).
    pub fn ses_bin_hz(&self) -> f64 {
        self.fs / self.n as f64
    }

    /// The kurtogram's layout: per planned level, Antoni's level number and its number of bands (the flat
    /// kurtogram holds the levels one after the other, bands by increasing frequency).
    pub fn kurtogram_layout(&self) -> Vec<(f64, usize)> {
        self.levels.iter().map(|l| (l.level, l.n_bands)).collect()
    }

    /// Total bands over all levels (the kurtogram's length).
    pub fn kurtogram_len(&self) -> usize {
        self.n_bands_total
    }

    /// Fresh scratch for this plan (allocates).
    pub fn make_scratch(&self) -> PhysicsScratch {
        let zero = Complex::new(0.0, 0.0);
        PhysicsScratch {
            spec: vec![zero; self.ses_len()],
            raw: vec![zero; self.ses_len()],
            ar: vec![0.0; self.ar_scratch_len()],
            buf: vec![zero; self.n],
            real: vec![0.0; self.n],
            fft: vec![zero; self.fft_scratch],
            floor: vec![0.0; self.ses_len()],
            ses_alt: vec![0.0; self.ses_len()],
            env: vec![0.0; self.range_reuse.as_ref().map_or(0, |r| r.m)],
            env_done: false,
            broadband_done: false,
        }
    }

    /// A mean of the last `windows` windows' SES for this plan (allocates `windows × (n / 2 + 1)` values).
    ///
    /// # Errors
    ///
    /// [`PhysicsPlanError::Option`] for `windows` outside `1 ..= MAX_AVERAGED_WINDOWS`.
    pub fn make_average(&self, windows: usize) -> Result<SesAverage, PhysicsPlanError> {
        if !(1..=MAX_AVERAGED_WINDOWS).contains(&windows) {
            return Err(PhysicsPlanError::Option {
                field: "average_windows",
                value: windows as f64,
                expected: "1 to 64 windows",
            });
        }
        Ok(SesAverage {
            rows: vec![0.0; windows * self.ses_len()],
            bins: self.ses_len(),
            windows,
            filled: 0,
            next: 0,
            fr_hz: 0.0,
            mean: vec![0.0; self.ses_len()],
        })
    }

    /// Folds the window [`PhysicsPlan::process`] just analysed (in `scratch` and `out`) into `avg` (with
    /// `join`; without, the window only reads the mean: for overlapping windows, of which every other one
    /// joins, so the mean's windows are disjoint as [`detect::null_db_averaged`] assumes), and
    /// where the mean of its windows (two or more) shows a defect's family more strongly than the window
    /// did, takes that detection ([`PhysicsResult::from_average`], [`PhysicsResult::averaged_windows`]).
    /// The whole range's SES is averaged (the kurtogram's band changes from window to window). Does
    /// nothing for an average of one window, a plan of another length, or with
    /// [`KurtogramOptions::broadband`] off. Allocates nothing.
    pub fn average(
        &self,
        avg: &mut SesAverage,
        join: bool,
        scratch: &mut PhysicsScratch,
        out: &mut PhysicsResult,
    ) {
        let len = self.ses_len();
        if avg.windows < 2
            || avg.bins != len
            || !self.opts.kurtogram.broadband
            || out.ses.len() != len
        {
            return;
        }
        // The window's speed is the mean's when within half the line tolerance of its first window's.
        let steady =
            (out.fr_hz - avg.fr_hz).abs() <= 0.5 * self.opts.detection.tolerance * avg.fr_hz;
        if !join {
            // Not one of the mean's windows (it overlaps the last one that joined): the mean as it is.
            if avg.filled >= 2 && steady {
                self.detect_in_mean(avg, scratch, out);
            }
            return;
        }
        if avg.filled > 0 && !steady {
            avg.clear();
        }
        if avg.filled == 0 {
            avg.fr_hz = out.fr_hz;
        }
        let src = if scratch.broadband_done {
            &scratch.ses_alt
        } else {
            &out.ses
        };
        let row = &mut avg.rows[avg.next * len..(avg.next + 1) * len];
        vector::squares(src, row);
        avg.next = (avg.next + 1) % avg.windows;
        avg.filled = (avg.filled + 1).min(avg.windows);
        let k = avg.filled;
        if k < 2 {
            return;
        }
        // The mean from the rows themselves each time (no running sum to drift).
        vector::rms_of_rows(&avg.rows[..k * len], 1.0 / k as f64, &mut avg.mean);
        self.detect_in_mean(avg, scratch, out);
    }

    /// The families in `avg`'s mean; each detection stronger than `out`'s replaces it.
    fn detect_in_mean(
        &self,
        avg: &mut SesAverage,
        scratch: &mut PhysicsScratch,
        out: &mut PhysicsResult,
    ) {
        let k = avg.filled;
        let df = self.ses_bin_hz();
        let nulls = detect::NullLevels::averaged(k);
        for (i, defect) in Defect::ALL.into_iter().enumerate() {
            let mut d = DefectDetection::empty(defect);
            detect::detect(
                defect,
                &out.frequencies,
                &avg.mean,
                df,
                &self.opts.detection,
                nulls,
                &mut scratch.floor,
                &mut d,
            );
            if d.statistic_db > out.detections[i].statistic_db {
                out.detections[i] = d;
                out.from_average[i] = true;
                out.from_broadband[i] = true;
            }
        }
        out.averaged_windows = k;
    }

    /// A result sized for this plan (allocates).
    pub fn make_result(&self) -> PhysicsResult {
        PhysicsResult {
            fr_hz: 0.0,
            fr_nominal_hz: 0.0,
            speed_score_db: None,
            frequencies: BearingGeometry::SKF_6205.fault_frequencies(0.0),
            band: SelectedBand::default(),
            detections: Defect::ALL.map(DefectDetection::empty),
            from_broadband: [false; 4],
            from_average: [false; 4],
            averaged_windows: 0,
            ses_bin_hz: self.ses_bin_hz(),
            ses: vec![0.0; self.ses_len()],
            kurtogram: vec![f64::NAN; self.n_bands_total],
        }
    }

    /// Whether `scratch` serves this plan: made by [`PhysicsPlan::make_scratch`] of this plan or of one
    /// with the same buffer lengths. A scratch holds nothing from one window to the next (only from
    /// [`PhysicsPlan::process`] to [`PhysicsPlan::average`] of the same window), so streams analysed
    /// one window at a time may share one.
    pub fn fits_scratch(&self, scratch: &PhysicsScratch) -> bool {
        self.check_scratch(scratch).is_ok()
    }

    fn check_scratch(&self, s: &PhysicsScratch) -> Result<(), PhysicsError> {
        for (what, expected, got) in [
            ("scratch spectrum", self.ses_len(), s.spec.len()),
            ("scratch raw spectrum", self.ses_len(), s.raw.len()),
            ("scratch ar", self.ar_scratch_len(), s.ar.len()),
            ("scratch buffer", self.n, s.buf.len()),
            ("scratch reals", self.n, s.real.len()),
            ("scratch fft", self.fft_scratch, s.fft.len()),
            ("scratch floor", self.ses_len(), s.floor.len()),
            ("scratch broadband SES", self.ses_len(), s.ses_alt.len()),
            (
                "scratch envelope",
                self.range_reuse.as_ref().map_or(0, |r| r.m),
                s.env.len(),
            ),
        ] {
            if expected != got {
                return Err(PhysicsError::Length {
                    what,
                    expected,
                    got,
                });
            }
        }
        Ok(())
    }

    fn check_window<T: Real>(&self, x: &[T]) -> Result<(), PhysicsError> {
        if x.len() != self.n {
            return Err(PhysicsError::Length {
                what: "window",
                expected: self.n,
                got: x.len(),
            });
        }
        if let Some(index) = first_non_finite(x) {
            return Err(PhysicsError::NonFinite { index });
        }
        Ok(())
    }

    /// Spectrum of `x` into `s.spec`, whitened (or not) and with DC dropped.
    fn whitened_spectrum<T: Real>(&self, x: &[T], s: &mut PhysicsScratch) {
        self.raw_spectrum(x, s);
        self.whiten(s);
    }

    /// Spectrum of `x` into `s.spec`, DC dropped.
    fn raw_spectrum<T: Real>(&self, x: &[T], s: &mut PhysicsScratch) {
        for (r, &v) in s.real.iter_mut().zip(x) {
            *r = v.to_f64();
        }
        let done = self
            .forward
            .process_with_scratch(&mut s.real, &mut s.spec, &mut s.fft);
        debug_assert!(done.is_ok(), "{done:?}");
        s.spec[0] = Complex::new(0.0, 0.0);
    }

    /// The configured pre-whitening of the spectrum in `s.spec`.
    fn whiten(&self, s: &mut PhysicsScratch) {
        match self.opts.prewhiten {
            Prewhitening::None => {}
            Prewhitening::Ar { order } => self.ar_residual_spectrum(order, s),
            Prewhitening::SelectionOnly => {
                s.raw.copy_from_slice(&s.spec);
                Self::unit_modulus(&mut s.spec);
            }
            Prewhitening::Cepstral => Self::unit_modulus(&mut s.spec),
        }
    }

    /// `c / |c|` on every bin (0 where `|c|` is 0).
    fn unit_modulus(spec: &mut [Complex<f64>]) {
        if !vector::unit_modulus(spec) {
            // Bins whose `|c|²` is below 1e-290 or overflows: `|c|` by `hypot` ([`magnitude`]).
            for c in spec.iter_mut() {
                let s = c.norm_sqr();
                if !(vector::fast(s) || s == 0.0) {
                    let m = magnitude(*c);
                    *c = if m > 0.0 && m.is_finite() {
                        *c / m
                    } else {
                        Complex::new(0.0, 0.0)
                    };
                }
            }
        }
    }

    /// Reals of scratch the AR pre-whitening needs (`2 (p + 1)`, 0 without it).
    fn ar_scratch_len(&self) -> usize {
        match self.opts.prewhiten {
            Prewhitening::Ar { order } => 2 * (order + 1),
            _ => 0,
        }
    }

    /// `s.spec *= A`, the spectrum of the order-`p` prediction-error filter (see [`Prewhitening::Ar`]).
    fn ar_residual_spectrum(&self, p: usize, s: &mut PhysicsScratch) {
        let n = self.n;
        // Autocorrelation: the inverse FFT of the (Hermitian) power spectrum.
        for (k, b) in s.buf.iter_mut().enumerate() {
            let c = s.spec[k.min(n - k)];
            *b = Complex::new(c.norm_sqr(), 0.0);
        }
        self.inverse.process_with_scratch(&mut s.buf, &mut s.fft);
        let (r, a) = s.ar.split_at_mut(p + 1);
        for (j, v) in r.iter_mut().enumerate() {
            *v = s.buf[j].re / n as f64;
        }
        levinson_durbin(r, a, &mut s.real[..p + 1]);
        s.real.fill(0.0);
        s.real[..=p].copy_from_slice(a);
        let done = self
            .forward
            .process_with_scratch(&mut s.real, &mut s.raw, &mut s.fft);
        debug_assert!(done.is_ok(), "{done:?}");
        for (x, f) in s.spec.iter_mut().zip(&s.raw) {
            *x *= f;
        }
    }

    /// Nominal edges (Hz) of band `j` of `level`.
    fn band_edges(&self, level: &Level, j: usize) -> (f64, f64) {
        let w = self.fs / 2.0 / level.n_bands as f64;
        (j as f64 * w, (j + 1) as f64 * w)
    }

    /// Bins of band `j` of `level` that lie in the range.
    fn kept_bins(&self, level: &Level, j: usize) -> usize {
        let start = level.start(j, self.n / 2);
        let end = start + level.bins - 1;
        let lo = start.max(self.keep.0);
        let hi = end.min(self.keep.1);
        if hi >= lo { hi - lo + 1 } else { 0 }
    }

    /// Fills `kurtogram` with the kurtosis of every band passing `candidate`, NaN elsewhere; returns the
    /// best (level index, band, K).
    fn kurtogram_pass(
        &self,
        s: &mut PhysicsScratch,
        kurtogram: &mut [f64],
        candidate: impl Fn(&Self, &Level, usize) -> bool,
    ) -> Option<(usize, usize, f64)> {
        let half = self.n / 2;
        let mut best: Option<(usize, usize, f64)> = None;
        for (li, level) in self.levels.iter().enumerate() {
            for j in 0..level.n_bands {
                let slot = level.offset + j;
                if !candidate(self, level, j) {
                    kurtogram[slot] = f64::NAN;
                    continue;
                }
                let fft_len = level.inverse.get_inplace_scratch_len();
                let k = kurtogram::band_kurtosis(
                    level,
                    &s.spec,
                    level.start(j, half),
                    self.keep,
                    &mut s.buf[..level.bins],
                    &mut s.fft[..fft_len],
                );
                kurtogram[slot] = k;
                if li == 0 && self.range_reuse.is_some() {
                    // The level-0 band's envelope, scaled as the SES's (`|2 c / n|²`).
                    vector::squared_moduli(&s.buf[..level.bins], 2.0 / self.n as f64, &mut s.env);
                    s.env_done = true;
                }
                if best.is_none_or(|b| k > b.2) {
                    best = Some((li, j, k));
                }
            }
        }
        best
    }

    /// The whole kurtogram of `window` (every planned band, candidates or not) into `out`
    /// ([`Self::kurtogram_len`] values, layout [`Self::kurtogram_layout`]), after the pre-whitening and with
    /// the frequency range applied. Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`PhysicsError::Length`] for a window, scratch or `out` that does not fit, [`PhysicsError::NonFinite`].
    pub fn kurtogram_into<T: Real>(
        &self,
        window: &[T],
        scratch: &mut PhysicsScratch,
        out: &mut [f64],
    ) -> Result<(), PhysicsError> {
        self.check_window(window)?;
        self.check_scratch(scratch)?;
        if out.len() != self.n_bands_total {
            return Err(PhysicsError::Length {
                what: "kurtogram",
                expected: self.n_bands_total,
                got: out.len(),
            });
        }
        self.whitened_spectrum(window, scratch);
        self.kurtogram_pass(scratch, out, |p, l, j| p.kept_bins(l, j) > 0);
        Ok(())
    }

    /// The highest defect line searched in the inner, outer and ball families (Hz).
    fn highest_line(&self, f: &FaultFrequencies) -> f64 {
        let h = self.opts.detection.harmonics as f64;
        [Defect::InnerRace, Defect::OuterRace, Defect::Ball]
            .into_iter()
            .map(|d| {
                let (fd, sb) = d.family(f);
                h * fd + sb
            })
            .fold(0.0, f64::max)
    }

    /// Runs the stage on one window at shaft rate `fr_hz` for bearing `geometry`, into `out`. Allocates
    /// nothing.
    ///
    /// # Errors
    ///
    /// [`PhysicsError::Length`] for a window, scratch or result that does not fit the plan,
    /// [`PhysicsError::NonFinite`] for a NaN or infinite sample, [`PhysicsError::ShaftRate`] for a shaft
    /// rate that is not positive and finite, [`PhysicsError::Geometry`] for an invalid geometry. On error
    /// `out` is left as it was.
    pub fn process<T: Real>(
        &self,
        window: &[T],
        fr_hz: f64,
        geometry: &BearingGeometry,
        scratch: &mut PhysicsScratch,
        out: &mut PhysicsResult,
    ) -> Result<(), PhysicsError> {
        self.check_window(window)?;
        self.check_scratch(scratch)?;
        for (what, expected, got) in [
            ("result SES", self.ses_len(), out.ses.len()),
            ("result kurtogram", self.n_bands_total, out.kurtogram.len()),
        ] {
            if expected != got {
                return Err(PhysicsError::Length {
                    what,
                    expected,
                    got,
                });
            }
        }
        if !(fr_hz.is_finite() && fr_hz > 0.0) {
            return Err(PhysicsError::ShaftRate { hz: fr_hz });
        }
        geometry.validate()?;
        let s = scratch;
        self.raw_spectrum(window, s);
        s.env_done = false;
        let nominal = fr_hz;
        let refined = speed::refine_shaft_rate(
            &s.spec,
            self.ses_bin_hz(),
            fr_hz,
            &self.opts.speed,
            &mut s.floor,
        );
        let fr_hz = refined.map_or(fr_hz, |r| r.0);
        self.whiten(s);
        let freqs = geometry.fault_frequencies(fr_hz * 60.0);

        // Band selection.
        let min_bw = self.opts.kurtogram.min_bandwidth_factor * self.highest_line(&freqs);
        let best = self.kurtogram_pass(s, &mut out.kurtogram, |p, l, j| {
            let (lo, hi) = p.band_edges(l, j);
            hi - lo >= min_bw && 2 * p.kept_bins(l, j) >= l.bins
        });
        let (li, j, k, candidate) = match best {
            Some((li, j, k)) => (li, j, k, true),
            None => {
                // No band is wide enough: the whole range (level 0).
                let level = &self.levels[0];
                let fft_len = level.inverse.get_inplace_scratch_len();
                let k = kurtogram::band_kurtosis(
                    level,
                    &s.spec,
                    0,
                    self.keep,
                    &mut s.buf[..level.bins],
                    &mut s.fft[..fft_len],
                );
                (0, 0, k, false)
            }
        };
        let level = &self.levels[li];
        let (lo_hz, hi_hz) = self.band_edges(level, j);
        out.band = SelectedBand {
            centre_hz: 0.5 * (lo_hz + hi_hz),
            bandwidth_hz: hi_hz - lo_hz,
            level: level.level,
            index: j,
            kurtosis: k,
            candidate,
        };

        // Squared envelope spectrum of the band, and its defect families.
        let start = level.start(j, self.n / 2);
        let band_bins = (
            start.max(self.keep.0),
            (start + level.bins - 1).min(self.keep.1),
        );
        let df = self.ses_bin_hz();
        let mut ses = std::mem::take(&mut out.ses);
        self.squared_envelope_spectrum(s, band_bins, &mut ses);
        for (slot, defect) in out.detections.iter_mut().zip(Defect::ALL) {
            detect::detect(
                defect,
                &freqs,
                &ses,
                df,
                &self.opts.detection,
                detect::NullLevels::single(),
                &mut s.floor,
                slot,
            );
        }
        out.ses = ses;
        out.from_broadband = [false; 4];
        out.from_average = [false; 4];
        out.averaged_windows = 0;
        s.broadband_done = false;

        // The whole range's SES, where the band is narrower.
        if self.opts.kurtogram.broadband && band_bins != self.keep {
            let mut alt = std::mem::take(&mut s.ses_alt);
            match &self.range_reuse {
                Some(r) if s.env_done && self.highest_floor_bin(&freqs) < r.exact_bins as f64 => {
                    self.range_ses_from_envelope(s, r, &mut alt)
                }
                _ => self.squared_envelope_spectrum(s, self.keep, &mut alt),
            }
            for ((slot, from), defect) in out
                .detections
                .iter_mut()
                .zip(out.from_broadband.iter_mut())
                .zip(Defect::ALL)
            {
                let mut d = DefectDetection::empty(defect);
                detect::detect(
                    defect,
                    &freqs,
                    &alt,
                    df,
                    &self.opts.detection,
                    detect::NullLevels::single(),
                    &mut s.floor,
                    &mut d,
                );
                if d.statistic_db > slot.statistic_db {
                    *slot = d;
                    *from = true;
                }
            }
            s.ses_alt = alt;
            s.broadband_done = true;
        }
        out.fr_hz = fr_hz;
        out.fr_nominal_hz = nominal;
        out.speed_score_db = refined.map(|r| r.1);
        out.frequencies = freqs;
        out.ses_bin_hz = df;
        Ok(())
    }

    /// The highest SES bin (fractional) a line search of the detection reads ([`detect`]: the noise
    /// floor's window of each family's highest line), at `1 + 2 tolerance` times the frequencies `f`.
    fn highest_floor_bin(&self, f: &FaultFrequencies) -> f64 {
        let o = &self.opts.detection;
        let df = self.ses_bin_hz();
        let scale = 1.0 + 2.0 * o.tolerance;
        Defect::ALL
            .into_iter()
            .map(|d| {
                let (fd, fs) = d.family(f);
                let top = (o.harmonics as f64 * fd + fs) * scale;
                (top + (o.floor_width * top).max(o.min_floor_bins * df)) / df + 1.0
            })
            .fold(0.0, f64::max)
    }

    /// The whole range's SES from the level-0 envelope in `s.env` ([`RangeReuse`]): bins `0 ..=
    /// exact_bins` as [`Self::squared_envelope_spectrum`] gives them, 0 above.
    fn range_ses_from_envelope(&self, s: &mut PhysicsScratch, r: &RangeReuse, ses: &mut [f64]) {
        let e = &mut s.real[..r.m];
        e.copy_from_slice(&s.env);
        ses_of_envelope(
            e,
            &*r.forward,
            &mut s.buf[..r.m / 2 + 1],
            &mut s.fft,
            r.exact_bins + 1,
            ses,
        );
    }

    /// The SES (crate docs) of the bins `bins.0 ..= bins.1` of `s.spec` (or `s.raw` with
    /// [`Prewhitening::SelectionOnly`]) into `ses`; uses `s.buf`, `s.real` and `s.fft`, and leaves the
    /// spectrum in `s.spec`/`s.raw` as it was.
    ///
    /// Zoomed, and exact: the band's analytic signal `z` holds `nb = bins.1 − bins.0 + 1` bins, so the
    /// spectrum `E` of its squared envelope `e = |z|²` is the band's autocorrelation, non-zero only at lags
    /// `|k| < nb`. Shifting the band to baseband (bin `bins.0` to 0) changes the phase of `z`, not `e`;
    /// the `m`-point inverse transform of the shifted bins (`m >= 2 nb − 1`) is `z` at `n / m` spacing, and
    /// the `m`-point transform of its squared modulus is `E[k] · m / n` for `k <= m / 2` with no lag aliased
    /// (and `E[k] = 0` beyond). So a band of `nb` bins costs two transforms of about `2 nb` points instead
    /// of two of `n`; `m` is the shortest planned length, the window's own when none is shorter. The bins
    /// `k >= nb` are set to 0 (where `n`-point transforms leave their rounding, some 1e-16 of the peak: a
    /// line searched wholly there, beyond the band's width, reads 0 dB instead of the ratio of two
    /// rounding errors).
    fn squared_envelope_spectrum(
        &self,
        s: &mut PhysicsScratch,
        bins: (usize, usize),
        ses: &mut [f64],
    ) {
        let (blo, bhi) = bins;
        let nb = if blo <= bhi { bhi - blo + 1 } else { 0 };
        let (m, inverse, forward) = match self.zooms.iter().find(|z| z.m + 1 >= 2 * nb) {
            Some(z) => (z.m, &z.inverse, &z.forward),
            None => (self.n, &self.inverse, &self.forward),
        };
        let zero = Complex::new(0.0, 0.0);
        let source = if self.opts.prewhiten == Prewhitening::SelectionOnly {
            &s.raw
        } else {
            &s.spec
        };
        let y = &mut s.buf[..m];
        if nb > 0 {
            for (b, c) in y[..nb].iter_mut().zip(&source[blo..=bhi]) {
                *b = c * 2.0;
            }
        }
        y[nb..].fill(zero);
        inverse.process_with_scratch(y, &mut s.fft);
        // `e` at `n / m` spacing, in the window's scale (the inverse FFT of the window's bins including
        // `1 / n`); its mean removed (bin 0 only, set to 0 below, but the transform's rounding is then
        // relative to the envelope's fluctuation, not its mean).
        let inv_n = 1.0 / self.n as f64;
        let e = &mut s.real[..m];
        vector::squared_moduli(y, inv_n, e);
        // The transform goes through `s.buf` (as complex scratch output of m/2+1 bins) so that the
        // window's spectrum in `s.spec` survives for a second band. No modulation at `nb` bins or
        // above: 0, not the transforms' rounding.
        ses_of_envelope(e, &**forward, &mut s.buf[..m / 2 + 1], &mut s.fft, nb, ses);
        if m == self.n && self.n.is_multiple_of(2) {
            ses[self.n / 2] *= 0.5;
        }
    }
}

/// The SES of a squared envelope `e` of `m` samples at `n / m` spacing (crate docs): its mean removed,
/// `2 |E_m[k]| / m` (which is `2 |E[k]| / n` with `E[k] = E_m[k] · n / m`) into `ses` for the first `kept`
/// bins, 0 above them and at DC. `out_bins` (`m / 2 + 1` bins) and `fft` are scratch; `e` is overwritten.
fn ses_of_envelope(
    e: &mut [f64],
    forward: &dyn RealToComplex<f64>,
    out_bins: &mut [Complex<f64>],
    fft: &mut [Complex<f64>],
    kept: usize,
    ses: &mut [f64],
) {
    let m = e.len();
    let mean = robodiag_dsp::real::sum_lanes(e) / m as f64;
    for v in e.iter_mut() {
        *v -= mean;
    }
    let done = forward.process_with_scratch(e, out_bins, fft);
    debug_assert!(done.is_ok(), "{done:?}");
    let scale = 2.0 / m as f64;
    let kept = kept.min(out_bins.len()).min(ses.len());
    let (head, tail) = ses.split_at_mut(kept);
    let bins = &out_bins[..kept];
    if !vector::moduli(bins, scale, head) {
        for (o, c) in head.iter_mut().zip(bins) {
            *o = magnitude(*c) * scale;
        }
    }
    tail.fill(0.0);
    if let Some(dc) = ses.first_mut() {
        *dc = 0.0;
    }
}

/// The Levinson–Durbin recursion: the prediction-error filter `a` (`a[0] = 1`, length `p + 1`) of the
/// autocorrelation `r` (length `p + 1`), with `tmp` (length `p + 1`) as work. Stops early (the remaining
/// coefficients 0) when the prediction error vanishes; a zero `r[0]` gives `a = [1, 0, …]`.
pub(crate) fn levinson_durbin(r: &[f64], a: &mut [f64], tmp: &mut [f64]) {
    let p = r.len() - 1;
    a.fill(0.0);
    a[0] = 1.0;
    let mut err = r[0];
    for i in 1..=p {
        if !(err > 0.0 && err.is_finite()) {
            break;
        }
        let mut acc = r[i];
        for j in 1..i {
            acc += a[j] * r[i - j];
        }
        let k = -acc / err;
        tmp[..i].copy_from_slice(&a[..i]);
        for j in 1..i {
            a[j] = tmp[j] + k * tmp[i - j];
        }
        a[i] = k;
        err *= 1.0 - k * k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A uniform generator on [−0.5, 0.5) (a 64-bit LCG), seeded.
    fn uniform_from(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        }
    }

    /// The SES as the stage took it before the zoom: the band in place in an `n`-point spectrum, an
    /// `n`-point inverse transform and an `n`-point real transform.
    fn ses_n_point(plan: &PhysicsPlan, spec: &[Complex<f64>], bins: (usize, usize)) -> Vec<f64> {
        let n = plan.n;
        let zero = Complex::new(0.0, 0.0);
        let mut buf = vec![zero; n];
        for k in bins.0..=bins.1 {
            buf[k] = spec[k] * 2.0;
        }
        let mut fft = vec![zero; plan.fft_scratch];
        plan.inverse.process_with_scratch(&mut buf, &mut fft);
        let inv_n = 1.0 / n as f64;
        let mut e: Vec<f64> = buf.iter().map(|z| z.norm_sqr() * inv_n * inv_n).collect();
        let mean = e.iter().sum::<f64>() / n as f64;
        e.iter_mut().for_each(|v| *v -= mean);
        let mut out = vec![zero; n / 2 + 1];
        plan.forward
            .process_with_scratch(&mut e, &mut out, &mut fft)
            .unwrap();
        let mut ses: Vec<f64> = out.iter().map(|c| magnitude(*c) * 2.0 * inv_n).collect();
        ses[0] = 0.0;
        if n.is_multiple_of(2) {
            ses[n / 2] *= 0.5;
        }
        ses
    }

    #[test]
    fn the_zoomed_ses_equals_the_n_point_one_for_every_band() {
        let mut uniform = uniform_from(11);
        for (n, fs, opts) in [
            (8192usize, 12_000.0, PhysicsOptions::nominal_speed()),
            (2048, 12_000.0, PhysicsOptions::default()),
            (3000, 48_000.0, PhysicsOptions::default()),
            (1001, 12_000.0, PhysicsOptions::default()),
        ] {
            let plan = PhysicsPlan::new(opts, n, fs).unwrap();
            assert!(!plan.zooms.is_empty(), "n {n}: some band is zoomed");
            let mut scratch = plan.make_scratch();
            // Dirty scratch: the zoom must not read what it did not write.
            scratch.buf.fill(Complex::new(f64::NAN, 7.0));
            scratch.real.fill(f64::NAN);
            scratch.fft.fill(Complex::new(f64::NAN, f64::NAN));
            for c in scratch.spec.iter_mut() {
                *c = Complex::new(uniform(), uniform());
            }
            let spec = scratch.spec.clone();
            let half = n / 2;
            let mut bands = vec![plan.keep];
            for level in &plan.levels {
                for j in 0..level.n_bands {
                    let start = level.start(j, half);
                    let (lo, hi) = (
                        start.max(plan.keep.0),
                        (start + level.bins - 1).min(plan.keep.1),
                    );
                    if lo <= hi {
                        bands.push((lo, hi));
                    }
                }
            }
            let mut ses = vec![f64::NAN; plan.ses_len()];
            for bins in bands {
                plan.squared_envelope_spectrum(&mut scratch, bins, &mut ses);
                assert_eq!(scratch.spec, spec, "the spectrum survives");
                let want = ses_n_point(&plan, &spec, bins);
                let top = want.iter().fold(0.0f64, |m, v| m.max(*v));
                assert!(top > 0.0);
                for (k, (a, b)) in ses.iter().zip(&want).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-12 * top,
                        "n {n} band {bins:?} ses[{k}]: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_range_ses_from_the_level_0_envelope_is_exact_where_the_detection_reads() {
        let (n, fs) = (8192usize, 12_000.0);
        let plan = PhysicsPlan::new(PhysicsOptions::nominal_speed(), n, fs).unwrap();
        let r = plan
            .range_reuse
            .clone()
            .expect("the engine's options reuse level 0");
        assert_eq!(r.m, n / 2);
        let mut full = plan.clone();
        full.range_reuse = None;
        let g = BearingGeometry::SKF_6205;
        let mut uniform = uniform_from(5);
        let bpfo = g.fault_frequencies(1797.0).bpfo;
        let mut reused = 0;
        for seed in 0..4 {
            let x: Vec<f64> = (0..n)
                .map(|i| {
                    let t = i as f64 / fs;
                    let pulse = (t * bpfo).fract() < 0.02;
                    uniform()
                        + if pulse {
                            2.0 * (seed as f64 + 1.0)
                        } else {
                            0.0
                        }
                })
                .collect();
            let (mut s1, mut s2) = (plan.make_scratch(), full.make_scratch());
            let (mut r1, mut r2) = (plan.make_result(), full.make_result());
            plan.process(&x, 29.95, &g, &mut s1, &mut r1).unwrap();
            full.process(&x, 29.95, &g, &mut s2, &mut r2).unwrap();
            assert!(s2.broadband_done);
            if s1.env_done {
                reused += 1;
            }
            let top = s2.ses_alt.iter().fold(0.0f64, |m, v| m.max(*v));
            for k in 0..=r.exact_bins {
                let (a, b) = (s1.ses_alt[k], s2.ses_alt[k]);
                assert!(
                    (a - b).abs() <= 1e-12 * top,
                    "seed {seed} bin {k}: {a} vs {b}"
                );
            }
            assert!(s1.ses_alt[r.exact_bins + 1..].iter().all(|&v| v == 0.0));
            for (a, b) in r1.statistics().iter().zip(r2.statistics()) {
                assert!((a - b).abs() < 1e-9, "seed {seed}: {a} vs {b}");
            }
            assert_eq!(r1.from_broadband, r2.from_broadband);
        }
        assert_eq!(reused, 4);
        // A shaft so fast that the lines' floors pass the exact bins: the full transform.
        let x: Vec<f64> = (0..n).map(|_| uniform()).collect();
        let mut s1 = plan.make_scratch();
        let mut r1 = plan.make_result();
        plan.process(&x, 100.0, &g, &mut s1, &mut r1).unwrap();
        assert!(s1.broadband_done, "the band is narrower than the range");
        assert!(plan.highest_floor_bin(&r1.frequencies) >= r.exact_bins as f64);
        assert!(s1.ses_alt[r.exact_bins + 1..].iter().any(|&v| v != 0.0));
        // Options that keep the Nyquist bin, or take the SES of the raw band: no reuse.
        let mut o = PhysicsOptions::nominal_speed();
        o.prewhiten = Prewhitening::SelectionOnly;
        assert!(PhysicsPlan::new(o, n, fs).unwrap().range_reuse.is_none());
        let mut o = PhysicsOptions::nominal_speed();
        o.kurtogram.band_hi_nyquist_fraction = 1.0;
        assert!(PhysicsPlan::new(o, n, fs).unwrap().range_reuse.is_none());
    }

    #[test]
    fn zoom_lengths_are_the_smallest_2a_3b() {
        assert_eq!(zoom_len(1), 2);
        assert_eq!(zoom_len(2), 2);
        assert_eq!(zoom_len(5), 6);
        assert_eq!(zoom_len(1023), 1024);
        assert_eq!(zoom_len(1025), 1152);
        assert_eq!(zoom_len(2 * 2799 - 1), 5832);
        assert_eq!(zoom_len(1363), 1458);
    }

    #[test]
    fn levinson_durbin_recovers_an_ar2_model() {
        // x[t] = 1.2 x[t-1] - 0.5 x[t-2] + e: r from the Yule–Walker equations with r[0] = 1:
        // r1 = 1.2 / 1.5 = 0.8, r2 = 1.2 r1 - 0.5 = 0.46, r3 = 1.2 r2 - 0.5 r1 = 0.152.
        let r = [1.0, 0.8, 0.46, 0.152];
        let mut a = [0.0; 4];
        let mut tmp = [0.0; 4];
        levinson_durbin(&r, &mut a, &mut tmp);
        for (got, want) in a.iter().zip([1.0, -1.2, 0.5, 0.0]) {
            assert!((got - want).abs() < 1e-12, "{a:?}");
        }
        levinson_durbin(&[0.0, 0.0], &mut a[..2], &mut tmp[..2]);
        assert_eq!(&a[..2], &[1.0, 0.0]);
    }
}
