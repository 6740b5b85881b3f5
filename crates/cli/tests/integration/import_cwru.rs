//! `robodiag import cwru`: the full data set read back bit-exactly, labels against the manifest,
//! selection and slicing (`*_real_data`: they need the real recordings and skip without them), and
//! the import and its error cases on a small fake data set (everywhere).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use robodiag_io::log::LogReader;
use robodiag_io::npy::{NpyArray, NpyData};
use robodiag_sim::import::{CwruImport, ImportError, import_cwru, read_manifest};
use sha2::{Digest, Sha256};

/// The shared CWRU data set (`../shared/data/cwru`, or `$ROBODIAG_SHARED_DATA/cwru`), when it is there.
fn cwru_dir() -> Option<PathBuf> {
    let dir = robodiag_testkit::shared_data("cwru").filter(|d| d.join("manifest.json").is_file());
    if dir.is_none() {
        eprintln!("skipping: the shared CWRU data is not here");
    }
    dir
}

fn args(dir: &Path, out: &Path) -> CwruImport {
    CwruImport {
        dir: dir.to_path_buf(),
        out: out.to_path_buf(),
        labels: vec![],
        loads: vec![],
        ids: vec![],
        channels: vec!["DE".into(), "FE".into()],
        start: 0.0,
        duration: None,
        normal_12k: false,
        compression: "zstd".into(),
        block_frames: 256,
    }
}

#[test]
fn full_cwru_import_is_bit_exact_with_manifest_labels_real_data() {
    let Some(dir) = cwru_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("cwru.mcap");
    let mut a = args(&dir, &out);
    a.channels = vec!["DE".into(), "FE".into(), "BA".into()];
    let summary = import_cwru(&a).unwrap();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let recs = manifest["recordings"].as_array().unwrap();
    assert_eq!(summary.recordings, recs.len());
    let n_files: usize = recs
        .iter()
        .map(|r| r["channels"].as_object().unwrap().len())
        .sum();
    assert_eq!(summary.sensors, n_files);

    let reader = LogReader::open(&out).unwrap();
    let mut by_sensor: BTreeMap<String, Vec<f32>> = BTreeMap::new();
    let mut rates: BTreeMap<String, f64> = BTreeMap::new();
    for b in reader.blocks() {
        let b = b.unwrap();
        assert_eq!(b.channels.len(), 1);
        assert!(b.sensor.ends_with(&format!("_{}", b.channels[0])));
        by_sensor
            .entry(b.sensor.clone())
            .or_default()
            .extend_from_slice(&b.samples);
        rates.insert(b.sensor.clone(), b.sample_rate_hz);
    }
    assert_eq!(by_sensor.len(), n_files);
    for r in recs {
        let id = r["id"].as_str().unwrap();
        for (ch, info) in r["channels"].as_object().unwrap() {
            let sensor = format!("{id}_{ch}");
            let npy = NpyArray::read(dir.join(info["file"].as_str().unwrap())).unwrap();
            let NpyData::F32(expected) = npy.data else {
                panic!("{sensor}: not f32")
            };
            let got = &by_sensor[&sensor];
            assert_eq!(
                got.len(),
                r["n_samples"].as_u64().unwrap() as usize,
                "{sensor}"
            );
            assert_eq!(got.len(), expected.len(), "{sensor}");
            assert!(
                got.iter()
                    .zip(&expected)
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{sensor}: samples differ"
            );
            assert_eq!(
                rates[&sensor],
                r["sample_rate"].as_f64().unwrap(),
                "{sensor}"
            );
            let label = &reader.labels()[&sensor];
            let kind = r["label"].as_str().unwrap();
            assert_eq!(label.fault, kind);
            assert_eq!(label.source, format!("cwru:{id}"));
            assert_eq!(label.load_hp, r["load_hp"].as_u64().map(|v| v as u32));
            assert_eq!(label.rpm, r["rpm"].as_f64());
            if kind == "normal" {
                assert_eq!(label.class, "normal");
                assert_eq!(label.diameter_in, None);
            } else {
                let d = r["fault_diameter_in"].as_f64().unwrap();
                assert_eq!(label.diameter_in, Some(d));
                assert_eq!(label.class, format!("{kind}_{d:.3}"));
            }
        }
    }
    // 097 is the native 48 kHz recording by default.
    assert_eq!(rates["097_DE"], 48_000.0);
    assert_eq!(by_sensor["097_DE"].len(), 243_938);
    assert_eq!(reader.labels()["105_DE"].class, "inner_0.007");
    assert_eq!(reader.labels()["234_FE"].class, "outer_0.021");
}

