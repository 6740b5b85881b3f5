//! The figures' data against the computations they show: the envelope figure's marked frequencies are
//! the bearing's defect frequencies at the configured speed, drawn as one vertical line each at their
//! place on the axis; the detections circled are the physics stage's; a page of figures references
//! nothing outside itself.

use robodiag_features::bearing::BearingGeometry;
use robodiag_io::score::ReplayTally;
use robodiag_physics::detect::Defect;
use robodiag_physics::speed::SpeedSearch;
use robodiag_physics::{PhysicsOptions, PhysicsPlan};
use robodiag_report::envelope::{DefectFrequency, EnvelopeFigure, defect_markers, vertical_lines};
use robodiag_report::html::external_references;
use robodiag_report::page::{Leaning, ReportInput, SensorFigures, SensorRow, assemble};
use robodiag_report::spectrogram::SpectrogramBuilder;
use robodiag_report::timeline::{TimelineFigure, TimelinePoint};

/// Outer-race impacts (jittered by 1 % of the period) ringing a 3 kHz resonance in noise.
fn outer_race_window(fs: f64, n: usize, rpm: f64, g: &BearingGeometry) -> Vec<f64> {
    let period = 1.0 / g.fault_frequencies(rpm).bpfo;
    let mut s = 11u64;
    let mut uniform = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    };
    let mut x: Vec<f64> = (0..n).map(|_| 0.3 * uniform()).collect();
    let mut k = 0.0;
    while k * period < n as f64 / fs {
        let t0 = (k + 0.035 * uniform()) * period;
        for (i, v) in x.iter_mut().enumerate() {
            let dt = i as f64 / fs - t0;
            if (0.0..0.01).contains(&dt) {
                *v += (-600.0 * dt).exp() * (std::f64::consts::TAU * 3000.0 * dt).sin();
            }
        }
        k += 1.0;
    }
    x
}

#[test]
fn the_envelope_figure_marks_the_fault_frequencies_of_the_configured_bearing_and_speed() {
    let (fs, n, rpm) = (12_000.0, 8192, 1797.0);
    let g = BearingGeometry::SKF_6205;
    let x = outer_race_window(fs, n, rpm, &g);
    // The speed search off: the configured speed, as it is.
    let opts = PhysicsOptions {
        speed: SpeedSearch::default(),
        ..PhysicsOptions::default()
    };
    let plan = PhysicsPlan::new(opts, n, fs).unwrap();
    let (mut scratch, mut result) = (plan.make_scratch(), plan.make_result());
    plan.process(&x, rpm / 60.0, &g, &mut scratch, &mut result)
        .unwrap();
    let thresholds = [3.0; 4];
    let fig = EnvelopeFigure::from_result("outer", &g, &result, thresholds);
    assert!((fig.rpm - rpm).abs() < 1e-9);
    // The data model: exactly the harmonics of fault_frequencies(rpm) that fit on the axis.
    let f = g.fault_frequencies(rpm);
    let want: Vec<(DefectFrequency, f64)> = [
        (DefectFrequency::Ftf, f.ftf, 3),
        (DefectFrequency::Bpfo, f.bpfo, 3),
        (DefectFrequency::Bpfi, f.bpfi, 3),
        (DefectFrequency::Bsf, f.bsf, 6),
    ]
    .iter()
    .flat_map(|&(k, hz, h)| (1..=h).map(move |i| (k, f64::from(i) * hz)))
    .filter(|(_, hz)| *hz <= fig.max_hz)
    .collect();
    let got: Vec<(DefectFrequency, f64)> = fig.markers.iter().map(|m| (m.kind, m.hz)).collect();
    assert_eq!(got, want);
    assert_eq!(
        fig.markers.len(),
        defect_markers(&g, rpm).len(),
        "the axis holds every marker"
    );
    // The detection is the stage's: the outer race over its threshold, its found lines circled.
    let outer = fig
        .defects
        .iter()
        .find(|d| d.defect == Defect::OuterRace)
        .unwrap();
    assert_eq!(
        outer.exceedance_db,
        result.detection(Defect::OuterRace).statistic_db - thresholds[1]
    );
    assert!(outer.detected() && !outer.found_hz.is_empty(), "{outer:?}");
    for hz in &outer.found_hz {
        assert!(
            (1..=3)
                .any(|h| (hz - f64::from(h) * f.bpfo).abs() <= 0.02 * f64::from(h) * f.bpfo + 1.5),
            "{hz} is no BPFO harmonic"
        );
    }
    // The SVG: one vertical line per marker in its frequency's colour, at its place on the axis
    // (harmonics equally spaced: x(h) − x(1) = (h − 1)(x(2) − x(1)) within the pixel rounding).
    let svg = fig.to_svg().unwrap();
    for kind in DefectFrequency::ALL {
        let xs = vertical_lines(&svg, kind.colour());
        let n = fig.markers.iter().filter(|m| m.kind == kind).count();
        assert_eq!(xs.len(), n, "{kind:?}: {xs:?}");
        if xs.len() >= 3 {
            let step = (xs[1] - xs[0]) as f64;
            for (h, x) in xs.iter().enumerate() {
                let expect = xs[0] as f64 + h as f64 * step;
                assert!(
                    (*x as f64 - expect).abs() <= 1.0 + h as f64,
                    "{kind:?} {xs:?}"
                );
            }
        }
        let first = fig
            .markers
            .iter()
            .find(|m| m.kind == kind && m.harmonic == 1)
            .unwrap();
        assert!(svg.contains(&format!("{} {:.1} Hz", kind.name(), first.hz)));
    }
    // BPFO lies at 3.585 orders, BPFI at 5.415: their lines stand in that proportion from 0 Hz.
    let bpfo = vertical_lines(&svg, DefectFrequency::Bpfo.colour());
    let bpfi = vertical_lines(&svg, DefectFrequency::Bpfi.colour());
    let step_o = (bpfo[1] - bpfo[0]) as f64;
    let step_i = (bpfi[1] - bpfi[0]) as f64;
    assert!(
        (step_i / step_o - f.bpfi / f.bpfo).abs() < 0.03,
        "{step_i} / {step_o}"
    );
    // The detected outer race is circled.
    assert!(svg.contains("<circle"), "no detection circled");
    // Drawn over the spectrum its detection was found in: the whole range's when the broadband search
    // found it, else the kurtogram band's (the same figure as above).
    let w = EnvelopeFigure::for_window("outer", &plan, &x, &g, &result, thresholds).unwrap();
    let strongest = fig
        .defects
        .iter()
        .max_by(|a, b| a.exceedance_db.total_cmp(&b.exceedance_db))
        .unwrap();
    assert_eq!(
        w.whole_range,
        result.from_broadband[strongest.defect.index()]
    );
    if !w.whole_range {
        assert_eq!(w, fig);
    }
    assert_eq!(w.markers, fig.markers);
    assert_eq!(w.defects, fig.defects);
}

