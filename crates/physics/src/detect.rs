//! Defect families in the squared envelope spectrum and their detection statistic.
//!
//! # Families
//!
//! Each [`Defect`] is a family of lines: carriers `h · f_d` for `h = 1 ..= H` ([`DetectionOptions::harmonics`],
//! default 3) and, where the defect is modulated, sidebands `h · f_d ± f_s`:
//!
//! | defect | `f_d` | sidebands `f_s` | why |
//! |---|---|---|---|
//! | outer race | BPFO | none | the defect sits still in the load zone: constant impacts |
//! | inner race | BPFI | shaft `fr` | the defect turns with the shaft through the load zone |
//! | ball | 2 × BSF | cage FTF | a ball defect strikes both races once per spin and travels with the cage |
//! | cage | FTF | none | |
//!
//! The ball family starts at 2×BSF, not BSF: a spall on a ball hits the inner and the outer race once per
//! spin each, so the impact rate is 2×BSF; the odd multiples of BSF only appear when the two impacts differ
//! (Randall & Antoni, MSSP 25 (2011), §2.3).
//!
//! # One line
//!
//! A line expected at `f` is searched for as the largest SES bin within `f ± max(tolerance · f,
//! min_tolerance_bins · df)` (default ±2 % of `f`, at least one bin: slip moves real defect frequencies
//! 1–2 % below the kinematic ones, and the speed estimate has its own error). Its **level** is
//! `20 log10(peak / floor)` dB (the SES is an amplitude spectrum, so this is also the power ratio in dB),
//! where the floor is the median SES over `f ± max(floor_width · f, min_floor_bins · df)` without the
//! search window (default ±10 % of `f`, at least 8 bins): a local noise floor that ignores the peak itself
//! and, being a median, the few other lines that may fall in the band. Levels are clipped to ±100 dB. A line
//! whose search window leaves the spectrum (`f` above Nyquist, or fewer than 4 floor bins) is *out of
//! range* and takes no part.
//!
//! # Shared lines
//!
//! Families of one bearing can meet: on the SKF 6205 the third BPFO harmonic (10.75 orders) lies 0.7 %
//! from the second BPFI (10.83). A line whose search window overlaps that of another defect's carrier
//! (`|f − g| ≤ w(f) + w(g)`, `w` the search half-width, for the carriers `g = k · f_d'` of the inner race,
//! outer race and ball families, `k = 1 ..= H`) is **shared**: a peak there is evidence for either
//! defect, and counting it for both makes an inner-race fault raise the outer race's statistic too. Shared
//! lines are reported but left out of the statistic, unless every line of the family is shared (then all
//! count). The cage's lines are never shared.
//!
//! # The statistic
//!
//! The largest of `m` noise bins stands over their median even without a line, the more so the wider the
//! window — and the window widens with the harmonic (±2 % of 3×BPFI covers several times the bins of ±2 %
//! of BPFI). So each line's level is first taken relative to what noise alone would give: if the SES bins
//! of noise have a Rayleigh amplitude (the squared envelope of Gaussian noise has a complex Gaussian
//! spectrum away from DC), a bin over the median by the factor `r` has `P(bin > r · median) = 2^(−r²)`, and
//! the median of the largest of `m` bins is `r_m = √(−log2(1 − 2^(−1/m)))`, i.e. `null_db(m) = 20 log10
//! r_m` (0 dB for one bin, 6.3 dB for 13). The line's **excess** is `level_db − null_db(m)`.
//!
//! Per defect, the statistic is the **mean over its in-range lines of `max(0, excess_db)`** in dB. The
//! mean rewards families whose harmonics and sidebands all stand out, which a lone coincident peak (a shaft
//! harmonic that happens to sit near one carrier) does not; clipping at 0 dB keeps the holes between
//! lines — a line in a trough of the floor — from cancelling the lines that are there. On noise each
//! line's excess is spread around 0 whatever the window, so the statistic's null distribution is narrow
//! and about the same for every window length, and its quantile makes a usable threshold
//! ([`crate::calibration`]). It is 0 when no line is in range.
//!
//! # Averaged spectra
//!
//! A line that stands a few dB over the floor in every window is hidden in any one of them by the noise's
//! spread (the largest of `m` noise bins is 6 dB over their median for `m = 13`). The mean of `N` windows'
//! SES powers keeps the line's level and narrows the floor's spread, so over `N` windows of one steady
//! speed the same family is found at a level one window cannot show — Smith & Randall's benchmark
//! diagnoses whole 10 s records, not 0.7 s windows. [`crate::SesAverage`] keeps that mean; its lines are
//! measured against the null of the mean ([`null_db_averaged`]: for noise the mean power of a bin is a
//! gamma variable of shape `N`, and the median of the largest of `m` is 3.5 dB over the median for `m =
//! 13`, `N = 4`, against 6.3 dB for one window), so each line's excess is again spread around 0 on noise.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::bearing::FaultFrequencies;
use serde::{Deserialize, Serialize};

