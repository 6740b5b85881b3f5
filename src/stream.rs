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
//! let block = SampleBlockRef { sensor: "s", n_channels: 1, sample_rate_hz: 1000.0, t_first_ns: 0, sequence: 0, channel_names: "", samples: &samples };
//! let mut windows = Vec::new();
//! front.push(&block, &mut |w| windows.push(w.channel(0).to_vec())).unwrap();
//! assert_eq!(windows, vec![vec![1.0, 2.0, 3.0, 4.0], vec![3.0, 4.0, 5.0, 6.0]]);
//! ```

use robodiag_dsp::real::all_finite;
use robodiag_dsp::resample::{Decimator, DecimatorPlan, Resampler, ResamplerPlan};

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
    /// The channels' names joined with commas (`"x,y,z"`), empty when the publisher names none
    /// ([`crate::channels`] matches them to the pipeline's).
    pub channel_names: &'a str,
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
    /// Convert other rates to the pipeline's: an integer multiple by the decimating FIR, any other rate
    /// by the polyphase resampler ([`robodiag_dsp::resample::ResamplerPlan`]); `false`: refuse them.
    pub resample_auto: bool,
    /// Low-pass every pipeline channel at this frequency (after any decimation), with a
    /// [`LOWPASS_TAPS`]-tap Hamming FIR; `None`: no filter.
    pub lowpass_hz: Option<f64>,
}

/// Taps of the conditioning low-pass filter.
pub const LOWPASS_TAPS: usize = 101;

/// Input frames conditioned per pass (blocks longer than this are taken in passes).
const CHUNK: usize = 512;

/// Relative tolerance within which two rates are the same rate (100 ppm): a rate estimated from a
/// clock with drift or integer-ns stamps, and a pipeline rate it matches, are not a rate change and need
/// no resampling; a 100 ppm error moves a 3 kHz line by 0.3 Hz, far below a spectral bin.
pub const SAME_RATE_TOLERANCE: f64 = 1e-4;