#[test]
fn selection_slicing_and_normal_12k_real_data() {
    let Some(dir) = cwru_dir() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("sel.mcap");
    let mut a = args(&dir, &out);
    a.labels = vec!["normal".into(), "inner".into()];
    a.loads = vec![0];
    a.channels = vec!["DE".into()];
    a.normal_12k = true;
    a.start = 0.7;
    a.duration = Some(2.0);
    a.compression = "lz4".into();
    let summary = import_cwru(&a).unwrap();
    // normal 097, inner 105, 169, 209 at 0 hp.
    assert_eq!(summary.recordings, 4);
    let r = LogReader::open(&out).unwrap();
    let sensors = r.sensors();
    let names: Vec<&str> = sensors.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, vec!["097_DE", "105_DE", "169_DE", "209_DE"]);
    let npy = NpyArray::read(dir.join("npy/097_DE_12k.npy")).unwrap();
    let NpyData::F32(full) = npy.data else {
        panic!()
    };
    // The slice starts at floor(0.7 n); 097's 12 kHz file has only 0.3 * 60985 samples (1.52 s) left.
    let first = (0.7 * full.len() as f64).floor() as usize;
    let len = (full.len() - first).min(24_000);
    assert_eq!(len, 18_296);
    assert!(sensors.iter().all(|s| s.sample_rate_hz == 12_000.0));
    assert_eq!(
        sensors.iter().map(|s| s.frames).collect::<Vec<_>>(),
        vec![18_296, 24_000, 24_000, 24_000]
    );
    let got: Vec<f32> = r
        .blocks_of(&["097_DE"])
        .flat_map(|b| b.unwrap().samples)
        .collect();
    assert_eq!(got, full[first..first + len]);
    assert_eq!(
        r.labels()["097_DE"].extra["slice_first_sample"],
        first.to_string()
    );
    // Recordings follow each other: a 1.52 s slice -> the next starts ceil(1.52) + 1 = 3 s later.
    assert_eq!(sensors[1].t_first_ns, 3_000_000_000);

    let mut b = args(&dir, &out);
    b.ids = vec!["105".into(), "97".into()];
    b.channels = vec!["FE".into()];
    let s = import_cwru(&b).unwrap();
    assert_eq!((s.recordings, s.sensors), (2, 2));
    let r = LogReader::open(&out).unwrap();
    assert_eq!(r.sensors()[0].name, "097_FE");
    assert_eq!(r.sensors()[0].sample_rate_hz, 48_000.0);
    let m = read_manifest(&dir).unwrap();
    assert_eq!(m.recordings.len(), 37);
}

/// A small fake data set: two recordings, one channel each.
fn fake_set(dir: &Path) {
    std::fs::create_dir_all(dir.join("npy")).unwrap();
    let mut recs = Vec::new();
    for (id, label, d) in [("001", "normal", 0.0), ("002", "ball", 0.014)] {
        let path = dir.join(format!("npy/{id}_DE.npy"));
        let data: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.1).sin()).collect();
        NpyArray {
            shape: vec![1000],
            data: NpyData::F32(data),
        }
        .write(&path)
        .unwrap();
        let sha = Sha256::digest(std::fs::read(&path).unwrap())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect::<String>();
        recs.push(serde_json::json!({
            "id": id, "label": label, "fault_diameter_in": d, "load_hp": 1, "rpm": 1772,
            "sample_rate": 12000, "n_samples": 1000,
            "channels": {"DE": {"file": format!("npy/{id}_DE.npy"), "dtype": "<f4", "shape": [1000], "sha256": sha}}
        }));
    }
    let m = serde_json::json!({"recordings": recs});
    std::fs::write(
        dir.join("manifest.json"),
        serde_json::to_vec_pretty(&m).unwrap(),
    )
    .unwrap();
}

fn set_manifest_field(dir: &Path, id: usize, f: impl FnOnce(&mut serde_json::Value)) {
    let p = dir.join("manifest.json");
    let mut m: serde_json::Value = serde_json::from_slice(&std::fs::read(&p).unwrap()).unwrap();
    f(&mut m["recordings"][id]);
    std::fs::write(&p, serde_json::to_vec(&m).unwrap()).unwrap();
}

