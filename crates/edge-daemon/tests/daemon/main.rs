//! robodiag-edge-daemon's integration tests, one binary: the transport conformance suite over the
//! in-process and the iceoryx2 backends. (`daemon_alloc` is a binary of its own: it counts the allocations
//! of every thread of the process.)

mod transport_conformance;
