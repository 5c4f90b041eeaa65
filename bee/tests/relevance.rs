//! The held-out relevance gauge: `roc_auc` against a count over every (positive, negative)
//! pair, and an explorer whose discriminators learn the examples' corner ranking held-out
//! corner frames above the agent's.

use bee::probe::roc_auc;
use bee::{BeeConfig, Explorer, Method, Preset, Replay};
use rand::{Rng, SeedableRng};

mod common;
use common::{episode, examples, frame, FL, TORCH_RNG};

/// The definition: P(pos > neg) + ½ P(pos = neg), over all pairs.
fn pairwise(pos: &[f64], neg: &[f64]) -> f64 {
    let mut s = 0.0;
    for p in pos {
        for n in neg {
            s += if p > n {
                1.0
            } else if p == n {
                0.5
            } else {
                0.0
            };
        }
    }
    s / (pos.len() * neg.len()) as f64
}

#[test]
fn auc_is_the_pairwise_win_rate_with_ties_as_halves() {
    assert_eq!(roc_auc(&[3.0, 4.0], &[1.0, 2.0]), Some(1.0));
    assert_eq!(roc_auc(&[1.0], &[2.0]), Some(0.0));
    assert_eq!(roc_auc(&[1.0, 1.0], &[1.0]), Some(0.5));
    // 2 beats 1, ties 2 (½), loses to 3: (1 + ½ + 0) / 3.
    assert_eq!(roc_auc(&[2.0], &[1.0, 2.0, 3.0]), Some(0.5));
    assert_eq!(roc_auc(&[], &[1.0]), None);
    assert_eq!(roc_auc(&[f64::NAN], &[1.0]), None);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    for _ in 0..50 {
        // Coarse values, so that ties within and across the groups are common.
        let draw = |rng: &mut rand::rngs::StdRng, n, shift| -> Vec<f64> {
            (0..n)
                .map(|_| (rng.gen_range(0..8) + shift) as f64)
                .collect()
        };
        let (np, nn) = (rng.gen_range(1..30), rng.gen_range(1..30));
        let shift = rng.gen_range(0..3);
        let pos = draw(&mut rng, np, shift);
        let neg = draw(&mut rng, nn, 0);
        let auc = roc_auc(&pos, &neg).unwrap();
        assert!(
            (auc - pairwise(&pos, &neg)).abs() < 1e-12,
            "{pos:?} {neg:?}"
        );
    }
}

#[test]
fn discriminators_rank_held_out_examples_above_agent_frames() {
    let _g = TORCH_RNG.lock().unwrap();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let cfg = BeeConfig {
        method: Method::Bee,
        ..BeeConfig::preset(Preset::Tiny)
    };
    let mut ex = Explorer::new(cfg, (64, 64), 5, examples(), 11).unwrap();
    assert!(ex.set_held_out_examples(vec![0; FL + 1]).is_err());
    // Held out: the examples' top-right corner, a pixel or two off any training example.
    let held: Vec<u8> = (0..4).flat_map(|i| frame(49 + i, 6)).collect();
    ex.set_held_out_examples(held.clone()).unwrap();
    let mut replay = Replay::new(500, FL, 5);
    let mut auc = None;
    for k in 0..6 {
        replay.push(episode(&mut rng, 12));
        ex.begin_episode(k as u64);
        auc = ex.train(&replay, k + 1).relevance_auc;
    }
    let auc = auc.expect("BEE with held-out examples reports an AUC");
    assert!(
        auc > 0.9,
        "held-out corner frames against the agent's: AUC {auc}"
    );

    // The same figure through another path: the state rewards `transition_rewards` gives each
    // frame after the first, for the held-out frames and for the probe's agent frames.
    let score = |frames: &[u8]| -> Vec<f64> {
        let n = frames.len() / FL;
        let all = [&frames[..FL], frames].concat();
        let r = ex.transition_rewards(&all, &vec![0.0; n * 5]);
        r.into_iter().map(f64::from).collect()
    };
    let p = ex.probe();
    let agent = &p.bytes[p.n_examples * FL..];
    assert!(p.n_frames >= 6, "{} probe frames", p.n_frames);
    let again = roc_auc(&score(&held), &score(agent)).unwrap();
    assert!((auc - again).abs() < 1e-6, "{auc} against {again}");
}
