//! Streaming resampling between any two rates: a rational polyphase FIR when the ratio reduces to a small
//! fraction, a table-driven fractional-delay (arbitrary-ratio) polyphase filter otherwise. Re-exported from
//! [`crate::resample`].
//!
//! # From two rates to a method
//!
//! [`ResamplerPlan::new`] reads each rate as a whole number of **millihertz** when it is one to 1 part in
//! 10⁹ (`|hz − m / 1000| ≤ 1e-9 · hz`, far below any crystal's tolerance): 51 200 Hz, 48 828 Hz,
//! 48 828.125 Hz and 12 000.048 Hz are all exact. With both rates exact, `up / down = output_mHz /
//! input_mHz` reduced by their gcd; the **rational** path is taken when `up ≤ max_up` (default
//! [`DEFAULT_MAX_UP`] = 1024 filter phases) and its filter has at most [`MAX_TAPS`] taps. Otherwise (a rate
//! that is not a whole number of millihertz, or a fraction such as 12 000.048 → 12 000 = 250 000 / 250 001)
//! the **arbitrary-ratio** path runs with the exact `f64` quotient `input_hz / output_hz` as its step.
//!
//! | rates | path |
//! | --- | --- |
//! | 51 200 → 12 000 | rational 15 / 64 (up = 15, down = 64: 1281-tap filter, 86 taps per output) |
//! | 20 000 → 12 000 | rational 3 / 5 |
//! | 48 828 → 12 000 | rational 1000 / 4069 (81 381 taps, 82 per output) |
//! | 12 000.048 → 12 000 | arbitrary, step 1.000004 |
//!
//! # The filter (both paths)
//!
//! The design of `scipy.signal.resample_poly` (scipy 1.17, `signal/_signaltools.py`): with
//! `R = max(up, down)`, a `2 · 10 R + 1`-tap Kaiser-windowed sinc (β = 5.0) at the upsampled rate, cutoff
//! `1 / R` of its Nyquist frequency (that is `fc = min(input_hz, output_hz) / 2`), scaled to a DC gain of
//! `up`. Measured on the designed filters (`filter_response_meets_the_stated_edges` tests it for several
//! ratios):
//!
//! - passband `0 ..= 0.8 fc`: gain within ±0.25 % (±0.022 dB) of 1;
//! - `fc` itself: gain ½ (−6 dB) — the band edge aliases, as in scipy;
//! - stopband `≥ 1.2 fc`: attenuation ≥ 54 dB.
//!
//! The arbitrary path samples the same continuous prototype, `h(t) = c · sinc(c t) · kaiser(t / (10 / c))`
//! with `c = min(1, output_hz / input_hz)` and `t` in input samples, at `P` fractional phases (default
//! [`DEFAULT_PHASES`] = 1024) and interpolates linearly between adjacent phases; each phase is normalised
//! to unit DC gain. The interpolation error against the exact prototype evaluated at every output's true
//! position (the "direct sinc", each output's weights normalised the same way) is bounded by
//! [`ResamplerPlan::error_bound`] times the input's peak. The bound is computed at plan time from the table's
//! second differences (`1.25 · Σₖ maxₚ |rowₚ₋₁ − 2 rowₚ + rowₚ₊₁|ₖ / 8`) and is below `12 c² / P²`: 2.4·10⁻⁶
//! at P = 1024, c ≈ 1 (12 000.048 → 12 000), where the error measured against a slow direct-sinc reference
//! is 1·10⁻⁷ of the peak (`arbitrary_ratio_matches_the_direct_sinc_within_the_stated_bound`). Between two
//! phases the weights are interpolated, so the path is a little less exact than the rational one but
//! equally deterministic.
//!
//! # Streaming and time stamps
//!
//! [`Resampler`] is causal: output `j` is the resampled signal at input position
//! [`ResamplerPlan::input_position`]`(j) = (j − D) · input_hz / output_hz` (input samples, 0 = the first
//! input), where `D =` [`ResamplerPlan::delay`] output samples; outputs `0..D` are the warm-up (the filter
//! over zero history). On the rational path, output `j ≥ D` is exactly `scipy.signal.resample_poly(x, up,
//! down)[j − D]`. Any chunking of the input gives the same outputs, bit for bit, and `process` does not
//! allocate.
//!
//! ```
//! use robodiag_dsp::resample::{Resampler, ResamplerPlan};
//! let plan = ResamplerPlan::new(51_200.0, 12_000.0).unwrap();
//! let mut r = Resampler::new(&plan);
//! let x: Vec<f64> = (0..5120).map(|i| (i as f64 * 0.01).sin()).collect();
//! let mut y = vec![0.0; Resampler::max_output_len(&plan, x.len())];
//! let n = r.process(&x, &mut y);
//! assert_eq!(n, 1200);
//! // Output 1199 is the signal at input sample (1199 − D) · 51 200 / 12 000.
//! let at = plan.input_position(1199);
//! assert!((at - (1199 - plan.delay()) as f64 * 51_200.0 / 12_000.0).abs() < 1e-9);
//! ```

