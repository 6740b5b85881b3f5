//! Scratch exploration (not part of the crate's API).
use robodiag_features::bearing::BearingGeometry;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};
use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};

fn main() {
    for (fs, rpm, geom) in [
        (12_000.0, 1797.0, BearingGeometry::SKF_6205),
        (48_000.0, 1200.0, BearingGeometry::new(12, 7.94, 38.5, 0.0).unwrap()),
    ] {
        let n = 8192;
        let plan = PhysicsPlan::new(PhysicsOptions::default(), n, fs).unwrap();
        let mut s = plan.make_scratch();
        let mut r = plan.make_result();
        for fault in [BearingFault::Normal, BearingFault::Outer, BearingFault::Inner, BearingFault::Ball] {
            let o = BearingSimOptions { fault, fs, rpm, seconds: 3.0, geometry: geom, resonance_hz: if fs > 20_000.0 { 8000.0 } else { 3000.0 }, ..Default::default() };
            let x = simulate_bearing(&o).unwrap();
            for w in 0..3 {
                plan.process(&x[w * n..(w + 1) * n], rpm / 60.0, &geom, &mut s, &mut r).unwrap();
                println!("fs {fs} {:?} w{w}: stats {:.1?} band c {:.0} bw {:.0} K {:.2}", fault, r.statistics(), r.band.centre_hz, r.band.bandwidth_hz, r.band.kurtosis);
            }
        }
    }
}
