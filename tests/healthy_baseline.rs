//! The default bundle's healthy baseline on real recordings (CWRU, `../shared/data/cwru/`): held-out
//! healthy windows stay `normal`; the same healthy vibration four times louder — a machine the bundle has
//! never seen — is never called `normal`: the verdicts that would have been are undecided and say `novel`.
//! Skips (with a message) when the data is absent.

use std::path::{Path, PathBuf};

use robodiag::config::EngineConfig;
use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, Verdict};

fn cwru() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/cwru/npy");
    if dir.join("097_DE.npy").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "skipping: no CWRU data at {} (see ../shared/data/cwru/README.md)",
            dir.display()
        );
        None
    }
}

/// A little-endian f32 `.npy` file (version 1 header), as the data's README describes it.
fn read_npy_f32(path: &Path) -> Vec<f32> {
    match robodiag_io::npy::NpyArray::read(path).unwrap_or_else(|e| panic!("{e}")) {
        robodiag_io::npy::NpyArray {
            data: robodiag_io::npy::NpyData::F32(v),
            ..
        } => v,
        _ => panic!("{}: expected float32 '<f4'", path.display()),
    }
}

fn replay(config: &EngineConfig, x: &[f32], rate: f64) -> (Vec<Verdict>, Engine) {
    let mut engine = Engine::new(config).unwrap();
    let mut out = Vec::new();
    let block = 4096;
    for (seq, chunk) in x.chunks(block).enumerate() {
        let t = (seq * block) as u64 * 1_000_000_000 / rate as u64;
        let b = SampleBlockRef {
            sensor: "097_DE",
            n_channels: 1,
            sample_rate_hz: rate,
            t_first_ns: t,
            sequence: seq as u64,
            channel_names: "",
            samples: chunk,
        };
        engine.push(&b, &mut |v| out.push(*v)).unwrap();
    }
    (out, engine)
}

#[test]
fn healthy_windows_stay_normal_and_an_unseen_machine_is_not_called_normal() {
    let Some(dir) = cwru() else { return };
    let bundle = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default");
    let config = EngineConfig::builtin_default(bundle);
    // The held-out last 30 % of the only healthy recording (48 kHz, decimated by the engine).
    let x = read_npy_f32(&dir.join("097_DE.npy"));
    let held_out = &x[x.len() * 7 / 10..];
    let (v, engine) = replay(&config, held_out, 48_000.0);
    let normal = engine
        .class_names(0)
        .iter()
        .position(|c| c == "normal")
        .expect("the default bundle has a normal class") as u16;
    assert!(v.len() >= 10, "{} verdicts", v.len());
    let healthy = v.iter().filter(|v| v.class_id == Some(normal)).count();
    assert_eq!(healthy, v.len(), "held-out healthy windows are all normal");
    assert!(v.iter().all(|v| !v.novel));

    // Four times louder: the spectrum's shape is unchanged, its level is not; with the baseline no
    // window is normal, and every refusal is marked.
    let loud: Vec<f32> = held_out.iter().map(|s| s * 4.0).collect();
    let (v, _) = replay(&config, &loud, 48_000.0);
    assert!(v.iter().all(|v| v.class_id != Some(normal)));
    assert!(v.iter().all(|v| !v.novel || v.class_id.is_none()));
    let novel = v.iter().filter(|v| v.novel).count();

    // Without the baseline the same windows are called normal: that is what the baseline prevents.
    let mut off = config.clone();
    off.fusion.healthy_baseline = Some(false);
    let (v_off, _) = replay(&off, &loud, 48_000.0);
    let called_normal = v_off.iter().filter(|v| v.class_id == Some(normal)).count();
    assert!(v_off.iter().all(|v| !v.novel));
    assert_eq!(
        novel, called_normal,
        "each window the baseline refused was a normal verdict without it"
    );
    assert!(
        called_normal > 0,
        "the loud healthy signal should fool the classifiers (else this test shows nothing)"
    );
}
