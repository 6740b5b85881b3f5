//! Signal processing for robodiag: lock-free ring buffers, windowing, wavelet filters, the wavelet packet
//! transform and threshold denoising, variational mode decomposition, the sliding-window Kalman filter and
//! envelope helpers.
//!
//! Every stage follows *plan, then process*: a `*Plan` validates its configuration once, precomputes its
//! tables and says how much scratch it needs; its `process_*` call takes input, output and scratch and never
//! allocates.

pub mod real;
pub mod resample;
pub mod vmd;
pub mod wavelet;
pub mod wpt;

pub use real::Real;
