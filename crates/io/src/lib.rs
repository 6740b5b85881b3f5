//! robodiag's file I/O: what comes in from disk and what goes out to it.
//!
//! - [`log`]: MCAP sample logs — [`log::LogWriter`] writes robodiag's own sample channels and labels,
//!   [`log::LogReader`] learns a log in one pass and streams its blocks in log-time order, in bounded
//!   memory, together with ROS 2 messages of any type (CDR with a `ros2msg` schema, every numeric
//!   field a channel, see [`log::ros2`]) and JSON sample channels recorded by other tools.
//! - [`limits`]: files read whole through a bound (JSON inputs, configs), and where every reader's
//!   limit is.
//! - [`rate`]: sample rates from timestamps — runs split at gaps and real rate changes, each with a
//!   least-squares rate that integer-ns stamps and drift do not move.
//! - [`npy`]: NumPy `.npy` arrays (f32/f64, any rank; 1-D or 2-D for signals), the format of training
//!   features and of the `dsp` commands' signals, read through the `npyz` crate.
//! - [`recording`]: content ids (SHA-256 of a sensor's samples) that tie training rows, bundles and
//!   replays to the recordings they come from.
//! - [`sink`]: where verdict lines go — a JSON-lines file or an MCAP verdict channel.
//! - [`score`]: a replay's verdict counts, accuracy, fault-type accuracy and confusion matrix, and its
//!   summary.
//!
//! This crate depends on no other robodiag crate: the engine, the simulators and the binary build on it.
//! So verdicts reach [`sink`] and [`score`] as plain data: JSON lines, class names, labels.
//!
//! ```
//! use robodiag_io::score::{ReplayTally, RunFacts};
//! let mut tally = ReplayTally::default();
//! tally.add(Some("normal"), false, Some("normal"));
//! let summary = tally.summary(&RunFacts { blocks: 1, sensors: 1, elapsed_s: 1.0, signal_s: 1.0, ..RunFacts::default() });
//! assert!(summary.text.contains("accuracy: 100.00 % of 1 labelled windows"));
//! ```

pub mod limits;
pub mod log;
pub mod npy;
pub mod rate;
pub mod recording;
pub mod score;
pub mod sink;
