//! TD3 and eq. 8 learning real tasks, through the agent's own terms
//! (`Td3::learn_from` with [`Terms`]): a reach task where the action's
//! effect is immediate, so the critics resolve their action slopes within
//! a unit test's budget, and `testbed/torque` through the real encoder and
//! env (docs/training.md, "TD3").

use super::nets::Shape;
use super::update::{Diversity, Terms};
use super::{Td3, Td3Config};
use crate::compile::Encoder;
use crate::env::{make, Action, Env, EnvOptions, Space};
use crate::train::backbone::Backbone;
use crate::train::experience::Step;
use crate::train::nn::{rng_for, unit_f32};
use crate::train::rows::RowLayout;

/// Eq. 8's push with the weights `w` and λ.
fn push(weights: &[f64], lambda: f64) -> Terms<'_> {
    Terms {
        diversity: Some(Diversity {
            weights,
            lambda,
            exact: None,
            q_bd_weights: None,
        }),
        ..Terms::default()
    }
}

/// The agent's action in state `obs`: its exploration (training) or the
/// deterministic actor (`greedy`).
fn act(agent: &mut Td3, obs: &[f32], feats: &[f32], greedy: bool) -> Vec<f64> {
    let mut rng = rng_for(0, &[]);
    let acts = match greedy {
        true => agent.actor().act(obs, 1, &mut rng, true).unwrap(),
        false => Backbone::act(agent, obs, feats, 1, &mut rng).unwrap(),
    };
    let Action::Continuous(a) = &acts[0] else {
        unreachable!()
    };
    a.clone()
}

/// One env's step for the agent.
#[allow(clippy::too_many_arguments)]
fn one_env_step(
    obs: &[f32],
    feats: &[f32],
    action: &[f64],
    reward: f64,
    terminated: bool,
    truncated: bool,
    next_obs: &[f32],
    next_feats: &[f32],
    final_bd: Option<Vec<f64>>,
) -> Step {
    Step {
        envs: 1,
        obs: obs.to_vec(),
        feats: feats.to_vec(),
        actions: vec![Action::Continuous(action.to_vec())],
        rewards: vec![reward],
        terminated: vec![terminated],
        truncated: vec![truncated],
        next_obs: next_obs.to_vec(),
        next_feats: next_feats.to_vec(),
        final_bd: vec![final_bd],
        bd_reward: vec![],
        sensitivity: vec![],
        action_effect: vec![],
    }
}

// The reach task: a point `x` moved by the mean of two "motors",
// `x' = x + 0.2·(a0 + a1)/2`, rewarded for staying at 0, `r = −|x'|`,
// 20-step episodes from a random start. Like `testbed/torque` the reward
// sees only the sum, so the mix is free; the BD is the first motor's mean
// action, and the encoder-style features are `[t / T, mean of a0 so far]`.

const T: usize = 20;

fn reach_agent(seed: u64) -> Td3 {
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
    Td3::seeded(&cfg, shape, true, seed).unwrap()
}

/// Runs `episodes` reach episodes (learning unless `greedy`); returns the
/// mean return and the mean BD (mean a0) of the episodes.
fn reach(agent: &mut Td3, episodes: usize, terms: &Terms, greedy: bool, seed: u64) -> (f64, f64) {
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
            let a = act(agent, &[x], &feats, greedy);
            let (a0, a1) = (a[0] as f32, a[1] as f32);
            let nx = x + 0.2 * (a0 + a1) / 2.0;
            let r = -nx.abs();
            sum0 += a0;
            ret += r as f64;
            let next_feats = [(t + 1) as f32 / T as f32, sum0 / (t + 1) as f32];
            let ended = t + 1 == T;
            if !greedy {
                let final_bd = ended.then(|| vec![(sum0 / T as f32) as f64]);
                let s = one_env_step(
                    &[x],
                    &feats,
                    &a,
                    r as f64,
                    false,
                    ended,
                    &[nx],
                    &next_feats,
                    final_bd,
                );
                agent.learn_from(&s, terms).unwrap();
            }
            x = nx;
        }
        bd += (sum0 / T as f32) as f64;
    }
    (ret / episodes as f64, bd / episodes as f64)
}

