//! TD3 on `testbed/torque` through the real encoder and env: without a
//! push, Q_B never reaches the actor. (Whether a push raises a BD there is
//! measured, not asserted: see docs/training.md, "TD3"; `reach_tests`
//! shows eq. 8 moving a BD on a task whose critics the budget resolves.)

use super::agent::Td3Agent;
use super::config::Td3Config;
use super::nets::Shape;
use super::replay::Transition;
use super::update::Signal;
use crate::compile::Encoder;
use crate::env::{make, Action, Env, EnvOptions, Space};
use crate::train::rows::RowLayout;

struct Episode {
    env: Box<dyn Env>,
    encoder: Encoder,
    layout: RowLayout,
    bds: usize,
    /// The index of the BD entry `torque[0]`.
    first: usize,
}

fn setup() -> Episode {
    let env = make("testbed/torque", &EnvOptions::default()).unwrap();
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
        encoder: Encoder::new(program, 100),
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
    agent: &mut Td3Agent,
    ep: &mut Episode,
    steps: usize,
    signal: Signal,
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
        let a = agent.act(&o, 1, greedy).unwrap();
        let action = Action::Continuous(a.clone());
        let step = ep.env.step(&action).unwrap();
        ep.layout.fill(&mut row, &action, &obs, &step).unwrap();
        ep.encoder.update(&row);
        ep.encoder.features(&mut next_feats);
        let ended = step.terminated || step.truncated;
        let final_bd = ended.then(|| f32s(&ep.encoder.finalize().unwrap()));
        if !greedy {
            let t = Transition {
                obs: &o,
                feats: &feats,
                action: &f32s(&a),
                reward: step.reward as f32,
                terminated: step.terminated,
                ended,
                next_obs: &f32s(&step.obs),
                next_feats: &next_feats,
                final_bd: final_bd.as_deref(),
            };
            agent.observe(&[t], signal, None).unwrap();
        }
        obs = step.obs;
        if let Some(bd) = final_bd {
            bds.push(bd.iter().map(|&x| x as f64).collect());
            ep.encoder.reset();
            obs = ep.env.reset(None).unwrap();
        }
    }
    bds
}

fn agent(ep: &Episode, seed: u64) -> Td3Agent {
    let Space::Box { low, high } = ep.env.action_space() else {
        unreachable!()
    };
    let shape = Shape {
        obs: ep.env.observation_space().size(),
        feats: ep.encoder.num_features(),
        bd: ep.bds,
        low,
        high,
        hidden: vec![64, 64],
    };
    let cfg = Td3Config {
        batch_size: 64,
        buffer_size: 20_000,
        learning_starts: 500,
        hidden: shape.hidden.clone(),
        ..Td3Config::default()
    };
    Td3Agent::new(&shape, &cfg, seed, 0).unwrap()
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
    let lambda_off = Signal {
        weights: &ones,
        lambda: 0.0,
    };
    let grad_off = Signal {
        weights: &zeros,
        lambda: 1.0,
    };
    run(&mut a, &mut ep, 800, lambda_off, false, 3);
    run(&mut b, &mut ep, 800, grad_off, false, 3);
    let (ta, tb) = (
        a.learner.nets.named_tensors(),
        b.learner.nets.named_tensors(),
    );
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
