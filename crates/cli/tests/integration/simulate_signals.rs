//! The simulations: determinism for a seed, bearing fault frequencies where theory puts them (the
//! envelope spectrum peaks at BPFO / BPFI / 2×BSF within 1 %), soft-actuator faults that change the
//! signals as documented, and the `simulate` command writing labelled logs.

use rustfft::FftPlanner;
use rustfft::num_complex::Complex;

use robodiag_features::bearing::BearingGeometry;
use robodiag_io::log::LogReader;
use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};
use robodiag_sim::soft_actuator::{
    SoftActuatorFault, SoftActuatorSimOptions, simulate_soft_actuator,
};

/// Envelope spectrum: band-pass `lo..hi` by zeroing FFT bins, analytic signal (positive frequencies
/// doubled), magnitude, mean removed, Hann window, zero-padded ×4 (so a line between bins is not
/// under-read), |FFT|. Returns (spectrum, bin width in Hz).
fn envelope_spectrum(x: &[f32], fs: f64, lo: f64, hi: f64) -> (Vec<f64>, f64) {
    let n = x.len();
    let mut planner = FftPlanner::<f64>::new();
    let mut buf: Vec<Complex<f64>> = x.iter().map(|&v| Complex::new(f64::from(v), 0.0)).collect();
    planner.plan_fft_forward(n).process(&mut buf);
    let df = fs / n as f64;
    for (k, c) in buf.iter_mut().enumerate() {
        let f = k as f64 * df;
        // Keep positive frequencies in the band, doubled; drop everything else (analytic signal).
        *c = if k <= n / 2 && f >= lo && f <= hi {
            *c * 2.0
        } else {
            Complex::new(0.0, 0.0)
        };
    }
    planner.plan_fft_inverse(n).process(&mut buf);
    let env: Vec<f64> = buf.iter().map(|c| c.norm() / n as f64).collect();
    let mean = env.iter().sum::<f64>() / n as f64;
    let m = 4 * n;
    let mut spec = vec![Complex::new(0.0, 0.0); m];
    for (i, &e) in env.iter().enumerate() {
        let w = 0.5 - 0.5 * (std::f64::consts::TAU * i as f64 / n as f64).cos();
        spec[i] = Complex::new((e - mean) * w, 0.0);
    }
    planner.plan_fft_forward(m).process(&mut spec);
    (
        spec[..m / 2].iter().map(|c| c.norm()).collect(),
        fs / m as f64,
    )
}

fn peak_hz(spec: &[f64], df: f64, lo: f64, hi: f64) -> f64 {
    let (a, b) = ((lo / df) as usize, (hi / df) as usize);
    let k = (a..b).max_by(|&i, &j| spec[i].total_cmp(&spec[j])).unwrap();
    k as f64 * df
}

fn bearing(fault: BearingFault, seed: u64) -> (BearingSimOptions, Vec<f32>) {
    let o = BearingSimOptions {
        fault,
        seconds: 4.0,
        seed,
        ..Default::default()
    };
    let x = simulate_bearing(&o).unwrap();
    (o, x)
}

