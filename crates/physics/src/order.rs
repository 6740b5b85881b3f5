//! Order tracking: resampling a window to constant shaft angle, so that its spectra are in orders
//! (multiples of the shaft speed) even when the speed changes within the window.
//!
//! Given the shaft speed `fr[i]` (Hz) at every sample — from a speed estimate, or from tacho pulses via
//! [`speed_from_tacho_into`] — the shaft angle in revolutions is the trapezoidal integral
//! `θ[0] = 0`, `θ[i] = θ[i−1] + (fr[i−1] + fr[i]) / (2 fs)`. The output sample `j` is the input
//! interpolated at angle `j / samples_per_rev` revolutions: the fractional sample position where `θ`
//! reaches it (linear between the two samples around it), then a cubic (Catmull–Rom) interpolation of the
//! input at that position. As many output samples are written as the angle covered allows.
//!
//! A spectrum of `m` resampled values has bins `samples_per_rev / m` orders wide. To run the physics stage
//! in orders, plan it for a fixed length `M` with a "sample rate" of `samples_per_rev` (frequencies are then
//! orders: set [`crate::KurtogramOptions::band_lo_hz`] in orders too, e.g. 20 for 256 samples per
//! revolution), process the first `M` resampled values with a shaft rate of 1, and skip windows for which
//! [`OrderResampler::process`] wrote fewer than `M` (they covered too few revolutions).
//! The test `order_tracking_turns_a_chirp_into_one_line` in this module states the error on an analytic
//! chirp.

use robodiag_dsp::Real;
use robodiag_dsp::real::first_non_finite;

/// Bad order-tracking input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OrderError {
    /// Bad samples per revolution or sample rate.
    #[error("order tracking: {field} = {value} is invalid; expected {expected}")]
    Option {
        /// The option.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// A buffer has the wrong length.
    #[error("order tracking: {what} has length {got}; expected {expected}")]
    Length {
        /// Which buffer.
        what: &'static str,
        /// Length needed.
        expected: usize,
        /// Length given.
        got: usize,
    },
    /// A sample is NaN or infinite.
    #[error("order tracking: sample {index} is NaN or infinite; expected finite samples")]
    NonFinite {
        /// The first bad sample.
        index: usize,
    },
    /// A speed is not positive and finite.
    #[error(
        "order tracking: speed {hz} Hz at sample {index} is invalid; expected positive and finite"
    )]
    Speed {
        /// Where.
        index: usize,
        /// The speed.
        hz: f64,
    },
    /// Tacho pulse times that do not increase, or fewer than two.
    #[error(
        "order tracking: tacho pulse {index} does not follow the previous one in time (need at least two increasing times)"
    )]
    Tacho {
        /// The offending pulse.
        index: usize,
    },
}

/// Resamples windows of `n` samples at `fs` to `samples_per_rev` samples per shaft revolution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrderResampler {
    n: usize,
    fs: f64,
    samples_per_rev: usize,
}

impl OrderResampler {
    /// Plans for `n`-sample windows at `fs` Hz.
    ///
    /// # Errors
    ///
    /// [`OrderError::Option`] for `n < 4`, `fs` not positive and finite, or `samples_per_rev < 4`.
    pub fn new(n: usize, fs: f64, samples_per_rev: usize) -> Result<Self, OrderError> {
        if n < 4 {
            return Err(OrderError::Option {
                field: "n",
                value: n as f64,
                expected: ">= 4",
            });
        }
        if !(fs.is_finite() && fs > 0.0) {
            return Err(OrderError::Option {
                field: "fs",
                value: fs,
                expected: "positive and finite",
            });
        }
        if samples_per_rev < 4 {
            return Err(OrderError::Option {
                field: "samples_per_rev",
                value: samples_per_rev as f64,
                expected: ">= 4",
            });
        }
        Ok(Self {
            n,
            fs,
            samples_per_rev,
        })
    }

    /// Samples per revolution.
    pub fn samples_per_rev(&self) -> usize {
        self.samples_per_rev
    }

    /// Scratch length of [`Self::process`]: `n`.
    pub fn scratch_len(&self) -> usize {
        self.n
    }