#[test]
fn fake_set_imports_and_labels() {
    let tmp = tempfile::tempdir().unwrap();
    fake_set(tmp.path());
    let out = tmp.path().join("o.mcap");
    let mut a = args(tmp.path(), &out);
    a.block_frames = 300;
    let s = import_cwru(&a).unwrap();
    assert_eq!((s.recordings, s.sensors, s.frames), (2, 2, 2000));
    let r = LogReader::open(&out).unwrap();
    assert_eq!(r.labels()["002_DE"].class, "ball_0.014");
    assert_eq!(r.labels()["001_DE"].class, "normal");
    assert_eq!(r.labels()["001_DE"].diameter_in, None);
    assert_eq!(
        r.blocks().map(|b| b.unwrap().frames()).collect::<Vec<_>>(),
        vec![300, 300, 300, 100, 300, 300, 300, 100]
    );
}

fn expect_err(dir: &Path, a: &CwruImport, needle: &str) -> ImportError {
    let _ = dir;
    let err = import_cwru(a).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains(needle),
        "{text:?} does not contain {needle:?}"
    );
    assert!(!text.contains('\n'), "{text}");
    err
}

#[test]
fn error_cases_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let out = dir.join("o.mcap");
    let a = args(dir, &out);

    // No manifest.
    let e = expect_err(dir, &a, "manifest.json");
    assert!(matches!(e, ImportError::Io { .. }));

    // A missing file named by the manifest.
    fake_set(dir);
    std::fs::remove_file(dir.join("npy/002_DE.npy")).unwrap();
    let e = expect_err(dir, &a, "002_DE.npy");
    assert!(matches!(e, ImportError::Io { .. }));

    // A sha256 mismatch.
    fake_set(dir);
    set_manifest_field(dir, 1, |r| {
        r["channels"]["DE"]["sha256"] = "00".repeat(32).into()
    });
    let e = expect_err(dir, &a, "002_DE.npy: sha256 mismatch");
    assert!(matches!(e, ImportError::Sha256 { .. }));

    // A float64 file (with a matching sha256): wrong dtype.
    fake_set(dir);
    let p = dir.join("npy/001_DE.npy");
    NpyArray {
        shape: vec![1000],
        data: NpyData::F64(vec![0.5; 1000]),
    }
    .write(&p)
    .unwrap();
    let sha: String = Sha256::digest(std::fs::read(&p).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    set_manifest_field(dir, 0, |r| r["channels"]["DE"]["sha256"] = sha.into());
    let e = expect_err(dir, &a, "001_DE.npy: wrong dtype");
    assert!(matches!(e, ImportError::Dtype { .. }));

    // The manifest says another dtype.
    fake_set(dir);
    set_manifest_field(dir, 0, |r| r["channels"]["DE"]["dtype"] = "<i2".into());
    expect_err(dir, &a, "dtype is not <f4");

    // A shape that differs from the manifest.
    fake_set(dir);
    set_manifest_field(dir, 1, |r| r["n_samples"] = 999.into());
    let e = expect_err(dir, &a, "002_DE.npy: shape [1000]");
    assert!(matches!(e, ImportError::Shape { .. }));

    // Malformed JSON, and a missing field.
    std::fs::write(dir.join("manifest.json"), b"{\"recordings\": [").unwrap();
    let e = expect_err(dir, &a, "manifest.json: bad manifest");
    assert!(matches!(e, ImportError::Manifest { .. }));
    fake_set(dir);
    set_manifest_field(dir, 0, |r| {
        r.as_object_mut().unwrap().remove("sample_rate");
    });
    expect_err(dir, &a, "sample_rate");

    // Options.
    fake_set(dir);
    let mut b = a.clone();
    b.compression = "brotli".into();
    expect_err(dir, &b, "--compression");
    let mut b = a.clone();
    b.start = 1.5;
    expect_err(dir, &b, "--start");
    let mut b = a.clone();
    b.labels = vec!["cracked".into()];
    expect_err(dir, &b, "--labels");
    let mut b = a.clone();
    b.loads = vec![3];
    let e = expect_err(dir, &b, "no recording matches");
    assert!(matches!(e, ImportError::NothingSelected { .. }));
    // Recordings selected but none has the channel: nothing written, no log created.
    let _ = std::fs::remove_file(&out);
    let mut b = a.clone();
    b.channels = vec!["BA".into()];
    let e = expect_err(
        dir,
        &b,
        "no selected recording has any of the channels [\"BA\"]",
    );
    assert!(matches!(e, ImportError::NoChannelSelected { .. }));
    assert!(!out.exists());
}
