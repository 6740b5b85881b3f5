//! Fixed-length, fixed-hop windows over a stream of interleaved multi-channel frames, without allocation per
//! window.
//!
//! Frames arrive interleaved (`f0c0 f0c1 … f1c0 …`, the layout of the daemon's sample blocks) in pieces of any
//! size; each complete window is handed to a callback de-interleaved, channel-major (`channel(c)` is that
//! channel's `len` samples, oldest first). Windows start every `hop` frames (`hop > len` skips frames).
//!
//! ```
//! use robodiag_dsp::window::Windower;
//! let mut w = Windower::<f32>::new(2, 4, 2)?; // 2 channels, length 4, hop 2
//! let frames: Vec<f32> = (0..8).flat_map(|i| [i as f32, -(i as f32)]).collect(); // 8 frames
//! let mut starts = Vec::new();
//! w.push(&frames, |win| {
//!     assert_eq!(win.channel(1)[0], -(win.first_frame() as f32));
//!     starts.push(win.first_frame());
//! })?;
//! assert_eq!(starts, [0, 2, 4]);
//! # Ok::<(), robodiag_dsp::window::WindowError>(())
//! ```

use crate::real::Real;

/// Errors from the windower.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WindowError {
    /// Zero channels, length or hop.
    #[error(
        "window needs channels, length and hop of at least 1; got channels {channels}, length {len}, hop {hop}"
    )]
    Config {
        /// Channels.
        channels: usize,
        /// Window length.
        len: usize,
        /// Hop.
        hop: usize,
    },
    /// A push whose length is not a whole number of frames.
    #[error("pushed {samples} samples, not a multiple of {channels} channels")]
    PartialFrame {
        /// Samples pushed.
        samples: usize,
        /// Channels per frame.
        channels: usize,
    },
}

/// One complete window, borrowed for the duration of the callback.
#[derive(Debug, Clone, Copy)]
pub struct Window<'a, T> {
    data: &'a [T],
    len: usize,
    index: u64,
    first_frame: u64,
}

impl<'a, T> Window<'a, T> {
    /// Channel `c`'s samples (`len` of them, oldest first).
    ///
    /// # Panics
    ///
    /// If `c` is not a channel (a programming error).
    pub fn channel(&self, c: usize) -> &'a [T] {
        &self.data[c * self.len..(c + 1) * self.len]
    }
    /// All channels, channel-major.
    pub fn data(&self) -> &'a [T] {
        self.data
    }
    /// Number of channels.
    pub fn channels(&self) -> usize {
        self.data.len() / self.len
    }
    /// Window index since the start (or the last reset), from 0.
    pub fn index(&self) -> u64 {
        self.index
    }
    /// Stream index of the window's first frame.
    pub fn first_frame(&self) -> u64 {
        self.first_frame
    }
}

/// The windower: buffers at most one window (channel-major), allocated once.
#[derive(Debug, Clone)]
pub struct Windower<T> {
    channels: usize,
    len: usize,
    hop: usize,
    buf: Vec<T>,
    filled: usize,
    skip: usize,
    frames_seen: u64,
    windows: u64,
}

impl<T: Real> Windower<T> {
    /// A windower for `channels` interleaved channels, windows of `len` frames every `hop` frames.
    ///
    /// # Errors
    ///
    /// [`WindowError::Config`] when any of them is 0.
    pub fn new(channels: usize, len: usize, hop: usize) -> Result<Self, WindowError> {
        if channels == 0 || len == 0 || hop == 0 {
            return Err(WindowError::Config { channels, len, hop });
        }
        Ok(Self {
            channels,
            len,
            hop,
            buf: vec![T::ZERO; channels * len],
            filled: 0,
            skip: 0,
            frames_seen: 0,
            windows: 0,
        })
    }

    /// Forgets buffered frames and restarts counting (e.g. after a gap in the stream).
    pub fn reset(&mut self) {
        self.filled = 0;
        self.skip = 0;
        self.frames_seen = 0;
        self.windows = 0;
    }

    /// Frames buffered towards the next window.
    pub fn buffered(&self) -> usize {
        self.filled
    }

    /// Feeds interleaved frames; calls `emit` for every window completed. Returns the number of windows emitted.
    /// Does not allocate.
    ///
    /// # Errors
    ///
    /// [`WindowError::PartialFrame`] when `interleaved.len()` is not a multiple of the channel count (nothing is
    /// consumed then).
    pub fn push<F: FnMut(Window<'_, T>)>(
        &mut self,
        interleaved: &[T],
        mut emit: F,
    ) -> Result<usize, WindowError> {
        if !interleaved.len().is_multiple_of(self.channels) {
            return Err(WindowError::PartialFrame {
                samples: interleaved.len(),
                channels: self.channels,
            });
        }
        let ch = self.channels;
        let mut frames = interleaved.chunks_exact(ch);
        let mut emitted = 0;
        loop {
            if self.skip > 0 {
                let k = self.skip.min(frames.len());
                if k == 0 {
                    break;
                }
                for _ in 0..k {
                    frames.next();
                }
                self.skip -= k;
                self.frames_seen += k as u64;
                continue;
            }
            let want = self.len - self.filled;
            let k = want.min(frames.len());
            if k == 0 && want > 0 {
                break;
            }
            for (t, frame) in frames.by_ref().take(k).enumerate() {
                for (c, &v) in frame.iter().enumerate() {
                    self.buf[c * self.len + self.filled + t] = v;
                }
            }
            self.filled += k;
            self.frames_seen += k as u64;
            if self.filled == self.len {
                emit(Window {
                    data: &self.buf,
                    len: self.len,
                    index: self.windows,
                    first_frame: self.frames_seen - self.len as u64,
                });
                self.windows += 1;
                emitted += 1;
                if self.hop >= self.len {
                    self.filled = 0;
                    self.skip = self.hop - self.len;
                } else {
                    for c in 0..ch {
                        let row = &mut self.buf[c * self.len..(c + 1) * self.len];
                        row.copy_within(self.hop.., 0);
                    }
                    self.filled = self.len - self.hop;
                }
            }
        }
        Ok(emitted)
    }
}