use crate::resample::{dot, sinc};

/// The most filter coefficients a plan may hold (rational taps, or the arbitrary path's phase table).
pub const MAX_TAPS: usize = 1 << 20;
/// Default bound on `up` (the rational filter's phase count) before the arbitrary path is taken.
pub const DEFAULT_MAX_UP: u64 = 1024;
/// Default phase count of the arbitrary path's table.
pub const DEFAULT_PHASES: usize = 1024;
/// The largest ratio either way (`output_hz / input_hz` and `input_hz / output_hz`).
pub const MAX_RATIO: f64 = 65_536.0;

/// Kaiser β of `scipy.signal.resample_poly`'s default window `('kaiser', 5.0)`.
const KAISER_BETA: f64 = 5.0;
/// `resample_poly`'s half-length per unit of `max(up, down)`.
const HALF_LEN_PER_RATE: u64 = 10;
/// Inputs per pass at least (a pass is also at least as long as the history, so shifting costs ≤ 1 copy
/// per input).
const MIN_PASS: usize = 512;
/// 2⁶⁴ as an `f64`.
const TWO_64: f64 = 18_446_744_073_709_551_616.0;

/// Which of the two rates an error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateRole {
    /// The input (sensor) rate.
    Input,
    /// The output (pipeline) rate.
    Output,
}

impl std::fmt::Display for RateRole {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Input => "input",
            Self::Output => "output",
        })
    }
}

/// Why a resampler cannot be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResamplerError {
    /// A rate that is not finite and positive.
    #[error("{role} rate must be a finite number of Hz above 0, got {hz}")]
    Rate {
        /// Which rate.
        role: RateRole,
        /// The rate given.
        hz: f64,
    },
    /// The rates are further apart than [`MAX_RATIO`] either way.
    #[error(
        "output/input rate ratio must be within 1/65536..=65536, got {input_hz} Hz -> {output_hz} Hz"
    )]
    Ratio {
        /// Input rate.
        input_hz: f64,
        /// Output rate.
        output_hz: f64,
    },
    /// The filter would hold more than [`MAX_TAPS`] coefficients.
    #[error("the resampling filter would need {taps} coefficients, more than the limit of {limit}")]
    Taps {
        /// Coefficients the ratio needs.
        taps: u64,
        /// [`MAX_TAPS`].
        limit: u64,
    },
    /// An arbitrary-path phase count outside `2..=65536`.
    #[error("the interpolation table needs 2..=65536 phases, got {phases}")]
    Phases {
        /// The count given.
        phases: usize,
    },
    /// A `max_up` outside `1..=65536`.
    #[error("max_up must be in 1..=65536, got {max_up}")]
    MaxUp {
        /// The bound given.
        max_up: u64,
    },
    /// [`ResamplerMethod::Rational`] was asked for, but a rate is not a whole number of millihertz.
    #[error(
        "a rational resampler needs both rates to be whole numbers of millihertz, got {input_hz} Hz -> {output_hz} Hz"
    )]
    NotRational {
        /// Input rate.
        input_hz: f64,
        /// Output rate.
        output_hz: f64,
    },
    /// [`ResamplerMethod::Rational`] was asked for, but the reduced `up` exceeds the bound.
    #[error("the reduced ratio {up}/{down} needs up <= {max_up} phases")]
    TooManyPhases {
        /// Reduced numerator (output side).
        up: u64,
        /// Reduced denominator (input side).
        down: u64,
        /// The bound in force.
        max_up: u64,
    },
}

/// Which path a plan may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ResamplerMethod {
    /// Rational when the rates reduce to a fraction within the bounds, else arbitrary.
    #[default]
    Auto,
    /// Rational or an error.
    Rational,
    /// The arbitrary-ratio path even for a rational ratio.
    Arbitrary,
}