/// Resampler plans kept per stream (one per input rate seen); a stream that keeps changing between
/// more rates plans again.
const MAX_RESAMPLER_PLANS: usize = 4;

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
    /// The rate is not the pipeline's and resampling is off, the rate is below the pipeline's (the
    /// sensor lacks the upper band the models were trained on: resampling up would fake it), or no
    /// resampler can be planned for it.
    #[error(
        "sensor {sensor}: sample rate {rate_hz} Hz does not fit the pipeline's {pipeline_hz} Hz (a rate below the pipeline's lacks the band its models were trained on: train at this rate, e.g. with sample_rate_hz = \"auto\"; a higher rate is resampled unless resampling is off)"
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
    /// Decimation factor in effect (1 = none; also 1 when the resampler converts the rate).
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
    /// The resampler per pipeline channel when the rate is neither the pipeline's nor a multiple.
    resamplers: Vec<Resampler>,
    resampler_plans: Vec<(u64, ResamplerPlan)>,
    /// Input frames fed to the resamplers since they were reset, and the time of the first.
    resampled_in: u64,
    resample_t0_ns: u64,
    /// Per-channel stride of `raw` and `work`: `CHUNK`, or the resampler's most outputs per chunk.
    stride: usize,
    /// De-interleaved input of one chunk, `channels × stride`.
    raw: Vec<f64>,
    /// The other conditioning buffer, `channels × stride`.
    work: Vec<f64>,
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
            resamplers: Vec::with_capacity(n),
            resampler_plans: Vec::new(),
            resampled_in: 0,
            resample_t0_ns: 0,
            stride: CHUNK,
            raw: vec![0.0; n * CHUNK],
            work: vec![0.0; n * CHUNK],
            opts,
        })
    }

    /// The options.
    pub fn options(&self) -> &StreamOptions {
        &self.opts
    }

    /// Feeds pipeline channel `k` from block channel `channels[k]` from now on; when that changes the
    /// mapping, the stream is reset (a window never mixes two channel layouts). Returns whether it
    /// changed. Allocates nothing.
    ///
    /// # Panics
    ///
    /// If `channels` does not have one entry per pipeline channel (a caller bug).
    pub fn set_channels(&mut self, channels: &[usize]) -> bool {
        assert_eq!(
            channels.len(),
            self.opts.channels.len(),
            "one block channel per pipeline channel"
        );
        if self.opts.channels == channels {
            return false;
        }
        self.opts.channels.copy_from_slice(channels);
        self.reset();
        true
    }

    /// The decimation factor in effect (1 = none).
    pub fn decimation(&self) -> u32 {
        u32::try_from(self.decimation).unwrap_or(u32::MAX)
    }

    /// Whether the polyphase resampler converts the current rate (neither the pipeline's nor a
    /// multiple of it).
    pub fn resampling(&self) -> bool {
        !self.resamplers.is_empty()
    }

    /// Discards the partial window and the filter state; the next window is index 0.
    pub fn reset(&mut self) {
        self.filled = 0;
        self.windows = 0;
        self.decimators.iter_mut().for_each(Decimator::reset);
        self.resamplers.iter_mut().for_each(Resampler::reset);
        self.resampled_in = 0;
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
        // Rate: within SAME_RATE_TOLERANCE of the current one it is the same stream.
        let same_rate = self
            .rate_hz
            .is_some_and(|r| (block.sample_rate_hz - r).abs() <= SAME_RATE_TOLERANCE * r);
        if !same_rate {
            if self.rate_hz.is_some() {
                report.rate_changed = true;
            }
            self.rate_hz = None;
            match self.conversion_for(block.sample_rate_hz) {
                Some(conversion) if self.set_conversion(conversion) => {
                    self.rate_hz = Some(block.sample_rate_hz);
                }
                _ => {
                    self.reset();
                    return Err(BlockError::Rate {
                        sensor: block.sensor.to_owned(),
                        rate_hz: block.sample_rate_hz,
                        pipeline_hz: self.opts.pipeline_rate_hz,
                    });
                }
            }
        }
        // Samples: a vectorized check of the whole block first (the usual case: all finite), the count in the
        // channels the pipeline reads only when some sample is not.
        let bad = if all_finite(block.samples) {
            0
        } else {
            block
                .samples
                .chunks_exact(nch)
                .map(|frame| {
                    self.opts
                        .channels
                        .iter()
                        .filter(|&&c| !frame[c].is_finite())
                        .count()
                })
                .sum::<usize>()
        };
        report.bad_samples = bad;
        if report.gap || report.rate_changed || bad > 0 {
            report.reset = true;
            self.reset();
        }
        if bad > 0 {
            return Ok(report);
        }
        // Times follow the rate the stream was set up for (a block within tolerance keeps it).
        let stream_rate = self.rate_hz.unwrap_or(block.sample_rate_hz);
        let ns_per_frame = 1e9 / stream_rate;
        let q = self.decimation;
        let resampling = !self.resamplers.is_empty();
        if resampling && self.resampled_in == 0 {
            self.resample_t0_ns = block.t_first_ns;
        }
        let stride = self.stride;
        let wl = self.opts.window_len;
        let hop = self.opts.hop;
        let nc = self.opts.channels.len();
        // Chunk by chunk: de-interleave each pipeline channel into `raw`, decimate into `work`, low-pass
        // into the other buffer, then copy runs of conditioned samples into the window buffer.
        for (ci, frames) in block.samples.chunks(nch * CHUNK).enumerate() {
            let len = frames.len() / nch;
            let first_frame = ci * CHUNK;
            for (k, &c) in self.opts.channels.iter().enumerate() {
                let dst = &mut self.raw[k * stride..k * stride + len];
                for (d, frame) in dst.iter_mut().zip(frames.chunks_exact(nch)) {
                    *d = f64::from(frame[c]);
                }
            }
            // Output j of this chunk belongs to input frame `first_frame + phase + j · q` (decimation),
            // or to the resampler's input position of its output index (resampling).
            let first_out = self
                .resamplers
                .first()
                .map_or(0, Resampler::next_output_index);
            let (phase, m, mut in_raw) = if resampling {
                let mut m = 0;
                for (k, r) in self.resamplers.iter_mut().enumerate() {
                    m = r.process(
                        &self.raw[k * stride..k * stride + len],
                        &mut self.work[k * stride..(k + 1) * stride],
                    );
                }
                self.resampled_in += len as u64;
                (0, m, false)
            } else if q == 1 {
                (0, len, true)
            } else {
                let phase = self.decimators[0].phase();
                let mut m = 0;
                for (k, d) in self.decimators.iter_mut().enumerate() {
                    m = d.process(
                        &self.raw[k * stride..k * stride + len],
                        &mut self.work[k * stride..(k + 1) * stride],
                    );
                }
                (phase, m, false)
            };
            if !self.lowpass.is_empty() {
                let (src, dst) = if in_raw {
                    (&self.raw, &mut self.work)
                } else {
                    (&self.work, &mut self.raw)
                };
                for (k, lp) in self.lowpass.iter_mut().enumerate() {
                    let got = lp.process(
                        &src[k * stride..k * stride + m],
                        &mut dst[k * stride..(k + 1) * stride],
                    );
                    debug_assert_eq!(got, m);
                }
                in_raw = !in_raw;
            }
            let fin = if in_raw { &self.raw } else { &self.work };
            let mut j = 0;
            while j < m {
                let take = (m - j).min(wl - self.filled);
                for k in 0..nc {
                    self.buf[k * wl + self.filled..k * wl + self.filled + take]
                        .copy_from_slice(&fin[k * stride + j..k * stride + j + take]);
                }
                self.filled += take;
                j += take;
                if self.filled == wl {
                    #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
                    let t_end_ns = if resampling {
                        let at = self.resamplers[0]
                            .plan()
                            .input_position(first_out + (j - 1) as u64)
                            .max(0.0);
                        self.resample_t0_ns
                            .saturating_add((at * ns_per_frame).round() as u64)
                    } else {
                        let i = first_frame + phase + (j - 1) * q;
                        block
                            .t_first_ns
                            .saturating_add((i as f64 * ns_per_frame).round() as u64)
                    };
                    on_window(WindowRef {
                        data: &self.buf,
                        window_len: wl,
                        index: self.windows,
                        t_end_ns,
                        decimation: self.decimation(),
                    });
                    self.windows += 1;
                    report.windows += 1;
                    for k in 0..nc {
                        self.buf.copy_within(k * wl + hop..(k + 1) * wl, k * wl);
                    }
                    self.filled = wl - hop;
                }
            }
        }
        Ok(report)
    }

    /// How an input rate becomes the pipeline's, or `None` when it cannot.
    fn conversion_for(&self, rate: f64) -> Option<Conversion> {
        let p = self.opts.pipeline_rate_hz;
        if !(rate.is_finite() && rate > 0.0) {
            return None;
        }
        if (rate - p).abs() <= SAME_RATE_TOLERANCE * p {
            return Some(Conversion::Decimate(1));
        }
        if !self.opts.resample_auto || rate < p {
            return None;
        }
        let ratio = rate / p;
        let q = ratio.round();
        if (2.0..=64.0).contains(&q) && (ratio - q).abs() <= SAME_RATE_TOLERANCE * ratio {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            return Some(Conversion::Decimate(q as usize));
        }
        Some(Conversion::Resample(rate))
    }

    /// Sets the stream up for `conversion`; `false` when no resampler can be planned for the rate.
    fn set_conversion(&mut self, conversion: Conversion) -> bool {
        match conversion {
            Conversion::Decimate(q) => {
                self.resamplers.clear();
                self.set_stride(CHUNK);
                self.set_decimation(q);
                true
            }
            Conversion::Resample(rate) => {
                self.decimation = 1;
                self.decimators.clear();
                let key = rate.to_bits();
                let plan = match self.resampler_plans.iter().find(|(k, _)| *k == key) {
                    Some((_, p)) => p.clone(),
                    None => match ResamplerPlan::new(rate, self.opts.pipeline_rate_hz) {
                        Ok(p) => {
                            if self.resampler_plans.len() >= MAX_RESAMPLER_PLANS {
                                self.resampler_plans.remove(0);
                            }
                            self.resampler_plans.push((key, p.clone()));
                            p
                        }
                        Err(_) => {
                            self.resamplers.clear();
                            return false;
                        }
                    },
                };
                self.set_stride(Resampler::max_output_len(&plan, CHUNK).max(CHUNK));
                self.resamplers.clear();
                for _ in 0..self.opts.channels.len() {
                    self.resamplers.push(Resampler::new(&plan));
                }
                self.resampled_in = 0;
                true
            }
        }
    }

    /// Resizes the conditioning buffers to `stride` per channel (only when a rate change needs it).
    fn set_stride(&mut self, stride: usize) {
        if stride != self.stride {
            self.stride = stride;
            let n = self.opts.channels.len();
            self.raw.resize(n * stride, 0.0);
            self.work.resize(n * stride, 0.0);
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

/// How a stream's rate becomes the pipeline's.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Conversion {
    /// Keep every `q`-th sample after the anti-aliasing FIR (`q = 1`: the rate is the pipeline's).
    Decimate(usize),
    /// The polyphase resampler from this rate.
    Resample(f64),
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
            channel_names: "",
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
            .push(&block(&[1.0; 8], 1, f64::NAN, 6), &mut sink)
            .unwrap_err();
        assert!(matches!(err, BlockError::Rate { .. }), "{err}");

        assert_eq!(got, vec![vec![9.0, 10.0, 11.0, 12.0]]);
    }

    #[test]
    fn only_the_channels_read_count_as_bad() {
        // Channel 1 is read; NaN and infinities in channel 0 do not matter, those in channel 1 drop the block.
        let mut f = StreamFront::new(opts(2, 2, vec![1])).unwrap();
        let mut got: Vec<Vec<f64>> = Vec::new();
        let mut sink = |w: WindowRef<'_>| got.push(w.channel(0).to_vec());
        let r = f
            .push(
                &block(&[f32::NAN, 1.0, f32::INFINITY, 2.0], 2, 1000.0, 0),
                &mut sink,
            )
            .unwrap();
        assert_eq!((r.bad_samples, r.windows), (0, 1));
        let r = f
            .push(
                &block(&[0.0, f32::NEG_INFINITY, 0.0, f32::NAN], 2, 1000.0, 1),
                &mut sink,
            )
            .unwrap();
        assert_eq!((r.bad_samples, r.windows), (2, 0));
        assert_eq!(got, vec![vec![1.0, 2.0]]);
        assert!(all_finite(&[0.0f32; 1000]));
        let mut x = [1.0f32; 1000];
        x[777] = f32::INFINITY;
        assert!(!all_finite(&x));
    }

    #[test]
    fn any_block_size_gives_the_windows_of_the_whole_signal() {
        // 2 channels at 4 kHz into a 1 kHz pipeline with a low-pass: decimate, filter, window.
        let mut o = opts(64, 24, vec![1, 0]);
        o.lowpass_hz = Some(300.0);
        let frames = 3000;
        let x: Vec<f32> = (0..2 * frames)
            .map(|i| (((i * 7919) % 1013) as f32 / 500.0 - 1.0) + (i as f32 * 0.01).sin())
            .collect();
        // Reference: the whole signal through the filters, then the windows and their end frames.
        let dplan = DecimatorPlan::new(4).unwrap();
        let lplan = DecimatorPlan::lowpass(300.0 / 500.0, LOWPASS_TAPS).unwrap();
        let mut want: Vec<(Vec<f64>, u64)> = Vec::new();
        let mut chans = Vec::new();
        for &c in &[1usize, 0] {
            let xc: Vec<f64> = (0..frames).map(|f| f64::from(x[f * 2 + c])).collect();
            let mut d = vec![0.0; frames];
            let m = Decimator::new(&dplan).process(&xc, &mut d);
            let mut y = vec![0.0; m];
            Decimator::new(&lplan).process(&d[..m], &mut y);
            chans.push(y);
        }
        let mut k = 0;
        while k * 24 + 64 <= chans[0].len() {
            let mut w = chans[0][k * 24..k * 24 + 64].to_vec();
            w.extend_from_slice(&chans[1][k * 24..k * 24 + 64]);
            // Output j comes from input frame 4 j; frames are 250 µs apart.
            want.push((w, ((k * 24 + 63) * 4 * 250_000) as u64));
            k += 1;
        }
        assert!(want.len() > 20);
        for block_frames in [1, 3, 100, 511, 512, 513, 1700, 3000] {
            let mut f = StreamFront::new(o.clone()).unwrap();
            let mut got: Vec<(Vec<f64>, u64)> = Vec::new();
            for (seq, b) in x.chunks(2 * block_frames).enumerate() {
                let mut blk = block(b, 2, 4000.0, seq as u64);
                blk.t_first_ns = (seq * block_frames * 250_000) as u64;
                f.push(&blk, &mut |w| {
                    let mut v = w.channel(0).to_vec();
                    v.extend_from_slice(w.channel(1));
                    got.push((v, w.t_end_ns));
                })
                .unwrap();
            }
            assert_eq!(got.len(), want.len(), "blocks of {block_frames}");
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.1, w.1, "blocks of {block_frames}, window {i}: end time");
                assert!(
                    g.0.iter()
                        .zip(&w.0)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "blocks of {block_frames}, window {i}: samples differ"
                );
            }
        }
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

    #[test]
    fn rates_within_the_tolerance_are_the_pipeline_rate_and_no_change() {
        // A 12 kHz sensor whose rate is estimated from integer-ns stamps, block by block.
        let mut o = opts(100, 100, vec![0]);
        o.pipeline_rate_hz = 12_000.0;
        let mut f = StreamFront::new(o).unwrap();
        let x: Vec<f32> = (0..250).map(|i| (i as f32 * 0.1).sin()).collect();
        let mut windows = 0;
        for (seq, rate) in [12_000.048, 12_000.05, 11_999.99, 12_000.0]
            .into_iter()
            .enumerate()
        {
            let r = f
                .push(&block(&x, 1, rate, seq as u64), &mut |w| {
                    windows += 1;
                    assert_eq!(w.decimation, 1);
                })
                .unwrap();
            assert!(!r.rate_changed && !r.reset, "rate {rate}");
            assert!(!f.resampling());
        }
        assert_eq!(windows, 10);
        // 1 % off is a real change, and is resampled.
        let r = f.push(&block(&x, 1, 12_120.0, 4), &mut |_| {}).unwrap();
        assert!(r.rate_changed && f.resampling());
    }

    #[test]
    fn other_rates_are_resampled_as_the_whole_signal_would_be() {
        // 51.2 kHz into a 12 kHz pipeline, two channels swapped: the windows are the whole signal through
        // the resampler, cut as the pipeline cuts them, whatever the block sizes.
        let (fin, fout) = (51_200.0, 12_000.0);
        let mut o = opts(256, 100, vec![1, 0]);
        o.pipeline_rate_hz = fout;
        let frames = 20_000;
        let x: Vec<f32> = (0..2 * frames)
            .map(|i| (i as f32 * 0.013).sin() + ((i * 31) % 17) as f32 / 17.0)
            .collect();
        let plan = ResamplerPlan::new(fin, fout).unwrap();
        let mut chans = Vec::new();
        for &c in &[1usize, 0] {
            let xc: Vec<f64> = (0..frames).map(|f| f64::from(x[f * 2 + c])).collect();
            let mut y = vec![0.0; Resampler::max_output_len(&plan, frames)];
            let m = Resampler::new(&plan).process(&xc, &mut y);
            y.truncate(m);
            chans.push(y);
        }
        let ns_per_in = 1e9 / fin;
        let mut want: Vec<(Vec<f64>, u64)> = Vec::new();
        let mut k = 0;
        while k * 100 + 256 <= chans[0].len() {
            let mut w = chans[0][k * 100..k * 100 + 256].to_vec();
            w.extend_from_slice(&chans[1][k * 100..k * 100 + 256]);
            let at = plan.input_position((k * 100 + 255) as u64).max(0.0);
            want.push((w, (at * ns_per_in).round() as u64));
            k += 1;
        }
        assert!(want.len() > 40);
        for block_frames in [1, 7, 256, 511, 512, 513, 4096] {
            let mut f = StreamFront::new(o.clone()).unwrap();
            let mut got: Vec<(Vec<f64>, u64)> = Vec::new();
            for (seq, b) in x.chunks(2 * block_frames).enumerate() {
                let mut blk = block(b, 2, fin, seq as u64);
                blk.t_first_ns = (seq as f64 * block_frames as f64 * ns_per_in).round() as u64;
                f.push(&blk, &mut |w| {
                    let mut v = w.channel(0).to_vec();
                    v.extend_from_slice(w.channel(1));
                    got.push((v, w.t_end_ns));
                })
                .unwrap();
            }
            assert!(f.resampling());
            assert_eq!(got.len(), want.len(), "blocks of {block_frames}");
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(g.1, w.1, "blocks of {block_frames}, window {i}: end time");
                assert!(
                    g.0.iter()
                        .zip(&w.0)
                        .all(|(a, b)| a.to_bits() == b.to_bits()),
                    "blocks of {block_frames}, window {i}: samples differ"
                );
            }
        }
    }
}
