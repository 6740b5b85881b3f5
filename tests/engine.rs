//! The engine end to end on a synthetic bundle: windows, resets, decimation, groups, determinism, errors.

use robodiag::config::{EngineConfig, SensorConfig};
use robodiag::stream::SampleBlockRef;
use robodiag::{Engine, EngineError, EnginePushError, Verdict};
use robodiag_testkit::{TEST_SPEC_XY, signal, test_bundle};

fn block<'a>(
    sensor: &'a str,
    samples: &'a [f32],
    rate: f64,
    seq: u64,
    t_ns: u64,
) -> SampleBlockRef<'a> {
    SampleBlockRef {
        sensor,
        n_channels: 1,
        sample_rate_hz: rate,
        t_first_ns: t_ns,
        sequence: seq,
        channel_names: "",
        samples,
    }
}

/// Feeds `x` in blocks of `block_len` and returns the verdicts.
fn run(engine: &mut Engine, sensor: &str, x: &[f32], block_len: usize, rate: f64) -> Vec<Verdict> {
    let mut out = Vec::new();
    for (seq, chunk) in x.chunks(block_len).enumerate() {
        let t = (seq * block_len) as u64 * 1_000_000_000 / rate as u64;
        engine
            .push(&block(sensor, chunk, rate, seq as u64, t), &mut |v| {
                out.push(*v)
            })
            .unwrap();
    }
    out
}

fn default_engine(tag: &str) -> Engine {
    Engine::new(&EngineConfig::builtin_default(test_bundle!(tag))).unwrap()
}

#[test]
fn one_verdict_per_window_and_valid_masses() {
    let mut e = default_engine("windows");
    let x = signal(12_000, 1);
    let v = run(&mut e, "s1", &x, 300, 12_000.0);
    // window 256, hop 128: 1 + (12000 - 256) / 128 windows.
    assert_eq!(v.len(), 1 + (12_000 - 256) / 128);
    for (i, verdict) in v.iter().enumerate() {
        assert_eq!(verdict.window, i as u64);
        let sum: f64 = verdict.masses().iter().sum();
        assert!((sum - 1.0).abs() < 1e-9, "masses sum to {sum}");
        assert!(verdict.masses().iter().all(|&m| (0.0..=1.0).contains(&m)));
        assert!(verdict.belief <= verdict.plausibility);
        // Two models: the first window has 2 evidences, then up to 3 windows × 2 models.
        assert_eq!(verdict.evidences, (2 * (i + 1)).min(6) as u32);
    }
    assert_eq!(e.health().windows, v.len() as u64);
    assert_eq!(e.n_sensors(), 1);
    assert_eq!(e.sensor_name(0), "s1");
}

#[test]
fn deterministic_and_independent_of_block_size() {
    let x = signal(9_000, 2);
    let a = run(&mut default_engine("det-a"), "s", &x, 256, 12_000.0);
    let b = run(&mut default_engine("det-b"), "s", &x, 256, 12_000.0);
    assert_eq!(a, b);
    let c = run(&mut default_engine("det-c"), "s", &x, 1000, 12_000.0);
    assert_eq!(a.len(), c.len());
    for (p, q) in a.iter().zip(&c) {
        // Same windows, same masses; only the window's end time is computed from another block start.
        assert_eq!(p.masses, q.masses);
        assert_eq!(p.class_id, q.class_id);
    }
}

