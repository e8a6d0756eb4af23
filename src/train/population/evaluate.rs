//! Archive evaluation: an agent's policy plays whole episodes and the exact
//! evaluator computes their BDs.

use crate::compile::Evaluator;
use crate::env::Env;
use crate::train::backbone::Actor;
use crate::train::experience::ActorError;
use crate::train::rows::RowLayout;
use rand::rngs::ChaCha8Rng;

/// How an archive evaluation is played.
pub struct EvalPlan {
    pub episodes: usize,
    /// Seed of the first episode's reset (then `seed + 1`, …).
    pub seed: u64,
    /// Greedy actions (argmax / mean) instead of sampling.
    pub greedy: bool,
}

/// An archive evaluation: (mean return, mean BD by the exact evaluator,
/// env steps played).
pub type Evaluation = (f64, Vec<f64>, u64);

/// Plays `episodes` evaluation episodes and returns their [`Evaluation`].
pub fn evaluate_agent(
    actor: &dyn Actor,
    env: &mut dyn Env,
    layout: &RowLayout,
    ev: &Evaluator,
    plan: &EvalPlan,
    rng: &mut ChaCha8Rng,
) -> Result<Evaluation, ActorError> {
    let EvalPlan {
        episodes,
        seed,
        greedy,
    } = *plan;
    let mut rows = Vec::new();
    let mut lengths = Vec::new();
    let mut total = 0.0;
    let mut row = vec![0.0; layout.width];
    for ep in 0..episodes {
        let mut obs = env
            .reset(Some(seed.wrapping_add(ep as u64)))
            .map_err(|x| ActorError::Env(x.to_string()))?;
        let mut len = 0;
        loop {
            let o: Vec<f32> = obs.iter().map(|&x| x as f32).collect();
            let actions = actor
                .act(&o, 1, rng, greedy)
                .map_err(|x| ActorError::Env(format!("policy: {x}")))?;
            let step = env
                .step(&actions[0])
                .map_err(|x| ActorError::Env(x.to_string()))?;
            layout
                .fill(&mut row, &actions[0], &obs, &step)
                .map_err(ActorError::Env)?;
            rows.extend_from_slice(&row);
            total += step.reward;
            len += 1;
            if step.done() {
                break;
            }
            obs = step.obs;
        }
        lengths.push(len);
    }
    let bds = layout
        .evaluate(ev, &rows, &lengths)
        .map_err(ActorError::Bd)?;
    let l = bds.first().map_or(0, Vec::len);
    let mut mean = vec![0.0; l];
    for b in &bds {
        for (m, x) in mean.iter_mut().zip(b) {
            *m += x / bds.len() as f64;
        }
    }
    Ok((
        total / episodes as f64,
        mean,
        lengths.iter().sum::<usize>() as u64,
    ))
}
