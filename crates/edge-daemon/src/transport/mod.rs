//! How samples, verdicts and health move between processes: one trait, two backends.
//!
//! - [`Transport`] opens [`Publisher`]s and [`Subscriber`]s of the [`crate::wire`] types on named
//!   services. A subscriber sleeps in [`Subscriber::wait`] until a publisher notifies it (no busy polling),
//!   then [`Subscriber::receive`]s everything that is there.
//! - [`shm::ShmTransport`] is iceoryx2 shared memory between processes: every service is a
//!   publish-subscribe service plus an event service (`<name>/event`) whose notifications wake the
//!   subscribers. Every endpoint is opened through one helper with one set of QoS values per type
//!   ([`WireType::QOS`]), so both sides always agree.
//! - [`inproc::InProcTransport`] is the same contract inside one process (mutex + condvar queues), for
//!   tests and for running the daemon's threads without shared memory.
//!
//! The contract both obey (checked by the generic tests in `tests/transport_*.rs`):
//! - a sample published while a subscriber exists and has room is received exactly once, in order;
//! - a subscriber's buffer holds [`Qos::buffer`] samples; when it is full the publisher either discards
//!   for that subscriber and counts it ([`OnFull::Discard`], [`Publisher::undelivered`]) or waits up to a
//!   bound for room ([`OnFull::Wait`]) — never silently;
//! - [`Subscriber::wait`] returns when notified, when [`Transport::wake`] is called on its service, or
//!   after the timeout; it reports publishers that went away.
//!
//! ```
//! use std::time::Duration;
//! use robodiag_edge_daemon::transport::{inproc::InProcTransport, OnFull, Publisher, Subscriber, Transport};
//! use robodiag_edge_daemon::wire::Health;
//!
//! let t = InProcTransport::new();
//! let mut sub = t.subscriber::<Health>("robodiag/health").unwrap();
//! let mut publ = t.publisher::<Health>("robodiag/health", OnFull::Discard).unwrap();
//! publ.publish(&mut |h: &mut Health| h.sequence = 7).unwrap();
//! sub.wait(Duration::from_secs(1)).unwrap();
//! let mut got = 0;
//! while sub.receive(&mut |h: &Health| got = h.sequence).unwrap() {}
//! assert_eq!(got, 7);
//! ```

pub mod inproc;
pub mod shm;

use std::fmt::Debug;
use std::time::Duration;

use iceoryx2::prelude::ZeroCopySend;

use crate::wire;

/// Quality of service of one wire type's services.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    /// Samples a subscriber's buffer holds.
    pub buffer: usize,
    /// Most publishers.
    pub max_publishers: usize,
    /// Most subscribers.
    pub max_subscribers: usize,
}

/// A type that travels over a [`Transport`].
pub trait WireType: Copy + Debug + Default + ZeroCopySend + Send + 'static {
    /// Its services' QoS.
    const QOS: Qos;
}

impl WireType for wire::SampleBlock {
    /// 64 blocks per subscriber (the daemon drains them into its ring at once); up to 64 sensor
    /// processes publish, the daemon and a monitor or two subscribe.
    const QOS: Qos = Qos {
        buffer: 64,
        max_publishers: 64,
        max_subscribers: 4,
    };
}

impl WireType for wire::WireVerdict {
    const QOS: Qos = Qos {
        buffer: 256,
        max_publishers: 2,
        max_subscribers: 8,
    };
}

impl WireType for wire::Health {
    const QOS: Qos = Qos {
        buffer: 16,
        max_publishers: 2,
        max_subscribers: 8,
    };
}

/// What a publisher does when a subscriber's buffer is full.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnFull {
    /// Skip that subscriber and count it in [`Publisher::undelivered`] (the daemon: a stalled listener
    /// never stalls the engine).
    Discard,
    /// Wait for room up to this long, then discard and count (a replaying sensor: backpressure).
    Wait(Duration),
}

