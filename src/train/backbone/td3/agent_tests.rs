//! The TD3 agent through its seam: exploration and the update schedule,
//! determinism, the round's inputs, PBT's copy and a resume by name (the
//! `Backbone` trait's `parameters` / `optimizer_state` / `load`, the path
//! PBT and `--resume` take), guidance, time-limit cuts.

use super::nets::Shape;
use super::update::{Diversity, Terms};
use super::{Td3, Td3Config};
use crate::env::Action;
use crate::train::backbone::{
    Actor, Backbone, DiversitySignal, Guide, OptimizerState, PolicyTerm, Round,
};
use crate::train::experience::Step;
use crate::train::nn::{rng_for, Result};
use crate::train::replay;
use candle_core::Tensor;
use std::collections::HashMap;

fn shape() -> Shape {
    Shape {
        obs: 3,
        feats: 2,
        bd: 2,
        low: vec![-1.0, 0.0],
        high: vec![1.0, 2.0],
        hidden: vec![8, 8],
    }
}

fn cfg() -> Td3Config {
    Td3Config {
        hidden: vec![8, 8],
        batch_size: 16,
        buffer_size: 50,
        learning_starts: 20,
        ..Td3Config::default()
    }
}

fn agent(seed: u64) -> Td3 {
    Td3::seeded(&cfg(), shape(), true, seed).unwrap()
}

const WEIGHTS: [f64; 2] = [0.5, -0.5];

fn signal() -> Terms<'static> {
    Terms {
        diversity: Some(Diversity {
            weights: &WEIGHTS,
            lambda: 0.3,
            exact: None,
            q_bd_weights: None,
        }),
        ..Terms::default()
    }
}

/// One env's step `k` of a synthetic task (every 7th ends an episode,
/// every 14th in a terminal state), acting with `a`'s exploration.
fn step(a: &mut Td3, k: usize) -> Step {
    let x = (k as f32 * 0.37).sin();
    let obs = vec![x, -x, 0.5];
    let actions = Backbone::act(a, &obs, &[x, 0.1], 1, &mut rng_for(0, &[])).unwrap();
    let Action::Continuous(v) = &actions[0] else {
        unreachable!()
    };
    let ended = k % 7 == 6;
    let terminated = k % 14 == 13;
    Step {
        envs: 1,
        obs,
        feats: vec![x, 0.1],
        rewards: vec![(x + v[0] as f32) as f64],
        actions,
        terminated: vec![terminated],
        truncated: vec![ended && !terminated],
        next_obs: vec![x + 0.1, -x, 0.5],
        next_feats: vec![x, 0.2],
        final_bd: vec![ended.then(|| vec![x as f64, 1.0 - x as f64])],
        bd_reward: vec![],
        sensitivity: vec![],
        action_effect: vec![],
    }
}

/// Feeds `n` steps from `from` on with `terms`; returns how many learned.
fn feed(a: &mut Td3, from: usize, n: usize, terms: &Terms) -> usize {
    (from..from + n)
        .filter(|&k| {
            let s = step(a, k);
            a.learn_from(&s, terms).unwrap().is_some()
        })
        .count()
}

fn values(ts: Vec<(String, Tensor)>) -> Vec<(String, Vec<f32>)> {
    ts.into_iter()
        .map(|(n, t)| (n, t.flatten_all().unwrap().to_vec1::<f32>().unwrap()))
        .collect()
}

fn moments(s: &OptimizerState) -> Vec<(String, Vec<f32>)> {
    let mut m = values(s.moments.clone());
    m.sort_by(|a, b| a.0.cmp(&b.0));
    m
}

fn greedy(a: &Td3, obs: &[f32]) -> Vec<f64> {
    let acts = a.actor().act(obs, 1, &mut rng_for(0, &[]), true).unwrap();
    let Action::Continuous(v) = &acts[0] else {
        unreachable!()
    };
    v.clone()
}

#[test]
fn random_actions_before_learning_starts_then_noisy_policy_in_bounds() {
    let mut a = agent(1);
    let sh = shape();
    let in_bounds = |acts: &[Action]| {
        acts.iter().all(|x| match x {
            Action::Continuous(v) => (0..2).all(|i| v[i] >= sh.low[i] && v[i] <= sh.high[i]),
            Action::Discrete(_) => false,
        })
    };
    let before = Backbone::act(&mut a, &[0.0; 9], &[0.0; 6], 3, &mut rng_for(0, &[])).unwrap();
    assert_eq!(before.len(), 3);
    assert!(in_bounds(&before));
    assert_eq!(
        feed(&mut a, 0, 19, &signal()),
        0,
        "no update before learning_starts"
    );
    let learned = feed(&mut a, 19, 11, &signal());
    assert_eq!(learned, 11, "one gradient step per env step after it");
    assert_eq!((a.env_steps, a.opt.critic.t, a.opt.actor.t), (30, 11, 5));
    let obs = [0.2, 0.1, 0.0];
    let noisy = Backbone::act(&mut a, &obs, &[0.0; 2], 1, &mut rng_for(0, &[])).unwrap();
    assert!(in_bounds(&noisy));
    let g = greedy(&a, &obs);
    assert!(in_bounds(&[Action::Continuous(g.clone())]));
    assert_ne!(noisy, [Action::Continuous(g.clone())]);
    assert_eq!(g, greedy(&a, &obs));
}