#[test]
fn gaps_nan_and_rate_changes_reset_and_are_counted() {
    let mut e = default_engine("resets");
    let x = signal(4_000, 3);
    let mut out = Vec::new();
    let mut sink = |v: &Verdict| out.push(*v);
    e.push(&block("s", &x[..1000], 12_000.0, 0, 0), &mut sink)
        .unwrap();
    // Sequence 5 after 0: a gap.
    let r = e
        .push(&block("s", &x[1000..2000], 12_000.0, 5, 1), &mut sink)
        .unwrap();
    assert!(r.gap && r.reset);
    let mut bad = x[2000..2500].to_vec();
    bad[17] = f32::NAN;
    let r = e
        .push(&block("s", &bad, 12_000.0, 6, 2), &mut sink)
        .unwrap();
    assert_eq!(r.bad_samples, 1);
    assert_eq!(r.windows, 0);
    let r = e
        .push(&block("s", &x[2500..4000], 12_000.0, 7, 3), &mut sink)
        .unwrap();
    assert!(!r.reset);
    let h = e.health().clone();
    assert_eq!((h.gaps, h.bad_samples, h.bad_blocks), (1, 1, 1));

    // Window indices restart after each reset, and the first verdict after a reset fuses one window only.
    let restarts: Vec<u64> = out
        .iter()
        .filter(|v| v.window == 0)
        .map(|v| u64::from(v.evidences))
        .collect();
    assert_eq!(restarts, vec![2, 2, 2]);
    // A rate the pipeline cannot take is refused, counted, and the sensor keeps working afterwards.
    let err = e
        .push(&block("s", &x[..600], 7_000.0, 8, 4), &mut |_| {})
        .unwrap_err();
    assert!(matches!(err, EnginePushError::Block(_)), "{err}");
    assert_eq!(e.health().refused_blocks, 1);
    let mut n = 0;
    e.push(&block("s", &x[..600], 12_000.0, 9, 5), &mut |_| n += 1)
        .unwrap();
    assert_eq!(n, 3);
}

#[test]
fn integer_multiple_rates_are_decimated_and_say_so() {
    let mut e = default_engine("decimate");
    let x = signal(48_000, 4);
    let v = run(&mut e, "fast", &x, 512, 48_000.0);
    assert_eq!(v.len(), 1 + (12_000 - 256) / 128);
    assert!(v.iter().all(|v| v.decimation == 4));
    let mut line = String::new();
    v[0].write_json("fast", e.class_names(0), None, None, &mut line);
    assert!(line.contains("\"decimation\":4"), "{line}");
}

#[test]
fn group_members_fuse_each_others_latest_evidence() {
    let bundle = test_bundle!("group");
    let mut config = EngineConfig::builtin_default(bundle.clone());
    config.default_sensor = Some(SensorConfig {
        bundle: Some(bundle),
        extra_bundles: Vec::new(),
        physics: None,
        physics_from_bundle: None,
        channel: None,
        channels: Default::default(),
        group: Some("{prefix}".into()),
    });
    let mut e = Engine::new(&config).unwrap();
    let (a, b) = (signal(2_000, 5), signal(2_000, 6));
    let mut evidences = Vec::new();
    for (seq, (ca, cb)) in a.chunks(500).zip(b.chunks(500)).enumerate() {
        for (name, chunk) in [("r1_DE", ca), ("r1_FE", cb)] {
            e.push(&block(name, chunk, 12_000.0, seq as u64, 0), &mut |v| {
                evidences.push((v.sensor, v.evidences))
            })
            .unwrap();
        }
    }
    // After both have a window, each verdict fuses its own history plus the other's latest 2 rows.
    let last_de = evidences.iter().rev().find(|(s, _)| *s == 0).unwrap().1;
    let last_fe = evidences.iter().rev().find(|(s, _)| *s == 1).unwrap().1;
    assert_eq!((last_de, last_fe), (8, 8));
}

