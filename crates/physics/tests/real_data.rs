//! The stage on the CWRU 12 kHz drive-end recordings (skipped when /work/shared/data/cwru is absent).
//!
//! Thresholds come from the calibration procedure only: `Calibration::fit` (α = 1 %, 1 dB guard) on the
//! healthy baseline 097 (its 12 kHz derivative, windows with a 2048-sample hop). No threshold is tuned to
//! the fault recordings. Run with `-- --nocapture` for the per-recording table.

use robodiag_io::npy::NpyArray;
use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::calibration::{Calibration, DEFAULT_ALPHA, DEFAULT_GUARD_DB};
use robodiag_physics::detect::Defect;
use robodiag_physics::evidence::{EvidenceOptions, evidence_masses};
use robodiag_physics::{PhysicsOptions, PhysicsPlan, Prewhitening};
use std::collections::BTreeMap;

const N: usize = 8192;
const FS: f64 = 12_000.0;

#[test]
fn cwru_drive_end_faults_real_data() {
    let Some(root) = robodiag_testkit::shared_data("cwru") else {
        eprintln!("skipped: no shared CWRU data");
        return;
    };
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("manifest.json")).unwrap())
            .unwrap();
    let no_whitening = PhysicsOptions {
        prewhiten: Prewhitening::None,
        ..PhysicsOptions::default()
    };
    let default = run(
        &root,
        &manifest,
        PhysicsOptions::default(),
        "default options",
    );
    let raw = run(&root, &manifest, no_whitening, "no pre-whitening");
    let selection = PhysicsOptions {
        prewhiten: Prewhitening::SelectionOnly,
        ..PhysicsOptions::default()
    };
    let _ = run(
        &root,
        &manifest,
        selection,
        "pre-whitening for the band selection only",
    );
    let ar = PhysicsOptions {
        prewhiten: Prewhitening::Ar { order: 32 },
        ..PhysicsOptions::default()
    };
    let _ = run(&root, &manifest, ar, "AR(32) residual");
    // Envelope analysis should find the inner-race faults of most recordings and the outer-race faults of
    // the 0.007 and 0.021 in recordings. The 0.014 in outer-race recordings (197–200) and the ball faults
    // are reported, not asserted: the CWRU benchmark study of Smith & Randall (MSSP 64–65, 2015) found
    // most of them without a clear envelope signature at the drive end.
    for (table, inner_min) in [(&default, 11), (&raw, 11)] {
        let inner = [
            "105", "106", "107", "108", "169", "170", "171", "172", "209", "210", "211", "212",
        ];
        let found = inner.iter().filter(|id| table[**id]).count();
        assert!(found >= inner_min, "inner race: {found} of 12 recordings");
        for id in ["130", "131", "132", "133", "234", "235", "236", "237"] {
            assert!(table[id], "outer race {id} missed");
        }
    }
}

/// Calibrates and runs the stage with `opts`, prints the table, returns per label (recordings with the
/// right component on most windows, recordings).
fn run(
    root: &std::path::Path,
    manifest: &serde_json::Value,
    opts: PhysicsOptions,
    what: &str,
) -> BTreeMap<String, bool> {
    println!("\n### {what}\n");
    let g = BearingGeometry::SKF_6205;
    let plan = PhysicsPlan::new(opts, N, FS).unwrap();
    let mut s = plan.make_scratch();
    let mut r = plan.make_result();
    let recs = manifest["recordings"].as_array().unwrap();

    // Calibrate on the healthy baseline.
    let normal = recs.iter().find(|e| e["id"] == "097").unwrap();
    let rpm = normal["rpm"].as_f64().unwrap();
    let x = NpyArray::read(root.join("npy/097_DE_12k.npy"))
        .unwrap()
        .data
        .to_f32();
    let mut healthy = Vec::new();
    let mut start = 0;
    while start + N <= x.len() {
        plan.process(&x[start..start + N], rpm / 60.0, &g, &mut s, &mut r)
            .unwrap();
        healthy.push(r.statistics());
        start += 2048;
    }
    let cal = Calibration::fit(&healthy, DEFAULT_ALPHA, DEFAULT_GUARD_DB).unwrap();
    println!(
        "calibration on 097 (12 kHz, {} windows): thresholds {:.2?} dB (inner, outer, ball, cage)",
        cal.n_windows, cal.thresholds_db
    );

    println!(
        "| rec | label | dia | hp | windows | detected as label | top = label | mean stats (in, out, ball, cage) dB | band (kHz) |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let ev = EvidenceOptions::default();
    let mut right = BTreeMap::<String, bool>::new();
    let mut summary = BTreeMap::<&'static str, (usize, usize)>::new();
    for e in recs {
        let (label, defect) = match e["label"].as_str().unwrap() {
            "inner" => ("inner", Defect::InnerRace),
            "outer" => ("outer", Defect::OuterRace),
            "ball" => ("ball", Defect::Ball),
            _ => continue,
        };
        let id = e["id"].as_str().unwrap();
        let rpm = e["rpm"].as_f64().unwrap();
        let file = e["channels"]["DE"]["file"].as_str().unwrap();
        let x = NpyArray::read(root.join(file)).unwrap().data.to_f32();
        let (mut windows, mut detected, mut top_right) = (0, 0, 0);
        let mut mean = [0.0; 4];
        let mut band = 0.0;
        for w in x.chunks_exact(N) {
            plan.process(w, rpm / 60.0, &g, &mut s, &mut r).unwrap();
            windows += 1;
            let ex = cal.exceedances(&r);
            detected += usize::from(ex[defect.index()] > 0.0);
            let m = evidence_masses(&r, &cal, &ev).unwrap();
            let top = (0..5).max_by(|&a, &b| m[a].total_cmp(&m[b])).unwrap();
            top_right += usize::from(top == defect.index() + 1);
            for (a, b) in mean.iter_mut().zip(r.statistics()) {
                *a += b;
            }
            band += r.band.centre_hz;
        }
        let mean = mean.map(|v| v / windows as f64);
        println!(
            "| {id} | {label} | {} | {} | {windows} | {detected} | {top_right} | {mean:.1?} | {:.2} |",
            e["fault_diameter_in"],
            e["load_hp"],
            band / windows as f64 / 1000.0
        );
        right.insert(id.to_owned(), 2 * top_right > windows);
        let t = summary.entry(label).or_default();
        t.0 += usize::from(2 * top_right > windows);
        t.1 += 1;
    }
    println!("recordings with the right component on most windows: {summary:?}");
    right
}