/// Options of [`ResamplerPlan::with_options`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResamplerOptions {
    /// Which path may be taken.
    pub method: ResamplerMethod,
    /// The largest `up` (phases of the rational filter) the rational path accepts.
    pub max_up: u64,
    /// Phases of the arbitrary path's table (the error falls as `1 / phases²`).
    pub phases: usize,
}

impl Default for ResamplerOptions {
    fn default() -> Self {
        Self {
            method: ResamplerMethod::Auto,
            max_up: DEFAULT_MAX_UP,
            phases: DEFAULT_PHASES,
        }
    }
}

/// The path a plan took.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResamplerKind {
    /// `up / down` polyphase FIR (`output_hz / input_hz = up / down`, reduced).
    Rational {
        /// Upsampling factor (output side).
        up: u64,
        /// Downsampling factor (input side).
        down: u64,
    },
    /// Fractional-delay table with linear interpolation between phases.
    Arbitrary {
        /// Phases of the table.
        phases: usize,
    },
}

#[derive(Debug, Clone, PartialEq)]
enum Core {
    Rational {
        up: u64,
        down: u64,
        /// `e = D · down − half_len`: output `j` sits at upsampled time `j · down − e`.
        lead: u64,
        /// The scipy filter (gain `up`), natural order.
        taps: Vec<f64>,
    },
    Arbitrary {
        phases: usize,
        /// Half the window: output at `i + f` reads inputs `i − m + 1 ..= i + m`.
        m: usize,
        /// `input_hz / output_hz` as 64.64 fixed point (exactly the `f64` quotient).
        step: u128,
        error_bound: f64,
    },
}

/// A planned resampler: the ratio, the method and its filter tables.
#[derive(Debug, Clone, PartialEq)]
pub struct ResamplerPlan {
    input_hz: f64,
    output_hz: f64,
    core: Core,
    /// Window length per output.
    window: usize,
    /// Rows of `window` coefficients, each reversed (oldest input first): `up` rows, or `phases + 1`.
    table: Vec<f64>,
    /// Output samples of delay `D`.
    delay: usize,
    /// Inputs of history the stream keeps.
    history: usize,
}

