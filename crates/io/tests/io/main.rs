//! robodiag-io's integration tests, one binary: MCAP logs written and read back, the conformance files of
//! `../shared/data` (skipped when absent), ROS 2 Imu bags.

mod log_conformance;
mod log_ros2_imu;
mod log_roundtrip;