/// Highest number of harmonics per family.
pub const MAX_HARMONICS: usize = 5;
/// Highest number of lines per family (carriers and two sidebands each).
pub const MAX_LINES: usize = 3 * MAX_HARMONICS;

/// A bearing defect, in the order of [`Defect::ALL`] (also the order of [`crate::evidence::Component`]
/// after `Normal`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Defect {
    /// Inner race (BPFI with ±fr sidebands).
    InnerRace,
    /// Outer race (BPFO).
    OuterRace,
    /// Rolling element (2×BSF with ±FTF sidebands).
    Ball,
    /// Cage (FTF).
    Cage,
}

impl Defect {
    /// All defects, in index order.
    pub const ALL: [Defect; 4] = [Self::InnerRace, Self::OuterRace, Self::Ball, Self::Cage];

    /// Index in [`Defect::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Short name (`inner_race`, `outer_race`, `ball`, `cage`).
    pub fn name(self) -> &'static str {
        match self {
            Self::InnerRace => "inner_race",
            Self::OuterRace => "outer_race",
            Self::Ball => "ball",
            Self::Cage => "cage",
        }
    }

    /// The family's fundamental and sideband spacing in Hz (0 = no sidebands).
    pub fn family(self, f: &FaultFrequencies) -> (f64, f64) {
        match self {
            Self::InnerRace => (f.bpfi, f.shaft),
            Self::OuterRace => (f.bpfo, 0.0),
            Self::Ball => (2.0 * f.bsf, f.ftf),
            Self::Cage => (f.ftf, 0.0),
        }
    }
}

/// How lines are searched for (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectionOptions {
    /// Harmonics `1 ..= H` of each family (`1 ..= MAX_HARMONICS`).
    pub harmonics: usize,
    /// Search half-width as a fraction of the line frequency (`[0, 0.2)`).
    pub tolerance: f64,
    /// Smallest search half-width in SES bins.
    pub min_tolerance_bins: f64,
    /// Noise-floor half-width as a fraction of the line frequency (`(tolerance, 0.5)`).
    pub floor_width: f64,
    /// Smallest noise-floor half-width in SES bins (at least `min_tolerance_bins + 4`).
    pub min_floor_bins: f64,
}

impl Default for DetectionOptions {
    /// 3 harmonics, ±2 % (at least 1 bin) search, ±10 % (at least 8 bins) floor.
    fn default() -> Self {
        Self {
            harmonics: 3,
            tolerance: 0.02,
            min_tolerance_bins: 1.0,
            floor_width: 0.10,
            min_floor_bins: 8.0,
        }
    }
}

/// One line of a family, as found.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LineDetection {
    /// Harmonic number `h` (1-based).
    pub harmonic: u8,
    /// −1 lower sideband, 0 carrier, +1 upper sideband.
    pub sideband: i8,
    /// Where the line should be (Hz).
    pub expected_hz: f64,
    /// The frequency of the largest bin in the search window (Hz); 0 when out of range.
    pub found_hz: f64,
    /// Peak over local floor in dB (±100 dB clip); 0 when out of range.
    pub level_db: f64,
    /// `level_db` minus the median level noise alone would reach in the same window (module docs).
    pub excess_db: f64,
    /// The local floor (median SES amplitude around the line).
    pub floor: f64,
    /// Whether the line was inside the spectrum.
    pub in_range: bool,
    /// Whether another defect's carrier lies within the two lines' search windows (module docs, "Shared
    /// lines"): such a line says nothing about which of the two defects it is, and takes no part in the
    /// statistic unless every line of the family is shared.
    pub shared: bool,
}

