//! robodiag's edge daemon: samples in from shared memory, verdicts and health out.
//!
//! - [`wire`]: the `#[repr(C)]` fixed-size types that cross shared memory (sample blocks, verdicts,
//!   health), each with its size asserted at compile time;
//! - [`transport`]: the publish/subscribe trait with an iceoryx2 ([`transport::shm`]) and an in-process
//!   ([`transport::inproc`]) backend, tested by one conformance suite;
//! - [`runtime`]: the runtime directory robodiag owns (checked owner and mode) and the one-daemon lock;
//! - [`daemon`]: the runtime — an ingest thread draining the transport into lock-free rings
//!   ([`robodiag_ring`]), a worker running a [`daemon::Diagnoser`] (the [`robodiag::Engine`]), health
//!   reports, the `[daemon]` config section, OS helpers (CPU pinning, PM QoS).
//!
//! The `robodiag daemon`, `publish` and `listen` commands (crate `robodiag-cli`) drive it.

pub mod daemon;
pub mod runtime;
pub mod transport;
pub mod wire;
