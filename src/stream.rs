//! The front of every sensor stream: sample blocks in, checked and decimated windows out.
//!
//! A [`StreamFront`] follows one sensor. For each block it checks the shape, the sequence number (a jump
//! is a gap), the sample rate (a change is counted and, when the new rate is an integer multiple of the
//! pipeline's, decimated with an anti-aliasing FIR) and the samples (a NaN or infinity drops the block).
//! Any of these resets the stream: the partial window is discarded, so a window never splices samples from
//! either side of a hole, and the caller is told so it can reset what it keeps per stream (temporal fusion).
//! Complete windows go to a callback as one contiguous slice per pipeline channel.
//!
//! No allocation after [`StreamFront::new`].
//!
//! ```
//! use robodiag::stream::{SampleBlockRef, StreamFront, StreamOptions};
//! let opts = StreamOptions {
//!     window_len: 4,
//!     hop: 2,
//!     pipeline_rate_hz: 1000.0,
//!     channels: vec![0],
//!     resample_auto: true,
//!     lowpass_hz: None,
//! };
//! let mut front = StreamFront::new(opts).unwrap();
//! let samples = [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0];
//! let block = SampleBlockRef { sensor: "s", n_channels: 1, sample_rate_hz: 1000.0, t_first_ns: 0, sequence: 0, samples: &samples };
//! let mut windows = Vec::new();
//! front.push(&block, &mut |w| windows.push(w.channel(0).to_vec())).unwrap();
//! assert_eq!(windows, vec![vec![1.0, 2.0, 3.0, 4.0], vec![3.0, 4.0, 5.0, 6.0]]);
//! ```

use robodiag_dsp::resample::{Decimator, DecimatorPlan};

/// Most pipeline channels one stream can feed.
pub const MAX_PIPELINE_CHANNELS: usize = 8;

/// A block of interleaved samples from one sensor, borrowed from wherever it arrived.
#[derive(Debug, Clone, Copy)]
pub struct SampleBlockRef<'a> {
    /// The sensor's name.
    pub sensor: &'a str,
    /// Channels per frame.
    pub n_channels: usize,
    /// Frames per second.
    pub sample_rate_hz: f64,
    /// Timestamp of the first frame, ns.
    pub t_first_ns: u64,
    /// The block's sequence number; consecutive blocks of a sensor count up by one.
    pub sequence: u64,
    /// Interleaved frames: frame 0 channel 0, frame 0 channel 1, …
    pub samples: &'a [f32],
}

impl SampleBlockRef<'_> {
    /// Frames in the block (samples / channels).
    pub fn frames(&self) -> usize {
        self.samples.len().checked_div(self.n_channels).unwrap_or(0)
    }
}

/// How a stream is windowed.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamOptions {
    /// Frames per window (after decimation).
    pub window_len: usize,
    /// Frames between window starts (after decimation).
    pub hop: usize,
    /// The pipeline's sample rate.
    pub pipeline_rate_hz: f64,
    /// For each pipeline channel, the index of the block channel that feeds it.
    pub channels: Vec<usize>,
    /// Decimate integer-multiple rates (else refuse them).
    pub resample_auto: bool,
    /// Low-pass every pipeline channel at this frequency (after any decimation), with a
    /// [`LOWPASS_TAPS`]-tap Hamming FIR; `None`: no filter.
    pub lowpass_hz: Option<f64>,
}

/// Taps of the conditioning low-pass filter.
pub const LOWPASS_TAPS: usize = 101;

/// Invalid stream options.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StreamOptionsError {
    /// Window or hop of zero, or hop longer than the window.
    #[error(
        "stream: need window_len ≥ 1 and 1 ≤ hop ≤ window_len, got window_len {window_len}, hop {hop}"
    )]
    Window {
        /// Window length given.
        window_len: usize,
        /// Hop given.
        hop: usize,
    },
    /// No channels or too many.
    #[error("stream: need 1..={MAX_PIPELINE_CHANNELS} pipeline channels, got {count}")]
    Channels {
        /// Channels given.
        count: usize,
    },
    /// The low-pass cutoff is not below the pipeline's Nyquist frequency.
    #[error("stream: the low-pass cutoff must be in (0, {nyquist}) Hz, got {cutoff}")]
    Lowpass {
        /// Cutoff given.
        cutoff: f64,
        /// Half the pipeline rate.
        nyquist: f64,
    },
    /// The pipeline rate is not positive and finite.
    #[error("stream: the pipeline sample rate must be positive and finite, got {rate}")]
    Rate {
        /// Rate given.
        rate: f64,
    },
}