#[test]
fn a_page_of_figures_references_nothing_outside_itself() {
    let mut tally = ReplayTally::default();
    tally.add(Some("outer"), false, Some("outer"));
    tally.add(None, false, Some("inner"));
    tally.add_component(Some("outer_race"), "outer_race");
    let mut sp = SpectrogramBuilder::new(12_000.0, 24_000);
    sp.push((0..24_000).map(|i| (f64::from(i) * 0.7).sin()));
    let timeline = TimelineFigure {
        title: "s".into(),
        classes: vec!["outer".into(), "inner".into()],
        components: vec![],
        points: (0..2)
            .map(|i| TimelinePoint {
                t_s: f64::from(i),
                class: (i == 0).then_some(0),
                label: Some(usize::try_from(i).unwrap()),
                component: None,
                label_component: None,
                belief: 0.8,
                conflict: 0.2,
                alarm: robodiag::AlarmLevel::Ok,
            })
            .collect(),
        stride: 1,
    };
    let input = ReportInput {
        facts: vec![("log".into(), "x.mcap".into())],
        summary_text: "summary".into(),
        tally: &tally,
        sensor_rows: vec![SensorRow {
            name: "s".into(),
            windows: 2,
            undecided: 1,
            labelled: 2,
            right: 1,
            top_class: "outer (1)".into(),
            alarm: "OK".into(),
            detailed: true,
        }],
        sensors: vec![SensorFigures {
            name: "s".into(),
            timeline,
            spectrogram: sp.finish("s: spectrogram"),
        }],
        sensors_note: String::new(),
        envelopes: vec![],
        envelopes_note: "none".into(),
        leaning: Leaning::Unavailable("no forest".into()),
    };
    let html = assemble("t", &input).unwrap().to_html();
    assert_eq!(external_references(&html), Vec::<String>::new());
    assert_eq!(
        html.matches("<svg").count(),
        3,
        "confusion, timeline, spectrogram"
    );
    // The per-class table is the tally's class_report.
    let r = tally.class_report().unwrap();
    assert!(html.contains(&format!("{:.3}", r.macro_avg.f1)));
    assert!(html.contains("component 100.00 %"));
}