#[test]
fn refuses_sensors_beyond_the_maximum_and_bad_bundles() {
    let mut config = EngineConfig::builtin_default(test_bundle!("max"));
    config.max_sensors = 1;
    let mut e = Engine::new(&config).unwrap();
    let x = signal(300, 7);
    e.push(&block("a", &x, 12_000.0, 0, 0), &mut |_| {})
        .unwrap();
    let err = e
        .push(&block("b", &x, 12_000.0, 0, 0), &mut |_| {})
        .unwrap_err();
    assert!(
        matches!(err, EnginePushError::SensorRefused { .. }),
        "{err}"
    );
    assert_eq!(e.health().refused_sensor_blocks, 1);

    // A bundle whose recorded hash is not its spec's: refused, naming the bundle.
    let dir = test_bundle!("badhash");
    let path = dir.join("bundle.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut j: serde_json::Value = serde_json::from_str(&text).unwrap();
    j["pipeline"]["hash"] = serde_json::json!("0000");
    std::fs::write(&path, serde_json::to_vec(&j).unwrap()).unwrap();
    let err = Engine::new(&EngineConfig::builtin_default(dir.clone())).unwrap_err();
    assert!(matches!(err, EngineError::Pipeline { .. }), "{err}");
    assert!(
        err.to_string().contains(&dir.display().to_string()),
        "{err}"
    );
    let err = Engine::new(&EngineConfig::builtin_default("/nonexistent/bundle")).unwrap_err();
    assert!(matches!(err, EngineError::Bundle { .. }), "{err}");
}

#[test]
fn a_config_can_pick_a_subset_of_the_bundles_models() {
    let mut config = EngineConfig::builtin_default(test_bundle!("subset"));
    config.fusion.models = Some(vec!["dbn_b".into()]);
    let mut e = Engine::new(&config).unwrap();
    let v = run(&mut e, "s", &signal(2_000, 8), 500, 12_000.0);
    let counts: Vec<u32> = v.iter().map(|v| v.evidences).collect();
    assert_eq!(&counts[..4], &[1, 2, 3, 3]);
    config.fusion.models = Some(vec!["nope".into()]);
    let err = Engine::new(&config).unwrap_err();
    assert!(err.to_string().contains("\"nope\""), "{err}");
}

/// Rewrites the test bundle's `fusion.rule` (and `temporal_window`) in its `bundle.json`.
fn bundle_with_rule(tag: &str, rule: &str, temporal_window: usize) -> std::path::PathBuf {
    let dir = test_bundle!(tag);
    let path = dir.join("bundle.json");
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    json["fusion"]["rule"] = rule.into();
    json["fusion"]["temporal_window"] = temporal_window.into();
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    dir
}

/// Every rule a bundle can name, `pcr5` and `auto` included, loads through the engine and is the rule its
/// verdicts report (the engine once parsed the bundle's rule with the config's parser, which lacked pcr5).
#[test]
fn a_bundle_loads_with_every_fusion_rule() {
    use robodiag::{Rule, RuleChoice};
    let x = signal(4_000, 5);
    let choices = Rule::ALL
        .into_iter()
        .map(RuleChoice::Fixed)
        .chain([RuleChoice::Auto]);
    for choice in choices {
        // PCR5 combines exactly two evidences: the test bundle's two models over one window.
        let window = if choice == RuleChoice::Fixed(Rule::Pcr5) {
            1
        } else {
            3
        };
        let dir = bundle_with_rule(&format!("rule-{choice}"), choice.name(), window);
        let mut e = Engine::new(&EngineConfig::builtin_default(&dir))
            .unwrap_or_else(|err| panic!("rule {choice}: {err}"));
        let v = run(&mut e, "s", &x, 256, 12_000.0);
        assert!(!v.is_empty(), "rule {choice}: no verdicts");
        assert_eq!(e.health().failed_windows, 0, "rule {choice}");
        for verdict in &v {
            match choice {
                RuleChoice::Fixed(rule) => assert_eq!(verdict.rule, Some(rule), "rule {choice}"),
                RuleChoice::Auto => assert!(
                    matches!(verdict.rule, Some(Rule::Dempster | Rule::Improved)),
                    "auto chose {:?}",
                    verdict.rule
                ),
            }
            let sum: f64 = verdict.masses().iter().sum();
            assert!(
                (sum - 1.0).abs() < 1e-9,
                "rule {choice}: masses sum to {sum}"
            );
        }
    }
}

/// A bundle asking PCR5 to combine more than two evidences per verdict is refused at load, naming why.
#[test]
fn pcr5_over_more_than_two_evidences_is_refused_at_load() {
    let dir = bundle_with_rule("rule-pcr5-wide", "pcr5", 3);
    let err = Engine::new(&EngineConfig::builtin_default(&dir)).unwrap_err();
    let text = err.to_string();
    assert!(text.contains("pcr5") && text.contains("6"), "{text}");
}

/// Interleaves channels into frames.
fn interleave(channels: &[&[f32]]) -> Vec<f32> {
    let n = channels[0].len();
    (0..n)
        .flat_map(|i| channels.iter().map(move |c| c[i]))
        .collect()
}

/// Feeds interleaved frames of `n_channels` channels named `names`, in blocks of 250 frames.
fn run_named(
    engine: &mut Engine,
    frames: &[f32],
    n_channels: usize,
    names: &str,
) -> Result<Vec<Verdict>, EnginePushError> {
    let mut out = Vec::new();
    for (seq, chunk) in frames.chunks(250 * n_channels).enumerate() {
        let b = SampleBlockRef {
            sensor: "arm",
            n_channels,
            sample_rate_hz: 12_000.0,
            t_first_ns: seq as u64 * 250 * 1_000_000_000 / 12_000,
            sequence: seq as u64,
            channel_names: names,
            samples: chunk,
        };
        engine.push(&b, &mut |v| out.push(*v))?;
    }
    Ok(out)
}

#[test]
fn channels_are_matched_by_name_whatever_their_order() {
    let bundle = test_bundle!("xy-order", TEST_SPEC_XY);
    let (x, y, z) = (signal(3_000, 11), signal(3_000, 12), signal(3_000, 13));
    let config = EngineConfig::builtin_default(bundle);
    let mut a = Engine::new(&config).unwrap();
    let reference = run_named(&mut a, &interleave(&[&x, &y]), 2, "x,y").unwrap();
    let mut b = Engine::new(&config).unwrap();
    let swapped = run_named(&mut b, &interleave(&[&z, &y, &x]), 3, "z,y,x").unwrap();
    assert!(!reference.is_empty());
    assert_eq!(reference.len(), swapped.len());
    for (r, s) in reference.iter().zip(&swapped) {
        assert_eq!(r.masses(), s.masses(), "window {}", r.window);
        assert_eq!(r.class_id, s.class_id);
    }
    // Taken by position instead, the swap would change the features (and so the masses).
    let mut c = Engine::new(&config).unwrap();
    let by_position = run_named(&mut c, &interleave(&[&y, &x]), 2, "x,y").unwrap();
    assert!(
        reference
            .iter()
            .zip(&by_position)
            .any(|(r, p)| r.masses() != p.masses())
    );
}

#[test]
fn a_missing_or_unnamed_channel_is_a_clear_error_and_a_map_fixes_it() {
    let bundle = test_bundle!("xy-missing", TEST_SPEC_XY);
    let (x, y) = (signal(1_000, 11), signal(1_000, 12));
    let frames = interleave(&[&x, &y]);
    let mut config = EngineConfig::builtin_default(bundle);
    let mut e = Engine::new(&config).unwrap();
    let err = run_named(&mut e, &frames, 2, "ax,ay")
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("arm") && err.contains("\"x\"") && err.contains("ax, ay"),
        "{err}"
    );
    assert_eq!(e.health().refused_blocks, 1);
    let err = run_named(&mut e, &frames, 2, "").unwrap_err().to_string();
    assert!(err.contains("carry no names"), "{err}");
    config.apply_channel_map(&"x=ax;y=ay".parse().unwrap());
    let mut mapped = Engine::new(&config).unwrap();
    assert!(
        !run_named(&mut mapped, &frames, 2, "ax,ay")
            .unwrap()
            .is_empty()
    );
}

