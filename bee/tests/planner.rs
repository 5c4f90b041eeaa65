//! The CEM planner on toy rewards with known optima.

use bee::planner::cem::{plan, CemConfig, Pick};
use tch::{Device, Kind, Tensor};

/// Reward: −‖mean action over the sequence − target‖², best at every action = target.
fn toy(seqs: &Tensor, target: &Tensor) -> Tensor {
    -(seqs.mean_dim([1i64].as_slice(), false, Kind::Float) - target)
        .square()
        .sum_dim_intlist([1i64].as_slice(), false, Kind::Float)
}

#[test]
fn cem_beats_random_sequences_on_a_toy_reward() {
    tch::manual_seed(7);
    let target = Tensor::from_slice(&[0.6f32, -0.4, 0.2, 0.0, -0.8]);
    let cfg = CemConfig {
        samples: 500,
        horizon: 10,
        iterations: 4,
        elites: 40,
        pick: Pick::Best,
    };
    let mut calls = 0;
    let p = plan(&cfg, 5, -1.0, 1.0, Device::Cpu, |s| {
        calls += 1;
        assert_eq!(s.size(), [500, 10, 5], "one batched call per iteration");
        toy(s, &target)
    });
    assert_eq!(calls, 4);
    let random = Tensor::rand([500, 10, 5], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
    let scores = toy(&random, &target);
    let random_mean = scores.mean(Kind::Float).double_value(&[]);
    let random_best = scores.max().double_value(&[]);
    assert!(
        p.score > -0.05,
        "CEM score {} is far from the optimum 0",
        p.score
    );
    assert!(
        p.score > random_best,
        "CEM {} does not beat the best of 500 random sequences {random_best}",
        p.score
    );
    assert!(
        p.score > random_mean * 0.1,
        "CEM {} vs random mean {random_mean}",
        p.score
    );
    assert_eq!(p.actions.size(), [10, 5]);
    let max = p.actions.abs().max().double_value(&[]);
    assert!(max <= 1.0, "actions leave the box: {max}");
}

#[test]
fn random_shooting_executes_one_of_the_top_k() {
    tch::manual_seed(8);
    let target = Tensor::from_slice(&[0.5f32, 0.5]);
    let cfg = CemConfig {
        samples: 1000,
        horizon: 10,
        iterations: 1,
        elites: 5,
        pick: Pick::UniformTopK(5),
    };
    let mut all = None;
    let p = plan(&cfg, 2, -1.0, 1.0, Device::Cpu, |s| {
        let r = toy(s, &target);
        all = Some(r.shallow_clone());
        r
    });
    let all = all.unwrap();
    let (top, _) = all.topk(5, 0, true, true);
    let fifth = top.double_value(&[4]);
    assert!(
        p.score >= fifth - 1e-9,
        "picked {} below the 5th best {fifth}",
        p.score
    );
    assert!(
        p.score > p.mean_score,
        "picked {} not better than the mean {}",
        p.score,
        p.mean_score
    );
}