#[test]
fn td3_learns_to_reach() {
    let mut a = reach_agent(1);
    let off = Terms::default();
    let (before, _) = reach(&mut a, 20, &off, true, 7);
    reach(&mut a, 100, &off, false, 1);
    let (after, _) = reach(&mut a, 20, &off, true, 7);
    eprintln!("reach: greedy return {before:.2} -> {after:.2}");
    // A start at |x| <= 1 costs about 1.3 if held at 0 in 5 steps, ~10 if never moved.
    assert!(after > -2.5 && after > before + 1.0, "{before} -> {after}");
}

#[test]
fn pushing_the_bd_through_eq8_moves_it_and_nothing_else_does() {
    for seed in [1, 2] {
        let mut out = Vec::new();
        for w in [1.0, 0.0, -1.0] {
            let mut a = reach_agent(seed);
            reach(&mut a, 100, &push(&[w], 2.0), false, seed);
            out.push(reach(&mut a, 20, &Terms::default(), true, 7));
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

// `testbed/torque`: without a push, Q_B never reaches the actor (training
// is bit-identical to the quality-only one), and pushing the BD
// `torque[0]` up through eq. 8 raises it above the same agent pushed down.
struct Episode {
    env: Box<dyn Env>,
    encoder: Encoder,
    layout: RowLayout,
    bds: usize,
    /// The index of the BD entry `torque[0]`.
    first: usize,
}

fn setup() -> Episode {
    setup_with(100)
}

/// testbed/torque with `t`-step episodes (its `max_episode_steps` option).
fn setup_with(t: usize) -> Episode {
    let opts = EnvOptions {
        max_episode_steps: Some(t),
        ..EnvOptions::default()
    };
    let env = make("testbed/torque", &opts).unwrap();
    let src = std::fs::read_to_string("bd_specs/torque.bd").unwrap();
    let program = crate::lang::check_source(&src)
        .program
        .expect("a valid spec");
    let names = program.entry_names();
    let bds = names.len();
    let first = names
        .iter()
        .position(|n| n == "torque[0]")
        .expect("torque[0]");
    Episode {
        layout: RowLayout::new(&program.schema),
        encoder: Encoder::new(program, t),
        env,
        bds,
        first,
    }
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// Runs `steps` env steps of `agent` (learning unless `greedy`) and returns
/// the final BDs of the episodes that ended.
fn run(
    agent: &mut Td3,
    ep: &mut Episode,
    steps: usize,
    terms: &Terms,
    greedy: bool,
    seed: u64,
) -> Vec<Vec<f64>> {
    let nf = ep.encoder.num_features();
    let mut feats = vec![0f32; nf];
    let mut next_feats = vec![0f32; nf];
    let mut row = vec![0f64; ep.layout.width];
    let mut obs = ep.env.reset(Some(seed)).unwrap();
    ep.encoder.reset();
    let mut bds = Vec::new();
    for _ in 0..steps {
        ep.encoder.features(&mut feats);
        let o = f32s(&obs);
        let a = act(agent, &o, &feats, greedy);
        let action = Action::Continuous(a.clone());
        let step = ep.env.step(&action).unwrap();
        ep.layout.fill(&mut row, &action, &obs, &step).unwrap();
        ep.encoder.update(&row);
        ep.encoder.features(&mut next_feats);
        let ended = step.terminated || step.truncated;
        let final_bd = ended.then(|| ep.encoder.finalize().unwrap());
        if !greedy {
            let s = one_env_step(
                &o,
                &feats,
                &a,
                step.reward,
                step.terminated,
                step.truncated,
                &f32s(&step.obs),
                &next_feats,
                final_bd.clone(),
            );
            agent.learn_from(&s, terms).unwrap();
        }
        obs = step.obs;
        if let Some(bd) = final_bd {
            bds.push(bd);
            ep.encoder.reset();
            obs = ep.env.reset(None).unwrap();
        }
    }
    bds
}

fn agent(ep: &Episode, seed: u64) -> Td3 {
    agent_with(ep, seed, &push_config())
}

fn agent_with(ep: &Episode, seed: u64, cfg: &Td3Config) -> Td3 {
    let Space::Box { low, high } = ep.env.action_space() else {
        unreachable!()
    };
    let shape = Shape {
        obs: ep.env.observation_space().size(),
        feats: ep.encoder.num_features(),
        bd: ep.bds,
        low,
        high,
        hidden: cfg.hidden.clone(),
    };
    Td3::seeded(cfg, shape, true, seed).unwrap()
}

#[test]
fn a_zero_push_leaves_training_bit_identical() {
    // λ = 0 and ∂f/∂B̂ = 0 both take the quality-only path: the same
    // seed gives the same networks either way.
    let mut ep = setup();
    let mut a = agent(&ep, 3);
    let mut b = agent(&ep, 3);
    let mut ones = vec![0.0; ep.bds];
    ones[ep.first] = 1.0;
    let zeros = vec![0.0; ep.bds];
    run(&mut a, &mut ep, 800, &push(&ones, 0.0), false, 3);
    run(&mut b, &mut ep, 800, &push(&zeros, 1.0), false, 3);
    let (ta, tb) = (a.parameters(), b.parameters());
    for ((na, x), (_, y)) in ta.iter().zip(&tb) {
        let d = (x - y)
            .unwrap()
            .abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert_eq!(d, 0.0, "{na}");
    }
}

/// The push test's agent: 64-64 nets, batch 64, Table 9's other values.
fn push_config() -> Td3Config {
    Td3Config {
        batch_size: 64,
        buffer_size: 20_000,
        learning_starts: 500,
        hidden: vec![64, 64],
        ..Td3Config::default()
    }
}

/// Trains a fresh agent for `steps` with the push `w` on `torque[0]` (λ = 1)
/// and returns the mean `torque[0]` of 5 greedy episodes afterwards.
fn pushed_torque0(seed: u64, steps: usize, w: f64) -> f64 {
    let mut ep = setup_with(100);
    let mut a = agent_with(&ep, seed, &push_config());
    let mut weights = vec![0.0; ep.bds];
    weights[ep.first] = w;
    run(&mut a, &mut ep, steps, &push(&weights, 1.0), false, seed);
    let bds = run(&mut a, &mut ep, 500, &Terms::default(), true, 99);
    mean_entry(&bds, ep.first)
}

/// 20 000 TD3 steps per run, 6 runs: ~2 min in a release build (CI runs it
/// with `--release`); below ~10⁴ steps TD3 does not learn this task yet (every
/// motor saturates at +1, docs/training.md), so no push can show.
#[test]
#[ignore = "6 TD3 runs of 20k steps: run with --release -- --ignored (CI does)"]
fn pushing_torque0_up_through_eq8_raises_it() {
    for seed in [1u64, 2, 3] {
        let up = pushed_torque0(seed, 20_000, 1.0);
        let down = pushed_torque0(seed, 20_000, -1.0);
        eprintln!("seed {seed}: torque[0] pushed up {up:.3}, down {down:.3}");
        assert!(up > 0.9, "seed {seed}: pushed up, torque[0] = {up:.3}");
        assert!(up - down > 0.3, "seed {seed}: up {up:.3} vs down {down:.3}");
    }
}

fn var(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Mean over episodes of one BD entry.
fn mean_entry(bds: &[Vec<f64>], i: usize) -> f64 {
    bds.iter().map(|b| b[i]).sum::<f64>() / bds.len().max(1) as f64
}

#[test]
#[ignore = "experiment: TORQUE_* env vars set the budget"]
fn torque_push_sweep() {
    let t = var("TORQUE_T", 100.0) as usize;
    let steps = var("TORQUE_STEPS", 3000.0) as usize;
    let lambda = var("TORQUE_LAMBDA", 1.0);
    let cfg = Td3Config {
        batch_size: 64,
        buffer_size: 20_000,
        learning_starts: var("TORQUE_LS", 500.0) as usize,
        exploration_noise: var("TORQUE_NOISE", 0.1),
        learning_rate: var("TORQUE_LR", 3e-4),
        gamma: var("TORQUE_GAMMA", 0.99),
        hidden: vec![64, 64],
        ..Td3Config::default()
    };
    for seed in [1u64, 2, 3] {
        let mut line = format!("T {t} steps {steps} lambda {lambda} seed {seed}:");
        // TORQUE_NONE_ONLY=1: only the unpushed run.
        let ws: &[f64] = if var("TORQUE_NONE_ONLY", 0.0) > 0.0 {
            &[0.0]
        } else {
            &[1.0, 0.0, -1.0]
        };
        for &w in ws {
            let mut ep = setup_with(t);
            let mut a = agent_with(&ep, seed, &cfg);
            scale_init(&a, var("TORQUE_INIT_SCALE", 1.0));
            let mut weights = vec![0.0; ep.bds];
            weights[ep.first] = w;
            run(&mut a, &mut ep, steps, &push(&weights, lambda), false, seed);
            let bds = run(&mut a, &mut ep, 5 * t, &Terms::default(), true, 99);
            let s = slopes(&a, ep.first);
            line += &format!(
                " w={w:+}: t0 {:.3} t1 {:.3} t2 {:.3} score {:.3} [{s}] |",
                mean_entry(&bds, ep.first),
                mean_entry(&bds, ep.first + 1),
                mean_entry(&bds, ep.first + 2),
                mean_entry(&bds, 0)
            );
        }
        eprintln!("{line}");
    }
}

/// What the critics and the actor do at the buffer's states: the share of
/// saturated first-motor actions, tanh' there, Q_R's slope in a0 where the
/// speed is above / below target, and Q_B's slope of `torque[first]` in a0
/// (mean, share > 0) at a = π(s).
fn slopes(agent: &Td3, first: usize) -> String {
    use super::nets::{q, q_bd};
    use candle_core::{Var, D};
    let mut rng = crate::train::nn::rng_for(5, &[]);
    let b = agent.buffer.sample(2000, &mut rng).unwrap();
    let n = &agent.nets;
    let pre = n.actor.forward(&b.obs).unwrap();
    let a = n.act(&b.obs).unwrap();
    let a_in = Var::from_tensor(&a.detach()).unwrap();
    let col = |t: &candle_core::Tensor, i: usize| -> Vec<f32> {
        t.narrow(D::Minus1, i, 1)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap()
    };
    let grad0 = |y: candle_core::Tensor| -> Vec<f32> {
        let g = y.sum_all().unwrap().backward().unwrap();
        col(g.get(&a_in).unwrap(), 0)
    };
    let gr = grad0(q(&n.critic1, &b.obs, a_in.as_tensor()).unwrap());
    let qb = q_bd(&n.q_bd, &b.obs, &b.feats, a_in.as_tensor()).unwrap();
    let gb = grad0(qb.narrow(1, first, 1).unwrap());
    let (a0, u0, v) = (col(&a, 0), col(&pre, 0), col(&b.obs, 0));
    let m = |x: &[f32]| x.iter().sum::<f32>() / x.len().max(1) as f32;
    let sat = a0.iter().filter(|x| x.abs() > 0.99).count() as f32 / a0.len() as f32;
    let dtanh: Vec<f32> = u0.iter().map(|u| 1.0 - u.tanh().powi(2)).collect();
    let pick = |hi: bool| -> Vec<f32> {
        gr.iter()
            .zip(&v)
            .filter(|(_, &v)| (v > 1.2) == hi && (v < 0.8 || hi))
            .map(|(g, _)| *g)
            .collect()
    };
    let (hi, lo) = (pick(true), pick(false));
    format!(
        "sat {sat:.2} tanh' {:.3} dQR/da0 v>1.2 {:+.3} (n {}) v<0.8 {:+.3} (n {}) dQB/da0 {:+.4} pos {:.2}",
        m(&dtanh),
        m(&hi),
        hi.len(),
        m(&lo),
        lo.len(),
        m(&gb),
        gb.iter().filter(|&&g| g > 0.0).count() as f32 / gb.len() as f32
    )
}

/// Multiplies every weight matrix of every net (online and target alike,
/// so targets stay copies) by `k`: `k = 1/sqrt(3)` turns qsd's LeCun
/// uniform init (variance 1/fan_in) into PyTorch's `nn.Linear` default
/// (variance 1/(3 fan_in)).
fn scale_init(agent: &Td3, k: f64) {
    if k == 1.0 {
        return;
    }
    let n = &agent.nets;
    for m in [
        &n.actor,
        &n.critic1,
        &n.critic2,
        &n.q_bd,
        &n.target_actor,
        &n.target_critic1,
        &n.target_critic2,
        &n.target_q_bd,
    ] {
        for (w, _) in &m.layers {
            w.set(&(w.as_tensor() * k).unwrap()).unwrap();
        }
    }
}
