//! The Env contract on real MuJoCo: spec, determinism, example states, action handling, config.

mod common;
use common::changed_pixels;
use sim::{Env, EnvError, SimConfig, DOMAINS};

#[test]
fn spec_matches_observations_for_every_domain() {
    for d in DOMAINS {
        let mut e = sim::make_env(d, &SimConfig::default()).unwrap();
        let spec = e.spec();
        let obs = e.reset(0).unwrap();
        assert_eq!(spec.domain, d);
        assert_eq!(spec.fps, 20);
        assert_eq!(obs.image.len(), spec.image_len());
        assert_eq!(obs.state.len(), spec.state_names.len());
        assert_eq!(obs.env_state.len(), spec.env_state_names.len());
        assert_eq!(spec.action_dim(), 5);
        assert!(
            obs.image.chunks(3).any(|p| p != &obs.image[..3]),
            "{d}: blank image"
        );
        let r = e.step(&[0.0; 5]).unwrap();
        assert_eq!(r.extras[0].0, spec.extras[0].key);
    }
}

#[test]
fn same_seed_and_actions_give_identical_images() {
    let run = || {
        let mut e = sim::make_env("blocks", &SimConfig::default()).unwrap();
        let mut imgs = vec![e.reset(5).unwrap().image];
        let mut rng = sim::rng::SplitMix64::new(11);
        for _ in 0..20 {
            let a: Vec<f32> = (0..5).map(|_| rng.range(-1.0, 1.0) as f32).collect();
            imgs.push(e.step(&a).unwrap().obs.image);
        }
        imgs
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    assert!(
        changed_pixels(&a[0], &a[20]) > 20,
        "the episode changed the image"
    );
}

#[test]
fn reset_noise_is_reproducible_per_seed() {
    let cfg = SimConfig {
        init_noise_m: 0.02,
        ..Default::default()
    };
    let mut e = sim::make_env("blocks", &cfg).unwrap();
    let a = e.reset(1).unwrap();
    let b = e.reset(2).unwrap();
    let a2 = e.reset(1).unwrap();
    assert_eq!(a, a2);
    assert_ne!(a.env_state, b.env_state);
}

#[test]
fn example_states_differ_and_follow_the_appendix() {
    for d in DOMAINS {
        let mut e = sim::make_env(d, &SimConfig::default()).unwrap();
        let ex = e.example_states(6, 1).unwrap();
        assert_eq!(ex.len(), 6);
        for w in ex.windows(2) {
            assert!(
                changed_pixels(&w[0].obs.image, &w[1].obs.image) > 5,
                "{d}: two examples look the same"
            );
        }
        assert_eq!(
            ex,
            e.example_states(6, 1).unwrap(),
            "{d}: same seed, same examples"
        );
        let start = {
            e.reset(0).unwrap();
            e.task_state()
        };
        for x in &ex {
            let ts = &x.task_state;
            match d {
                "blocks" => {
                    let p = start.object("block_pink").unwrap();
                    assert!(
                        (ts.gripper[0] - p[0]).abs() <= 0.021
                            && (ts.gripper[1] - p[1]).abs() <= 0.021
                    );
                    assert!(ts.gripper[2] > 0.05);
                }
                "door" => {
                    let a = ts.joint("door_hinge").unwrap().abs().to_degrees();
                    assert!((4.9..=45.1).contains(&a), "door at {a}°");
                }
                "drawer" => {
                    let s = ts.joint("drawer_slide").unwrap();
                    assert!((0.0..=0.14).contains(&s), "drawer at {s}");
                }
                // A domain's own appendix numbers belong with its own tests; the checks above
                // every domain must pass.
                _ => {}
            }
        }
    }
}

#[test]
fn out_of_range_actions_are_clipped_and_nan_is_an_error() {
    let mut e = common::env("blocks");
    let big = e.step(&[5.0, -7.0, 1e9, 3.0, 2.0]).unwrap();
    assert_eq!(big.extras[0].1, vec![1.0, -1.0, 1.0, 1.0, 1.0]);
    let mut f = common::env("blocks");
    let clipped = f.step(&[1.0, -1.0, 1.0, 1.0, 1.0]).unwrap();
    assert_eq!(big.obs, clipped.obs, "clipping is the documented behaviour");

    let before = e.task_state();
    let err = e.step(&[0.0, f32::NAN, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(
        matches!(err, EnvError::ActionNotFinite { index: 1, .. }),
        "{err}"
    );
    assert!(err.to_string().contains("vy"), "{err}");
    assert_eq!(e.task_state(), before, "a rejected action changes nothing");
    assert!(matches!(
        e.step(&[f32::INFINITY; 5]),
        Err(EnvError::ActionNotFinite { index: 0, .. })
    ));
    assert!(matches!(
        e.step(&[0.0; 3]),
        Err(EnvError::ActionDim {
            expected: 5,
            got: 3
        })
    ));
    // Slamming into the table and the workspace walls for a while keeps physics sane.
    for i in 0..60 {
        let s = if i % 20 < 10 { 1.0 } else { -1.0 };
        e.step_physics(&[s * 100.0, -s, -1.0, s, s]).unwrap();
    }
    let g = e.task_state().gripper;
    let lo = e.config().control.workspace_low;
    assert!(
        g[2] > lo[2] as f32 - 0.01,
        "gripper stays above the table: {g:?}"
    );
}

#[test]
fn step_before_reset_and_bad_config_are_clear_errors() {
    let mut e = sim::make_env("drawer", &SimConfig::default()).unwrap();
    assert!(matches!(e.step(&[0.0; 5]), Err(EnvError::NeedsReset(_))));
    let err = sim::make_env("kitchen", &SimConfig::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("blocks, door, drawer"), "{err}");
    let err = SimConfig::from_toml_str("[control]\nhz = 30\n").unwrap_err();
    assert!(err.to_string().contains("whole number"), "{err}");
    let err = SimConfig::from_toml_str("[door]\ndistractors = 4\n").unwrap_err();
    assert!(err.to_string().contains("3 or 5"), "{err}");
    assert!(
        SimConfig::from_toml_str("[blocks]\ntargt = 1\n").is_err(),
        "unknown keys are refused"
    );
    let cfg =
        SimConfig::from_toml_str("[control]\nhz = 10\n[blocks]\ntargets = [\"pink\", \"green\"]\n")
            .unwrap();
    let e = sim::make_env("blocks", &cfg).unwrap();
    assert_eq!(e.spec().fps, 10);
    assert_eq!(e.substeps(), 20);
}

#[test]
fn every_scene_renders_cheaply_at_its_image_size() {
    let cfg = SimConfig {
        image: sim::ImageConfig {
            width: 96,
            height: 80,
        },
        ..Default::default()
    };
    for d in DOMAINS {
        let mut e = sim::make_env(d, &cfg).unwrap();
        let xml = e.scene_xml();
        assert!(
            xml.contains(r#"<quality shadowsize="0" offsamples="0"/>"#),
            "{d}"
        );
        assert!(xml.contains(r#"offwidth="96" offheight="80""#), "{d}");
        assert!(!xml.contains("{{"), "{d}: unfilled placeholder");
        assert_eq!(e.reset(0).unwrap().image.len(), 96 * 80 * 3);
    }
}
