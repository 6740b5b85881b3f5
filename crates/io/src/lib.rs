//! robodiag's file I/O: what comes in from disk and what goes out to it.
//!
//! - [`log`]: MCAP sample logs — [`log::LogWriter`] writes robodiag's own sample channels and labels,
//!   [`log::LogReader`] reads them back together with ROS 2 `sensor_msgs/msg/Imu` (CDR) and JSON sample
//!   channels recorded by other tools.
//! - [`npy`]: NumPy `.npy` arrays (f32/f64/i16, 1-D or 2-D), the format of training features and of the
//!   `dsp` commands' signals.
//!
//! This crate depends on no other robodiag crate: the engine, the simulators and the binary build on it.

pub mod log;
pub mod npy;