/// A block the stream could not use. The stream has been reset; nothing of the block was windowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BlockError {
    /// The sample count is not a multiple of the channel count, or there are no channels.
    #[error("sensor {sensor}: {samples} samples do not make whole frames of {n_channels} channels")]
    Shape {
        /// The sensor.
        sensor: String,
        /// Samples in the block.
        samples: usize,
        /// Channels per frame.
        n_channels: usize,
    },
    /// The block lacks a channel the pipeline needs.
    #[error("sensor {sensor}: the pipeline reads channel {needed}, the block has {n_channels}")]
    MissingChannel {
        /// The sensor.
        sensor: String,
        /// The channel index needed.
        needed: usize,
        /// Channels the block has.
        n_channels: usize,
    },
    /// The rate is neither the pipeline's nor an integer multiple it may decimate.
    #[error(
        "sensor {sensor}: sample rate {rate_hz} Hz does not fit the pipeline's {pipeline_hz} Hz (expected it or an integer multiple 2..=64 with resampling on)"
    )]
    Rate {
        /// The sensor.
        sensor: String,
        /// The block's rate.
        rate_hz: f64,
        /// The pipeline's rate.
        pipeline_hz: f64,
    },
}

/// What happened to a block besides windowing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BlockReport {
    /// The block did not follow the previous one (sequence jump); the stream was reset first.
    pub gap: bool,
    /// The sample rate changed from the previous block's; the stream was reset first.
    pub rate_changed: bool,
    /// Non-finite samples in the channels the pipeline reads; when non-zero the block was dropped.
    pub bad_samples: usize,
    /// Windows completed.
    pub windows: usize,
    /// The stream was reset (gap, rate change or bad samples): per-stream state downstream must reset too.
    pub reset: bool,
}

/// One complete window: a contiguous slice per pipeline channel.
#[derive(Debug, Clone, Copy)]
pub struct WindowRef<'a> {
    data: &'a [f64],
    window_len: usize,
    /// Index of the window since the stream's last reset.
    pub index: u64,
    /// Timestamp of the window's last frame, ns.
    pub t_end_ns: u64,
    /// Decimation factor in effect (1 = none).
    pub decimation: u32,
}

impl<'a> WindowRef<'a> {
    /// The window's samples of pipeline channel `c`.
    ///
    /// # Panics
    ///
    /// If `c` is not a pipeline channel.
    pub fn channel(&self, c: usize) -> &'a [f64] {
        &self.data[c * self.window_len..(c + 1) * self.window_len]
    }

    /// Number of pipeline channels.
    pub fn n_channels(&self) -> usize {
        self.data.len() / self.window_len
    }

    /// The channels as slices, in `refs[..n_channels()]` (no allocation).
    pub fn channels_into<'r>(
        &self,
        refs: &'r mut [&'a [f64]; MAX_PIPELINE_CHANNELS],
    ) -> &'r [&'a [f64]] {
        let n = self.n_channels();
        for (c, r) in refs.iter_mut().enumerate().take(n) {
            *r = self.channel(c);
        }
        &refs[..n]
    }
}

/// One sensor's stream state.
#[derive(Debug)]
pub struct StreamFront {
    opts: StreamOptions,
    /// `channels × window_len`, channel-major, filled up to `filled` frames.
    buf: Vec<f64>,
    filled: usize,
    windows: u64,
    next_seq: Option<u64>,
    rate_hz: Option<f64>,
    decimation: usize,
    decimators: Vec<Decimator>,
    plans: Vec<(usize, DecimatorPlan)>,
    /// Decimated outputs of one input frame per channel.
    dec_out: Vec<f64>,
    /// The conditioning low-pass, one per pipeline channel (empty: none).
    lowpass: Vec<Decimator>,
}