#[test]
fn a_one_channel_pipeline_takes_a_one_channel_sensor_by_any_name() {
    let mut e = default_engine("single-any-name");
    let x = signal(1_000, 3);
    assert!(!run_named(&mut e, &x, 1, "DE").unwrap().is_empty());
}

#[test]
fn a_speed_channel_without_a_valid_speed_gives_undecided_verdicts_not_failures() {
    // The physics evidence alone, its speed from a channel that reads 0 rpm (a stopped or broken
    // tachometer): no window can be analysed, so every verdict is undecided (the vacuous mass), none fails.
    let config = EngineConfig::from_toml_str(
        "[default_sensor]\nbearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }\nrpm = 1500\nchannels = { vibration = \"DE\" }\nspeed_channel = \"speed_rpm\"\n",
        std::path::Path::new("."),
    )
    .unwrap();
    let mut engine = Engine::new(&config).unwrap();
    let x = signal(3 * 8192, 7);
    let speed = vec![0.0f32; x.len()];
    let v = run_named(&mut engine, &interleave(&[&x, &speed]), 2, "DE,speed_rpm").unwrap();
    assert!(!v.is_empty());
    assert!(
        v.iter().all(|v| v.class_id.is_none() && !v.physics),
        "{v:?}"
    );
    assert_eq!(engine.health().failed_windows, 0);
    // A real speed gives the physics evidence back.
    let mut engine = Engine::new(&config).unwrap();
    let speed = vec![1500.0f32; x.len()];
    let v = run_named(&mut engine, &interleave(&[&x, &speed]), 2, "DE,speed_rpm").unwrap();
    assert!(v.iter().all(|v| v.physics), "{v:?}");
}