/// One defect's detection in one window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DefectDetection {
    /// The defect.
    pub defect: Defect,
    /// The family's fundamental (Hz).
    pub fundamental_hz: f64,
    /// The statistic: mean of `max(0, excess_db)` over the in-range lines (module docs).
    pub statistic_db: f64,
    lines: [LineDetection; MAX_LINES],
    n_lines: usize,
}

impl DefectDetection {
    pub(crate) fn empty(defect: Defect) -> Self {
        Self {
            defect,
            fundamental_hz: 0.0,
            statistic_db: 0.0,
            lines: [LineDetection::default(); MAX_LINES],
            n_lines: 0,
        }
    }

    /// The family's lines, by harmonic, each as lower sideband, carrier, upper sideband when the family has
    /// sidebands.
    pub fn lines(&self) -> &[LineDetection] {
        &self.lines[..self.n_lines]
    }

    /// Number of lines inside the spectrum.
    pub fn lines_in_range(&self) -> usize {
        self.lines().iter().filter(|l| l.in_range).count()
    }

    /// Number of in-range lines at least `db` over their floor.
    pub fn lines_over(&self, db: f64) -> usize {
        self.lines()
            .iter()
            .filter(|l| l.in_range && l.level_db >= db)
            .count()
    }
}

/// Searches one line at `f` Hz in `ses` (bin width `df`), using `floor_buf` (at least `ses.len()`) for the
/// median.
fn search_line(
    ses: &[f64],
    df: f64,
    f: f64,
    opts: &DetectionOptions,
    nulls: NullLevels,
    floor_buf: &mut [f64],
) -> LineDetection {
    let mut line = LineDetection {
        expected_hz: f,
        ..LineDetection::default()
    };
    let last = ses.len() - 1;
    if !(f.is_finite() && f > 0.0) {
        return line;
    }
    let tw = (opts.tolerance * f).max(opts.min_tolerance_bins * df);
    let fw = (opts.floor_width * f).max(opts.min_floor_bins * df);
    let lo = ((f - tw) / df).ceil().max(1.0);
    let hi = ((f + tw) / df).floor();
    if hi > last as f64 || hi < lo {
        return line;
    }
    let (lo, hi) = (lo as usize, hi as usize);
    let flo = (((f - fw) / df).ceil().max(1.0)) as usize;
    let fhi = (((f + fw) / df).floor().min(last as f64)) as usize;
    let mut m = 0;
    for (k, &v) in ses.iter().enumerate().take(fhi + 1).skip(flo) {
        if k < lo || k > hi {
            floor_buf[m] = v;
            m += 1;
        }
    }
    if m < 4 {
        return line;
    }
    let (mut best, mut peak) = (lo, ses[lo]);
    for (k, &v) in ses.iter().enumerate().take(hi + 1).skip(lo + 1) {
        if v > peak {
            best = k;
            peak = v;
        }
    }
    let buf = &mut floor_buf[..m];
    let (_, median, _) = buf.select_nth_unstable_by(m / 2, f64::total_cmp);
    let floor = *median;
    let tiny = 1e-300;
    line.found_hz = best as f64 * df;
    line.floor = floor;
    line.level_db = (20.0 * ((peak + tiny) / (floor + tiny)).log10()).clamp(-100.0, 100.0);
    line.excess_db = line.level_db - nulls.db(hi - lo + 1);
    line.in_range = true;
    line
}

/// The median level (dB over the median) of the largest of `m` Rayleigh bins: `20 log10 √(−log2(1 −
/// 2^(−1/m)))`.
pub fn null_db(m: usize) -> f64 {
    let m = m.max(1) as f64;
    let tail = 1.0 - (-1.0 / m).exp2();
    10.0 * (-tail.log2()).log10()
}