    /// Resamples `x` with speed profile `speed_hz` (both `n` long) into `out`, returning how many samples
    /// were written (the angle covered times `samples_per_rev`, at most `out.len()`). Allocates nothing.
    ///
    /// # Errors
    ///
    /// [`OrderError::Length`], [`OrderError::NonFinite`], [`OrderError::Speed`].
    pub fn process<T: Real>(
        &self,
        x: &[T],
        speed_hz: &[f64],
        scratch: &mut [f64],
        out: &mut [f64],
    ) -> Result<usize, OrderError> {
        for (what, got) in [
            ("window", x.len()),
            ("speed", speed_hz.len()),
            ("scratch", scratch.len()),
        ] {
            if got != self.n {
                return Err(OrderError::Length {
                    what,
                    expected: self.n,
                    got,
                });
            }
        }
        if let Some(index) = first_non_finite(x) {
            return Err(OrderError::NonFinite { index });
        }
        if let Some(index) = speed_hz.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(OrderError::Speed {
                index,
                hz: speed_hz[index],
            });
        }
        let theta = scratch;
        theta[0] = 0.0;
        let half_dt = 0.5 / self.fs;
        for i in 1..self.n {
            theta[i] = theta[i - 1] + (speed_hz[i - 1] + speed_hz[i]) * half_dt;
        }
        let step = 1.0 / self.samples_per_rev as f64;
        let at = |i: isize| -> f64 {
            let i = i.clamp(0, self.n as isize - 1) as usize;
            x[i].to_f64()
        };
        let mut i = 0usize;
        let mut written = 0;
        for (j, o) in out.iter_mut().enumerate() {
            let target = j as f64 * step;
            if target > theta[self.n - 1] {
                break;
            }
            while i + 2 < self.n && theta[i + 1] <= target {
                i += 1;
            }
            let span = theta[i + 1] - theta[i];
            let u = ((target - theta[i]) / span).clamp(0.0, 1.0);
            let k = i as isize;
            let (p0, p1, p2, p3) = (at(k - 1), at(k), at(k + 1), at(k + 2));
            // Catmull–Rom.
            *o = p1
                + 0.5
                    * u
                    * (p2 - p0
                        + u * (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3
                            + u * (3.0 * (p1 - p2) + p3 - p0)));
            written += 1;
        }
        Ok(written)
    }
}

