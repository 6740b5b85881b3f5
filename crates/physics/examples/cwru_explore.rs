//! Scratch exploration on CWRU (not part of the API).
use robodiag_features::bearing::BearingGeometry;
use robodiag_io::npy::NpyArray;
use robodiag_physics::{PhysicsOptions, PhysicsPlan, Prewhitening};

fn main() {
    let root = robodiag_testkit::shared_data("cwru").unwrap();
    let g = BearingGeometry::SKF_6205;
    let n = 8192;
    for (id, rpm) in [("105", 1797.0), ("130", 1796.0), ("169", 1796.0), ("209", 1797.0), ("097", 1796.0)] {
        let f = if id == "097" { format!("npy/{id}_DE_12k.npy") } else { format!("npy/{id}_DE.npy") };
        let x = NpyArray::read(root.join(f)).unwrap().data.to_f32();
        for (name, pw, hi, lo) in [
            ("default", Prewhitening::Cepstral, None, 500.0),
            ("hi5000", Prewhitening::Cepstral, Some(5000.0), 500.0),
            ("nowhite", Prewhitening::None, None, 500.0),
            ("nowhite-hi5000", Prewhitening::None, Some(5000.0), 500.0),
        ] {
            let mut o = PhysicsOptions::default();
            o.prewhiten = pw;
            o.kurtogram.band_hi_hz = hi;
            o.kurtogram.band_lo_hz = lo;
            let plan = PhysicsPlan::new(o, n, 12_000.0).unwrap();
            let mut s = plan.make_scratch();
            let mut r = plan.make_result();
            let mut out = String::new();
            for w in x.chunks_exact(n).take(4) {
                plan.process(w, rpm / 60.0, &g, &mut s, &mut r).unwrap();
                out += &format!(" {:.1?}@{:.0}/{:.0}K{:.1}", r.statistics(), r.band.centre_hz, r.band.bandwidth_hz, r.band.kurtosis);
            }
            println!("{id} {name}:{out}");
        }
    }
}