impl StreamFront {
    /// A new stream.
    ///
    /// # Errors
    ///
    /// [`StreamOptionsError`] for a zero window or hop, a hop longer than the window, no or too many
    /// channels, or a bad rate.
    pub fn new(opts: StreamOptions) -> Result<Self, StreamOptionsError> {
        if opts.window_len == 0 || opts.hop == 0 || opts.hop > opts.window_len {
            return Err(StreamOptionsError::Window {
                window_len: opts.window_len,
                hop: opts.hop,
            });
        }
        if opts.channels.is_empty() || opts.channels.len() > MAX_PIPELINE_CHANNELS {
            return Err(StreamOptionsError::Channels {
                count: opts.channels.len(),
            });
        }
        if !(opts.pipeline_rate_hz.is_finite() && opts.pipeline_rate_hz > 0.0) {
            return Err(StreamOptionsError::Rate {
                rate: opts.pipeline_rate_hz,
            });
        }
        let n = opts.channels.len();
        let lowpass = match opts.lowpass_hz {
            None => Vec::new(),
            Some(cutoff) => {
                let nyquist = opts.pipeline_rate_hz / 2.0;
                let plan = DecimatorPlan::lowpass(cutoff / nyquist, LOWPASS_TAPS)
                    .map_err(|_| StreamOptionsError::Lowpass { cutoff, nyquist })?;
                (0..n).map(|_| Decimator::new(&plan)).collect()
            }
        };
        Ok(Self {
            lowpass,
            buf: vec![0.0; n * opts.window_len],
            filled: 0,
            windows: 0,
            next_seq: None,
            rate_hz: None,
            decimation: 1,
            decimators: Vec::with_capacity(n),
            plans: Vec::new(),
            dec_out: vec![0.0; n],
            opts,
        })
    }

    /// The options.
    pub fn options(&self) -> &StreamOptions {
        &self.opts
    }

    /// The decimation factor in effect (1 = none).
    pub fn decimation(&self) -> u32 {
        u32::try_from(self.decimation).unwrap_or(u32::MAX)
    }

    /// Discards the partial window and the filter state; the next window is index 0.
    pub fn reset(&mut self) {
        self.filled = 0;
        self.windows = 0;
        self.decimators.iter_mut().for_each(Decimator::reset);
        self.lowpass.iter_mut().for_each(Decimator::reset);
    }

