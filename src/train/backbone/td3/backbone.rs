//! TD3 behind the backbone seam: [`Td3`] turns the loop's vector steps into
//! replay transitions, hands its agent the round's diversity signal and
//! guide, and exposes its parameters, optimizer state and counters by name.

use super::agent::{Td3Agent, Teacher};
use super::config::Td3Config;
use super::nets::{Shape, Td3Nets};
use super::replay::Transition;
use super::update::{DvdTerm, Signal};
use crate::env::Action;
use crate::train::backbone::{ActSpace, Actor, Backbone, Dims, Losses, OptimizerState, Round};
#[cfg(test)]
use crate::train::backbone::PolicyTerm;
use crate::train::experience::Step;
use crate::train::nn::Result;
use candle_core::{DType, Device, Tensor};
use rand::rngs::ChaCha8Rng;
use rand::Rng;
use std::collections::HashMap;

/// The optimizers' names in [`OptimizerState`].
const ACTOR_OPT: &str = "actor";
const CRITIC_OPT: &str = "critic";
/// The agent's counters, stored as "optimizer steps" so the run state
/// carries them (`owed` by its bits: exact).
const ENV_STEPS: &str = "td3.env_steps";
const UPDATES: &str = "td3.updates";
const OWED: &str = "td3.owed_bits";

pub struct Td3 {
    pub agent: Td3Agent,
    /// The last actor loss (the actor learns every `policy_delay` updates).
    last_actor: f64,
}

impl Td3 {
    /// `train_q_bd`: whether the run's method pushes with Q_B (only then
    /// does Q_B train; [`super::update::Hyper::train_q_bd`]).
    pub fn new(cfg: &Td3Config, dims: Dims, train_q_bd: bool, rng: &mut ChaCha8Rng) -> Result<Td3> {
        let ActSpace::Continuous { low, high } = dims.space else {
            candle_core::bail!("TD3 needs continuous actions");
        };
        let shape = Shape {
            obs: dims.obs,
            feats: dims.feats,
            bd: dims.bds,
            low,
            high,
            hidden: cfg.hidden.clone(),
        };
        // The agent's streams are named by a seed drawn from the loop's
        // stream for it (so agents differ and the run stays seeded).
        let seed = rng.next_u64();
        let mut agent = Td3Agent::new(&shape, cfg, seed, 0)?;
        agent.learner.hyper.train_q_bd = train_q_bd;
        Ok(Td3 {
            agent,
            last_actor: f64::NAN,
        })
    }
}

fn f32s(v: &[f64]) -> Vec<f32> {
    v.iter().map(|&x| x as f32).collect()
}

/// A frozen deterministic actor (guidance, `qsd rollout --policy`).
pub struct Td3Policy {
    pub nets: Td3Nets,
}

impl Td3Policy {
    /// A copy of `nets`' current values.
    pub fn copy_of(nets: &Td3Nets) -> Result<Td3Policy> {
        let copy = Td3Nets::new(
            &nets.shape,
            nets.dtype,
            &mut crate::train::nn::rng_for(0, &[]),
        )?;
        copy.load(&nets.named_tensors().into_iter().collect())?;
        Ok(Td3Policy { nets: copy })
    }
}

fn act_with(nets: &Td3Nets, obs: &[f32], n: usize) -> Result<Vec<f32>> {
    let x = Tensor::from_vec(obs.to_vec(), (n, nets.shape.obs), &Device::Cpu)?;
    nets.act(&x)?.to_dtype(DType::F32)?.flatten_all()?.to_vec1()
}

/// The deterministic actor's actions on `n` observations.
fn actions_of(nets: &Td3Nets, obs: &[f32], n: usize) -> Result<Vec<Action>> {
    Ok(to_actions(&act_with(nets, obs, n)?, nets.shape.act()))
}

fn to_actions(flat: &[f32], width: usize) -> Vec<Action> {
    flat.chunks(width)
        .map(|a| Action::Continuous(a.iter().map(|&x| x as f64).collect()))
        .collect()
}

