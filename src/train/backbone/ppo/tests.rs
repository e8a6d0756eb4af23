//! Tests of the PPO backbone on the seam: the rollout it records from
//! backbone-neutral steps (the time-limit bootstrap, terminal steps), and
//! copies by name (PBT, resume).

use super::*;
use crate::compile::Encoder;
use crate::env::{make, EnvOptions};
use crate::train::experience::{Envs, Timing};
use crate::train::nn::rng_for;
use crate::train::rows::RowLayout;
use std::path::PathBuf;

/// A config for `id`, its PPO backbone and its envs (one env), for `spec`.
fn setup(id: &str, spec: &str, max_steps: usize, bootstrap: bool) -> (Ppo, Envs, RowLayout) {
    let yaml = format!(
        "env: {{ id: {id}, num_envs: 1, max_episode_steps: {max_steps} }}\nbd: x.bd\n\
         diversity: {{ measure: mean_pairwise }}\ntotal_steps: 1000\n\
         network: {{ hidden: [8] }}\nppo: {{ gamma: 0.9, bootstrap_truncated: {bootstrap} }}\n"
    );
    let loaded = crate::train::config::parse(&yaml, "c.yaml", PathBuf::from(".")).unwrap();
    let opts = EnvOptions {
        max_episode_steps: Some(max_steps),
        ..EnvOptions::default()
    };
    let env = make(id, &opts).expect("a built-in env");
    let src = std::fs::read_to_string(spec).expect("a bd_specs file");
    let program = crate::lang::check_source(&src).program.expect("valid");
    let encoder = Encoder::new(program.clone(), max_steps);
    let dims = Dims::for_run(env.as_ref(), &encoder, program.entry_names().len());
    let ppo = Ppo::new(&loaded.config, dims, 1, &mut rng_for(3, &[])).unwrap();
    let layout = RowLayout::new(&program.schema);
    let envs = Envs::new(Box::new(crate::env::Each(vec![env])), &encoder, &[11]).unwrap();
    (ppo, envs, layout)
}

/// Plays `steps` vector steps and records them (no update).
fn play(ppo: &mut Ppo, envs: &mut Envs, layout: &RowLayout, steps: usize, seed: u64) -> Vec<Step> {
    let mut rng = rng_for(seed, &[]);
    let mut timing = Timing::default();
    (0..steps)
        .map(|_| {
            let a = ppo.act(envs.obs(), envs.feats(), 1, &mut rng).unwrap();
            let (step, _) = envs.step(a, layout, &mut timing).unwrap();
            ppo.record(&step).unwrap();
            step
        })
        .collect()
}

/// The tunnel ends every episode by its time limit: the cut step's
/// reward is the env's plus γ·V(s_T) of the cut state (its last
/// observation, not the reset's), the other steps are the env's.
#[test]
fn a_time_limit_cut_is_bootstrapped_with_the_value_of_the_cut_state() {
    let (mut ppo, mut envs, layout) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 3, true);
    let steps = play(&mut ppo, &mut envs, &layout, 3, 4);
    let ro = ppo.rollout();
    assert_eq!(ro.ends, [false, false, true]);
    assert!(steps[2].truncated[0] && !steps[2].terminated[0]);
    assert!(steps[2].final_bd[0].is_some() && steps[1].final_bd[0].is_none());
    // Replay the same actions on a fresh env for the rewards and the cut state.
    let mut plain = make(
        "testbed/tunnel",
        &EnvOptions {
            max_episode_steps: Some(3),
            ..EnvOptions::default()
        },
    )
    .unwrap();
    plain.reset(Some(11)).unwrap();
    for (s, a) in ro.actions.iter().enumerate() {
        let step = plain.step(&Action::Discrete(*a as usize)).unwrap();
        let cut: Vec<f32> = step.obs.iter().map(|&x| x as f32).collect();
        assert_eq!(steps[s].next_obs, cut, "step {s}: the successor");
        let extra = if s == 2 {
            0.9 * ppo.agent.values(&cut, 1).unwrap()[0]
        } else {
            0.0
        };
        assert!(
            extra.abs() > 0.0 || s < 2,
            "an untrained V is not exactly 0"
        );
        assert_eq!(ro.rewards[s], step.reward + extra, "step {s}");
    }
    // After the cut the envs start from the reset, not from the cut state.
    assert_ne!(envs.obs(), &steps[2].next_obs[..]);
}

