//! Every method end to end on synthetic frames with the `tiny` preset: planning, per-step
//! rewards, training, and checkpoint round trips.

use bee::{BeeConfig, Explorer, Method, Preset, Replay};
use rand::SeedableRng;

mod common;
use common::{episode, examples, frame, FL, TORCH_RNG};

#[test]
fn every_method_plans_trains_and_checkpoints() {
    let _g = TORCH_RNG.lock().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..3 {
        replay.push(episode(&mut rng, 12));
    }
    for method in [
        Method::Bee,
        Method::Disagreement,
        Method::Smm,
        Method::Random,
    ] {
        let cfg = BeeConfig {
            method,
            ..BeeConfig::preset(Preset::Tiny)
        };
        let t = cfg.planner.horizon;
        let mut ex = Explorer::new(cfg.clone(), (64, 64), 5, examples(), 7).unwrap();
        ex.begin_episode(5);
        let stats = ex.train(&replay, 3);
        if method == Method::Random {
            assert!(stats.vae_loss.is_none(), "random trains nothing");
        } else {
            assert!(stats.vae_loss.unwrap().is_finite());
            assert!(stats.dynamics_loss.unwrap().is_finite());
        }
        if matches!(method, Method::Bee | Method::Smm) {
            assert!(
                stats.reward_loss.unwrap().is_finite(),
                "{method:?} reward model trained"
            );
        }
        let f0 = frame(28, 28);
        let plan = ex.plan(&f0, 5);
        assert_eq!(plan.len(), t * 5);
        assert!(
            plan.iter().all(|a| (-1.0..=1.0).contains(a)),
            "{method:?} actions in the box"
        );

        let ep = episode(&mut rng, 6);
        let r = ex.transition_rewards(&ep.frames, &ep.actions);
        assert_eq!(r.len(), 6);
        assert!(r.iter().all(|v| v.is_finite()));

        // A restored checkpoint plans exactly like the original under the same seed.
        let dir = tempfile::tempdir().unwrap();
        ex.save(dir.path()).unwrap();
        let mut back = Explorer::new(cfg, (64, 64), 5, examples(), 7).unwrap();
        back.load(dir.path()).unwrap();
        ex.begin_episode(9);
        let original = ex.plan(&f0, 5);
        back.begin_episode(9);
        assert_eq!(
            original,
            back.plan(&f0, 5),
            "{method:?}: restored explorer plans differently"
        );
    }
}

#[test]
fn bad_settings_are_refused_with_reasons() {
    let _g = TORCH_RNG.lock().unwrap();
    let cfg = BeeConfig::preset(Preset::Tiny);
    let err = Explorer::new(cfg.clone(), (64, 64), 5, vec![], 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("needs example images"), "{err}");
    let err = Explorer::new(cfg.clone(), (48, 48), 5, examples(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("64×64"), "{err}");
    let bad = BeeConfig {
        replan_every: 50,
        ..cfg
    };
    let err = Explorer::new(bad, (64, 64), 5, examples(), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("replan_every"), "{err}");
}

#[test]
fn horizon_curriculum_follows_the_paper() {
    let c = BeeConfig::default();
    let h: Vec<usize> = [0, 49, 50, 149, 150, 299, 300, 1000]
        .iter()
        .map(|&e| c.horizon_at(e))
        .collect();
    assert_eq!(h, [2, 2, 4, 4, 8, 8, 10, 10]);
}
