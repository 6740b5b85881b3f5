//! On the CWRU recordings (`../shared/data/cwru/`, skipped when absent): the `bearing-physics` fault-band
//! features put the largest envelope level at the labelled fault's frequency (BPFO for outer-race, BPFI for
//! inner-race recordings, among BPFO / BPFI / 2×BSF) for most windows. Prints the fractions.

use std::path::PathBuf;

use robodiag_features::extractor::{FeatureExtractor, WindowContext};
use robodiag_features::spec::PipelineSpec;

fn data_dir() -> Option<PathBuf> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = root.join("../shared/data/cwru");
    dir.join("manifest.json").exists().then_some(dir)
}

/// A minimal reader for 1-D little-endian float32 `.npy` files (the CWRU layout).
fn read_f4_1d(path: &std::path::Path) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(&bytes[..6], b"\x93NUMPY", "{}", path.display());
    let major = bytes[6];
    let (hlen, off) = if major == 1 {
        (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10)
    } else {
        (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        )
    };
    let header = std::str::from_utf8(&bytes[off..off + hlen]).unwrap();
    assert!(
        header.contains("'<f4'") && header.contains("False"),
        "{header}"
    );
    bytes[off + hlen..]
        .chunks_exact(4)
        .map(|c| f64::from(f32::from_le_bytes([c[0], c[1], c[2], c[3]])))
        .collect()
}

#[test]
fn fault_bands_peak_at_the_labelled_fault() {
    let Some(dir) = data_dir() else {
        println!("SKIP: ../shared/data/cwru not found; the CWRU fault-band check did not run");
        return;
    };
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    let spec = PipelineSpec::builtin("bearing-physics").unwrap();
    let names = spec.feature_names();
    let col = |n: &str| names.iter().position(|x| x == n).unwrap();
    let (bpfo, bpfi, bsf2) = (col("fb_bpfo"), col("fb_bpfi"), col("fb_2bsf"));
    let mut fx = FeatureExtractor::new(&spec, 12_000.0).unwrap();
    let mut row = vec![0.0; fx.n_features()];
    let (mut hits, mut totals) = ([0usize; 2], [0usize; 2]);
    for rec in manifest["recordings"].as_array().unwrap() {
        let label = rec["label"].as_str().unwrap();
        let which = match label {
            "outer" => 0,
            "inner" => 1,
            _ => continue,
        };
        let id = rec["id"].as_str().unwrap();
        let x = read_f4_1d(&dir.join(format!("npy/{id}_DE.npy")));
        let ctx = WindowContext {
            rpm: rec["rpm"].as_f64(),
        };
        let (mut h, mut t) = (0, 0);
        let mut start = 0;
        while start + fx.window_len() <= x.len() {
            fx.process_window(&[&x[start..start + fx.window_len()]], &ctx, &mut row)
                .unwrap();
            let want = if which == 0 { bpfo } else { bpfi };
            let best = [bpfo, bpfi, bsf2]
                .into_iter()
                .max_by(|&a, &b| row[a].total_cmp(&row[b]))
                .unwrap();
            h += usize::from(best == want);
            t += 1;
            start += fx.hop();
        }
        println!("cwru {id} {label}: {h}/{t} windows peak at the labelled fault frequency");
        hits[which] += h;
        totals[which] += t;
    }
    let frac = |i: usize| hits[i] as f64 / totals[i] as f64;
    println!(
        "cwru fault bands: outer race {}/{} = {:.3}, inner race {}/{} = {:.3}",
        hits[0],
        totals[0],
        frac(0),
        hits[1],
        totals[1],
        frac(1)
    );
    assert!(totals[0] > 100 && totals[1] > 100);
    assert!(frac(0) > 0.5, "outer race: {}", frac(0));
    assert!(frac(1) > 0.5, "inner race: {}", frac(1));
}