/// Without `bootstrap_truncated` the cut is a terminal state: rewards as played.
#[test]
fn without_bootstrap_a_cut_keeps_its_reward() {
    let (mut ppo, mut envs, layout) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 3, false);
    let steps = play(&mut ppo, &mut envs, &layout, 3, 4);
    let rewards: Vec<f64> = steps.iter().map(|s| s.rewards[0]).collect();
    assert_eq!(ppo.rollout().rewards, rewards);
}

/// CartPole's pole falling is a real end: no bootstrap term there.
#[test]
fn a_terminal_step_keeps_its_reward() {
    let (mut ppo, mut envs, layout) = setup("cartpole", "bd_specs/cartpole.bd", 500, true);
    let steps = play(&mut ppo, &mut envs, &layout, 200, 5);
    assert!(
        steps.iter().any(|s| s.terminated[0]),
        "a random policy drops the pole within 200 steps"
    );
    // Every CartPole reward is 1, terminal or not.
    assert!(ppo.rollout().rewards.iter().all(|&r| r == 1.0));
}

/// A full rollout updates once and returns its losses by name; the next
/// round starts an empty rollout.
#[test]
fn a_full_rollout_updates_and_starts_over() {
    let (mut ppo, mut envs, layout) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 20, true);
    ppo.params.ppo.rollout_steps = crate::train::config::Count(8);
    let mut rng = rng_for(6, &[]);
    let mut timing = Timing::default();
    // Copies: `parameters` shares the variables' storage, which updates in place.
    let before: Vec<Vec<f32>> = ppo.parameters().iter().map(|(_, t)| flat(t)).collect();
    let mut got = Vec::new();
    for _ in 0..8 {
        let a = ppo.act(envs.obs(), envs.feats(), 1, &mut rng).unwrap();
        let (step, _) = envs.step(a, &layout, &mut timing).unwrap();
        got.push(ppo.observe(&step, &Round::default(), &mut rng).unwrap());
    }
    assert!(got[..7].iter().all(Option::is_none));
    let losses = got[7].clone().expect("the update's losses");
    let names: Vec<&str> = losses.0.iter().map(|(n, _)| *n).collect();
    assert_eq!(
        names,
        ["policy", "value", "bd", "entropy", "approx_kl", "guidance"]
    );
    assert!(losses.all_finite());
    assert_eq!(ppo.rollout().steps, 0);
    assert!(ppo.rollout().obs.is_empty() && ppo.rollout().logp.is_empty());
    let moved = before
        .iter()
        .zip(ppo.parameters())
        .any(|(a, (_, b))| *a != flat(&b));
    assert!(moved, "the update changed the parameters");
    assert_eq!(ppo.optimizer_state().steps, [("adam".to_string(), 4)]);
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

/// PBT's copy through the seam: after `load(parameters, optimizer_state)`
/// and the hyperparameters, the copy holds the source's every tensor and
/// moment, and a round from the same experience and stream updates both
/// to the same parameters.
#[test]
fn a_copy_by_name_is_complete() {
    let (mut a, mut envs_a, layout) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 20, true);
    let (_, mut envs_b, _) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 20, true);
    a.params.ppo.rollout_steps = crate::train::config::Count(8);
    // Train `a` a little so its moments are not zero.
    let mut rng = rng_for(7, &[]);
    let mut timing = Timing::default();
    for _ in 0..16 {
        let act = a.act(envs_a.obs(), envs_a.feats(), 1, &mut rng).unwrap();
        let (step, _) = envs_a.step(act, &layout, &mut timing).unwrap();
        a.observe(&step, &Round::default(), &mut rng).unwrap();
    }
    a.set_hyper("learning_rate", 0.002).unwrap();
    a.set_hyper("entropy_coef", 0.03).unwrap();
    let (mut b, _, _) = setup("testbed/tunnel", "bd_specs/tunnel.bd", 20, true);
    b.params.ppo.rollout_steps = crate::train::config::Count(8);
    let params: HashMap<_, _> = a.parameters().into_iter().collect();
    b.load(&params, Some(&a.optimizer_state())).unwrap();
    for (k, v) in a.hyper() {
        b.set_hyper(k, v).unwrap();
    }
    assert_eq!(a.hyper(), b.hyper());
    assert_eq!(a.optimizer_state().steps, b.optimizer_state().steps);
    for ((na, ta), (nb, tb)) in a
        .optimizer_state()
        .moments
        .iter()
        .zip(&b.optimizer_state().moments)
    {
        assert_eq!(na, nb);
        assert_eq!(flat(ta), flat(tb), "{na}");
    }
    // The same round on both: identical parameters after the update.
    let mut ra = rng_for(8, &[]);
    let mut rb = rng_for(8, &[]);
    for _ in 0..8 {
        let act = a.act(envs_b.obs(), envs_b.feats(), 1, &mut ra).unwrap();
        let act_b = b.act(envs_b.obs(), envs_b.feats(), 1, &mut rb).unwrap();
        assert_eq!(act, act_b);
        let (step, _) = envs_b.step(act, &layout, &mut timing).unwrap();
        a.observe(&step, &Round::default(), &mut ra).unwrap();
        b.observe(&step, &Round::default(), &mut rb).unwrap();
    }
    for ((n, ta), (_, tb)) in a.parameters().iter().zip(b.parameters()) {
        assert_eq!(flat(ta), flat(&tb), "{n}");
    }
    // A missing tensor is named.
    let mut partial = params.clone();
    partial.remove("value.0.w");
    let e = b.load(&partial, None).unwrap_err();
    assert!(e.contains("`value.0.w`"), "{e}");
    assert!(b.set_hyper("tau", 0.1).unwrap_err().contains("`tau`"));
}

