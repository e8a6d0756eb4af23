//! QD-PG (`method: qd-pg`; Pierrot et al. 2022, "Diversity Policy Gradient
//! for Sample Efficient Quality-Diversity Optimization"): MAP-Elites whose
//! variation operators are TD3 policy gradients. docs/training.md
//! ("QD-PG") has its hyperparameters, the paper's and this machine's.
//!
//! The N agents are the generation's offspring; they do not learn
//! ([`PopulationMethod::learns`]): they play their round with their
//! actors, and every vector step goes to the method
//! ([`PopulationMethod::takes_steps`]). Each generation is one round and
//! one archive point:
//!
//! 1. the round's transitions of every offspring enter the ONE replay
//!    buffer, their states' descriptors (the action of the state, the
//!    paper's MuJoCo choice, appendix C.1 of the QSD-PBT paper) the
//!    archive of state descriptors ([`learner::Learner::observe`]);
//! 2. the two shared critics train `critic_steps` TD3 steps on it, the
//!    quality critic on the env's reward, the diversity critic on each
//!    state's novelty against the state descriptors
//!    ([`learner::Learner::train`]);
//! 3. N parents are drawn uniformly from the archive's elites (the
//!    workers' own initial policies before any elite exists);
//! 4. the first ⌈N/2⌉ offspring are their parents moved `pg_steps` Adam
//!    steps along the quality critic, the others along the diversity
//!    critic ([`learner::Learner::vary`]), and load into the agents;
//! 5. the archive point's exact evaluation of each offspring (quality,
//!    BD) inserts it into the MAP-Elites archive (`qd:`) when its cell is
//!    empty or it beats the incumbent; the cell keeps its actor.
//!
//! Across MPI ranks each rank plays, varies and evaluates its own block of
//! offspring, and every rank holds the whole learner: the round's steps of
//! every offspring are all-gathered (agent order, bit-exact) before step 1,
//! so every rank's replay buffer, descriptors and critics are one
//! process's; after step 4 every offspring's actor is shared, so every
//! rank's archive keeps the same actors and draws the same parents.

pub mod descriptors;
pub mod learner;

use super::qd_archive::{Archive, Elite};
use super::{After, PopulationMethod, Saved};
use crate::seeded::{rng_for, stream};
use crate::train::backbone::{Backbone, Dims, Losses};
use crate::train::config::QdPgConfig;
use crate::train::TrainError;
use candle_core::Tensor;
use learner::{Along, Learner, Params};
use rand::RngExt;
use std::collections::HashMap;

/// The resume point's tensor names: the elite of cell `c`'s actor
/// parameter `name` is `qd_pg.e{c}.{name}`; the learner's are under
/// `qd_pg.learner.`.
const ELITE_PREFIX: &str = "qd_pg.e";
const LEARNER_PREFIX: &str = "qd_pg.learner.";
/// An actor's parameters' prefix in a TD3 agent.
const ACTOR: &str = "actor.";

pub struct QdPg {
    s: QdPgConfig,
    seed: u64,
    learner: Learner,
    qd: Archive,
    /// Per cell, the actor of its elite.
    policies: Vec<Option<Params>>,
    /// The actors the agents play now (what the next archive point scores).
    offspring: Vec<Params>,
    generation: u64,
    /// The step of the last round, which the archive point evaluates.
    step: u64,
    /// The generation's last critic step's losses (for the metrics line).
    losses: Losses,
}

fn internal(e: impl std::fmt::Display) -> TrainError {
    TrainError::Internal(format!("qd-pg: {e}"))
}

/// Agent `agent`'s actor.
fn actor_of(agent: &dyn Backbone) -> Params {
    agent
        .parameters()
        .into_iter()
        .filter(|(k, _)| k.starts_with(ACTOR))
        .collect()
}

/// Loads `actor` into `agent`, its other networks as they are.
fn load_actor(agent: &mut dyn Backbone, actor: &Params) -> Result<(), TrainError> {
    let mut all: HashMap<String, Tensor> = agent.parameters().into_iter().collect();
    all.extend(actor.iter().map(|(k, t)| (k.clone(), t.clone())));
    agent.load(&all, None).map_err(internal)
}

/// The critic offspring `j` of `n` is moved along: the first ⌈n/2⌉ along
/// quality, the rest along diversity.
pub fn along(j: usize, n: usize) -> Along {
    match j < n - n / 2 {
        true => Along::Quality,
        false => Along::Diversity,
    }
}

impl QdPg {
    pub fn new(
        s: QdPgConfig,
        td3: &crate::train::backbone::td3::Td3Config,
        dims: &Dims,
        seed: u64,
        qd: Archive,
    ) -> Result<QdPg, String> {
        let learner = Learner::new(td3, &s, dims, seed).map_err(|e| e.to_string())?;
        Ok(QdPg {
            policies: vec![None; qd.elites.len()],
            s,
            seed,
            learner,
            qd,
            offspring: Vec::new(),
            generation: 0,
            step: 0,
            losses: Losses::default(),
        })
    }

    /// The cells whose elite's actor is kept, in cell order.
    fn filled(&self) -> Vec<usize> {
        (0..self.policies.len())
            .filter(|&c| self.policies[c].is_some())
            .collect()
    }