/// A sensor section with `bundles` (the config's form) and a group.
fn sensor_config(bundles: &[std::path::PathBuf], group: Option<&str>) -> SensorConfig {
    SensorConfig {
        bundle: Some(bundles[0].clone()),
        extra_bundles: bundles[1..].to_vec(),
        physics: None,
        physics_from_bundle: None,
        channel: None,
        channels: Default::default(),
        group: group.map(str::to_owned),
    }
}

#[test]
fn a_sensor_fuses_the_newest_evidence_of_its_other_bundles_and_says_how_many() {
    // Two byte-identical bundles in two directories: the second must not leave the fusion.
    let (a, b) = (test_bundle!("multi-a"), test_bundle!("multi-b"));
    let mut config = EngineConfig::builtin_default(a.clone());
    config.default_sensor = Some(sensor_config(&[a.clone(), b.clone()], None));
    let mut e = Engine::new(&config).unwrap();
    let x = signal(4_000, 8);
    let v = run(&mut e, "s", &x, 500, 12_000.0);
    assert_eq!(
        v.len(),
        1 + (4_000 - 256) / 128,
        "one verdict per window of the first bundle"
    );
    let last = v.last().unwrap();
    // Its own 3 windows × 2 models, and the other bundle's newest window's 2 models.
    assert_eq!(last.evidences, 8);
    let per: Vec<(String, u32)> = last
        .bundle_evidences()
        .map(|(n, c)| (n.to_owned(), c))
        .collect();
    // (Names are kept to 32 bytes in a verdict.)
    let name = |p: &std::path::Path| {
        let n = p.file_name().unwrap().to_str().unwrap();
        n[..n.len().min(32)].to_owned()
    };
    assert_eq!(per, [(name(&a), 6), (name(&b), 2)]);
    let mut line = String::new();
    last.write_json("s", e.class_names(0), None, None, &mut line);
    assert!(
        line.contains(&format!(
            "\"bundles\":{{\"{}\":6,\"{}\":2}}",
            name(&a),
            name(&b)
        )),
        "{line}"
    );
    // The same evidence fused twice sharpens the verdict: never less belief than the first bundle
    // alone on the same windows.
    let alone = run(&mut default_engine("multi-alone"), "s", &x, 500, 12_000.0);
    assert_eq!(alone.len(), v.len());
    assert!(v.last().unwrap().belief >= alone.last().unwrap().belief - 1e-12);

    // A second bundle whose classes the first lacks is refused with a clear error, not fused wrongly.
    let c = test_bundle!("multi-c");
    let path = c.join("bundle.json");
    let mut j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    j["classes"][1] = serde_json::json!("unheard_of");
    std::fs::write(&path, serde_json::to_vec(&j).unwrap()).unwrap();
    let mut config = EngineConfig::builtin_default(a.clone());
    config.default_sensor = Some(sensor_config(&[a.clone(), c], None));
    let mut e = Engine::new(&config).unwrap();
    let err = e
        .push(&block("s", &x[..500], 12_000.0, 0, 0), &mut |_| {})
        .unwrap_err();
    assert!(
        err.to_string()
            .contains("\"unheard_of\" is not one of them"),
        "{err}"
    );
    assert_eq!(e.n_sensors(), 0, "all of the sensor or none of it");
}