#[test]
fn same_seed_same_agent() {
    let (mut a, mut b) = (agent(5), agent(5));
    feed(&mut a, 0, 60, &signal());
    feed(&mut b, 0, 60, &signal());
    assert_eq!(a.buffer, b.buffer);
    assert_eq!(values(a.parameters()), values(b.parameters()));
    assert_ne!(values(agent(6).parameters()), values(agent(5).parameters()));
}

/// Through `observe`, the round's inputs reach the update: a diversity
/// signal trains as the same push handed over in TD3's terms, and the
/// first update (policy delay 2) leaves `actor` out of the losses rather
/// than report a NaN.
#[test]
fn the_round_reaches_the_update_and_early_losses_are_finite() {
    let sig = DiversitySignal {
        lambda: 0.3,
        grad: WEIGHTS.to_vec(),
    };
    let round = Round::new(vec![PolicyTerm::BdGradient(&sig)]).unwrap();
    let (mut seam, mut direct) = (agent(3), agent(3));
    for k in 0..30 {
        let s = step(&mut seam, k);
        let l = seam.observe(&s, &round, &mut rng_for(0, &[])).unwrap();
        let s = step(&mut direct, k);
        let m = direct.learn_from(&s, &signal()).unwrap();
        assert_eq!(l, m, "step {k}");
        if k == 19 {
            let names: Vec<_> = l.as_ref().unwrap().0.iter().map(|(n, _)| *n).collect();
            assert_eq!(names, ["critic", "q_bd"], "the first update");
        }
        assert!(l.is_none_or(|l| l.all_finite()));
    }
    assert_eq!(values(seam.parameters()), values(direct.parameters()));
    let mut quality_only = agent(3);
    feed(&mut quality_only, 0, 30, &Terms::default());
    assert_ne!(values(quality_only.parameters()), values(seam.parameters()));
}

/// PBT's exploit through the seam: every network and target, both
/// optimizers' moments and step counts, the counters and the perturbed
/// hyperparameters by name; the replay buffer stays with its agent, and
/// a missing tensor is an error that names it.
#[test]
fn pbt_copies_a_td3_agent_completely_through_the_seam() {
    let (mut top, mut low) = (agent(7), agent(8));
    feed(&mut top, 0, 60, &signal());
    feed(&mut low, 100, 30, &signal());
    top.set_hyper("exploration_noise", 0.3).unwrap();
    top.set_hyper("learning_rate", 1e-3).unwrap();
    let e = top.set_hyper("entropy_coef", 0.1).unwrap_err();
    assert!(e.contains("no hyperparameter"), "{e}");
    let own_buffer = low.buffer.clone();
    let params: HashMap<_, _> = top.parameters().into_iter().collect();
    low.load(&params, Some(&top.optimizer_state())).unwrap();
    for (n, v) in top.hyper() {
        low.set_hyper(n, v).unwrap();
    }
    for net in ["actor", "critic1", "critic2", "q_bd"] {
        assert!(params.keys().any(|n| n.starts_with(&format!("{net}."))));
        assert!(params
            .keys()
            .any(|n| n.starts_with(&format!("target.{net}."))));
    }
    assert_eq!(values(low.parameters()), values(top.parameters()));
    let (a, b) = (top.optimizer_state(), low.optimizer_state());
    assert_eq!(a.steps, b.steps);
    assert_eq!(a.steps, [("actor".into(), 20), ("critic".into(), 41)]);
    assert_eq!(moments(&a), moments(&b));
    assert_eq!(a.counters, b.counters);
    assert_eq!(a.counter("env_steps"), Ok(60.0));
    assert_eq!((low.hyper(), low.opt.critic.lr), (top.hyper(), 1e-3));
    assert_eq!(low.buffer, own_buffer, "the buffer stays with its agent");
    assert_eq!(
        greedy(&low, &[0.3, -0.2, 0.9]),
        greedy(&top, &[0.3, -0.2, 0.9])
    );
    let missing: HashMap<_, _> = params
        .iter()
        .filter(|(n, _)| *n != "target.actor.1.b")
        .map(|(n, t)| (n.clone(), t.clone()))
        .collect();
    let e = low.load(&missing, None).unwrap_err();
    assert!(e.contains("target.actor.1.b"), "{e}");
}

