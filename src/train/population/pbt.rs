//! PBT's exploit and explore (`method: pbt`, appendix C.4), on any backbone:
//! agents are copied through their tensors and scalars by name.

use super::monitor::Monitor;
use crate::seeded::rng_for;
use crate::train::backbone::Backbone;
use crate::train::config::TrainConfig;
use rand::Rng;
use std::collections::HashMap;

/// Truncation selection: the bottom fraction (by the monitor's running
/// return) copies a random top-fraction agent's parameters, optimizer state
/// and hyperparameters, then multiplies each hyperparameter PBT perturbs
/// (`Backbone::hyper`) by a factor drawn from `pbt.perturb`. Returns the
/// (replaced, source) pairs.
pub fn exploit(
    agents: &mut [Box<dyn Backbone>],
    monitor: &mut Monitor,
    cfg: &TrainConfig,
    iteration: u64,
) -> Result<Vec<(usize, usize)>, String> {
    let n = agents.len();
    let r = monitor.returns();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| r[b].total_cmp(&r[a]).then(a.cmp(&b)));
    let k = ((n as f64 * cfg.pbt.truncation.0).ceil() as usize).clamp(1, n / 2);
    let mut rng = rng_for(cfg.seed, &[4, iteration]);
    let factors = &cfg.pbt.perturb;
    let mut pairs = Vec::new();
    for &bottom in &order[n - k..] {
        let top = order[(rng.next_u64() % k as u64) as usize];
        let params: HashMap<_, _> = agents[top].parameters().into_iter().collect();
        let opt = agents[top].optimizer_state();
        let hyper = agents[top].hyper();
        let b = &mut agents[bottom];
        b.load(&params, Some(&opt))
            .map_err(|e| format!("PBT: agent {bottom} from agent {top}: {e}"))?;
        for (name, value) in hyper {
            let f = factors[(rng.next_u64() % factors.len() as u64) as usize].0;
            b.set_hyper(name, value * f)?;
        }
        monitor.windows[bottom] = monitor.windows[top].clone();
        pairs.push((bottom, top));
    }
    Ok(pairs)
}
