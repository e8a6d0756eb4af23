//! PBT's exploit and explore (`method: pbt`, appendix C.4), on any backbone:
//! every `pbt.interval` agent steps (once every agent has finished an
//! episode) the bottom fraction by running return copies a top agent's
//! parameters, optimizer state and hyperparameters, through tensors and
//! scalars by name, across ranks when the two agents live on different
//! ones (`Ranks::copy_agent`), then perturbs the hyperparameters.

use super::{After, PopulationMethod, Saved};
use crate::seeded::{rng_for, stream};
use crate::train::backbone::Backbone;
use crate::train::config::PbtConfig;
use crate::train::population::monitor::Monitor;
use crate::train::population::ranks::Ranks;
use crate::train::TrainError;
use candle_core::Tensor;
use rand::Rng;
use std::collections::HashMap;

/// The resume point's key for the next exploitation step.
const NEXT_EXPLOIT: &str = "next_exploit";

pub struct Pbt {
    settings: PbtConfig,
    seed: u64,
    /// The interval in agent env steps ([`PbtConfig::interval_for`]).
    interval: u64,
    /// Agent steps at which the next exploitation is due.
    next_exploit: u64,
    /// This round's (replaced, source) pairs.
    exploits: Vec<(usize, usize)>,
}

impl Pbt {
    pub fn new(settings: PbtConfig, seed: u64, total_steps: u64) -> Pbt {
        let interval = settings.interval_for(total_steps);
        Pbt {
            next_exploit: interval,
            interval,
            settings,
            seed,
            exploits: Vec::new(),
        }
    }
}

impl PopulationMethod for Pbt {
    fn end_round(&mut self, round: &mut After) -> Result<(), TrainError> {
        self.exploits.clear();
        if round.steps < self.next_exploit || !round.monitor.ready() {
            return Ok(());
        }
        while self.next_exploit <= round.steps {
            self.next_exploit += self.interval;
        }
        self.exploits = exploit(
            round.agents,
            round.ranks,
            round.monitor,
            &self.settings,
            rng_for(self.seed, &[stream::PBT_EXPLOIT, round.iteration]),
        )
        .map_err(TrainError::Internal)?;
        Ok(())
    }

    fn report(&self, line: &mut serde_json::Map<String, serde_json::Value>) {
        line.insert("exploit".into(), serde_json::json!(self.exploits));
    }

    fn save(&self) -> Result<Saved, TrainError> {
        let mut scalars = serde_json::Map::new();
        scalars.insert(NEXT_EXPLOIT.into(), self.next_exploit.into());
        Ok(Saved {
            scalars,
            tensors: Vec::new(),
        })
    }

    fn restore(
        &mut self,
        scalars: &serde_json::Map<String, serde_json::Value>,
        _tensors: &HashMap<String, Tensor>,
    ) -> Result<(), String> {
        if let Some(v) = scalars.get(NEXT_EXPLOIT) {
            self.next_exploit = v
                .as_u64()
                .ok_or_else(|| format!("`method.{NEXT_EXPLOIT}` is {v}, expected a step count"))?;
        }
        Ok(())
    }
}

/// Truncation selection: the bottom fraction (by the monitor's running
/// return) copies a random top-fraction agent's parameters, optimizer state
/// and hyperparameters, then multiplies each hyperparameter PBT perturbs
/// (`Backbone::hyper`) by a factor drawn from `pbt.perturb`. Every rank makes
/// the same draws; `local` are this rank's agents. Returns the (replaced,
/// source) pairs.
fn exploit(
    local: &mut [Box<dyn Backbone>],
    ranks: &Ranks,
    monitor: &mut Monitor,
    settings: &PbtConfig,
    mut rng: rand::rngs::ChaCha8Rng,
) -> Result<Vec<(usize, usize)>, String> {
    let n = ranks.n();
    let r = monitor.returns();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| r[b].total_cmp(&r[a]).then(a.cmp(&b)));
    let k = ((n as f64 * settings.truncation.0).ceil() as usize).clamp(1, n / 2);
    let factors = &settings.perturb;
    // Every agent has the same backbone, so the same hyperparameter names.
    let names: Vec<&'static str> = local
        .first()
        .map(|a| a.hyper().into_iter().map(|(k, _)| k).collect())
        .unwrap_or_default();
    let mut pairs = Vec::new();
    for &bottom in &order[n - k..] {
        let top = order[(rng.next_u64() % k as u64) as usize];
        let perturb: Vec<(&'static str, f64)> = names
            .iter()
            .map(|&name| {
                let f = factors[(rng.next_u64() % factors.len() as u64) as usize].0;
                (name, f)
            })
            .collect();
        ranks.copy_agent(local, top, bottom, &perturb)?;
        monitor.windows[bottom] = monitor.windows[top].clone();
        pairs.push((bottom, top));
    }
    Ok(pairs)
}