/// The speed profile (Hz per sample, `out.len()` samples at `fs`) from tacho pulse times in seconds
/// (`pulses_per_rev` pulses per revolution): the speed between two pulses, `1 / (pulses_per_rev Δt)`,
/// placed at their midpoint and interpolated linearly (held constant before the first midpoint and after
/// the last). Allocates nothing.
///
/// # Errors
///
/// [`OrderError::Tacho`] for fewer than two pulses or times that do not increase; [`OrderError::Option`]
/// for `pulses_per_rev == 0` or a bad `fs`.
pub fn speed_from_tacho_into(
    pulse_times_s: &[f64],
    pulses_per_rev: usize,
    fs: f64,
    out: &mut [f64],
) -> Result<(), OrderError> {
    if pulses_per_rev == 0 {
        return Err(OrderError::Option {
            field: "pulses_per_rev",
            value: 0.0,
            expected: ">= 1",
        });
    }
    if !(fs.is_finite() && fs > 0.0) {
        return Err(OrderError::Option {
            field: "fs",
            value: fs,
            expected: "positive and finite",
        });
    }
    if pulse_times_s.len() < 2 {
        return Err(OrderError::Tacho {
            index: pulse_times_s.len(),
        });
    }
    for i in 1..pulse_times_s.len() {
        let (a, b) = (pulse_times_s[i - 1], pulse_times_s[i]);
        if !(a.is_finite() && b.is_finite() && b > a) {
            return Err(OrderError::Tacho { index: i });
        }
    }
    let mid = |k: usize| 0.5 * (pulse_times_s[k] + pulse_times_s[k + 1]);
    let rate = |k: usize| 1.0 / (pulses_per_rev as f64 * (pulse_times_s[k + 1] - pulse_times_s[k]));
    let last = pulse_times_s.len() - 2;
    let mut k = 0;
    for (i, o) in out.iter_mut().enumerate() {
        let t = i as f64 / fs;
        while k < last && mid(k + 1) <= t {
            k += 1;
        }
        *o = if t <= mid(0) {
            rate(0)
        } else if k == last {
            rate(last)
        } else {
            let (t0, t1) = (mid(k), mid(k + 1));
            let w = (t - t0) / (t1 - t0);
            rate(k) + w * (rate(k + 1) - rate(k))
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tone at order 5.5 under a linear ramp 20 → 30 Hz, resampled at 64 samples per revolution, is the
    /// same sinusoid in angle: max error 1.0e-5 of the amplitude measured, 5e-5 asserted (cubic interpolation of a 165 Hz tone at
    /// 12 kHz, and the trapezoidal angle of a linear ramp is exact), and its order spectrum has one line
    /// at order 5.5 holding all but 1e-6 of the energy.
    #[test]
    fn order_tracking_turns_a_chirp_into_one_line() {
        let (fs, n, spr) = (12_000.0, 24_000, 64);
        let (f0, f1) = (20.0, 30.0);
        let dur = n as f64 / fs;
        let slope = (f1 - f0) / dur;
        let speed: Vec<f64> = (0..n).map(|i| f0 + slope * i as f64 / fs).collect();
        let order = 5.5;
        let x: Vec<f64> = (0..n)
            .map(|i| {
                let t = i as f64 / fs;
                let theta = f0 * t + 0.5 * slope * t * t;
                (std::f64::consts::TAU * order * theta).sin()
            })
            .collect();
        let r = OrderResampler::new(n, fs, spr).unwrap();
        let mut scratch = vec![0.0; r.scratch_len()];
        let mut out = vec![0.0; 4096];
        let m = r.process(&x, &speed, &mut scratch, &mut out).unwrap();
        // The last sample is 1/fs short of 50 revolutions: 3200 samples at angles 0 .. 49.98.
        assert_eq!(m, 3200);
        let mut err = 0.0f64;
        for (j, &v) in out[..m].iter().enumerate() {
            let want = (std::f64::consts::TAU * order * j as f64 / spr as f64).sin();
            err = err.max((v - want).abs());
        }
        eprintln!("order tracking: max abs error {err:.2e} (amplitude 1)");
        assert!(err < 5e-5, "max error {err}");
        // Order spectrum of 3200 samples (50 revolutions): order 5.5 is bin 275; the DFT there holds
        // the whole sinusoid.
        let m = 3200;
        let power = |k: usize| {
            let (mut re, mut im) = (0.0, 0.0);
            for (j, &v) in out[..m].iter().enumerate() {
                let a = std::f64::consts::TAU * (k * j) as f64 / m as f64;
                re += v * a.cos();
                im -= v * a.sin();
            }
            (re * re + im * im) / (m as f64 * m as f64) * 2.0
        };
        let line = power(275);
        let total: f64 = out[..m].iter().map(|v| v * v).sum::<f64>() / m as f64;
        assert!((line - total).abs() < 1e-6 * total + 1e-7, "{line} {total}");
        assert!(power(274) < 1e-6 && power(276) < 1e-6);
    }

    #[test]
    fn tacho_pulses_give_the_speed() {
        // One pulse per revolution at a constant 25 Hz.
        let pulses: Vec<f64> = (0..30).map(|k| f64::from(k) / 25.0).collect();
        let mut s = vec![0.0; 1000];
        speed_from_tacho_into(&pulses, 1, 1000.0, &mut s).unwrap();
        assert!(s.iter().all(|v| (v - 25.0).abs() < 1e-9));
        assert!(matches!(
            speed_from_tacho_into(&[0.0, 0.0], 1, 1000.0, &mut s),
            Err(OrderError::Tacho { index: 1 })
        ));
        let r = OrderResampler::new(16, 100.0, 8).unwrap();
        let mut sc = vec![0.0; 16];
        let mut o = vec![0.0; 16];
        assert!(matches!(
            r.process(&[0.0f64; 16], &[0.0; 16], &mut sc, &mut o),
            Err(OrderError::Speed { index: 0, .. })
        ));
    }
}
