//! The planned hot calls allocate nothing: a counting global allocator around each call.

use robodiag_dsp::denoise::{DenoiseBasis, DenoiseOptions, DenoisePlan};
use robodiag_dsp::envelope::{Complex, EnvelopePlan};
use robodiag_dsp::kalman::{KalmanModel, KalmanOptions, KalmanPlan};
use robodiag_dsp::resample::{Resampler, ResamplerPlan};
use robodiag_dsp::wavelet::Wavelet;
use robodiag_dsp::window::Windower;
use robodiag_dsp::wpt::{Mode, WptPlan};
use robodiag_testkit::{CountingAllocator, count};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

// One test function so no other test thread allocates while we count.
#[test]
fn hot_calls_do_not_allocate() {
    let n = 1050;
    let x: Vec<f64> = (0..n)
        .map(|i| (i as f64 * 0.37).sin() + 0.1 * (i as f64 * 3.1).cos())
        .collect();
    let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
    let w = Wavelet::from_name("db4").unwrap();

    for mode in [Mode::Symmetric, Mode::Periodization] {
        for level in [3, 7] {
            let plan = WptPlan::<f64>::new(&w, n, level, mode).unwrap();
            let mut coeffs = vec![0.0; plan.output_len()];
            let mut scratch = vec![0.0; plan.scratch_len()];
            let mut energies = vec![0.0; plan.nodes()];
            let mut rec = vec![0.0; n];
            let mut rows = vec![0.0; plan.nodes() * n];
            let mut tree = vec![0.0; plan.tree_len()];
            let (_, a) = count(|| {
                plan.process_decompose(&x, &mut coeffs, &mut scratch)
                    .unwrap();
                plan.node_energies(&coeffs, &mut energies).unwrap();
                plan.process_reconstruct(&coeffs, &mut rec, &mut scratch)
                    .unwrap();
                plan.process_reconstruct_node(&coeffs, 1, &mut rec, &mut scratch)
                    .unwrap();
                plan.process_reconstruct_nodes(&coeffs, &mut rows, &mut scratch)
                    .unwrap();
                plan.process_decompose_tree(&x, &mut tree, &mut scratch)
                    .unwrap();
            });
            assert_eq!(a, 0, "wpt {mode} level {level}");
            let p32 = WptPlan::<f32>::new(&w, n, level, mode).unwrap();
            let mut c32 = vec![0f32; p32.output_len()];
            let mut s32 = vec![0f32; p32.scratch_len()];
            let (_, a) = count(|| p32.process_decompose(&x32, &mut c32, &mut s32).unwrap());
            assert_eq!(a, 0, "wpt f32");
        }
    }

    for basis in [
        DenoiseBasis::Dwt,
        DenoiseBasis::FullLevel,
        DenoiseBasis::Best(robodiag_dsp::basis::Cost::Shannon),
    ] {
        for rule in [
            robodiag_dsp::denoise::ThresholdRule::Universal,
            robodiag_dsp::denoise::ThresholdRule::Sure,
        ] {
            let mut plan = DenoisePlan::<f64>::new(
                n,
                &DenoiseOptions {
                    basis,
                    rule,
                    ..DenoiseOptions::default()
                },
            )
            .unwrap();
            let mut out = vec![0.0; n];
            let mut scratch = vec![0.0; plan.scratch_len()];
            let (_, a) = count(|| plan.process_denoise(&x, &mut out, &mut scratch).unwrap());
            assert_eq!(a, 0, "denoise {basis:?} {rule:?}");
        }
    }

    for model in [KalmanModel::ConstantLevel, KalmanModel::ConstantVelocity] {
        let plan = KalmanPlan::new(
            n,
            KalmanOptions {
                model,
                ..KalmanOptions::default()
            },
        )
        .unwrap();
        let mut out = vec![0.0; n];
        let mut scratch = vec![0.0; plan.scratch_len()];
        let (_, a) = count(|| plan.process_window(&x, &mut out, &mut scratch).unwrap());
        assert_eq!(a, 0, "kalman {model:?}");
    }

    let plan = EnvelopePlan::new(n)
        .unwrap()
        .with_band(12_000.0, 2_000.0, 5_000.0)
        .unwrap();
    let mut spec = vec![0.0; plan.spectrum_len()];
    let mut env = vec![0.0; n];
    let mut z = vec![Complex::default(); n];
    let mut scratch = vec![Complex::default(); plan.scratch_len()];
    let (_, a) = count(|| {
        plan.envelope_spectrum(&x, &mut spec, &mut scratch).unwrap();
        plan.process_envelope(&x32, &mut env, &mut scratch).unwrap();
        plan.process_analytic(&x, &mut z, &mut scratch).unwrap();
    });
    assert_eq!(a, 0, "envelope");

    let mut win = Windower::<f32>::new(2, 256, 100).unwrap();
    let frames: Vec<f32> = (0..2 * 3000).map(|i| i as f32).collect();
    let mut sum = 0.0f32;
    let (_, a) = count(|| {
        for chunk in frames.chunks(2 * 64) {
            win.push(chunk, |w| sum += w.channel(1)[0]).unwrap();
        }
    });
    assert_eq!(a, 0, "windower");
    assert!(sum > 0.0);

    for (fs_in, fs_out) in [
        (51_200.0, 12_000.0),
        (48_828.0, 12_000.0),
        (12_000.048, 12_000.0),
    ] {
        let plan = ResamplerPlan::new(fs_in, fs_out).unwrap();
        let mut r = Resampler::new(&plan);
        let mut out = vec![0.0; Resampler::max_output_len(&plan, 700)];
        let mut total = 0;
        let (_, a) = count(|| {
            for _ in 0..3 {
                for chunk in x.chunks(700) {
                    total += r.process(chunk, &mut out);
                }
            }
            r.reset();
        });
        assert_eq!(a, 0, "resampler {fs_in} -> {fs_out}");
        assert!(total > 0);
    }
}