#[test]
fn group_members_with_other_bundles_fuse_and_old_evidence_is_dropped_and_counted() {
    let (a, b) = (test_bundle!("xgroup-a"), test_bundle!("xgroup-b"));
    let mut config = EngineConfig::builtin_default(a.clone());
    config.default_sensor = Some(sensor_config(std::slice::from_ref(&a), Some("{prefix}")));
    config.sensors.push((
        "r1_FE".into(),
        sensor_config(std::slice::from_ref(&b), Some("{prefix}")),
    ));
    config.fusion.max_evidence_age_ns = Some(50_000_000);
    let mut e = Engine::new(&config).unwrap();
    let (xa, xb) = (signal(6_000, 5), signal(6_000, 6));
    let mut out: Vec<Verdict> = Vec::new();
    let t = |seq: usize| (seq * 500) as u64 * 1_000_000_000 / 12_000;
    for (seq, (ca, cb)) in xa.chunks(500).zip(xb.chunks(500)).enumerate() {
        // FE goes quiet after 1000 samples (83 ms); DE goes on to 500 ms.
        let names: &[(&str, &[f32])] = if seq < 2 {
            &[("r1_DE", ca), ("r1_FE", cb)]
        } else {
            &[("r1_DE", ca)]
        };
        for &(name, chunk) in names {
            e.push(
                &block(name, chunk, 12_000.0, seq as u64, t(seq)),
                &mut |v| out.push(*v),
            )
            .unwrap();
        }
    }
    // While both publish, each fuses the other's newest window across the two bundles...
    let fe_last = out.iter().rev().find(|v| v.sensor == 1).unwrap();
    assert_eq!(fe_last.evidences, 8);
    assert_eq!(fe_last.bundle_evidences().count(), 2);
    // ...and once FE's newest evidence is more than 50 ms old, DE fuses its own alone, and says so.
    let de_last = out.iter().rev().find(|v| v.sensor == 0).unwrap();
    assert_eq!(de_last.evidences, 6);
    assert!(e.health().stale_evidence > 0);
}

/// The physics stage's working buffers are the engine's, shared by every sensor whose plan has their
/// lengths (one set a window length): sensors at two rates, their blocks interleaved, get the verdicts
/// each gets alone in an engine of its own, to the bit.
#[test]
fn sensors_sharing_the_physics_buffers_get_the_verdicts_they_get_alone() {
    use robodiag_sim::bearing::{BearingFault, BearingSimOptions, simulate_bearing};
    let config = EngineConfig::from_toml_str(
        "[default_sensor]\nbearing = { balls = 9, ball_diameter = 0.3126, pitch_diameter = 1.537, contact_angle_deg = 0.0 }\nrpm = 1500\n",
        std::path::Path::new("."),
    )
    .unwrap();
    let sim = |fault, fs: f64, seed| {
        simulate_bearing(&BearingSimOptions {
            fault,
            fs,
            rpm: 1500.0,
            seconds: 4.0,
            seed,
            ..BearingSimOptions::default()
        })
        .unwrap()
    };
    let sensors = [
        ("a", sim(BearingFault::Inner, 12_000.0, 1), 12_000.0),
        ("b", sim(BearingFault::Outer, 12_000.0, 2), 12_000.0),
        ("c", sim(BearingFault::Inner, 24_000.0, 3), 24_000.0),
    ];
    let alone: Vec<Vec<Verdict>> = sensors
        .iter()
        .map(|(name, x, rate)| run(&mut Engine::new(&config).unwrap(), name, x, 500, *rate))
        .collect();
    let mut shared = Engine::new(&config).unwrap();
    let mut together: Vec<Vec<Verdict>> = vec![Vec::new(); sensors.len()];
    let blocks = sensors
        .iter()
        .map(|s| s.1.len().div_ceil(500))
        .max()
        .unwrap();
    for seq in 0..blocks {
        for (i, (name, x, rate)) in sensors.iter().enumerate() {
            let Some(chunk) = x.chunks(500).nth(seq) else {
                continue;
            };
            let t = (seq * 500) as u64 * 1_000_000_000 / *rate as u64;
            shared
                .push(&block(name, chunk, *rate, seq as u64, t), &mut |v| {
                    together[i].push(*v)
                })
                .unwrap();
        }
    }
    for (i, (name, _, _)) in sensors.iter().enumerate() {
        assert!(
            alone[i].iter().any(|v| v.physics),
            "{name}: no physics evidence"
        );
        assert_eq!(alone[i].len(), together[i].len(), "{name}");
        for (a, t) in alone[i].iter().zip(&together[i]) {
            assert_eq!(
                Verdict {
                    sensor: t.sensor,
                    ..*a
                },
                *t,
                "{name}"
            );
        }
    }
}