/// `Some(m)` when `hz` is `m` millihertz to 1 part in 10⁹.
fn millihertz(hz: f64) -> Option<u64> {
    let m = (hz * 1000.0).round();
    ((1.0..=9.0e15).contains(&m) && (hz - m / 1000.0).abs() <= 1e-9 * hz).then_some(m as u64)
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// The modified Bessel function I₀ by its power series `Σ ((x/2)ᵏ / k!)²` (all terms positive, so no
/// cancellation; for the |x| ≤ 5 used here it converges to a relative 1e-17 in under 30 terms).
fn bessel_i0(x: f64) -> f64 {
    let q = x * x / 4.0;
    let (mut sum, mut term) = (1.0, 1.0);
    for k in 1..200 {
        term *= q / (k as f64 * k as f64);
        sum += term;
        if term < sum * 1e-17 {
            break;
        }
    }
    sum
}

/// The Kaiser window at `x ∈ [−1, 1]` (relative position from the centre), 0 outside.
fn kaiser(x: f64, beta: f64) -> f64 {
    if x.abs() > 1.0 {
        return 0.0;
    }
    bessel_i0(beta * (1.0 - x * x).max(0.0).sqrt()) / bessel_i0(beta)
}

/// `scipy.signal.firwin(2 half + 1, 1 / rate, window=('kaiser', 5.0))` scaled by `gain` (firwin scales to
/// unit DC gain; `resample_poly` multiplies by `up`).
fn kaiser_sinc(half: usize, rate: u64, gain: f64) -> Vec<f64> {
    let n = 2 * half + 1;
    let cutoff = 1.0 / rate as f64;
    let mut taps: Vec<f64> = (0..n)
        .map(|i| {
            let m = i as f64 - half as f64;
            cutoff * sinc(cutoff * m) * kaiser(m / half as f64, KAISER_BETA)
        })
        .collect();
    for i in 0..half {
        taps[n - 1 - i] = taps[i];
    }
    let sum: f64 = taps.iter().sum();
    taps.iter_mut().for_each(|t| *t *= gain / sum);
    taps
}

impl ResamplerPlan {
    /// Plans resampling from `input_hz` to `output_hz` with [`ResamplerOptions::default`].
    ///
    /// # Errors
    ///
    /// See [`ResamplerPlan::with_options`].
    pub fn new(input_hz: f64, output_hz: f64) -> Result<Self, ResamplerError> {
        Self::with_options(input_hz, output_hz, ResamplerOptions::default())
    }

    /// Plans resampling from `input_hz` to `output_hz`.
    ///
    /// # Errors
    ///
    /// - [`ResamplerError::Rate`] for a rate that is not finite and positive;
    /// - [`ResamplerError::Ratio`] when the rates differ by more than [`MAX_RATIO`] either way;
    /// - [`ResamplerError::Phases`] / [`ResamplerError::MaxUp`] for options out of range;
    /// - [`ResamplerError::Taps`] when the filter would exceed [`MAX_TAPS`] coefficients (a rational filter
    ///   with `max(up, down) > 52 428` under [`ResamplerMethod::Rational`], or an arbitrary table of
    ///   `(phases + 1) · 2 (⌊10 · input_hz / output_hz⌋ + 1)` coefficients when downsampling a lot);
    /// - [`ResamplerError::NotRational`] / [`ResamplerError::TooManyPhases`] when
    ///   [`ResamplerMethod::Rational`] cannot be honoured.
    pub fn with_options(
        input_hz: f64,
        output_hz: f64,
        options: ResamplerOptions,
    ) -> Result<Self, ResamplerError> {
        for (role, hz) in [(RateRole::Input, input_hz), (RateRole::Output, output_hz)] {
            if !(hz.is_finite() && hz > 0.0) {
                return Err(ResamplerError::Rate { role, hz });
            }
        }
        let ratio = output_hz / input_hz;
        if !(ratio.is_finite() && (1.0 / MAX_RATIO..=MAX_RATIO).contains(&ratio)) {
            return Err(ResamplerError::Ratio {
                input_hz,
                output_hz,
            });
        }
        if !(2..=65_536).contains(&options.phases) {
            return Err(ResamplerError::Phases {
                phases: options.phases,
            });
        }
        if !(1..=65_536).contains(&options.max_up) {
            return Err(ResamplerError::MaxUp {
                max_up: options.max_up,
            });
        }
        let fraction = match (millihertz(input_hz), millihertz(output_hz)) {
            (Some(a), Some(b)) => {
                let g = gcd(a, b);
                Some((b / g, a / g))
            }
            _ => None,
        };
        match (options.method, fraction) {
            (ResamplerMethod::Arbitrary, _) => Self::arbitrary(input_hz, output_hz, options.phases),
            (ResamplerMethod::Rational, None) => Err(ResamplerError::NotRational {
                input_hz,
                output_hz,
            }),
            (ResamplerMethod::Rational, Some((up, down))) => {
                if up > options.max_up {
                    return Err(ResamplerError::TooManyPhases {
                        up,
                        down,
                        max_up: options.max_up,
                    });
                }
                Self::rational(input_hz, output_hz, up, down)
            }
            (ResamplerMethod::Auto, Some((up, down)))
                if up <= options.max_up && rational_taps(up, down) <= MAX_TAPS as u64 =>
            {
                Self::rational(input_hz, output_hz, up, down)
            }
            (ResamplerMethod::Auto, _) => Self::arbitrary(input_hz, output_hz, options.phases),
        }
    }

    fn rational(input_hz: f64, output_hz: f64, up: u64, down: u64) -> Result<Self, ResamplerError> {
        let taps_len = rational_taps(up, down);
        if taps_len > MAX_TAPS as u64 {
            return Err(ResamplerError::Taps {
                taps: taps_len,
                limit: MAX_TAPS as u64,
            });
        }
        let (taps, half) = if up == 1 && down == 1 {
            (vec![1.0], 0)
        } else {
            let rate = up.max(down);
            let half = (HALF_LEN_PER_RATE * rate) as usize;
            (kaiser_sinc(half, rate, up as f64), half as u64)
        };
        let delay = half.div_ceil(down);
        let lead = delay * down - half;
        // Row φ holds taps φ, φ + up, φ + 2 up, …: the newest input first, so reversed into `window` slots.
        let (u, n) = (up as usize, taps.len());
        let window = n.div_ceil(u);
        let mut table = vec![0.0; u * window];
        for (phi, row) in table.chunks_exact_mut(window).enumerate() {
            for (k, t) in taps.iter().skip(phi).step_by(u).enumerate() {
                row[window - 1 - k] = *t;
            }
        }
        let history = window - 1 + lead.div_ceil(up) as usize;
        Ok(Self {
            input_hz,
            output_hz,
            core: Core::Rational {
                up,
                down,
                lead,
                taps,
            },
            window,
            table,
            delay: delay as usize,
            history,
        })
    }

    fn arbitrary(input_hz: f64, output_hz: f64, phases: usize) -> Result<Self, ResamplerError> {
        let c = (output_hz / input_hz).min(1.0);
        let half = HALF_LEN_PER_RATE as f64 / c;
        let m = half.floor() as usize + 1;
        let window = 2 * m;
        let coefficients = (phases as u64 + 1) * window as u64;
        if coefficients > MAX_TAPS as u64 {
            return Err(ResamplerError::Taps {
                taps: coefficients,
                limit: MAX_TAPS as u64,
            });
        }
        // Row p is the window at fractional position f = p / P: slot k (oldest first) is input i − m + 1 + k,
        // at distance t = f + m − 1 − k from the output.
        let mut table = vec![0.0; (phases + 1) * window];
        for (p, row) in table.chunks_exact_mut(window).enumerate() {
            let f = p as f64 / phases as f64;
            for (k, w) in row.iter_mut().enumerate() {
                *w = prototype(f + (m - 1) as f64 - k as f64, c, half);
            }
            let sum: f64 = row.iter().sum();
            row.iter_mut().for_each(|w| *w /= sum);
        }
        // Linear interpolation between rows p and p + 1 errs by at most |second derivative| · Δ² / 8 per
        // coefficient; the second difference of three rows is that derivative times Δ². 1.25 covers the
        // higher-order terms of the estimate.
        let mut bound = 0.0;
        for k in 0..window {
            let mut worst = 0.0f64;
            for p in 1..phases {
                let d = table[(p - 1) * window + k] - 2.0 * table[p * window + k]
                    + table[(p + 1) * window + k];
                worst = worst.max(d.abs());
            }
            bound += worst;
        }
        let step_f = input_hz / output_hz;
        let step = (step_f * TWO_64) as u128;
        // D = ⌈m / step⌉ output samples: output j, centred at input (j − D) · step, needs inputs up to
        // ⌊(j − D) step⌋ + m ≤ ⌊j step⌋.
        let mfix = (m as u128) << 64;
        let delay = mfix.div_ceil(step);
        let back = (delay * step).div_ceil(1u128 << 64);
        let history = m - 1 + back as usize;
        Ok(Self {
            input_hz,
            output_hz,
            core: Core::Arbitrary {
                phases,
                m,
                step,
                error_bound: 1.25 * bound / 8.0,
            },
            window,
            table,
            delay: delay as usize,
            history,
        })
    }

    /// The input rate, Hz.
    pub fn input_hz(&self) -> f64 {
        self.input_hz
    }

    /// The output rate, Hz.
    pub fn output_hz(&self) -> f64 {
        self.output_hz
    }

    /// The path taken.
    pub fn kind(&self) -> ResamplerKind {
        match self.core {
            Core::Rational { up, down, .. } => ResamplerKind::Rational { up, down },
            Core::Arbitrary { phases, .. } => ResamplerKind::Arbitrary { phases },
        }
    }

    /// The rational path's filter in natural order (`scipy.signal.resample_poly`'s, gain `up`); empty on
    /// the arbitrary path.
    pub fn taps(&self) -> &[f64] {
        match &self.core {
            Core::Rational { taps, .. } => taps,
            Core::Arbitrary { .. } => &[],
        }
    }

    /// The low-pass cutoff `fc = min(input_hz, output_hz) / 2`, Hz (gain ½ there; passband to `0.8 fc`,
    /// stopband from `1.2 fc`).
    pub fn cutoff_hz(&self) -> f64 {
        self.input_hz.min(self.output_hz) / 2.0
    }

    /// Output samples `D` of delay: output `j` is the signal at input position `(j − D) · input_hz /
    /// output_hz`, and outputs `0..D` are the warm-up over zero history.
    pub fn delay(&self) -> usize {
        self.delay
    }

    /// The input position (in input samples, 0 = the first input, fractional) that output `j` represents:
    /// `(j − D) · input_hz / output_hz`, negative for the warm-up. Exact on the rational path up to the
    /// final rounding; on the arbitrary path the fixed-point position is rounded to `f64` (relative
    /// 1.1·10⁻¹⁶).
    pub fn input_position(&self, j: u64) -> f64 {
        let k = j as i128 - self.delay as i128;
        match self.core {
            Core::Rational { up, down, .. } => {
                let num = k * down as i128;
                let (q, r) = (num.div_euclid(up as i128), num.rem_euclid(up as i128));
                q as f64 + r as f64 / up as f64
            }
            Core::Arbitrary { step, .. } => {
                let whole = k * (step >> 64) as i128;
                let frac = k as f64 * ((step as u64) as f64 / TWO_64);
                whole as f64 + frac
            }
        }
    }

    /// The worst-case difference, relative to the input's peak, between an output and the exact filter at
    /// its position: 0 on the rational path (the filter is applied exactly), the phase-interpolation bound
    /// on the arbitrary path.
    pub fn error_bound(&self) -> f64 {
        match self.core {
            Core::Rational { .. } => 0.0,
            Core::Arbitrary { error_bound, .. } => error_bound,
        }
    }

    /// Filter coefficients each output reads (the dot-product length; twice that on the arbitrary path,
    /// which reads two adjacent phases).
    pub fn window_len(&self) -> usize {
        self.window
    }
}

/// Taps of the rational filter for `up / down`.
fn rational_taps(up: u64, down: u64) -> u64 {
    if up == 1 && down == 1 {
        1
    } else {
        2 * HALF_LEN_PER_RATE * up.max(down) + 1
    }
}

/// The arbitrary path's continuous prototype at `t` input samples from the output: the same Kaiser-windowed
/// sinc as the rational design, `c · sinc(c t) · kaiser(t / half)`, 0 beyond `half`.
fn prototype(t: f64, c: f64, half: f64) -> f64 {
    if t.abs() > half {
        0.0
    } else {
        c * sinc(c * t) * kaiser(t / half, KAISER_BETA)
    }
}

/// The streaming state of one resampled channel. Allocates at construction only.
#[derive(Debug, Clone)]
pub struct Resampler {
    plan: ResamplerPlan,
    /// `history` inputs, then room for one pass.
    buf: Vec<f64>,
    pass: usize,
    /// Position of the next output relative to `buf[0]`: upsampled units (rational) or 64.64 input samples.
    cursor: u128,
    /// Index `j` of the next output.
    next_output: u64,
}

impl Resampler {
    /// A resampler in its initial state (zero history).
    pub fn new(plan: &ResamplerPlan) -> Self {
        let pass = MIN_PASS.max(plan.history);
        let mut r = Self {
            plan: plan.clone(),
            buf: vec![0.0; plan.history + pass],
            pass,
            cursor: 0,
            next_output: 0,
        };
        r.reset();
        r
    }

    /// Back to the initial state.
    pub fn reset(&mut self) {
        self.buf.iter_mut().for_each(|v| *v = 0.0);
        self.next_output = 0;
        let h = self.plan.history as u128;
        self.cursor = match self.plan.core {
            Core::Rational { up, lead, .. } => h * up as u128 - lead as u128,
            Core::Arbitrary { step, .. } => (h << 64) - self.plan.delay as u128 * step,
        };
    }

    /// The most outputs `input_len` inputs can produce in any state: `⌈input_len · output_hz /
    /// input_hz⌉ + 1` (saturating).
    pub fn max_output_len(plan: &ResamplerPlan, input_len: usize) -> usize {
        let n = input_len as u128;
        let k = match plan.core {
            Core::Rational { up, down, .. } => (n * up as u128).div_ceil(down as u128),
            Core::Arbitrary { step, .. } => (n << 64).div_ceil(step),
        };
        usize::try_from(k + 1).unwrap_or(usize::MAX)
    }

    /// Exactly how many outputs the next [`Resampler::process`] of `input_len` inputs writes.
    pub fn output_len(&self, input_len: usize) -> usize {
        if input_len == 0 {
            // A warm-up output whose window lies wholly before the first input waits for that input.
            return 0;
        }
        let end = self.plan.history as u128 + input_len as u128;
        let k = match self.plan.core {
            Core::Rational { up, down, .. } => (end * up as u128)
                .saturating_sub(self.cursor)
                .div_ceil(down as u128),
            Core::Arbitrary { m, step, .. } => ((end - m as u128) << 64)
                .saturating_sub(self.cursor)
                .div_ceil(step),
        };
        usize::try_from(k).unwrap_or(usize::MAX)
    }

    /// Index `j` of the next output (outputs written so far); its time stamp is
    /// [`ResamplerPlan::input_position`]`(j)`.
    pub fn next_output_index(&self) -> u64 {
        self.next_output
    }

    /// The plan this resampler runs.
    pub fn plan(&self) -> &ResamplerPlan {
        &self.plan
    }

    /// Feeds `input` and writes the outputs it completes to the front of `out`; returns how many (exactly
    /// [`Resampler::output_len`]). Does not allocate. Non-finite inputs propagate to the outputs that read
    /// them.
    ///
    /// # Panics
    ///
    /// If `out` is shorter than [`Resampler::output_len`] for `input.len()` (any `out` of
    /// [`Resampler::max_output_len`] is long enough).
    pub fn process(&mut self, input: &[f64], out: &mut [f64]) -> usize {
        let need = self.output_len(input.len());
        assert!(
            out.len() >= need,
            "resampler output buffer holds {} samples, {need} needed",
            out.len()
        );
        let h = self.plan.history;
        let w = self.plan.window;
        let mut written = 0;
        for chunk in input.chunks(self.pass) {
            let len = chunk.len();
            self.buf[h..h + len].copy_from_slice(chunk);
            let data = &self.buf[..h + len];
            match self.plan.core {
                Core::Rational { up, down, .. } => {
                    let (up, down) = (up as u128, down as u128);
                    let end = (h + len) as u128 * up;
                    while self.cursor < end {
                        let newest = (self.cursor / up) as usize;
                        let phi = (self.cursor % up) as usize;
                        let row = &self.plan.table[phi * w..phi * w + w];
                        out[written] = dot(&data[newest + 1 - w..=newest], row);
                        written += 1;
                        self.cursor += down;
                    }
                    self.cursor -= len as u128 * up;
                }
                Core::Arbitrary {
                    phases, m, step, ..
                } => {
                    let end = ((h + len - m) as u128) << 64;
                    while self.cursor < end {
                        let i = (self.cursor >> 64) as usize;
                        let fp = (self.cursor as u64) as u128 * phases as u128;
                        let p = (fp >> 64) as usize;
                        let a = ((fp as u64) >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
                        let x = &data[i + 1 - m..=i + m];
                        let (y0, y1) = dot2(x, &self.plan.table[p * w..(p + 2) * w]);
                        out[written] = y0 + a * (y1 - y0);
                        written += 1;
                        self.cursor += step;
                    }
                    self.cursor -= (len as u128) << 64;
                }
            }
            self.buf.copy_within(len..len + h, 0);
        }
        self.next_output += written as u64;
        debug_assert_eq!(written, need);
        written
    }
}

/// `(Σ x[k] rows[k], Σ x[k] rows[w + k])` for two adjacent table rows (`rows.len() = 2 x.len()`), in one pass
/// over `x` with four lanes per sum, added in the same order as [`dot`]'s.
#[inline]
fn dot2(x: &[f64], rows: &[f64]) -> (f64, f64) {
    let w = x.len();
    debug_assert_eq!(rows.len(), 2 * w);
    let (r0, r1) = rows.split_at(w);
    let mut a = [0.0f64; 4];
    let mut b = [0.0f64; 4];
    let body = w - w % 4;
    for ((xs, p), q) in x[..body]
        .chunks_exact(4)
        .zip(r0[..body].chunks_exact(4))
        .zip(r1[..body].chunks_exact(4))
    {
        for l in 0..4 {
            a[l] += xs[l] * p[l];
            b[l] += xs[l] * q[l];
        }
    }
    let (mut ta, mut tb) = (0.0, 0.0);
    for k in body..w {
        ta += x[k] * r0[k];
        tb += x[k] * r1[k];
    }
    (
        (a[0] + a[2]) + (a[1] + a[3]) + ta,
        (b[0] + b[2]) + (b[1] + b[3]) + tb,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_become_fractions() {
        let kind = |a, b| ResamplerPlan::new(a, b).unwrap().kind();
        assert_eq!(
            kind(51_200.0, 12_000.0),
            ResamplerKind::Rational { up: 15, down: 64 }
        );
        assert_eq!(
            kind(20_000.0, 12_000.0),
            ResamplerKind::Rational { up: 3, down: 5 }
        );
        assert_eq!(
            kind(48_828.0, 12_000.0),
            ResamplerKind::Rational {
                up: 1000,
                down: 4069
            }
        );
        assert_eq!(
            kind(48_828.125, 12_000.0),
            ResamplerKind::Rational {
                up: 768,
                down: 3125
            }
        );
        assert_eq!(
            kind(12_000.0, 12_000.0),
            ResamplerKind::Rational { up: 1, down: 1 }
        );
        assert_eq!(
            kind(12_000.048, 12_000.0),
            ResamplerKind::Arbitrary { phases: 1024 }
        );
        // Not a whole number of millihertz.
        assert_eq!(
            kind(12_000.000_1, 12_000.0),
            ResamplerKind::Arbitrary { phases: 1024 }
        );
    }

    #[test]
    fn refuses_absurd_inputs() {
        for (a, b) in [
            (0.0, 1.0),
            (-1.0, 1.0),
            (f64::NAN, 1.0),
            (f64::INFINITY, 1.0),
        ] {
            assert!(matches!(
                ResamplerPlan::new(a, b),
                Err(ResamplerError::Rate {
                    role: RateRole::Input,
                    ..
                })
            ));
            assert!(matches!(
                ResamplerPlan::new(b, a),
                Err(ResamplerError::Rate {
                    role: RateRole::Output,
                    ..
                })
            ));
        }
        assert!(matches!(
            ResamplerPlan::new(1e300, 1e-300),
            Err(ResamplerError::Ratio { .. })
        ));
        assert!(matches!(
            ResamplerPlan::new(1.0, 1e6),
            Err(ResamplerError::Ratio { .. })
        ));
        // Downsampling by 10 000 at a non-rational ratio: a table of 1025 × 200 002 coefficients.
        assert!(matches!(
            ResamplerPlan::new(120_000_000.5, 12_000.0),
            Err(ResamplerError::Taps { .. })
        ));
        let opts = |method, max_up, phases| ResamplerOptions {
            method,
            max_up,
            phases,
        };
        assert_eq!(
            ResamplerPlan::with_options(2.0, 1.0, opts(ResamplerMethod::Auto, 1024, 1)),
            Err(ResamplerError::Phases { phases: 1 })
        );
        assert_eq!(
            ResamplerPlan::with_options(2.0, 1.0, opts(ResamplerMethod::Auto, 0, 8)),
            Err(ResamplerError::MaxUp { max_up: 0 })
        );
        assert!(matches!(
            ResamplerPlan::with_options(12_000.000_1, 12e3, opts(ResamplerMethod::Rational, 8, 8)),
            Err(ResamplerError::NotRational { .. })
        ));
        assert_eq!(
            ResamplerPlan::with_options(12_000.048, 12e3, opts(ResamplerMethod::Rational, 1024, 8)),
            Err(ResamplerError::TooManyPhases {
                up: 250_000,
                down: 250_001,
                max_up: 1024
            })
        );
        // 60 000 / 1 downsampling: 1 200 001 taps.
        assert!(matches!(
            ResamplerPlan::with_options(60_000.0, 1.0, opts(ResamplerMethod::Rational, 1024, 8)),
            Err(ResamplerError::Taps { .. })
        ));
        // …which Auto moves to the arbitrary path, too big there as well.
        assert!(matches!(
            ResamplerPlan::new(60_000.0, 1.0),
            Err(ResamplerError::Taps { .. })
        ));
        let e = ResamplerPlan::new(f64::NAN, 1.0).unwrap_err().to_string();
        assert!(e.contains("input") && e.contains("NaN"), "{e}");
    }

    #[test]
    fn identity_passes_through() {
        let plan = ResamplerPlan::new(12_000.0, 12_000.0).unwrap();
        assert_eq!(plan.delay(), 0);
        let mut r = Resampler::new(&plan);
        let x: Vec<f64> = (0..1000).map(|i| (i as f64).sqrt()).collect();
        let mut y = vec![f64::NAN; Resampler::max_output_len(&plan, x.len())];
        assert_eq!(r.process(&x, &mut y), 1000);
        assert_eq!(&y[..1000], &x[..]);
    }

    #[test]
    fn dot2_is_two_dots_bitwise() {
        for w in [1usize, 3, 4, 21, 22, 40] {
            let x: Vec<f64> = (0..w).map(|i| (i as f64 * 0.7).sin()).collect();
            let rows: Vec<f64> = (0..2 * w).map(|i| (i as f64 * 1.3).cos()).collect();
            let (a, b) = dot2(&x, &rows);
            assert_eq!(a.to_bits(), dot(&x, &rows[..w]).to_bits());
            assert_eq!(b.to_bits(), dot(&x, &rows[w..]).to_bits());
        }
    }

    #[test]
    fn bessel_i0_matches_known_values() {
        // Abramowitz & Stegun table 9.8: I0(1) = 1.266065877752008, I0(5) = 27.239871823604442.
        assert!((bessel_i0(1.0) - 1.266_065_877_752_008).abs() < 1e-15);
        assert!((bessel_i0(5.0) - 27.239_871_823_604_442).abs() < 1e-12);
        assert_eq!(bessel_i0(0.0), 1.0);
    }
}
