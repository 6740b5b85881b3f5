//! Helpers the benches share: the input signals (real CWRU windows, or robodiag-sim's when the recordings
//! are absent), the papers' comparison mode's input file, its printed rows, its time budget and the process
//! CPU clock, and the ring workload (`ring`). Each bench uses a part of this module.
#![allow(dead_code)]

pub mod ring;

use std::path::{Path, PathBuf};

/// The CWRU recording the signal stages read: 105_DE, inner race 0.007 in, drive end, 12 kHz, 1797 rpm.
pub const CWRU_RECORDING: &str = "105_DE";
/// Its sample rate in Hz.
pub const FS: f64 = 12_000.0;
/// Its shaft speed in rpm.
pub const RPM: f64 = 1797.0;

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A 1-D float32 `.npy` file (the CWRU layout) as f64, or why not.
pub fn read_f32_npy(path: &Path) -> Result<Vec<f64>, String> {
    match robodiag_io::npy::NpyArray::read(path).map_err(|e| e.to_string())? {
        robodiag_io::npy::NpyArray {
            shape,
            data: robodiag_io::npy::NpyData::F32(v),
        } if shape.len() == 1 => Ok(v.into_iter().map(f64::from).collect()),
        _ => Err(format!("{}: not a 1-D float32 array", path.display())),
    }
}

/// `count` consecutive windows of `n` samples of a simulated inner-race fault (robodiag-sim, 0.007 in,
/// seed 3, 12 kHz, 1797 rpm): what the benches use when the recordings are absent, and always for the
/// instruction counts (so the committed figure does not depend on the data).
pub fn sim_windows(n: usize, count: usize) -> Vec<Vec<f64>> {
    use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};
    let o = BearingSimOptions {
        fault: BearingFault::Inner,
        diameter_in: 0.007,
        seconds: ((n * (count + 1)) as f64 / FS).ceil(),
        seed: 3,
        ..BearingSimOptions::default()
    };
    let x = simulate_bearing(&o).expect("the simulator's defaults are valid");
    (0..count)
        .map(|w| {
            x[(w + 1) * n..(w + 2) * n]
                .iter()
                .map(|&v| f64::from(v))
                .collect()
        })
        .collect()
}

/// `count` consecutive windows of `n` samples of [`CWRU_RECORDING`] (from 30 % into it, or earlier if they
/// would not fit), or
/// [`sim_windows`] with a printed reason when `../shared/data/cwru` is absent or `ROBODIAG_BENCH_SIM` is
/// set. Returns the source (`"cwru"` or `"sim"`) with the windows.
pub fn vibration_windows(n: usize, count: usize) -> (&'static str, Vec<Vec<f64>>) {
    let path = root().join(format!("../shared/data/cwru/npy/{CWRU_RECORDING}.npy"));
    let real = if std::env::var_os("ROBODIAG_BENCH_SIM").is_some() {
        Err("ROBODIAG_BENCH_SIM is set".to_owned())
    } else {
        read_f32_npy(&path).and_then(|x| {
            if n * count > x.len() {
                return Err(format!("{}: too short", path.display()));
            }
            let start = (x.len() * 3 / 10).min(x.len() - n * count);
            Ok((0..count)
                .map(|w| x[start + w * n..start + (w + 1) * n].to_vec())
                .collect())
        })
    };
    match real {
        Ok(w) => ("cwru", w),
        Err(why) => {
            eprintln!("SKIP CWRU windows ({why}); using robodiag-sim bearing windows instead");
            ("sim", sim_windows(n, count))
        }
    }
}

/// The process's user + system CPU time in seconds (`/proc/self/stat` fields 14 and 15, clock ticks at
/// 100 Hz on Linux); NaN where that file is not readable.
pub fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1.to_owned();
            let f: Vec<&str> = rest.split_whitespace().collect();
            let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
            Some(ticks / 100.0)
        })
        .unwrap_or(f64::NAN)
}

/// How long the comparison mode times the chain: `ROBODIAG_BENCH_SECONDS` (a number of seconds in
/// (0, 3600)), else 3 s.
pub fn bench_seconds() -> std::time::Duration {
    let s = std::env::var("ROBODIAG_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0 && *s < 3600.0)
        .unwrap_or(3.0);
    std::time::Duration::from_secs_f64(s)
}

/// Writes windows (each a list of channels) to `path` as float64 little-endian, `windows × channels ×
/// samples`, for the Python side of a comparison.
pub fn write_windows(path: &str, windows: &[Vec<Vec<f64>>]) {
    let mut bytes = Vec::new();
    for w in windows {
        for ch in w {
            for v in ch {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    std::fs::write(path, bytes).unwrap();
}

/// Prints `tag` and `values` at full precision on one line.
pub fn print_row(tag: &str, values: &[f64]) {
    let row: Vec<String> = values.iter().map(|p| format!("{p:.17e}")).collect();
    println!("{tag} {}", row.join(" "));
}
