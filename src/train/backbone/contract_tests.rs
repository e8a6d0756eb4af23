//! The `Backbone` trait's own tests: what the population loop, PBT and
//! `--resume` rely on from any backbone, checked the same way for each
//! ([`backbone_contract`]). A new backbone calls it from its own tests,
//! with [`config`] and [`dims`] for a small agent.

use super::{build, ActSpace, Backbone, Dims, Needs, OptimizerState, Round};
use crate::env::Action;
use crate::train::config::{parse, TrainConfig};
use crate::train::experience::Step;
use crate::train::nn::rng_for;
use candle_core::Tensor;
use std::collections::HashMap;

/// Envs per agent in these tests.
const ENVS: usize = 2;

/// Checks `b` (for an agent of `dims` with [`ENVS`] envs) against the
/// trait's contract: a round of `observe` runs, actions and embeddings
/// have their shapes, the snapshot acts as the policy, parameters and
/// optimizer state round-trip by name (and a missing or misshapen tensor
/// is an error naming it), the hyperparameters set and read back by name,
/// and the experience files come back.
pub(crate) fn backbone_contract(b: &mut dyn Backbone, dims: &Dims) {
    assert!(b.round_steps() >= 1);
    play_a_round(b, dims);
    check_actions(b, dims);
    check_parameters(b);
    check_optimizer_state(b);
    check_hyper(b);
    check_experience(b);
}

/// Observations for `n` states: distinct, deterministic.
fn states(dims: &Dims, n: usize, k: usize) -> Vec<f32> {
    (0..n * dims.obs)
        .map(|i| ((i + 7 * k) as f32 * 0.37).sin())
        .collect()
}

/// One round of vector steps with the default round (quality only); the
/// losses any of them returns are named and finite.
fn play_a_round(b: &mut dyn Backbone, dims: &Dims) {
    let mut rng = rng_for(1, &[]);
    let feats = vec![0.25; ENVS * dims.feats];
    for k in 0..b.round_steps() {
        let obs = states(dims, ENVS, k);
        let actions = b.act(&obs, &feats, ENVS, &mut rng).unwrap();
        let ends = k % 5 == 4;
        let step = Step {
            envs: ENVS,
            next_obs: states(dims, ENVS, k + 1),
            obs,
            feats: feats.clone(),
            actions,
            rewards: vec![0.5, -0.5],
            terminated: vec![false; ENVS],
            truncated: vec![ends; ENVS],
            next_feats: feats.clone(),
            final_bd: vec![ends.then(|| vec![0.5; dims.bds]); ENVS],
            bd_reward: vec![],
            sensitivity: vec![],
            action_effect: vec![],
        };
        let losses = b.observe(&step, &Round::default(), &mut rng).unwrap();
        if let Some(l) = losses {
            assert!(!l.0.is_empty() && l.all_finite(), "{l:?}");
        }
    }
}

/// An action per state, of the action space; the deterministic (greedy)
/// policy, its frozen snapshot and its guide targets agree; an embedding
/// has the same width per state.
fn check_actions(b: &mut dyn Backbone, dims: &Dims) {
    let mut rng = rng_for(2, &[]);
    let obs = states(dims, 3, 100);
    let acts = b
        .act(&obs, &vec![0.0; 3 * dims.feats], 3, &mut rng)
        .unwrap();
    assert_eq!(acts.len(), 3);
    for a in &acts {
        match (a, &dims.space) {
            (Action::Discrete(i), ActSpace::Discrete(n)) => assert!(i < n),
            (Action::Continuous(v), ActSpace::Continuous { low, .. }) => {
                assert_eq!(v.len(), low.len())
            }
            (a, space) => panic!("{a:?} in {space:?}"),
        }
    }
    let greedy = b.actor().act(&obs, 3, &mut rng, true).unwrap();
    assert_eq!(greedy.len(), 3);
    let frozen = b.snapshot().unwrap();
    assert_eq!(frozen.act(&obs, 3, &mut rng, true).unwrap(), greedy);
    let targets = b.actor().guide_targets(&obs, 3).unwrap();
    assert_eq!(frozen.guide_targets(&obs, 3).unwrap(), targets);
    assert!(!targets.is_empty() && targets.len().is_multiple_of(3));
    let e = b.embed(&obs, 3).unwrap();
    assert!(!e.is_empty() && e.len().is_multiple_of(3));
    assert_eq!(b.embed(&obs[..dims.obs], 1).unwrap().len() * 3, e.len());
}

