//! robodiag-io's integration tests, one binary: MCAP logs written and read back, the conformance files of
//! `../shared/data` (skipped when absent), ROS 2 bags of any type (Imu, generic), the streaming
//! reader's order and memory.

mod hostile_mcap;
mod log_conformance;
mod log_ros2_imu;
mod log_roundtrip;
mod log_segments;
mod log_streaming;
mod peak_alloc;

#[global_allocator]
static GLOBAL: peak_alloc::PeakAllocator = peak_alloc::PeakAllocator;
mod log_ros2_generic;