/// [`null_db`] for an SES whose power is the mean of `averages` windows' (module docs, "Averaged
/// spectra"): the median level of the largest of `m` bins whose power is a mean of `averages` independent
/// exponential powers (a gamma variable of shape `averages`), over the median of one. Equals [`null_db`]
/// for `averages <= 1`; falls with `averages` (the floor of a mean spectrum is smoother, so a line need
/// not stand as far over it).
pub fn null_db_averaged(m: usize, averages: usize) -> f64 {
    if averages <= 1 {
        return null_db(m);
    }
    let m = m.max(1) as f64;
    let q_max = gamma_mean_quantile(averages, (-1.0 / m).exp2());
    let q_med = gamma_mean_quantile(averages, 0.5);
    10.0 * (q_max / q_med).log10()
}

/// Search widths the process-wide memo of [`null_db_averaged`] holds, for every mean of 2 to
/// [`crate::MAX_AVERAGED_WINDOWS`] windows.
const MEMO_WIDTHS: usize = 256;
const MEMO_LEN: usize = (crate::MAX_AVERAGED_WINDOWS - 1) * MEMO_WIDTHS;

/// [`null_db_averaged`] by `(k, m)`, as the bits of the level (0: not computed yet). It is a pure
/// function that takes two bisections, and every sensor's stage asks for the same few widths: the first
/// to need one computes it, the rest read it (any thread; a value written twice is the same value).
static AVERAGED_NULLS: [AtomicU64; MEMO_LEN] = [const { AtomicU64::new(0) }; MEMO_LEN];

/// [`null_db_averaged`] through the process-wide memo (the same value, to the bit).
fn null_db_averaged_memo(m: usize, k: usize) -> f64 {
    if !(2..=crate::MAX_AVERAGED_WINDOWS).contains(&k) || m >= MEMO_WIDTHS {
        return null_db_averaged(m, k);
    }
    let slot = &AVERAGED_NULLS[(k - 2) * MEMO_WIDTHS + m];
    match slot.load(Ordering::Relaxed) {
        0 => {
            let v = null_db_averaged(m, k);
            slot.store(v.to_bits(), Ordering::Relaxed);
            v
        }
        bits => f64::from_bits(bits),
    }
}

