//! VMD throughput: K = 8, α = 2000 (the paper's window setting) at N = 1024 … 16384, cold and warm-started,
//! on consecutive windows of a real CWRU recording (105_DE; robodiag-sim's when ../shared/data is absent).
//!
//! Run briefly: `cargo bench --bench vmd -- --warm-up-time 1 --measurement-time 3`.
//! Before criterion runs (under `cargo bench`, not `cargo test --benches`), a summary table prints sweeps per window (cold and warm), time per window, sweeps
//! per second and the cost growth per doubling of N. Criterion's throughput is in sweeps per second.
//!
//! `VMD_BENCH_INPUT=x.npy` (a 1-D float64 `.npy`) switches to the comparison mode used by
//! `compare_vmdpy.py`: decompose that signal (K = 8, α = 2000, vmdpy's defaults) repeatedly and print one
//! `VMD_RUST ...` line with the result and the time per call; no criterion run.

mod common;

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{BenchmarkId, Criterion, Throughput};
use robodiag_dsp::Real;
use robodiag_dsp::vmd::{VmdFloat, VmdOptions, VmdOutput, VmdPlan, VmdScratch};

const K: usize = 8;
const ALPHA: f64 = 2000.0;
const SIZES: [usize; 6] = [1024, 2048, 2500, 4096, 8192, 16384];
/// Windows per criterion iteration (consecutive, non-overlapping, from one recording).
const WINDOWS: usize = 4;

struct Setup<T: VmdFloat> {
    n: usize,
    plan: VmdPlan<T>,
    windows: Vec<Vec<T>>,
    out: VmdOutput<T>,
    scratch: VmdScratch<T>,
}

impl<T: VmdFloat> Setup<T> {
    fn new(n: usize) -> Self {
        let x: Vec<f64> = common::vibration_windows(n * WINDOWS, 1).1.remove(0);
        let plan = VmdPlan::new(n, VmdOptions::reference(K, ALPHA)).expect("plan");
        let windows = x
            .chunks_exact(n)
            .map(|w| w.iter().map(|&v| <T as Real>::from_f64(v)).collect())
            .collect();
        let out = plan.make_output();
        let scratch = plan.make_scratch();
        Self {
            n,
            plan,
            windows,
            out,
            scratch,
        }
    }

    /// Sweeps over all windows, cold.
    fn cold(&mut self) -> usize {
        let mut sweeps = 0;
        for w in &self.windows {
            self.plan
                .process(w, &mut self.out, &mut self.scratch)
                .expect("process");
            sweeps += self.out.iterations();
        }
        sweeps
    }

    /// Sweeps over all windows, each warm-started from the previous one (the first from the last of the
    /// previous pass, as in a running stream).
    fn warm(&mut self) -> usize {
        let mut sweeps = 0;
        for w in &self.windows {
            self.plan
                .process_warm(w, &mut self.out, &mut self.scratch)
                .expect("process");
            sweeps += self.out.iterations();
        }
        sweeps
    }
}

fn time_it(mut f: impl FnMut() -> usize, budget: Duration) -> (Duration, usize) {
    let start = Instant::now();
    let mut reps = 0u32;
    while reps < 2 || start.elapsed() < budget {
        black_box(f());
        reps += 1;
    }
    (start.elapsed() / reps, reps as usize)
}

fn summary() {
    eprintln!(
        "VMD summary (K = {K}, alpha = {ALPHA}, Reference variant, {WINDOWS} consecutive windows per pass)"
    );
    eprintln!(
        "{:>6} {:>6} {:>6} {:>12} {:>12} {:>12} {:>10} {:>9} {:>9} {:>6} {:>12}",
        "N",
        "cold",
        "warm",
        "cold/window",
        "warm/window",
        "sweeps/s",
        "ns/sweep/N",
        "x/2N",
        "saved",
        "f32",
        "f32 cold/win"
    );
    let mut prev: Option<(usize, f64)> = None;
    for n in SIZES {
        let mut s = Setup::<f64>::new(n);
        let cold_sweeps = s.cold();
        let mut s32 = Setup::<f32>::new(n);
        let cold_sweeps_32 = s32.cold();
        s.warm(); // prime the warm chain
        let warm_sweeps = s.warm();
        let budget = Duration::from_millis(400);
        let (tc, _) = time_it(|| s.cold(), budget);
        let (tw, _) = time_it(|| s.warm(), budget);
        let (tc32, _) = time_it(|| s32.cold(), budget);
        let per_window_c = tc.as_secs_f64() / WINDOWS as f64;
        let per_window_w = tw.as_secs_f64() / WINDOWS as f64;
        let per_sweep = tc.as_secs_f64() / cold_sweeps as f64;
        let growth = prev.map(|(pn, ps)| {
            // Cost per sweep, normalised to one doubling of N.
            (per_sweep / ps).powf(1.0 / (n as f64 / pn as f64).log2())
        });
        eprintln!(
            "{:>6} {:>6.1} {:>6.1} {:>10.3}ms {:>10.3}ms {:>12.0} {:>10.3} {:>9} {:>8.1}% {:>6.1} {:>10.3}ms",
            n,
            cold_sweeps as f64 / WINDOWS as f64,
            warm_sweeps as f64 / WINDOWS as f64,
            per_window_c * 1e3,
            per_window_w * 1e3,
            1.0 / per_sweep,
            per_sweep * 1e9 / (n * K) as f64,
            growth.map_or("-".to_owned(), |g| format!("{g:.2}")),
            100.0 * (cold_sweeps as f64 - warm_sweeps as f64) / cold_sweeps as f64,
            cold_sweeps_32 as f64 / WINDOWS as f64,
            tc32.as_secs_f64() / WINDOWS as f64 * 1e3,
        );
        prev = Some((n, per_sweep));
        let _ = s.n;
    }
}

