//! The sample-publishing path a sensor stand-in uses: one [`SamplePublisher`] over the iceoryx2
//! sample service, shared by `robodiag publish` (recorded logs) and `robodiag-bridge` (ROS 2 topics),
//! so both fill blocks, watch for dead subscribers and count what may not have arrived the same way.
//!
//! A publisher waits for room in a full subscriber buffer ([`OnFull::Wait`], 2 s a block) before
//! counting a block undelivered; every [`PEER_CHECK`] it removes dead subscribers (a daemon killed
//! with SIGKILL stays connected until then) and counts the blocks sent since the previous check as
//! possibly lost to it.

use std::time::{Duration, Instant};

use crate::daemon::{ServiceNames, wall_ns};
use crate::transport::shm::{ShmPublisher, ShmTransport};
use crate::transport::{OnFull, Publisher as _, Transport as _, TransportError};
use crate::wire::{self, WireBlockError};

/// How often the publisher looks for dead subscribers.
pub const PEER_CHECK: Duration = Duration::from_millis(500);
/// How long a block waits for room in a full subscriber buffer.
pub const FULL_WAIT: Duration = Duration::from_secs(2);

/// One block to send: interleaved frames of one sensor.
#[derive(Debug, Clone, Copy)]
pub struct BlockOut<'a> {
    /// The sensor's name.
    pub sensor: &'a str,
    /// Channels per frame.
    pub n_channels: usize,
    /// Channel names (empty: unnamed).
    pub names: &'a [String],
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Per-sensor block sequence (a jump is a gap).
    pub sequence: u64,
    /// Time of the first frame, ns.
    pub t_first_ns: u64,
    /// [`wire::SampleBlock::flags`].
    pub flags: u32,
    /// The publisher's id of the sensor.
    pub sensor_id: u32,
    /// `frames × n_channels` samples.
    pub samples: &'a [f32],
}

/// Why a block was not sent.
#[derive(Debug, thiserror::Error)]
pub enum PublishError {
    /// The block does not fit the wire type.
    #[error("sensor {sensor:?}: {source}")]
    Block {
        /// The sensor.
        sensor: String,
        /// The wire type's complaint.
        #[source]
        source: WireBlockError,
    },
    /// The transport failed.
    #[error(transparent)]
    Transport(#[from] TransportError),
}

/// What a [`SamplePublisher`] sent, and what may not have arrived.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PublishReport {
    /// Blocks sent.
    pub sent: u64,
    /// Frames sent.
    pub frames: u64,
    /// Blocks that reached no subscriber (no daemon running).
    pub unreached: u64,
    /// Blocks sent to a subscriber found dead afterwards.
    pub maybe_lost: u64,
    /// Deliveries skipped because a subscriber's buffer stayed full for [`FULL_WAIT`].
    pub undelivered: u64,
}

/// A publisher of [`wire::SampleBlock`]s on the daemon's sample service (see the module docs).
pub struct SamplePublisher {
    service: String,
    publisher: ShmPublisher<wire::SampleBlock>,
    report: PublishReport,
    sent_since_check: u64,
    next_check: Instant,
}

impl std::fmt::Debug for SamplePublisher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SamplePublisher")
            .field("service", &self.service)
            .field("report", &self.report)
            .finish_non_exhaustive()
    }
}

impl SamplePublisher {
    /// Opens the sample service: `service`, else `<prefix>robodiag/samples`; `node` names the
    /// iceoryx2 node.
    ///
    /// # Errors
    ///
    /// [`TransportError`] when the service cannot be opened.
    pub fn open(
        node: &str,
        prefix: Option<&str>,
        service: Option<&str>,
    ) -> Result<Self, TransportError> {
        let service = match service {
            Some(s) => s.to_owned(),
            None => ServiceNames::with_prefix(prefix.unwrap_or("")).samples,
        };
        let transport = ShmTransport::new(node);
        let publisher =
            transport.publisher::<wire::SampleBlock>(&service, OnFull::Wait(FULL_WAIT))?;
        Ok(Self {
            service,
            publisher,
            report: PublishReport::default(),
            sent_since_check: 0,
            next_check: Instant::now() + PEER_CHECK,
        })
    }

    /// The service name.
    pub fn service(&self) -> &str {
        &self.service
    }

    /// Subscribers connected now.
    pub fn subscribers(&self) -> usize {
        self.publisher.subscribers()
    }

    /// Waits up to `timeout` for a subscriber; whether one is there.
    pub fn wait_for_subscriber(&self, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout.min(Duration::from_secs(3600));
        while self.publisher.subscribers() == 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        self.publisher.subscribers() > 0
    }

    fn check_peers(&mut self) {
        let m = self.publisher.maintain();
        if m.cleaned > 0 {
            self.report.maybe_lost += self.sent_since_check;
            tracing::warn!(
                "{} dead subscriber(s) cleaned up: up to {} block(s) sent since the last check may be lost",
                m.cleaned,
                self.sent_since_check
            );
        }
        self.sent_since_check = 0;
        self.next_check = Instant::now() + PEER_CHECK;
    }

    /// Sends one block; returns the subscribers it reached.
    ///
    /// # Errors
    ///
    /// [`PublishError::Block`] for a block the wire type cannot hold (nothing is sent),
    /// [`PublishError::Transport`].
    pub fn send(&mut self, b: &BlockOut<'_>) -> Result<usize, PublishError> {
        if Instant::now() >= self.next_check {
            self.check_peers();
        }
        let n_frames = b.samples.len() / b.n_channels.max(1);
        let mut err = None;
        let reached = self.publisher.publish(&mut |w: &mut wire::SampleBlock| {
            let r = (|| {
                w.set_header(b.sensor, b.n_channels, b.rate_hz, b.sequence, b.t_first_ns)?;
                if !b.names.is_empty() {
                    w.set_channel_names(b.names)?;
                }
                w.samples_mut(n_frames)?
                    .copy_from_slice(&b.samples[..n_frames * b.n_channels]);
                Ok(())
            })();
            if let Err(e) = r {
                // Sent anyway (a loan cannot be taken back): as an empty block the daemon refuses.
                w.n_frames = 0;
                err = Some(e);
            }
            w.flags = b.flags;
            w.sensor_id = b.sensor_id;
            w.t_sent_ns = wall_ns();
        })?;
        if let Some(source) = err {
            return Err(PublishError::Block {
                sensor: b.sensor.to_owned(),
                source,
            });
        }
        if reached == 0 {
            self.report.unreached += 1;
        }
        self.sent_since_check += 1;
        self.report.sent += 1;
        self.report.frames += n_frames as u64;
        Ok(reached)
    }

    /// Checks for dead subscribers one last time and reports.
    pub fn finish(&mut self) -> PublishReport {
        self.check_peers();
        self.report.undelivered = self.publisher.undelivered();
        self.report
    }

    /// The counts so far.
    pub fn report(&self) -> PublishReport {
        PublishReport {
            undelivered: self.publisher.undelivered(),
            ..self.report
        }
    }
}