/// The `p` quantile of the mean of `k` independent unit exponentials (gamma, shape `k`, mean 1), by
/// bisection on its CDF `1 − e^(−kx) Σ_{j<k} (kx)^j / j!`.
fn gamma_mean_quantile(k: usize, p: f64) -> f64 {
    let cdf = |x: f64| {
        let y = k as f64 * x;
        let (mut term, mut sum) = (1.0, 1.0);
        for j in 1..k {
            term *= y / j as f64;
            sum += term;
        }
        1.0 - (-y).exp() * sum
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    while cdf(hi) < p && hi < 1e6 {
        hi *= 2.0;
    }
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The null levels a line search measures its lines against: one window's ([`null_db`], closed form) or
/// a mean of `k` windows' ([`null_db_averaged`], through the process-wide memo, as it takes a bisection).
#[derive(Debug, Clone, Copy)]
pub(crate) struct NullLevels {
    k: usize,
}

impl NullLevels {
    /// One window's SES.
    pub(crate) fn single() -> NullLevels {
        NullLevels { k: 1 }
    }

    /// A mean of `k` windows' SES powers.
    pub(crate) fn averaged(k: usize) -> Self {
        Self { k }
    }

    fn db(self, m: usize) -> f64 {
        if self.k <= 1 {
            null_db(m)
        } else {
            null_db_averaged_memo(m, self.k)
        }
    }
}

/// Fills `out` with `defect`'s lines in `ses` (one window's SES, or the amplitude of a mean of windows'
/// SES powers, as `nulls` says) and its statistic.
#[allow(clippy::too_many_arguments)]
pub(crate) fn detect(
    defect: Defect,
    freqs: &FaultFrequencies,
    ses: &[f64],
    df: f64,
    opts: &DetectionOptions,
    nulls: NullLevels,
    floor_buf: &mut [f64],
    out: &mut DefectDetection,
) {
    let (fd, fs) = defect.family(freqs);
    out.defect = defect;
    out.fundamental_hz = fd;
    out.n_lines = 0;
    let half_width = |f: f64| (opts.tolerance * f).max(opts.min_tolerance_bins * df);
    let (mut sum, mut count) = (0.0, 0usize);
    let (mut shared_sum, mut shared_count) = (0.0, 0usize);
    for h in 1..=opts.harmonics {
        let centre = h as f64 * fd;
        let sides: &[i8] = if fs > 0.0 { &[-1, 0, 1] } else { &[0] };
        for &s in sides {
            let f = centre + f64::from(s) * fs;
            let mut line = search_line(ses, df, f, opts, nulls, floor_buf);
            line.harmonic = h as u8;
            line.sideband = s;
            line.shared = defect != Defect::Cage
                && SHARING.iter().any(|&other| {
                    other != defect
                        && (1..=opts.harmonics).any(|k| {
                            let g = k as f64 * other.family(freqs).0;
                            (f - g).abs() <= half_width(f) + half_width(g)
                        })
                });
            if line.in_range {
                if line.shared {
                    shared_sum += line.excess_db.max(0.0);
                    shared_count += 1;
                } else {
                    sum += line.excess_db.max(0.0);
                    count += 1;
                }
            }
            out.lines[out.n_lines] = line;
            out.n_lines += 1;
        }
    }
    if count == 0 {
        (sum, count) = (shared_sum, shared_count);
    }
    out.statistic_db = if count == 0 { 0.0 } else { sum / count as f64 };
}

/// The defects whose carriers make another family's lines shared (the cage's sit too near DC and too
/// densely to tell anything apart, and its own lines are never called shared).
const SHARING: [Defect; 3] = [Defect::InnerRace, Defect::OuterRace, Defect::Ball];

#[cfg(test)]
mod memo_tests {
    use super::*;

    #[test]
    fn the_memo_gives_the_computed_level_to_the_bit() {
        for k in [2, 4, 64] {
            for m in [1, 7, 13, 255, 256, 300] {
                let first = null_db_averaged_memo(m, k);
                assert_eq!(first.to_bits(), null_db_averaged(m, k).to_bits(), "{k} {m}");
                assert_eq!(
                    null_db_averaged_memo(m, k).to_bits(),
                    first.to_bits(),
                    "{k} {m}"
                );
            }
        }
        assert_eq!(null_db_averaged_memo(5, 1).to_bits(), null_db(5).to_bits());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_over_a_flat_floor_reads_its_ratio() {
        let mut ses = vec![1.0; 1000];
        ses[101] = 10.0; // expected at 100 Hz, 1 % off: inside ±2 %
        let mut buf = vec![0.0; 1000];
        let l = search_line(
            &ses,
            1.0,
            100.0,
            &DetectionOptions::default(),
            NullLevels::single(),
            &mut buf,
        );
        assert!(l.in_range);
        assert_eq!(l.found_hz, 101.0);
        assert!((l.level_db - 20.0).abs() < 1e-9);
        // ±2 Hz at 1 Hz bins: 5 bins searched.
        assert!((l.excess_db - (20.0 - null_db(5))).abs() < 1e-9);
        // 3 % off: outside the window, the floor reads 0 dB.
        let l = search_line(
            &ses,
            1.0,
            97.5,
            &DetectionOptions::default(),
            NullLevels::single(),
            &mut buf,
        );
        assert!(l.level_db.abs() < 1e-9, "{l:?}");
        // Above Nyquist.
        let l = search_line(
            &ses,
            1.0,
            990.0,
            &DetectionOptions::default(),
            NullLevels::single(),
            &mut buf,
        );
        assert!(!l.in_range);
    }

    #[test]
    fn the_noise_maximum_grows_with_the_window() {
        assert!(null_db(1).abs() < 1e-12);
        // m = 13: 2^(-1/13) = 0.94807, r² = -log2(0.05193) = 4.2672, 10 log10 = 6.301 dB.
        assert!((null_db(13) - 6.301).abs() < 1e-3, "{}", null_db(13));
        assert!((2..50).all(|m| null_db(m) > null_db(m - 1)));
    }

    #[test]
    fn the_inner_race_family_has_sidebands() {
        let f = FaultFrequencies {
            shaft: 30.0,
            ftf: 12.0,
            bpfo: 100.0,
            bpfi: 144.0,
            bsf: 95.0,
        };
        let mut ses = vec![1.0; 2000];
        for h in 1..=3 {
            ses[144 * h] = 100.0;
            ses[144 * h - 30] = 10.0;
            ses[144 * h + 30] = 10.0;
        }
        let mut buf = vec![0.0; 2000];
        let mut d = DefectDetection::empty(Defect::InnerRace);
        detect(
            Defect::InnerRace,
            &f,
            &ses,
            1.0,
            &DetectionOptions::default(),
            NullLevels::single(),
            &mut buf,
            &mut d,
        );
        assert_eq!(d.lines().len(), 9);
        assert_eq!(d.lines_over(19.0), 9);
        let want: f64 = d.lines().iter().map(|l| l.excess_db).sum::<f64>() / 9.0;
        assert!((d.statistic_db - want).abs() < 1e-9);
        assert!(d.lines().iter().all(|l| l.excess_db > 10.0));
        let mut o = DefectDetection::empty(Defect::OuterRace);
        detect(
            Defect::OuterRace,
            &f,
            &ses,
            1.0,
            &DetectionOptions::default(),
            NullLevels::single(),
            &mut buf,
            &mut o,
        );
        assert_eq!(o.lines().len(), 3);
        assert!(o.statistic_db < 1e-9);
    }

    #[test]
    fn a_line_two_families_share_counts_for_neither() {
        // The SKF 6205's third BPFO harmonic (10.75 orders) and second BPFI (10.83): a peak there alone
        // is no evidence for the outer race.
        let fr = 30.0;
        let f = FaultFrequencies {
            shaft: fr,
            ftf: 0.3983 * fr,
            bpfo: 3.5848 * fr,
            bpfi: 5.4152 * fr,
            bsf: 2.3573 * fr,
        };
        let df = 0.5;
        let mut ses = vec![1.0; 4000];
        // The inner race's carriers only.
        for h in 1..=3 {
            ses[(h as f64 * f.bpfi / df).round() as usize] = 100.0;
        }
        let mut buf = vec![0.0; 4000];
        let opts = DetectionOptions::default();
        let mut o = DefectDetection::empty(Defect::OuterRace);
        detect(
            Defect::OuterRace,
            &f,
            &ses,
            df,
            &opts,
            NullLevels::single(),
            &mut buf,
            &mut o,
        );
        let third = o.lines()[2];
        assert!(third.shared && third.level_db > 30.0, "{third:?}");
        assert!(o.lines()[..2].iter().all(|l| !l.shared));
        assert!(o.statistic_db < 1e-9, "{o:?}");
        let mut i = DefectDetection::empty(Defect::InnerRace);
        detect(
            Defect::InnerRace,
            &f,
            &ses,
            df,
            &opts,
            NullLevels::single(),
            &mut buf,
            &mut i,
        );
        // Its second carrier is shared with the outer race's third harmonic; the others carry it.
        assert!(i.lines().iter().filter(|l| l.shared).count() >= 1);
        assert!(i.statistic_db > 5.0, "{i:?}");
    }

    #[test]
    fn the_null_of_a_mean_spectrum_is_lower_and_one_window_is_the_rayleigh_null() {
        for m in [1, 5, 13, 40] {
            assert!((null_db_averaged(m, 1) - null_db(m)).abs() < 1e-12);
            // The exponential (one window) through the gamma path agrees with the closed form.
            let q = gamma_mean_quantile(1, (-1.0 / m as f64).exp2()) / gamma_mean_quantile(1, 0.5);
            assert!((10.0 * q.log10() - null_db(m)).abs() < 1e-9, "{m}");
        }
        // Gamma(2, mean 1): CDF 1 - e^{-2x}(1 + 2x); its median 0.8391735 (scipy.stats.gamma(2, scale=0.5)).
        assert!((gamma_mean_quantile(2, 0.5) - 0.839_173_5).abs() < 1e-6);
        let (one, four, sixteen) = (
            null_db(13),
            null_db_averaged(13, 4),
            null_db_averaged(13, 16),
        );
        assert!(
            one > four && four > sixteen && sixteen > 0.0,
            "{one} {four} {sixteen}"
        );
        // One bin: its own median, 0 dB.
        assert!(null_db_averaged(1, 8).abs() < 1e-9);
    }
}
