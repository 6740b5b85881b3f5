//! Measures the null distribution of the detection statistics on Gaussian white noise (the numbers behind
//! `calibration::WHITE_NOISE_Q99_DB`). Run: `cargo run -p robodiag-physics --example null -- 4096`.
use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::calibration::quantile_inverted_cdf;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};

fn main() {
    let windows: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(1024);
    let g = BearingGeometry::SKF_6205;
    let fr = 1797.0 / 60.0;
    let mut s = 12345u64;
    let mut uniform = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    for n in [8192usize, 2048] {
        let plan = PhysicsPlan::new(PhysicsOptions::default(), n, 12_000.0).unwrap();
        let mut scratch = plan.make_scratch();
        let mut r = plan.make_result();
        let mut stats: Vec<Vec<f64>> = vec![Vec::new(); 4];
        let mut x = vec![0.0f64; n];
        for _ in 0..windows {
            for v in x.iter_mut() {
                *v = (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
            }
            plan.process(&x, fr, &g, &mut scratch, &mut r).unwrap();
            for (d, v) in r.statistics().into_iter().enumerate() {
                stats[d].push(v);
            }
        }
        let q: Vec<f64> = stats
            .iter_mut()
            .map(|c| quantile_inverted_cdf(c, 0.99))
            .collect();
        let med: Vec<f64> = stats
            .iter_mut()
            .map(|c| quantile_inverted_cdf(c, 0.5))
            .collect();
        println!("n {n}, {windows} windows: median {med:.2?}, q99 {q:.2?}");
    }
}