    /// The parents of this rank's offspring (`agents`, offspring `first`,
    /// … of `n`): uniform draws (with replacement) from the elites, all N
    /// drawn on every rank, or each agent's own actor while there is none.
    fn parents(&self, agents: &[Box<dyn Backbone>], first: usize, n: usize) -> Vec<Params> {
        let cells = self.filled();
        if cells.is_empty() {
            return agents.iter().map(|a| actor_of(a.as_ref())).collect();
        }
        let mut rng = rng_for(self.seed, &[stream::QD_PG_SELECT, self.generation]);
        let drawn: Vec<usize> = (0..n)
            .map(|_| cells[rng.random_range(0..cells.len())])
            .collect();
        drawn[first..first + agents.len()]
            .iter()
            .map(|&c| self.policies[c].clone().unwrap_or_default())
            .collect()
    }

    /// Steps 1–4 of the module docs for the round the agents just played.
    fn generation_step(&mut self, round: &mut After) -> Result<(), TrainError> {
        let played = round
            .ranks
            .all_gather_steps(std::mem::take(&mut round.played))?;
        for steps in &played {
            for step in steps {
                self.learner.observe(step).map_err(internal)?;
            }
        }
        self.losses = self.learner.train(self.s.critic_steps).map_err(internal)?;
        let (first, n) = (round.ranks.mine.start, round.ranks.n());
        let parents = self.parents(round.agents, first, n);
        let children: Vec<Params> = parents
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let j = first + i;
                let mut rng = rng_for(self.seed, &[stream::QD_PG_VARY, self.generation, j as u64]);
                let (steps, lr) = (self.s.pg_steps, self.s.policy_learning_rate);
                self.learner.vary(p, along(j, n), steps, lr, &mut rng)
            })
            .collect::<Result<_, _>>()
            .map_err(internal)?;
        for (agent, child) in round.agents.iter_mut().zip(&children) {
            load_actor(agent.as_mut(), child)?;
        }
        // Every offspring's actor on every rank, for the archive to keep.
        let all: Vec<usize> = (0..n).collect();
        let named = |c: &Params| c.iter().map(|(k, t)| (k.clone(), t.clone())).collect();
        self.offspring = round
            .ranks
            .share_tensors(&all, |j| Ok(named(&children[j - first])))?
            .into_iter()
            .map(|actor| actor.into_iter().collect())
            .collect();
        self.generation += 1;
        Ok(())
    }
}

impl PopulationMethod for QdPg {
    fn learns(&self) -> bool {
        false
    }

    fn takes_steps(&self) -> bool {
        true
    }

    fn end_round(&mut self, round: &mut After) -> Result<(), TrainError> {
        self.step = round.steps;
        self.generation_step(round)
    }

    fn archived(&mut self, evals: &[(f64, Vec<f64>)]) {
        for (j, (quality, bd)) in evals.iter().enumerate() {
            let cell = self.qd.cells.index(bd);
            let entered = self.qd.insert(Elite {
                quality: *quality,
                bd: bd.clone(),
                agent: j as u64,
                step: self.step,
            });
            if let (true, Some(actor)) = (entered, self.offspring.get(j)) {
                self.policies[cell] = Some(actor.clone());
            }
        }
    }

    fn report(&self, line: &mut serde_json::Map<String, serde_json::Value>) {
        line.insert("qd".into(), serde_json::json!(self.qd.metrics()));
        let losses: serde_json::Map<String, serde_json::Value> = self
            .losses
            .0
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
            .collect();
        line.insert(
            "qd_pg".into(),
            serde_json::json!({"generation": self.generation, "losses": losses,
                               "replay": self.learner.buffer.len(),
                               "descriptors": self.learner.descriptors.len(),
                               "critic_steps": self.learner.steps}),
        );
    }

    fn progress(&self) -> String {
        let m = self.qd.metrics();
        format!(
            "gen {} QD {:.1} cov {:.0}%",
            self.generation,
            m.qd_score,
            100.0 * m.coverage
        )
    }

    fn save(&self) -> Result<Saved, TrainError> {
        let (mut tensors, learner) = self.learner.save(LEARNER_PREFIX).map_err(internal)?;
        for c in self.filled() {
            for (k, t) in self.policies[c].iter().flatten() {
                tensors.push((format!("{ELITE_PREFIX}{c}.{k}"), t.clone()));
            }
        }
        let scalars = serde_json::json!({
            "generation": self.generation, "step": self.step, "qd": self.qd.to_json(),
            "policies": self.filled(), "learner": learner,
        });
        Saved::new(scalars, tensors)
    }

    fn restore(
        &mut self,
        scalars: &serde_json::Map<String, serde_json::Value>,
        tensors: &HashMap<String, Tensor>,
    ) -> Result<(), String> {
        #[derive(serde::Deserialize)]
        struct State {
            generation: u64,
            step: u64,
            qd: serde_json::Value,
            policies: Vec<usize>,
            learner: serde_json::Value,
        }
        let st: State = super::read_scalars(scalars, "qd-pg")?;
        self.qd.restore(&st.qd)?;
        self.learner.restore(LEARNER_PREFIX, tensors, &st.learner)?;
        self.policies = vec![None; self.qd.elites.len()];
        for c in st.policies {
            let prefix = format!("{ELITE_PREFIX}{c}.");
            let actor: Params = super::tensors_under(tensors, &prefix).into_iter().collect();
            match (actor.is_empty(), self.policies.get_mut(c)) {
                (false, Some(slot)) => *slot = Some(actor),
                _ => return Err(format!("cell {c}'s actor ({prefix}*) is missing")),
            }
        }
        // The losses are the next round's to report: not kept.
        (self.generation, self.step) = (st.generation, st.step);
        Ok(())
    }
}

#[cfg(test)]
mod tests;
