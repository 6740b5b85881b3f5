//! A driver for profiling the stage per window (`perf record`, `valgrind --tool=callgrind`): the engine's
//! options ([`PhysicsOptions::nominal_speed`]) and its mean SES of every other window, on consecutive
//! 8192-sample windows of a CWRU recording (12 kHz), or of white noise with impacts when the recording is
//! absent. Prints the time per window and a checksum of the statistics.
//!
//! Run: `cargo run --release -p robodiag-physics --example profile -- [WINDOWS] [RECORDING.npy]`.
use std::time::Instant;

use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};

fn main() {
    let mut args = std::env::args().skip(1);
    let windows: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(200);
    let path = args
        .next()
        .unwrap_or_else(|| "../shared/data/cwru/npy/105_DE.npy".to_string());
    let (n, fs, fr) = (8192usize, 12_000.0, 1797.0 / 60.0);
    let signal: Vec<f64> = match robodiag_io::npy::NpyArray::read(std::path::Path::new(&path)) {
        Ok(robodiag_io::npy::NpyArray {
            data: robodiag_io::npy::NpyData::F32(v),
            ..
        }) => v.into_iter().map(f64::from).collect(),
        _ => {
            eprintln!("{path}: not readable as float32 .npy; white noise with impacts instead");
            let mut s = 7u64;
            (0..n * 8)
                .map(|i| {
                    s = s
                        .wrapping_mul(6364136223846793005)
                        .wrapping_add(1442695040888963407);
                    ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
                        + if i % 97 == 0 { 3.0 } else { 0.0 }
                })
                .collect()
        }
    };
    let hop = n / 2;
    let count = (signal.len() - n) / hop + 1;
    let g = BearingGeometry::SKF_6205;
    let plan = PhysicsPlan::new(PhysicsOptions::nominal_speed(), n, fs).unwrap();
    let mut scratch = plan.make_scratch();
    let mut result = plan.make_result();
    let mut avg = plan.make_average(8).unwrap();
    let mut check = 0.0;
    let t = Instant::now();
    for w in 0..windows {
        let start = (w % count) * hop;
        let x = &signal[start..start + n];
        plan.process(x, fr, &g, &mut scratch, &mut result).unwrap();
        plan.average(&mut avg, w % 2 == 0, &mut scratch, &mut result);
        check += result.statistics().iter().sum::<f64>();
    }
    let dt = t.elapsed();
    println!(
        "{windows} windows: {:.1} us per window, checksum {check:.9}",
        dt.as_secs_f64() * 1e6 / windows as f64
    );
}