    /// Feeds one block; calls `on_window` for every window it completes.
    ///
    /// # Errors
    ///
    /// [`BlockError`] when the block cannot be used at all (shape, missing channel, unusable rate); the
    /// stream is reset and the next good block starts afresh.
    pub fn push(
        &mut self,
        block: &SampleBlockRef<'_>,
        on_window: &mut dyn FnMut(WindowRef<'_>),
    ) -> Result<BlockReport, BlockError> {
        let mut report = BlockReport::default();
        let nch = block.n_channels;
        if nch == 0 || !block.samples.len().is_multiple_of(nch) {
            self.reset();
            self.next_seq = None;
            return Err(BlockError::Shape {
                sensor: block.sensor.to_owned(),
                samples: block.samples.len(),
                n_channels: nch,
            });
        }
        if let Some(&needed) = self.opts.channels.iter().find(|&&c| c >= nch) {
            self.reset();
            self.next_seq = None;
            return Err(BlockError::MissingChannel {
                sensor: block.sensor.to_owned(),
                needed,
                n_channels: nch,
            });
        }
        // Sequence.
        if let Some(expected) = self.next_seq
            && block.sequence != expected
        {
            report.gap = true;
        }
        self.next_seq = Some(block.sequence.wrapping_add(1));
        // Rate.
        if self.rate_hz != Some(block.sample_rate_hz) {
            if self.rate_hz.is_some() {
                report.rate_changed = true;
            }
            self.rate_hz = None;
            match self.factor_for(block.sample_rate_hz) {
                Some(q) => {
                    self.set_decimation(q);
                    self.rate_hz = Some(block.sample_rate_hz);
                }
                None => {
                    self.reset();
                    return Err(BlockError::Rate {
                        sensor: block.sensor.to_owned(),
                        rate_hz: block.sample_rate_hz,
                        pipeline_hz: self.opts.pipeline_rate_hz,
                    });
                }
            }
        }
        // Samples.
        let bad = block
            .samples
            .chunks_exact(nch)
            .map(|frame| {
                self.opts
                    .channels
                    .iter()
                    .filter(|&&c| !frame[c].is_finite())
                    .count()
            })
            .sum::<usize>();
        report.bad_samples = bad;
        if report.gap || report.rate_changed || bad > 0 {
            report.reset = true;
            self.reset();
        }
        if bad > 0 {
            return Ok(report);
        }
        let ns_per_frame = 1e9 / block.sample_rate_hz;
        for (i, frame) in block.samples.chunks_exact(nch).enumerate() {
            let produced = if self.decimation == 1 {
                for (slot, &c) in self.dec_out.iter_mut().zip(&self.opts.channels) {
                    *slot = f64::from(frame[c]);
                }
                true
            } else {
                let mut produced = false;
                for (k, &c) in self.opts.channels.iter().enumerate() {
                    if let Some(y) = self.decimators[k].process_one(f64::from(frame[c])) {
                        self.dec_out[k] = y;
                        produced = true;
                    }
                }
                produced
            };
            if !produced {
                continue;
            }
            for (v, lp) in self.dec_out.iter_mut().zip(&mut self.lowpass) {
                // Factor 1: every input produces an output.
                *v = lp.process_one(*v).unwrap_or(*v);
            }
            let wl = self.opts.window_len;
            for (k, &v) in self.dec_out.iter().enumerate() {
                self.buf[k * wl + self.filled] = v;
            }
            self.filled += 1;
            if self.filled == wl {
                #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                let t_end_ns = block
                    .t_first_ns
                    .saturating_add((i as f64 * ns_per_frame).round() as u64);
                on_window(WindowRef {
                    data: &self.buf,
                    window_len: wl,
                    index: self.windows,
                    t_end_ns,
                    decimation: self.decimation(),
                });
                self.windows += 1;
                report.windows += 1;
                let hop = self.opts.hop;
                for k in 0..self.opts.channels.len() {
                    self.buf.copy_within(k * wl + hop..(k + 1) * wl, k * wl);
                }
                self.filled = wl - hop;
            }
        }
        Ok(report)
    }

    /// The decimation factor for an input rate, or `None` when it cannot be used.
    fn factor_for(&self, rate: f64) -> Option<usize> {
        let p = self.opts.pipeline_rate_hz;
        if !(rate.is_finite() && rate > 0.0) {
            return None;
        }
        if (rate - p).abs() <= 1e-9 * p {
            return Some(1);
        }
        if !self.opts.resample_auto {
            return None;
        }
        let ratio = rate / p;
        let q = ratio.round();
        if (2.0..=64.0).contains(&q) && (ratio - q).abs() <= 1e-9 * ratio {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            Some(q as usize)
        } else {
            None
        }
    }

    fn set_decimation(&mut self, q: usize) {
        if q == self.decimation && (q == 1 || !self.decimators.is_empty()) {
            return;
        }
        self.decimation = q;
        self.decimators.clear();
        if q > 1 {
            // Plans are kept per factor: switching back and forth allocates once per factor.
            let plan = match self.plans.iter().find(|(f, _)| *f == q) {
                Some((_, p)) => p.clone(),
                None => {
                    let p = DecimatorPlan::new(q).expect("factor checked to be in 2..=64");
                    self.plans.push((q, p.clone()));
                    p
                }
            };
            for _ in 0..self.opts.channels.len() {
                self.decimators.push(Decimator::new(&plan));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn block(samples: &[f32], n_channels: usize, rate: f64, seq: u64) -> SampleBlockRef<'_> {
        SampleBlockRef {
            sensor: "s",
            n_channels,
            sample_rate_hz: rate,
            t_first_ns: seq * 1_000_000,
            sequence: seq,
            samples,
        }
    }

    fn opts(window_len: usize, hop: usize, channels: Vec<usize>) -> StreamOptions {
        StreamOptions {
            window_len,
            hop,
            pipeline_rate_hz: 1000.0,
            channels,
            resample_auto: true,
            lowpass_hz: None,
        }
    }

    #[test]
    fn windows_span_blocks_and_pick_channels() {
        let mut f = StreamFront::new(opts(3, 3, vec![1])).unwrap();
        let a = [0.0f32, 10.0, 1.0, 11.0];
        let b = [2.0f32, 12.0, 3.0, 13.0, 4.0, 14.0, 5.0, 15.0];
        let mut got = Vec::new();
        f.push(&block(&a, 2, 1000.0, 0), &mut |w| {
            got.push(w.channel(0).to_vec())
        })
        .unwrap();
        let r = f
            .push(&block(&b, 2, 1000.0, 1), &mut |w| {
                got.push(w.channel(0).to_vec())
            })
            .unwrap();
        assert_eq!(got, vec![vec![10.0, 11.0, 12.0], vec![13.0, 14.0, 15.0]]);
        assert_eq!(r.windows, 2);
        assert!(!r.reset);
    }

    #[test]
    fn gap_nan_and_rate_change_reset_without_splicing() {
        let mut f = StreamFront::new(opts(4, 4, vec![0])).unwrap();
        let mut got: Vec<Vec<f64>> = Vec::new();
        let mut sink = |w: WindowRef<'_>| got.push(w.channel(0).to_vec());
        f.push(&block(&[1.0, 2.0, 3.0], 1, 1000.0, 0), &mut sink)
            .unwrap();
        // Sequence 2 follows 0: a gap. The three old samples must not reach a window.
        let r = f
            .push(&block(&[4.0, 5.0, 6.0], 1, 1000.0, 2), &mut sink)
            .unwrap();
        assert!(r.gap && r.reset);
        let r = f
            .push(&block(&[7.0, f32::NAN, 8.0], 1, 1000.0, 3), &mut sink)
            .unwrap();
        assert_eq!(r.bad_samples, 1);
        let r = f
            .push(&block(&[9.0, 10.0, 11.0, 12.0], 1, 1000.0, 4), &mut sink)
            .unwrap();
        assert_eq!(r.windows, 1);
        let r = f.push(&block(&[1.0; 8], 1, 3000.0, 5), &mut sink).unwrap();
        assert!(r.rate_changed && r.reset);
        let err = f
            .push(&block(&[1.0; 8], 1, 1500.0, 6), &mut sink)
            .unwrap_err();
        assert!(matches!(err, BlockError::Rate { .. }), "{err}");

        assert_eq!(got, vec![vec![9.0, 10.0, 11.0, 12.0]]);
    }

    #[test]
    fn decimates_integer_multiples() {
        let mut f = StreamFront::new(opts(10, 10, vec![0])).unwrap();
        let x: Vec<f32> = vec![1.0; 400];
        let mut n = 0;
        let mut last = Vec::new();
        let r = f
            .push(&block(&x, 1, 4000.0, 0), &mut |w| {
                n += 1;
                assert_eq!(w.decimation, 4);
                last = w.channel(0).to_vec();
            })
            .unwrap();
        assert_eq!(r.windows, 10);
        assert_eq!(n, 10);
        // DC passes with unit gain once the filter has filled.
        assert!(last.iter().all(|v| (v - 1.0).abs() < 1e-9), "{last:?}");
        let mut off = StreamFront::new(StreamOptions {
            resample_auto: false,
            ..opts(10, 10, vec![0])
        })
        .unwrap();
        assert!(off.push(&block(&x, 1, 4000.0, 0), &mut |_| {}).is_err());
    }

    #[test]
    fn lowpass_removes_content_above_the_cutoff() {
        let o = StreamOptions {
            lowpass_hz: Some(200.0),
            ..opts(1000, 1000, vec![0])
        };
        let mut f = StreamFront::new(o).unwrap();
        // 50 Hz passes, 400 Hz goes.
        let x: Vec<f32> = (0..3000)
            .map(|i| {
                let t = i as f64 / 1000.0;
                ((2.0 * std::f64::consts::PI * 50.0 * t).sin()
                    + (2.0 * std::f64::consts::PI * 400.0 * t).sin()) as f32
            })
            .collect();
        let mut last = Vec::new();
        f.push(&block(&x, 1, 1000.0, 0), &mut |w| {
            last = w.channel(0).to_vec()
        })
        .unwrap();
        let peak = last.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(
            (peak - 1.0).abs() < 0.05,
            "peak {peak}: the 50 Hz tone should pass alone"
        );
    }

    #[test]
    fn bad_shapes_and_options() {
        let mut f = StreamFront::new(opts(4, 2, vec![0, 2])).unwrap();
        assert!(matches!(
            f.push(&block(&[1.0; 5], 2, 1000.0, 0), &mut |_| {}),
            Err(BlockError::Shape { .. })
        ));
        assert!(matches!(
            f.push(&block(&[1.0; 4], 2, 1000.0, 0), &mut |_| {}),
            Err(BlockError::MissingChannel { needed: 2, .. })
        ));
        assert!(StreamFront::new(opts(4, 5, vec![0])).is_err());
        assert!(StreamFront::new(opts(0, 0, vec![0])).is_err());
        assert!(StreamFront::new(opts(4, 2, vec![])).is_err());
        let lp = |hz| StreamOptions {
            lowpass_hz: Some(hz),
            ..opts(4, 2, vec![0])
        };
        assert!(matches!(
            StreamFront::new(lp(500.0)),
            Err(StreamOptionsError::Lowpass { .. })
        ));
        assert!(StreamFront::new(lp(400.0)).is_ok());
    }
}