/// CPU time of this thread in seconds (Linux `/proc/self/schedstat`), if available.
fn cpu_seconds() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Repeated `process` calls on one window for about `budget`, in batches of ten: (wall seconds per call
/// (mean), wall seconds per call of the fastest batch, CPU seconds per call (mean over all calls: the
/// kernel updates this counter only at scheduler ticks, so it is read around the whole run), calls, the
/// last output).
fn time_calls<T: VmdFloat>(
    plan: &VmdPlan<T>,
    x: &[T],
    budget: Duration,
) -> (f64, f64, f64, usize, VmdOutput<T>) {
    const BATCH: usize = 10;
    let mut out = plan.make_output();
    let mut scratch = plan.make_scratch();
    plan.process(x, &mut out, &mut scratch).expect("process");
    let mut reps = 0;
    let mut best = f64::INFINITY;
    let cpu0 = cpu_seconds();
    let start = Instant::now();
    while reps < 5 * BATCH || start.elapsed() < budget {
        let t0 = Instant::now();
        for _ in 0..BATCH {
            plan.process(black_box(x), &mut out, &mut scratch)
                .expect("process");
        }
        best = best.min(t0.elapsed().as_secs_f64() / BATCH as f64);
        reps += BATCH;
    }
    let wall = start.elapsed().as_secs_f64() / reps as f64;
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => (b - a) / reps as f64,
        _ => f64::NAN,
    };
    (wall, best, cpu, reps, out)
}

fn compare(path: &str) {
    let a = robodiag_io::npy::NpyArray::read(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(a.shape.len(), 1, "{path}: expected a 1-D array");
    let robodiag_io::npy::NpyData::F64(x) = a.data else {
        panic!("{path}: expected float64 '<f8'");
    };
    let n = x.len();
    let plan = VmdPlan::<f64>::new(n, VmdOptions::reference(K, ALPHA)).expect("plan");
    let (wall, best, cpu, reps, out) = time_calls(&plan, &x, Duration::from_secs(2));
    let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
    let plan32 = VmdPlan::<f32>::new(n, VmdOptions::reference(K, ALPHA)).expect("plan");
    let (_, best32, cpu32, _, out32) = time_calls(&plan32, &x32, Duration::from_secs(1));
    let omega: Vec<String> = out
        .center_frequencies()
        .iter()
        .map(|w| format!("{w:.17e}"))
        .collect();
    println!(
        "VMD_RUST n={n} k={K} iterations={} seconds_per_call={wall:.9e} best_seconds_per_call={best:.9e} \
         cpu_seconds_per_call={cpu:.9e} reps={reps} f32_iterations={} f32_best_seconds_per_call={best32:.9e} \
         f32_cpu_seconds_per_call={cpu32:.9e} omega={}",
        out.iterations(),
        out32.iterations(),
        omega.join(",")
    );
}

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("vmd_k8_alpha2000");
    g.sample_size(10);
    for n in SIZES {
        let mut s = Setup::<f64>::new(n);
        let cold_sweeps = s.cold();
        g.throughput(Throughput::Elements(cold_sweeps as u64));
        g.bench_with_input(BenchmarkId::new("cold", n), &n, |b, _| b.iter(|| s.cold()));
        s.warm();
        let warm_sweeps = s.warm();
        g.throughput(Throughput::Elements(warm_sweeps as u64));
        g.bench_with_input(BenchmarkId::new("warm", n), &n, |b, _| b.iter(|| s.warm()));
    }
    g.finish();
}

fn main() {
    if let Ok(path) = std::env::var("VMD_BENCH_INPUT") {
        compare(&path);
        return;
    }
    // The summary is for `cargo bench` (which passes --bench); `cargo test --benches` runs each case once.
    if std::env::args().any(|a| a == "--bench") {
        summary();
    }
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c);
    c.final_summary();
}
