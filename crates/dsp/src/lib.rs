//! Signal processing for robodiag: windowing, wavelet filters, the wavelet packet
//! transform and threshold denoising, variational mode decomposition, the sliding-window Kalman filter and
//! envelope analysis.
//!
//! Every stage follows *plan, then process*: a `*Plan` validates its configuration once, precomputes its
//! tables and says how much scratch it needs; its `process_*` call takes input, output and scratch and never
//! allocates.
//!
//! # API summary (for the stages built on this crate)
//!
//! - [`wavelet::Wavelet`]: `Wavelet::from_name("db4")?` (db1–db10, sym2–sym10, coif1–coif5; an unknown name
//!   errors with the list), `dec_lo()/dec_hi()/rec_lo()/rec_hi()`, `filter_len()`, `max_level(n)`.
//! - [`wpt::WptPlan<T>`] (`T` = `f32` or `f64`): `WptPlan::<f64>::new(&wavelet, n, level, Mode::Symmetric)?`;
//!   `nodes()`, `node_len()`, `output_len()`, `scratch_len()`;
//!   `process_decompose(&x, &mut coeffs, &mut scratch)` (level-L nodes, natural order, node `i` at
//!   `coeffs[i * node_len()..]`); `node_energies(&coeffs, &mut energies)`;
//!   `process_reconstruct_node(&coeffs, i, &mut out_n, &mut scratch)` (node `i` alone, others zeroed, to the input
//!   length), `process_reconstruct_nodes(&coeffs, &mut out_nodes_x_n, &mut scratch)`,
//!   `process_reconstruct(&coeffs, &mut out_n, &mut scratch)`; orders and bands: `frequency_to_natural(p)`,
//!   `natural_to_frequency(i)`, `node_path(i)` (`"ada"`), `path_to_natural("ada")`, `node_band(i, fs)`;
//!   the whole tree (levels 0..=L) for best-basis work: `process_decompose_tree`, `tree_len()`,
//!   `tree_node_offset(l, i)`. [`wpt::energy`] is the sum of squares of a slice.
//!
//! Parity: PyWavelets 1.9 `WaveletPacket` (all wavelets and modes, ≤ 1e-10 in f64).
//! - [`basis::Basis`]: best basis by [`basis::Cost`] (Shannon, log-energy, threshold) on the tree;
//!   `Basis::new(&plan)`, `process_select(&plan, &tree, cost)`, `leaves()`, `process_reconstruct`.
//! - [`denoise::DenoisePlan<T>`]: `DenoisePlan::new(n, &DenoiseOptions { wavelet, level, mode, basis, rule,
//!   thresholding, noise })?`, `process_denoise(&x, &mut out, &mut scratch)` (`&mut self`), `scratch_len()`.
//! - [`metrics`]: `snr_db(&clean, &est)?`, `rmse(&clean, &est)?`.
//! - [`kalman::KalmanPlan`]: `KalmanPlan::new(n, KalmanOptions::default())?` (constant level / velocity, noise
//!   estimated per window by default), `process_window(&x, &mut out, &mut scratch) -> NoiseUsed`.
//! - [`envelope::EnvelopePlan`] (the one envelope implementation): `EnvelopePlan::new(n)?` or
//!   `EnvelopePlan::with_planners(n, &mut planners)?`, optionally `.with_edge_bins(EdgeBins::Drop)` (DC and
//!   Nyquist zeroed) and `.with_band(fs, lo, hi)?` (an FFT-bin mask); `process_analytic`,
//!   `process_envelope(&x, &mut env, &mut scratch)`, the amplitude spectrum
//!   `envelope_spectrum(&x, &mut spectrum /* n/2+1 */, &mut scratch /* Complex<f64>, scratch_len() */)` and the
//!   power spectrum `envelope_power_spectrum` (same buffers), `bin_frequency(k, fs)`.
//! - [`resample`]: [`resample::DecimatorPlan`] / [`resample::Decimator`] (integer factors, scipy's `decimate` FIR) and
//!   [`resample::ResamplerPlan`] / [`resample::Resampler`] (any two rates: scipy's `resample_poly` design as a
//!   rational polyphase filter, or a fractional-delay table; module [`polyphase`]):
//!   `ResamplerPlan::new(51_200.0, 12_000.0)?`, `Resampler::new(&plan)`, `process(&x, &mut y) -> usize`,
//!   `delay()`, `input_position(j)`.
//! - [`fft::FftPlanners`]: the real and complex FFT planners that spectral stages share.
//! - [`real`]: the finite check every stage uses ([`real::all_finite`], [`real::first_non_finite`]) and the
//!   fixed-lane sums ([`real::sum_lanes`], [`real::lane_map_sum`]).
//! - [`window::Windower<T>`]: `Windower::new(channels, len, hop)?`, `push(&interleaved, |win| …)`; the window is
//!   channel-major (`win.channel(c)`), with `index()` and `first_frame()`.

pub mod basis;
pub mod denoise;
pub mod envelope;
pub mod fft;
pub mod kalman;
pub mod metrics;
pub mod polyphase;
pub mod real;
pub mod resample;
pub mod vmd;
pub mod wavelet;
pub mod window;
pub mod wpt;

pub use real::Real;