/// What went wrong in a transport.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A service or node name the backend refuses.
    #[error("invalid service or node name {name:?}")]
    Name {
        /// The name.
        name: String,
    },
    /// Opening or creating a service, node or port failed.
    #[error("cannot open {what} {name:?}: {detail}")]
    Open {
        /// `service`, `publisher`, `subscriber`, `node`, …
        what: &'static str,
        /// Its name.
        name: String,
        /// The backend's error, as it describes it.
        detail: String,
    },
    /// The runtime directory is unusable (another user's, writable by others, not a directory).
    #[error(transparent)]
    RuntimeDir(#[from] crate::runtime::RuntimeDirError),
    /// iceoryx2 refuses the runtime directory as its root path.
    #[error("the runtime directory {} cannot be iceoryx2's root path: {detail}", path.display())]
    Config {
        /// The directory.
        path: std::path::PathBuf,
        /// Why.
        detail: String,
    },
    /// Sending or receiving failed.
    #[error("{op} on {name:?} failed: {detail}")]
    Io {
        /// `send`, `receive`, `wait`, `notify`.
        op: &'static str,
        /// Service name.
        name: String,
        /// The backend's error.
        detail: String,
    },
}

/// What woke a [`Subscriber::wait`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WakeReport {
    /// Notifications received (0: timed out).
    pub notifications: u64,
    /// Publishers that left cleanly since the last wait.
    pub publishers_left: u64,
    /// Publishers that died (process gone) since the last wait.
    pub publishers_died: u64,
    /// [`Transport::wake`] was called.
    pub woken: bool,
}

/// What [`Subscriber::maintain`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MaintenanceReport {
    /// Dead peers whose resources were removed.
    pub cleaned: u64,
    /// Dead peers that could not be cleaned (permissions, or in cleanup elsewhere).
    pub failed: u64,
}

/// Sends one wire type on one service, notifying its subscribers after every sample.
pub trait Publisher<T: WireType> {
    /// Loans a sample, lets `fill` write it in place (it starts as `T::default()` or as the previous
    /// contents — fill every field you need), sends it and notifies. Returns the subscribers reached.
    ///
    /// # Errors
    ///
    /// [`TransportError::Io`] when the backend fails.
    fn publish(&mut self, fill: &mut dyn FnMut(&mut T)) -> Result<usize, TransportError>;

    /// Deliveries skipped because a subscriber's buffer was full, since this publisher was made.
    fn undelivered(&self) -> u64;

    /// Subscribers connected now.
    fn subscribers(&self) -> usize;
}

/// Receives one wire type from one service.
pub trait Subscriber<T: WireType> {
    /// Sleeps until a publisher notifies, [`Transport::wake`] is called, or `timeout` passes.
    /// Returns at once when notifications are pending.
    ///
    /// # Errors
    ///
    /// [`TransportError::Io`] when the backend fails.
    fn wait(&mut self, timeout: Duration) -> Result<WakeReport, TransportError>;

    /// Takes the oldest pending sample, if any, and hands it to `f`; `Ok(false)` when there was none.
    ///
    /// # Errors
    ///
    /// [`TransportError::Io`] when the backend fails.
    fn receive(&mut self, f: &mut dyn FnMut(&T)) -> Result<bool, TransportError>;

    /// Housekeeping on a tick: removes the resources of dead peers.
    fn maintain(&mut self) -> MaintenanceReport;
}

/// Opens endpoints on named services. Cheap to clone, `Send` and `Sync`: each thread opens its own
/// endpoints.
pub trait Transport: Clone + Send + Sync + 'static {
    /// The publisher type.
    type Publisher<T: WireType>: Publisher<T>;
    /// The subscriber type.
    type Subscriber<T: WireType>: Subscriber<T>;

    /// A publisher of `T` on `service`, created if it does not exist yet.
    ///
    /// # Errors
    ///
    /// [`TransportError`] when the service cannot be opened or has an incompatible type or QoS.
    fn publisher<T: WireType>(
        &self,
        service: &str,
        on_full: OnFull,
    ) -> Result<Self::Publisher<T>, TransportError>;

    /// A subscriber of `T` on `service`, created if it does not exist yet.
    ///
    /// # Errors
    ///
    /// [`TransportError`] when the service cannot be opened or has an incompatible type or QoS.
    fn subscriber<T: WireType>(&self, service: &str)
    -> Result<Self::Subscriber<T>, TransportError>;

    /// Wakes every subscriber waiting on `service` (e.g. to let it see a stop flag). Callable from
    /// any thread, including a signal-handling one.
    ///
    /// # Errors
    ///
    /// [`TransportError`] when the backend fails.
    fn wake(&self, service: &str) -> Result<(), TransportError>;
}