impl Actor for Td3Policy {
    /// The deterministic actor; TD3 has no stochastic policy, so `greedy`
    /// changes nothing here.
    fn act(
        &self,
        obs: &[f32],
        n: usize,
        _rng: &mut ChaCha8Rng,
        _greedy: bool,
    ) -> Result<Vec<Action>> {
        actions_of(&self.nets, obs, n)
    }

    fn guide_targets(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        act_with(&self.nets, obs, n)
    }
}

impl Actor for Td3Agent {
    fn act(
        &self,
        obs: &[f32],
        n: usize,
        _rng: &mut ChaCha8Rng,
        _greedy: bool,
    ) -> Result<Vec<Action>> {
        actions_of(&self.learner.nets, obs, n)
    }

    fn guide_targets(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        act_with(&self.learner.nets, obs, n)
    }
}

impl Backbone for Td3 {
    fn round_steps(&self) -> usize {
        self.agent.cfg.round_steps
    }

    fn act(
        &mut self,
        obs: &[f32],
        _feats: &[f32],
        n: usize,
        _rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Action>> {
        let a = self.agent.act(obs, n, false)?;
        Ok(a.chunks(self.agent.shape().act())
            .map(|v| Action::Continuous(v.to_vec()))
            .collect())
    }

    fn observe(
        &mut self,
        step: &Step,
        round: &Round<'_>,
        _rng: &mut ChaCha8Rng,
    ) -> Result<Option<Losses>> {
        let sh = self.agent.shape().clone();
        let (o, f, a) = (sh.obs, sh.feats, sh.act());
        let actions: Vec<Vec<f32>> = step
            .actions
            .iter()
            .map(|x| match x {
                Action::Continuous(v) => Ok(f32s(v)),
                Action::Discrete(_) => {
                    Err(candle_core::Error::Msg("TD3 got a discrete action".into()))
                }
            })
            .collect::<Result<_>>()?;
        let finals: Vec<Option<Vec<f32>>> = step
            .final_bd
            .iter()
            .map(|b| b.as_deref().map(f32s))
            .collect();
        let transitions: Vec<Transition> = (0..step.envs)
            .map(|k| Transition {
                obs: &step.obs[k * o..(k + 1) * o],
                feats: &step.feats[k * f..(k + 1) * f],
                action: &actions[k][..a.min(actions[k].len())],
                reward: step.rewards[k] as f32,
                terminated: step.terminated[k],
                ended: step.done(k),
                next_obs: &step.next_obs[k * o..(k + 1) * o],
                next_feats: &step.next_feats[k * f..(k + 1) * f],
                final_bd: finals[k].as_deref(),
            })
            .collect();
        let zeros = vec![0.0; sh.bd];
        let signal = match round.bd_gradient() {
            Some(s) => Signal {
                weights: &s.grad,
                lambda: s.lambda,
            },
            None => Signal {
                weights: &zeros,
                lambda: 0.0,
            },
        };
        let teach = |obs: &[f32], n: usize| match round.imitation() {
            Some(g) => g.actor.guide_targets(obs, n),
            None => Ok(vec![]),
        };
        let teacher = round.imitation().map(|g| Teacher {
            coef: g.coef,
            actions: &teach,
        });
        let dtype = self.agent.learner.nets.dtype;
        self.agent.learner.dvd = match round.embedding() {
            Some(p) => Some(DvdTerm::new(p, o, dtype)?),
            None => None,
        };
        let observed = self.agent.observe(&transitions, signal, teacher.as_ref());
        self.agent.learner.dvd = None;
        let Some(l) = observed? else {
            return Ok(None);
        };
        if let Some(x) = l.actor {
            self.last_actor = x;
        }
        let mut losses = vec![("critic", l.critic)];
        losses.extend(l.q_bd.map(|q| ("q_bd", q)));
        // Before the first (delayed) actor step there is no actor loss to
        // report; a NaN here would read as divergence.
        if !self.last_actor.is_nan() {
            losses.push(("actor", self.last_actor));
        }
        Ok(Some(Losses(losses)))
    }

    fn actor(&self) -> &dyn Actor {
        &self.agent
    }

    fn snapshot(&self) -> Result<Box<dyn Actor>> {
        Ok(Box::new(Td3Policy::copy_of(&self.agent.learner.nets)?))
    }

    fn parameters(&self) -> Vec<(String, Tensor)> {
        self.agent.learner.nets.named_tensors()
    }

    fn optimizer_state(&self) -> OptimizerState {
        let l = &self.agent.learner;
        let mut s = l.actor_opt.adam.state(ACTOR_OPT);
        s.extend(l.critic_opt.adam.state(CRITIC_OPT));
        let (steps, owed) = self.agent.counters();
        s.steps.push((ENV_STEPS.into(), steps));
        s.steps.push((UPDATES.into(), l.updates));
        s.steps.push((OWED.into(), owed.to_bits()));
        s
    }

    fn load(
        &mut self,
        params: &HashMap<String, Tensor>,
        opt: Option<&OptimizerState>,
    ) -> std::result::Result<(), String> {
        self.agent
            .learner
            .nets
            .load(params)
            .map_err(|e| e.to_string())?;
        let Some(s) = opt else { return Ok(()) };
        self.agent.learner.actor_opt.adam.load_state(ACTOR_OPT, s)?;
        self.agent
            .learner
            .critic_opt
            .adam
            .load_state(CRITIC_OPT, s)?;
        let get = |name: &str| {
            s.steps
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, v)| *v)
                .ok_or_else(|| format!("the optimizer state has no `{name}`"))
        };
        self.agent
            .set_counters(get(ENV_STEPS)?, f64::from_bits(get(OWED)?));
        self.agent.learner.updates = get(UPDATES)?;
        Ok(())
    }

    fn hyper(&self) -> Vec<(&'static str, f64)> {
        self.agent.hyper()
    }

    fn set_hyper(&mut self, name: &str, value: f64) -> std::result::Result<(), String> {
        self.agent.set_hyper(name, value)
    }

    fn save_experience(
        &self,
        prefix: &std::path::Path,
    ) -> std::result::Result<Vec<std::path::PathBuf>, String> {
        let path = replay_path(prefix);
        super::replay_io::save(&path, &self.agent.buffer)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(vec![path])
    }

    fn load_experience(&mut self, prefix: &std::path::Path) -> std::result::Result<(), String> {
        let path = replay_path(prefix);
        let b = &self.agent.buffer;
        self.agent.buffer = super::replay_io::load(&path, b.widths(), b.capacity())?;
        Ok(())
    }

    fn embed(&self, obs: &[f32], n: usize) -> Result<Vec<f32>> {
        act_with(&self.agent.learner.nets, obs, n)
    }

    fn divergence_hint(&self) -> &'static str {
        "lower `td3.learning_rate` or `lambda.lambda0`, or scale the rewards"
    }
}

