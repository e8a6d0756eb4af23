//! TD3 and eq. 8 on a task where the action's effect is immediate, so the
//! critics can resolve their action slopes within a unit test's budget:
//! a point `x` moved by the mean of two "motors", `x' = x + 0.2·(a0 + a1)/2`,
//! rewarded for staying at 0, `r = −|x'|`, 20-step episodes from a random
//! start. Like `testbed/torque` the reward sees only the sum, so the mix is
//! free; the BD is the first motor's mean action, and the encoder-style
//! features are `[t / T, mean of a0 so far]`.

use super::agent::Td3Agent;
use super::config::Td3Config;
use super::nets::Shape;
use super::replay::Transition;
use super::update::Signal;
use crate::train::nn::{rng_for, unit_f32};

const T: usize = 20;

fn agent(seed: u64) -> Td3Agent {
    let shape = Shape {
        obs: 1,
        feats: 2,
        bd: 1,
        low: vec![-1.0, -1.0],
        high: vec![1.0, 1.0],
        hidden: vec![64, 64],
    };
    let cfg = Td3Config {
        learning_rate: 1e-3,
        gamma: 0.9,
        batch_size: 64,
        buffer_size: 20_000,
        learning_starts: 400,
        hidden: shape.hidden.clone(),
        ..Td3Config::default()
    };
    Td3Agent::new(&shape, &cfg, seed, 0).unwrap()
}

/// Runs `episodes` episodes (learning unless `greedy`); returns the mean
/// return and the mean BD (mean a0) of the episodes.
fn run(
    agent: &mut Td3Agent,
    episodes: usize,
    signal: Signal,
    greedy: bool,
    seed: u64,
) -> (f64, f64) {
    let mut rng = rng_for(seed, &[]);
    let (mut ret, mut bd) = (0.0, 0.0);
    for _ in 0..episodes {
        let mut x = 2.0 * unit_f32(&mut rng) - 1.0;
        let mut sum0 = 0.0f32;
        for t in 0..T {
            let feats = [
                t as f32 / T as f32,
                if t == 0 { 0.0 } else { sum0 / t as f32 },
            ];
            let a = agent.act(&[x], 1, greedy).unwrap();
            let a: Vec<f32> = a.iter().map(|&v| v as f32).collect();
            let nx = x + 0.2 * (a[0] + a[1]) / 2.0;
            let r = -nx.abs();
            sum0 += a[0];
            ret += r as f64;
            let next_feats = [(t + 1) as f32 / T as f32, sum0 / (t + 1) as f32];
            let ended = t + 1 == T;
            let final_bd = [sum0 / T as f32];
            if !greedy {
                let tr = Transition {
                    obs: &[x],
                    feats: &feats,
                    action: &a,
                    reward: r,
                    terminated: false,
                    ended,
                    next_obs: &[nx],
                    next_feats: &next_feats,
                    final_bd: ended.then_some(&final_bd[..]),
                };
                agent.observe(&[tr], signal, None).unwrap();
            }
            x = nx;
        }
        bd += (sum0 / T as f32) as f64;
    }
    (ret / episodes as f64, bd / episodes as f64)
}

const OFF: Signal = Signal {
    weights: &[0.0],
    lambda: 0.0,
};

#[test]
fn td3_learns_to_reach() {
    let mut a = agent(1);
    let (before, _) = run(&mut a, 20, OFF, true, 7);
    run(&mut a, 100, OFF, false, 1);
    let (after, _) = run(&mut a, 20, OFF, true, 7);
    eprintln!("reach: greedy return {before:.2} -> {after:.2}");
    // A start at |x| <= 1 costs about 1.3 if held at 0 in 5 steps, ~10 if never moved.
    assert!(after > -2.5 && after > before + 1.0, "{before} -> {after}");
}

#[test]
fn pushing_the_bd_through_eq8_moves_it_and_nothing_else_does() {
    for seed in [1, 2] {
        let mut out = Vec::new();
        for w in [1.0, 0.0, -1.0] {
            let mut a = agent(seed);
            let sig = Signal {
                weights: &[w],
                lambda: 2.0,
            };
            run(&mut a, 100, sig, false, seed);
            out.push(run(&mut a, 20, OFF, true, 7));
        }
        eprintln!(
            "seed {seed}: (return, mean a0) pushed up {:?}, none {:?}, down {:?}",
            out[0], out[1], out[2]
        );
        let (up, none, down) = (out[0].1, out[1].1, out[2].1);
        assert!(
            up > none + 0.2 && down < none - 0.2,
            "seed {seed}: {up} / {none} / {down}"
        );
    }
}