/// Dense BD credit (`bd_estimator.credit: dense`): each step's BD reward is
/// the change of the spec's BD value so far, so over an episode the rewards
/// sum to the episode's exact final BD, on a real spec and env.
#[test]
fn dense_bd_rewards_telescope_to_each_episodes_final_bd() {
    let (mut ppo, envs, layout) = setup("testbed/tunnel", "bd_specs/tunnel_style.bd", 7, false);
    let mut envs = envs.with_dense_bd();
    let steps = play(&mut ppo, &mut envs, &layout, 30, 5);
    let mut sum = vec![0.0; 3];
    let mut episodes = 0;
    for (s, step) in steps.iter().enumerate() {
        assert_eq!(step.bd_reward[0].len(), 3, "step {s}");
        for (a, r) in sum.iter_mut().zip(&step.bd_reward[0]) {
            *a += r;
        }
        if let Some(bd) = &step.final_bd[0] {
            for (i, (a, b)) in sum.iter().zip(bd).enumerate() {
                assert!((a - b).abs() < 1e-12, "step {s}, BD {i}: {a} vs {b}");
            }
            sum = vec![0.0; 3];
            episodes += 1;
        }
    }
    assert_eq!(episodes, 4);
    // The first step's reward is the one-step BD itself: fire_rate is 0 or 1.
    let first = steps[0].bd_reward[0][1];
    assert!(first == 0.0 || first == 1.0, "{first}");
}

/// Without dense credit the steps carry no BD rewards, and a dense-credit
/// agent given such steps says what is missing instead of reading zeros.
#[test]
fn dense_credit_without_bd_rewards_is_an_error() {
    let (_, mut envs, layout) = setup("testbed/tunnel", "bd_specs/tunnel_style.bd", 7, false);
    let yaml = "env: { id: testbed/tunnel, num_envs: 1 }\nbd: x.bd\n\
                diversity: { measure: mean_pairwise }\ntotal_steps: 1000\n\
                network: { hidden: [8] }\nbd_estimator: { credit: dense }\n";
    let loaded = crate::train::config::parse(yaml, "c.yaml", PathBuf::from(".")).unwrap();
    let env = make("testbed/tunnel", &EnvOptions::default()).unwrap();
    let src = std::fs::read_to_string("bd_specs/tunnel_style.bd").unwrap();
    let program = crate::lang::check_source(&src).program.expect("valid");
    let encoder = Encoder::new(program.clone(), 7);
    let dims = Dims::for_run(env.as_ref(), &encoder, program.entry_names().len());
    let mut ppo = Ppo::new(&loaded.config, dims, 1, &mut rng_for(3, &[])).unwrap();
    let mut rng = rng_for(1, &[]);
    let a = ppo.act(envs.obs(), envs.feats(), 1, &mut rng).unwrap();
    let (step, _) = envs.step(a, &layout, &mut Timing::default()).unwrap();
    let err = ppo.record(&step).unwrap_err().to_string();
    assert!(err.contains("bd_estimator.credit: dense"), "{err}");
}