#[test]
fn envelope_peaks_at_the_defect_frequencies() {
    let f = BearingGeometry::SKF_6205.fault_frequencies(1797.0);
    for (fault, expected) in [
        (BearingFault::Outer, f.bpfo),
        (BearingFault::Inner, f.bpfi),
        (BearingFault::Ball, 2.0 * f.bsf),
    ] {
        for seed in [1, 2] {
            let (o, x) = bearing(fault, seed);
            assert_eq!(x.len(), 48_000);
            assert!((o.impact_rate_hz() - expected).abs() < 1e-9);
            let (spec, df) = envelope_spectrum(&x, o.fs, 2_000.0, 4_000.0);
            // Search 60 Hz .. 1 kHz: above the shaft-rate modulation lines, over several harmonics.
            let p = peak_hz(&spec, df, 60.0, 1_000.0);
            assert!(
                (p - expected).abs() / expected < 0.01,
                "{fault:?} seed {seed}: peak {p} Hz, expected {expected}"
            );
        }
    }
    // Inner-race faults are modulated at shaft rate: sidebands at BPFI ± f_r stand out of the floor.
    let (o, x) = bearing(BearingFault::Inner, 3);
    let (spec, df) = envelope_spectrum(&x, o.fs, 2_000.0, 4_000.0);
    let at = |hz: f64| {
        spec[(hz / df).round() as usize - 2..=(hz / df).round() as usize + 2]
            .iter()
            .cloned()
            .fold(0.0, f64::max)
    };
    let floor = {
        let mut v: Vec<f64> = spec[(60.0 / df) as usize..(1000.0 / df) as usize].to_vec();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    assert!(at(f.bpfi + f.shaft) > 5.0 * floor && at(f.bpfi - f.shaft) > 5.0 * floor);
    // A normal bearing has no such line.
    let (o, x) = bearing(BearingFault::Normal, 1);
    let (spec, df) = envelope_spectrum(&x, o.fs, 2_000.0, 4_000.0);
    let k = (f.bpfo / df).round() as usize;
    let local = spec[k - 2..=k + 2].iter().cloned().fold(0.0, f64::max);
    let med = {
        let mut v = spec[k - 100..k + 100].to_vec();
        v.sort_by(f64::total_cmp);
        v[100]
    };
    assert!(local < 6.0 * med, "normal bearing shows a BPFO line");
}

#[test]
fn same_seed_same_samples_different_seed_different() {
    for fault in [
        BearingFault::Normal,
        BearingFault::Inner,
        BearingFault::Ball,
        BearingFault::Outer,
    ] {
        let (_, a) = bearing(fault, 11);
        let (_, b) = bearing(fault, 11);
        let (_, c) = bearing(fault, 12);
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_ne!(a, c);
    }
    for fault in [
        SoftActuatorFault::Normal,
        SoftActuatorFault::FrontBlockage,
        SoftActuatorFault::RootLeakage,
        SoftActuatorFault::MidRupture,
    ] {
        let o = SoftActuatorSimOptions {
            fault,
            seconds: 5.0,
            seed: 4,
            ..Default::default()
        };
        let a = simulate_soft_actuator(&o).unwrap();
        assert_eq!(a.len(), 2 * 5 * 512);
        assert_eq!(a, simulate_soft_actuator(&o).unwrap());
        assert_ne!(
            a,
            simulate_soft_actuator(&SoftActuatorSimOptions { seed: 5, ..o }).unwrap()
        );
    }
}

fn soft(fault: SoftActuatorFault) -> (Vec<f64>, Vec<f64>) {
    let o = SoftActuatorSimOptions {
        fault,
        seconds: 24.0,
        seed: 9,
        ..Default::default()
    };
    let x = simulate_soft_actuator(&o).unwrap();
    let force = x.chunks(2).map(|f| f64::from(f[0])).collect();
    let ind = x.chunks(2).map(|f| f64::from(f[1])).collect();
    (force, ind)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Power of the first difference: high-frequency content.
fn hf_power(v: &[f64]) -> f64 {
    v.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum::<f64>() / v.len() as f64
}

#[test]
fn soft_actuator_faults_change_the_signals_as_documented() {
    let (f0, l0) = soft(SoftActuatorFault::Normal);
    let (f1, l1) = soft(SoftActuatorFault::FrontBlockage);
    let (f2, l2) = soft(SoftActuatorFault::RootLeakage);
    let (f3, l3) = soft(SoftActuatorFault::MidRupture);
    // The pressure ramp reaches 40 kPa: at the end of the ramp (t = 9.9 s) the normal actuator pushes
    // about k_F * 40 = 2 N and its inductance has dropped by most of ΔL.
    let at = |v: &[f64], t: f64| v[(t * 512.0) as usize];
    assert!((at(&f0, 9.9) - 2.0).abs() < 0.15, "{}", at(&f0, 9.9));
    assert!(at(&l0, 0.01) - at(&l0, 9.9) > 1.0);
    // Every fault lowers the mean output force; blockage and rupture bend less.
    let m0 = mean(&f0);
    for (name, f) in [("F1", &f1), ("F2", &f2), ("F3", &f3)] {
        assert!(
            mean(f) < 0.85 * m0,
            "{name}: mean force {} vs {m0}",
            mean(f)
        );
    }
    let swing = |l: &[f64]| at(l, 0.01) - at(l, 9.9);
    assert!(swing(&l1) < 0.8 * swing(&l0));
    assert!(swing(&l3) < swing(&l0));
    // The leak hisses and the rupture flutters: more high-frequency force content than normal.
    assert!(hf_power(&f2) > 2.0 * hf_power(&f0));
    assert!(hf_power(&f3) > 2.0 * hf_power(&f0));
    // The rupture makes the inductance wander.
    assert!(hf_power(&l3) > hf_power(&l0));
    let _ = l2;
}

#[test]
fn bad_options_are_errors() {
    let o = BearingSimOptions {
        fs: 1e3,
        resonance_hz: 3e3,
        ..Default::default()
    };
    assert!(simulate_bearing(&o).is_err());
    assert!(
        simulate_bearing(&BearingSimOptions {
            seconds: -1.0,
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        simulate_bearing(&BearingSimOptions {
            rpm: f64::NAN,
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        simulate_soft_actuator(&SoftActuatorSimOptions {
            severity: 0.0,
            ..Default::default()
        })
        .is_err()
    );
    assert!("cracked".parse::<BearingFault>().is_err());
    assert_eq!(
        "F2".parse::<SoftActuatorFault>().unwrap(),
        SoftActuatorFault::RootLeakage
    );
    assert_eq!(
        "F3_mid_rupture".parse::<SoftActuatorFault>().unwrap(),
        SoftActuatorFault::MidRupture
    );
}

fn robodiag(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_robodiag"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn simulate_command_writes_identical_labelled_logs() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_owned();
    for (name, seed) in [("a.mcap", "5"), ("b.mcap", "5"), ("c.mcap", "6")] {
        let out = robodiag(&[
            "simulate",
            "--kind",
            "bearing",
            "--fault",
            "inner",
            "--seconds",
            "1",
            "--seed",
            seed,
            "--out",
            &p(name),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let (a, b, c) = (
        std::fs::read(p("a.mcap")).unwrap(),
        std::fs::read(p("b.mcap")).unwrap(),
        std::fs::read(p("c.mcap")).unwrap(),
    );
    assert_eq!(a, b);
    assert_ne!(a, c);
    let r = LogReader::open(p("a.mcap")).unwrap();
    let label = &r.labels()["sim_DE"];
    assert_eq!(label.class, "inner_0.007");
    assert_eq!(label.rpm, Some(1797.0));
    assert_eq!(label.source, "sim:bearing:seed=5");
    assert_eq!(r.sensors()[0].frames, 12_000);
    let expected = simulate_bearing(&BearingSimOptions {
        fault: BearingFault::Inner,
        seconds: 1.0,
        seed: 5,
        ..Default::default()
    })
    .unwrap();
    let got: Vec<f32> = r.blocks().flat_map(|b| b.unwrap().samples).collect();
    assert_eq!(got, expected);

    let out = robodiag(&[
        "simulate",
        "--kind",
        "soft-actuator",
        "--fault",
        "F1",
        "--seconds",
        "2",
        "--seed",
        "1",
        "--out",
        &p("s.mcap"),
        "--compression",
        "lz4",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = LogReader::open(p("s.mcap")).unwrap();
    assert_eq!(r.labels()["actuator"].class, "F1_front_blockage");
    let s = &r.sensors()[0];
    assert_eq!(
        (s.channels.clone(), s.sample_rate_hz, s.frames),
        (
            vec!["vibration".to_owned(), "inductance".to_owned()],
            512.0,
            1024
        )
    );

    let out = robodiag(&[
        "simulate",
        "--kind",
        "bearing",
        "--fault",
        "outer",
        "--seconds",
        "1",
        "--rpm",
        "1750",
        "--severity",
        "0.021",
        "--fs",
        "48000",
        "--out",
        &p("o.mcap"),
    ]);
    assert!(out.status.success());
    let r = LogReader::open(p("o.mcap")).unwrap();
    assert_eq!(r.labels()["sim_DE"].class, "outer_0.021");
    assert_eq!(r.sensors()[0].sample_rate_hz, 48_000.0);
}