/// Saved through the seam (parameters, optimizer state with its counters,
/// hyperparameters, the replay buffer on disk) mid-run, an agent continues
/// exactly as the one that never stopped; a state without a moment or a
/// counter is refused, naming it, before anything is loaded.
#[test]
fn a_resumed_agent_continues_bit_identically() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("exp-1-a0");
    let mut a = agent(1);
    feed(&mut a, 0, 30, &signal());
    a.set_hyper("exploration_noise", 0.25).unwrap();
    let (params, opt, hyper) = (a.parameters(), a.optimizer_state(), a.hyper());
    let copied: HashMap<_, _> = params
        .into_iter()
        .map(|(n, t)| (n, t.copy().unwrap()))
        .collect();
    a.save_experience(&prefix).unwrap();
    let mut b = agent(1);
    b.load(&copied, Some(&opt)).unwrap();
    for (n, v) in hyper {
        b.set_hyper(n, v).unwrap();
    }
    b.load_experience(&prefix).unwrap();
    assert_eq!(
        feed(&mut a, 30, 20, &signal()),
        feed(&mut b, 30, 20, &signal())
    );
    assert_eq!((a.env_steps, a.owed_updates), (b.env_steps, b.owed_updates));
    assert_eq!(values(a.parameters()), values(b.parameters()));
    assert_eq!(moments(&a.optimizer_state()), moments(&b.optimizer_state()));
    let mut torn = opt.clone();
    torn.moments.retain(|(n, _)| n != "v.q_bd.0.w");
    let e = agent(1).load(&copied, Some(&torn)).unwrap_err();
    assert!(e.contains("`v.q_bd.0.w` is missing"), "{e}");
    let mut earlier = opt.clone();
    earlier.counters.clear();
    let mut c = agent(1);
    let e = c.load(&copied, Some(&earlier)).unwrap_err();
    assert!(
        e.contains("`env_steps`") && e.contains("earlier qsd"),
        "{e}"
    );
    assert_eq!(values(c.parameters()), values(agent(1).parameters()));
}

/// A guide that always asks for the same actions.
struct Fixed([f32; 2]);

impl Actor for Fixed {
    fn act(
        &self,
        _: &[f32],
        n: usize,
        _: &mut rand::rngs::ChaCha8Rng,
        _: bool,
    ) -> Result<Vec<Action>> {
        let a = Action::Continuous(self.0.iter().map(|&x| x as f64).collect());
        Ok(vec![a; n])
    }
    fn guide_targets(&self, _: &[f32], n: usize) -> Result<Vec<f32>> {
        Ok(self.0.repeat(n))
    }
}

#[test]
fn guidance_pulls_the_actor_toward_the_teacher() {
    let teacher = Fixed([0.8, 1.6]);
    let guide = Guide {
        coef: 50.0,
        actor: &teacher,
    };
    let run = |guided: bool| {
        let fast = Td3Config {
            learning_rate: 1e-2,
            ..cfg()
        };
        let mut a = Td3::seeded(&fast, shape(), true, 9).unwrap();
        let terms = Terms {
            guide: guided.then_some(&guide),
            ..signal()
        };
        feed(&mut a, 0, 120, &terms);
        let g = greedy(&a, &[0.3, -0.3, 0.5]);
        ((g[0] - 0.8).powi(2) + (g[1] - 1.6).powi(2)).sqrt()
    };
    let (free, guided) = (run(false), run(true));
    assert!(
        guided < 0.5 * free && guided < 0.2,
        "distance to the teacher: free {free}, guided {guided}"
    );
}

#[test]
fn a_cut_is_terminal_only_when_bootstrap_truncated_is_off() {
    for bootstrap in [true, false] {
        let c = Td3Config {
            bootstrap_truncated: bootstrap,
            ..cfg()
        };
        let mut a = Td3::seeded(&c, shape(), true, 1).unwrap();
        let cut = Step {
            envs: 1,
            obs: vec![0.0; 3],
            feats: vec![0.0; 2],
            actions: vec![Action::Continuous(vec![0.0, 1.0])],
            rewards: vec![1.0],
            terminated: vec![false],
            truncated: vec![true],
            next_obs: vec![0.0; 3],
            next_feats: vec![0.0; 2],
            final_bd: vec![Some(vec![0.5, 0.5])],
            bd_reward: vec![],
            sensitivity: vec![],
            action_effect: vec![],
        };
        a.learn_from(&cut, &signal()).unwrap();
        let b = a.buffer.gather(&[0]).unwrap();
        let term = b
            .terminated
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert_eq!(term, [if bootstrap { 0.0 } else { 1.0 }]);
        assert_eq!(b.final_bd.to_vec2::<f32>().unwrap(), [[0.5, 0.5]]);
    }
}

/// A replay file of another agent's widths or capacity is refused, naming it.
#[test]
fn a_foreign_replay_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("exp-2-a1");
    let mut a = agent(2);
    feed(&mut a, 0, 5, &signal());
    a.save_experience(&prefix).unwrap();
    let bigger = Td3Config {
        buffer_size: 60,
        ..cfg()
    };
    let mut b = Td3::seeded(&bigger, shape(), true, 2).unwrap();
    let e = b.load_experience(&prefix).unwrap_err();
    assert!(
        e.contains("exp-2-a1.replay.safetensors") && e.contains("capacity 50"),
        "{e}"
    );
    let back = replay::io::load(
        &dir.path().join("exp-2-a1.replay.safetensors"),
        a.buffer.widths(),
        50,
    );
    assert_eq!(back.unwrap(), a.buffer);
}
