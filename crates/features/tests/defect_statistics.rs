//! The `defect-statistics` block: the physics stage's detection statistics as features, on simulated
//! bearings (no recordings needed).

use robodiag_features::extractor::{FeatureError, FeatureExtractor, WindowContext};
use robodiag_features::spec::PipelineSpec;
use robodiag_physics::bearing::BearingGeometry;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};
use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};

const FS: f64 = 12_000.0;
const RPM: f64 = 1797.0;

fn spec(extra: &str) -> PipelineSpec {
    PipelineSpec::from_toml_str(&format!(
        "name = \"ds\"\nwindow = 2048\nhop = 2048\nchannels = [\"vibration\"]\n\
         [[blocks]]\nkind = \"defect-statistics\"\nchannel = \"vibration\"\n{extra}"
    ))
    .unwrap()
}

fn windows(fault: BearingFault, seed: u64) -> Vec<Vec<f64>> {
    let x = simulate_bearing(&BearingSimOptions {
        fault,
        diameter_in: 0.014,
        rpm: RPM,
        fs: FS,
        seconds: 2.0,
        seed,
        ..Default::default()
    })
    .unwrap();
    x.chunks_exact(2048)
        .map(|w| w.iter().map(|&v| f64::from(v)).collect())
        .collect()
}

#[test]
fn names_follow_the_physics_stage_defects() {
    let s = spec("");
    assert_eq!(
        s.feature_names(),
        [
            "ds_inner_race_db",
            "ds_outer_race_db",
            "ds_ball_db",
            "ds_cage_db",
            "ds_band_kurtosis"
        ]
    );
}

#[test]
fn each_fault_raises_its_own_statistic_most() {
    let mut fx = FeatureExtractor::new(&spec(""), FS).unwrap();
    let ctx = WindowContext { rpm: Some(RPM) };
    let mut row = vec![0.0; fx.n_features()];
    for (fault, want) in [(BearingFault::Inner, 0), (BearingFault::Outer, 1)] {
        let ws = windows(fault, 3);
        let mut wins = 0;
        for w in &ws {
            fx.process_window(&[w], &ctx, &mut row).unwrap();
            assert!(row.iter().all(|v| v.is_finite()), "{row:?}");
            let best = (0..3).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
            wins += usize::from(best == want && row[want] > 3.0);
        }
        assert!(
            wins * 10 >= ws.len() * 8,
            "{fault:?}: its statistic led in {wins} of {} windows",
            ws.len()
        );
    }
    // A healthy bearing: no family stands out as a fault's does.
    for w in &windows(BearingFault::Normal, 4) {
        fx.process_window(&[w], &ctx, &mut row).unwrap();
        assert!(row[..3].iter().all(|&v| v < 3.0), "{row:?}");
    }
}

#[test]
fn the_block_is_the_engines_physics_stage() {
    let geometry = BearingGeometry {
        balls: 8,
        ball_diameter: 7.9,
        pitch_diameter: 33.5,
        contact_angle_deg: 0.0,
    };
    let s = spec(
        "speed = \"fixed\"\nrpm = 1500.0\n\
         bearing = { balls = 8, ball_diameter = 7.9, pitch_diameter = 33.5, contact_angle_deg = 0.0 }\n",
    );
    let mut fx = FeatureExtractor::new(&s, FS).unwrap();
    let plan = PhysicsPlan::new(PhysicsOptions::nominal_speed(), 2048, FS).unwrap();
    let (mut scratch, mut result) = (plan.make_scratch(), plan.make_result());
    let w = &windows(BearingFault::Outer, 5)[2];
    let mut row = vec![0.0; 5];
    // The label's rpm is ignored with `speed = "fixed"`.
    fx.process_window(&[w], &WindowContext { rpm: Some(900.0) }, &mut row)
        .unwrap();
    plan.process(w, 1500.0 / 60.0, &geometry, &mut scratch, &mut result)
        .unwrap();
    let want: Vec<f64> = robodiag_physics::detect::Defect::ALL
        .iter()
        .map(|&d| result.detection(d).statistic_db)
        .chain([result.band.kurtosis])
        .collect();
    assert_eq!(row, want);
}

#[test]
fn a_missing_speed_or_a_bad_bearing_is_refused_naming_the_block() {
    let mut fx = FeatureExtractor::new(&spec(""), FS).unwrap();
    let w = &windows(BearingFault::Normal, 1)[0];
    let mut row = vec![0.0; 5];
    let e = fx
        .process_window(&[w], &WindowContext::default(), &mut row)
        .unwrap_err();
    assert!(
        matches!(
            e,
            FeatureError::MissingRpm {
                block: 0,
                kind: "defect-statistics"
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("defect-statistics"), "{e}");
    let e = PipelineSpec::from_toml_str(
        "name = \"ds\"\nwindow = 2048\nhop = 2048\nchannels = [\"vibration\"]\n\
         [[blocks]]\nkind = \"defect-statistics\"\nchannel = \"vibration\"\nspeed = \"fixed\"\n",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("blocks[0].rpm"), "{e}");
    let e = PipelineSpec::from_toml_str(
        "name = \"ds\"\nwindow = 2048\nhop = 2048\nchannels = [\"vibration\"]\n\
         [[blocks]]\nkind = \"defect-statistics\"\nchannel = \"vibration\"\n\
         bearing = { balls = 0, ball_diameter = 1.0, pitch_diameter = 2.0, contact_angle_deg = 0.0 }\n",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("blocks[0].bearing"), "{e}");
}