/// The replay buffer's file for the resume point `prefix` (`RUN/state/exp-K-aJ`).
fn replay_path(prefix: &std::path::Path) -> std::path::PathBuf {
    let mut name = prefix.as_os_str().to_owned();
    name.push(".replay.safetensors");
    name.into()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::nn::rng_for;

    fn td3(seed: u64) -> Td3 {
        td3_with(seed, 1.0)
    }

    fn td3_with(seed: u64, gradient_steps: f64) -> Td3 {
        let dims = Dims {
            obs: 3,
            feats: 2,
            bds: 2,
            space: ActSpace::Continuous {
                low: vec![-1.0; 2],
                high: vec![1.0; 2],
            },
        };
        let cfg = Td3Config {
            hidden: vec![8],
            batch_size: 8,
            buffer_size: 100,
            learning_starts: 10,
            gradient_steps,
            ..Td3Config::default()
        };
        Td3::new(&cfg, dims, true, &mut rng_for(seed, &[])).unwrap()
    }

    /// One vector step of 2 envs through the seam (the second env's
    /// episode is cut by its time limit).
    fn step(t: &mut Td3, k: usize) {
        let x = (k as f32 * 0.3).sin();
        let obs = vec![x, 0.0, 1.0, -x, 0.5, 0.0];
        let actions = Backbone::act(t, &obs, &[0.0; 4], 2, &mut rng_for(0, &[])).unwrap();
        let s = Step {
            envs: 2,
            obs: obs.clone(),
            feats: vec![0.1; 4],
            actions,
            rewards: vec![x as f64, 1.0],
            terminated: vec![false, false],
            truncated: vec![false, k % 4 == 3],
            next_obs: obs,
            next_feats: vec![0.2; 4],
            final_bd: vec![None, (k % 4 == 3).then(|| vec![0.5, 0.25])],
        };
        let sig = crate::train::backbone::DiversitySignal {
            lambda: 0.3,
            grad: vec![1.0, -1.0],
        };
        let round = Round::new(vec![PolicyTerm::BdGradient(&sig)]).unwrap();
        let l = t.observe(&s, &round, &mut rng_for(0, &[])).unwrap();
        assert!(l.as_ref().is_none_or(|l| l.all_finite()), "{l:?}");
    }

    fn values(ts: Vec<(String, Tensor)>) -> Vec<(String, Vec<f32>)> {
        ts.into_iter()
            .map(|(n, t)| (n, t.flatten_all().unwrap().to_vec1::<f32>().unwrap()))
            .collect()
    }

    /// The first update of a run has no actor step yet (policy delay 2):
    /// its losses leave `actor` out rather than report a NaN.
    #[test]
    fn losses_before_the_first_actor_step_are_finite() {
        let mut t = td3_with(3, 0.5);
        // 5 vector steps of 2 envs: learning starts at 10 env steps, with one update.
        for k in 0..5 {
            step(&mut t, k);
        }
        assert_eq!(t.agent.learner.updates, 1);
    }

    /// PBT's copy through the seam (parameters, optimizer state, hyper):
    /// every network and target, both optimizers' moments and counts by
    /// name; the replay buffer stays.
    #[test]
    fn pbt_copies_a_td3_agent_completely_through_the_seam() {
        let (mut top, mut low) = (td3(1), td3(2));
        for k in 0..20 {
            step(&mut top, k);
            step(&mut low, k + 100);
        }
        top.set_hyper("exploration_noise", 0.2).unwrap();
        let own = low.agent.buffer.clone();
        let params: HashMap<_, _> = top.parameters().into_iter().collect();
        low.load(&params, Some(&top.optimizer_state())).unwrap();
        for (n, v) in top.hyper() {
            low.set_hyper(n, v).unwrap();
        }
        assert_eq!(values(low.parameters()), values(top.parameters()));
        let (a, b) = (top.optimizer_state(), low.optimizer_state());
        assert_eq!(a.steps, b.steps);
        assert!(a.steps.iter().any(|(n, t)| n == "critic" && *t > 0));
        assert_eq!(values(a.moments), values(b.moments));
        assert_eq!(low.agent.buffer, own, "the buffer stays with its agent");
        // The copy acts as its source (its own noise and batches stay its own).
        let obs = [0.3, -0.2, 0.9];
        let mut r = rng_for(0, &[]);
        let (x, y) = (
            top.actor().guide_targets(&obs, 1),
            low.actor().guide_targets(&obs, 1),
        );
        assert_eq!(x.unwrap(), y.unwrap());
        let _ = low.snapshot().unwrap().act(&obs, 1, &mut r, true).unwrap();
        let missing: HashMap<_, _> = params
            .into_iter()
            .filter(|(n, _)| n != "q_bd.0.w")
            .collect();
        assert!(low.load(&missing, None).unwrap_err().contains("q_bd.0.w"));
    }
}