fn values(ts: Vec<(String, Tensor)>) -> Vec<(String, Vec<f32>)> {
    let mut out: Vec<_> = ts
        .into_iter()
        .map(|(n, t)| (n, t.flatten_all().unwrap().to_vec1::<f32>().unwrap()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// The parameters by name, copied (they share the variables' storage).
fn copied_parameters(b: &dyn Backbone) -> HashMap<String, Tensor> {
    b.parameters()
        .into_iter()
        .map(|(n, t)| (n, t.copy().unwrap()))
        .collect()
}

/// Every parameter comes back by name, changed values included; a missing
/// or misshapen one is an error that names it.
fn check_parameters(b: &mut dyn Backbone) {
    let own = copied_parameters(b);
    assert!(!own.is_empty());
    let moved: HashMap<String, Tensor> = own
        .iter()
        .map(|(n, t)| (n.clone(), t.affine(0.5, 0.125).unwrap()))
        .collect();
    b.load(&moved, None).unwrap();
    assert_eq!(values(b.parameters()), values(moved.into_iter().collect()));
    let first = own.keys().min().unwrap().clone();
    let mut missing = own.clone();
    missing.remove(&first);
    let e = b.load(&missing, None).unwrap_err();
    assert!(e.contains(&first), "{e}");
    let mut misshapen = own.clone();
    misshapen.insert(
        first.clone(),
        Tensor::zeros(7, candle_core::DType::F32, &candle_core::Device::Cpu).unwrap(),
    );
    let e = b.load(&misshapen, None).unwrap_err();
    assert!(e.contains(&first), "{e}");
    b.load(&own, None).unwrap();
    assert_eq!(values(b.parameters()), values(own.into_iter().collect()));
}

fn same_state(a: &OptimizerState, b: &OptimizerState) {
    let mut steps = (a.steps.clone(), b.steps.clone());
    steps.0.sort();
    steps.1.sort();
    assert_eq!(steps.0, steps.1);
    assert_eq!(values(a.moments.clone()), values(b.moments.clone()));
    assert_eq!(a.counters, b.counters);
}

/// The optimizer state (steps, moments, counters) comes back by name, and
/// a state without one of its moments is refused, naming it.
fn check_optimizer_state(b: &mut dyn Backbone) {
    let params = copied_parameters(b);
    let state = b.optimizer_state();
    assert!(!state.steps.is_empty());
    b.load(&params, Some(&state)).unwrap();
    same_state(&b.optimizer_state(), &state);
    if let Some((name, _)) = state.moments.first() {
        let mut torn = state.clone();
        torn.moments.remove(0);
        let e = b.load(&params, Some(&torn)).unwrap_err();
        assert!(e.contains(name.as_str()), "{e}");
    }
}

/// Each hyperparameter sets and reads back by name; an unknown one is an error.
fn check_hyper(b: &mut dyn Backbone) {
    let before = b.hyper();
    assert!(!before.is_empty());
    for (name, v) in &before {
        b.set_hyper(name, v * 1.5).unwrap();
        let now = b.hyper();
        let got = now.iter().find(|(n, _)| n == name).unwrap().1;
        assert_eq!(got, v * 1.5, "{name}");
        b.set_hyper(name, *v).unwrap();
    }
    assert_eq!(b.hyper(), before);
    assert!(b.set_hyper("no_such_hyperparameter", 1.0).is_err());
}

/// What `save_experience` writes lies under its prefix and reads back.
fn check_experience(b: &mut dyn Backbone) {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("exp-1-a0");
    let files = b.save_experience(&prefix).unwrap();
    for f in &files {
        assert!(
            f.to_string_lossy().starts_with(&*prefix.to_string_lossy()),
            "{f:?}"
        );
        assert!(f.exists(), "{f:?}");
    }
    b.load_experience(&prefix).unwrap();
}

/// A small run's config (`testbed/tunnel`, 1000 steps) with `extra` appended.
pub(super) fn config(extra: &str) -> TrainConfig {
    let yaml = format!(
        "env: {{ id: testbed/tunnel }}\nbd: x.bd\ndiversity: {{ measure: mean_pairwise }}\n\
         total_steps: 1000\n{extra}"
    );
    parse(&yaml, "c.yaml", ".".into()).unwrap().config
}

/// A small agent's shapes (3 observation values, 2 features, 2 BDs, 8 hidden) in `space`.
pub(super) fn dims(space: ActSpace) -> Dims {
    Dims {
        obs: 3,
        feats: 2,
        bds: 2,
        space,
    }
}

#[test]
fn ppo_meets_the_backbone_contract() {
    let cfg = config("ppo: { rollout_steps: 8, minibatch_size: 8, update_epochs: 1 }\n");
    for space in [
        ActSpace::Discrete(3),
        ActSpace::Continuous {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        },
    ] {
        let d = dims(space);
        let mut b = build(
            &cfg,
            d.clone(),
            ENVS,
            Needs { bd_estimator: true },
            &mut rng_for(3, &[]),
        )
        .unwrap();
        backbone_contract(b.as_mut(), &d);
    }
}

#[test]
fn td3_meets_the_backbone_contract() {
    let cfg = config(
        "backbone: td3\ntd3: { hidden: [8], batch_size: 4, buffer_size: 64, \
         learning_starts: 8, round_steps: 12 }\n",
    );
    let d = dims(ActSpace::Continuous {
        low: vec![-1.0, 0.0],
        high: vec![1.0, 2.0],
    });
    let mut b = build(
        &cfg,
        d.clone(),
        ENVS,
        Needs { bd_estimator: true },
        &mut rng_for(4, &[]),
    )
    .unwrap();
    backbone_contract(b.as_mut(), &d);
}
