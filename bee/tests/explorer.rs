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
            assert!(stats.encoder.is_none());
        } else {
            let h = stats.encoder.expect("the encoder's health after training");
            assert!(h.min_relu_active > 0.02 && h.latent_spread > 0.0, "{h:?}");
            // The probe set: the six examples, then every tenth frame of the last episode
            // trained on while the replay held ≤ 10 episodes (13 frames: 0 and 10).
            assert_eq!((ex.probe().n_examples, ex.probe().n_frames), (6, 2));
            let p = stats.probe.expect("the probe's health after training");
            assert!(p.channels.iter().all(|c| (0.0..=1.0).contains(c)), "{p:?}");
            assert!(p.example_spread > 0.0 && p.mean_sigma > 0.0, "{p:?}");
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
        assert_eq!(
            back.probe(),
            ex.probe(),
            "{method:?}: the probe set is checkpointed"
        );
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

/// Training is a function of the models, their optimizer state, the replay buffer and the
/// episode count, not of what planning drew before it: an explorer restored from a checkpoint
/// that trains on an episode straight away (a robot's episode committed just before a crash)
/// ends bit-identical to the live one that planned the episode first.
#[test]
fn training_after_a_restore_matches_training_after_planning() {
    let _g = TORCH_RNG.lock().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..3 {
        replay.push(episode(&mut rng, 12));
    }
    for method in [Method::Bee, Method::Disagreement, Method::Smm] {
        let cfg = BeeConfig {
            method,
            warmup_episodes: 0,
            ..BeeConfig::preset(Preset::Tiny)
        };
        let mut live = Explorer::new(cfg.clone(), (64, 64), 5, examples(), 7).unwrap();
        live.begin_episode(2);
        live.train(&replay, 3);
        let dir = tempfile::tempdir().unwrap();
        live.save(dir.path()).unwrap();
        // The live run plans episode 3 (drawing from every generator), then trains.
        live.begin_episode(3);
        let _ = live.plan(&frame(20, 30), 3);
        let _ = live.plan(&frame(24, 30), 3);
        replay.push(episode(&mut rng, 12));
        let a = live.train(&replay, 4);
        // The resumed one trains on the committed episode 3 at once.
        let mut back = Explorer::new(cfg, (64, 64), 5, examples(), 7).unwrap();
        back.load(dir.path()).unwrap();
        let b = back.train(&replay, 4);
        assert_eq!(
            (a.vae_loss, a.dynamics_loss, a.reward_loss),
            (b.vae_loss, b.dynamics_loss, b.reward_loss),
            "{method:?}: the losses differ"
        );
        let (d1, d2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        live.save(d1.path()).unwrap();
        back.save(d2.path()).unwrap();
        let mut names: Vec<_> = std::fs::read_dir(d1.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        names.sort();
        assert!(names.len() >= 4, "{names:?}");
        for n in names {
            assert_eq!(
                std::fs::read(d1.path().join(&n)).unwrap(),
                std::fs::read(d2.path().join(&n)).unwrap(),
                "{method:?}: {n:?} differs"
            );
        }
    }
}

/// A policy (the variables alone) is exactly the weight files of a checkpoint, and an explorer
/// that loads only it plans and scores like the one that wrote it: what a collector acting
/// with a learner's snapshot needs.
#[test]
fn a_saved_policy_is_the_checkpoints_weights_and_acts_the_same() {
    let _g = TORCH_RNG.lock().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut replay = Replay::new(500, FL, 5);
    for _ in 0..3 {
        replay.push(episode(&mut rng, 12));
    }
    for method in [Method::Bee, Method::Disagreement, Method::Smm] {
        let cfg = BeeConfig {
            method,
            warmup_episodes: 0,
            ..BeeConfig::preset(Preset::Tiny)
        };
        let mut ex = Explorer::new(cfg.clone(), (64, 64), 5, examples(), 7).unwrap();
        ex.train(&replay, 3);
        let (ck, pol) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        ex.save(ck.path()).unwrap();
        ex.save_policy(pol.path()).unwrap();
        let names = |d: &std::path::Path| {
            let mut v: Vec<String> = std::fs::read_dir(d)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        };
        let weights: Vec<String> = names(ck.path())
            .into_iter()
            .filter(|n| bee::is_policy_file(n))
            .collect();
        assert_eq!(names(pol.path()), weights, "{method:?}");
        assert!(
            weights.iter().any(|n| n == "vae.safetensors"),
            "{weights:?}"
        );
        for n in &weights {
            assert_eq!(
                std::fs::read(ck.path().join(n)).unwrap(),
                std::fs::read(pol.path().join(n)).unwrap(),
                "{method:?}: {n}"
            );
        }
        // The same seed (planning and SMM's sampled densities draw from it), so before the
        // load the actor holds the untrained initial weights: only the policy can make it act
        // like the trained explorer.
        let mut actor = Explorer::new(cfg, (64, 64), 5, examples(), 7).unwrap();
        let f0 = frame(30, 22);
        let ep = episode(&mut rng, 6);
        // The plan and the rewards of a fixed transition: CEM's pick can stay the same sample
        // after a little training (Disagreement at the VAE's 3e-4), the rewards cannot.
        let outcome = |x: &mut Explorer| {
            x.begin_episode(4);
            let plan = x.plan(&f0, 4);
            (plan, x.transition_rewards(&ep.frames, &ep.actions))
        };
        let untrained = outcome(&mut actor);
        actor.load_policy(pol.path()).unwrap();
        let want = outcome(&mut ex);
        assert_ne!(want, untrained, "{method:?}: training changed nothing");
        assert_eq!(
            want,
            outcome(&mut actor),
            "{method:?}: the policy acts differently"
        );
        // A missing weight file is an error that names the folder, not a silent default.
        std::fs::remove_file(pol.path().join("vae.safetensors")).unwrap();
        let err = actor.load_policy(pol.path()).unwrap_err().to_string();
        assert!(err.contains(&pol.path().display().to_string()), "{err}");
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
