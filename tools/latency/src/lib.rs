//! The daemon latency bench lives in `benches/daemon_latency.rs`; this library is empty.
