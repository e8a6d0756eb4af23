//! One agent's round of play: act, step its envs, and observe (learn).

use super::{interrupted, Played};
use crate::train::backbone::{Backbone, Losses, Round};
use crate::train::experience::{ActorError, Envs, Timing};
use crate::train::rows::RowLayout;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// How an agent plays its round: the method's terms, the states it picks
/// (sorted indices `t · envs + k`; DvD's probes), the stop flag, whether
/// the agent learns ([`super::methods::PopulationMethod::learns`]) and whether the
/// method keeps the round's steps ([`super::methods::PopulationMethod::takes_steps`]).
pub struct How<'r> {
    pub round: &'r Round<'r>,
    pub picks: &'r [usize],
    pub stop: Option<&'r AtomicBool>,
    pub learns: bool,
    pub keep_steps: bool,
}

/// One agent's round: `round_steps` vector steps, each acted, stepped and
/// observed (unless the method moves the parameters itself: `learns`
/// false), until `stop` is set. Returns the round's (last) losses, the
/// finished episodes, the time split, the observations at `picks` and,
/// when the method keeps them, every vector step.
pub fn play(
    agent: &mut dyn Backbone,
    envs: &mut Envs,
    layout: &RowLayout,
    how: How<'_>,
    rng: &mut rand::rngs::ChaCha8Rng,
) -> Result<Played, ActorError> {
    let mut timing = Timing::default();
    let mut losses = Losses::default();
    let mut episodes = Vec::new();
    let mut picked = Vec::new();
    let mut steps = Vec::new();
    let mut next = how.picks.iter().peekable();
    for t in 0..agent.round_steps() {
        if interrupted(how.stop) {
            break;
        }
        let width = envs.obs().len() / envs.len().max(1);
        while let Some(&&p) = next.peek() {
            if p / envs.len().max(1) != t {
                break;
            }
            let k = p % envs.len().max(1);
            picked.extend_from_slice(&envs.obs()[k * width..(k + 1) * width]);
            next.next();
        }
        let c0 = Instant::now();
        let actions = match how.learns {
            true => agent.act(envs.obs(), envs.feats(), envs.len(), rng),
            false => agent.actor().act(envs.obs(), envs.len(), rng, true),
        }
        .map_err(|x| ActorError::Env(format!("policy: {x}")))?;
        timing.inference += c0.elapsed().as_secs_f64();
        let (step, eps) = envs.step(actions, layout, &mut timing)?;
        episodes.extend(eps);
        if how.learns {
            let l0 = Instant::now();
            if let Some(ls) = agent
                .observe(&step, how.round, rng)
                .map_err(|x| ActorError::Env(format!("update: {x}")))?
            {
                losses = ls;
            }
            timing.learn += l0.elapsed().as_secs_f64();
        }
        if how.keep_steps {
            steps.push(step);
        }
    }
    Ok(Played {
        losses,
        episodes,
        timing,
        picked,
        steps,
    })
}
