//! Helpers the papers' chain benches share (`paper_vmd_borf`, `paper_dbn_ds`): the comparison mode's
//! input file, its printed rows, its time budget and the process CPU clock.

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
