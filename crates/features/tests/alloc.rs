//! `FeatureExtractor::process_window` performs no heap allocation (counting global allocator), for every
//! built-in pipeline that this build can plan and for a combined spec; and gives the same row twice
//! (no state leaks between windows).

use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::spec::PipelineSpec;
use robodiag_testkit::{CountingAllocator, allocations};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn signal(n: usize, seed: u64) -> Vec<f64> {
    let mut s = seed;
    (0..n)
        .map(|i| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5;
            (i as f64 * 0.05).sin() + 0.3 * (i as f64 * 1.3).sin() + noise
        })
        .collect()
}

fn check(spec: &PipelineSpec, fs: f64) {
    let mut fx = FeatureExtractor::new(spec, fs).unwrap();
    let chans: Vec<Vec<f64>> = (0..spec.channels.len())
        .map(|c| signal(fx.window_len(), c as u64 + 1))
        .collect();
    let refs: Vec<&[f64]> = chans.iter().map(Vec::as_slice).collect();
    let ctx = WindowContext { rpm: Some(1797.0) };
    let mut a = vec![0.0; fx.n_features()];
    let mut b = vec![f64::NAN; fx.n_features()];
    fx.process_window(&refs, &ctx, &mut a).unwrap(); // warm-up
    let before = allocations();
    fx.process_window(&refs, &ctx, &mut b).unwrap();
    let after = allocations();
    assert_eq!(after - before, 0, "{}: process_window allocated", spec.name);
    assert_eq!(a, b, "{}: second window differs", spec.name);
    assert!(b.iter().all(|v| v.is_finite()));
}

#[test]
fn process_window_does_not_allocate() {
    check(
        &PipelineSpec::builtin("wpt-energy-entropy").unwrap(),
        12_000.0,
    );
    check(&PipelineSpec::builtin("bearing-physics").unwrap(), 12_000.0);
    check(&PipelineSpec::builtin("vmd-mpe-cloud").unwrap(), 512.0);
    let denoised = PipelineSpec::from_toml_str(
        "name = \"denoised\"\nwindow = 1050\nhop = 1050\nchannels = [\"vibration\"]\n\
         [[blocks]]\nkind = \"wpt-energy-entropy\"\nchannel = \"vibration\"\ndenoise = { method = \"wavelet\" }\n",
    )
    .unwrap();
    check(&denoised, 12_000.0);
    let combined = PipelineSpec::from_toml_str(
        "name = \"combined\"\nwindow = 1000\nhop = 500\nchannels = [\"vibration\", \"inductance\"]\n\
         [[blocks]]\nkind = \"wpt-energy-entropy\"\nchannel = \"vibration\"\nlevel = 4\n\
         [[blocks]]\nkind = \"mpe\"\nchannel = \"vibration\"\nvmd = { modes = 4, imfs = { by = \"energy\", count = 2 } }\n\
         [[blocks]]\nkind = \"mpe\"\nchannel = \"inductance\"\nprefix = \"mpe_raw\"\nweighted = true\n\
         [[blocks]]\nkind = \"cloud\"\nchannel = \"inductance\"\n\
         [[blocks]]\nkind = \"statistics\"\nchannel = \"vibration\"\n\
         [[blocks]]\nkind = \"fault-bands\"\nchannel = \"vibration\"\n\
         [[blocks]]\nkind = \"defect-statistics\"\nchannel = \"vibration\"\n",
    )
    .unwrap();
    assert_eq!(combined.n_features(), 16 + 10 + 5 + 3 + 11 + 22 + 5);
    check(&combined, 12_000.0);
}
