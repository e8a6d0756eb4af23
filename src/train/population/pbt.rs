//! PBT's exploit and explore (`method: pbt`, appendix C.4), on any backbone:
//! agents are copied through their tensors and scalars by name, across ranks
//! when the two agents live on different ones (`Ranks::copy_agent`).

use super::monitor::Monitor;
use super::ranks::Ranks;
use crate::seeded::rng_for;
use crate::train::backbone::Backbone;
use crate::train::config::TrainConfig;
use rand::Rng;

/// Truncation selection: the bottom fraction (by the monitor's running
/// return) copies a random top-fraction agent's parameters, optimizer state
/// and hyperparameters, then multiplies each hyperparameter PBT perturbs
/// (`Backbone::hyper`) by a factor drawn from `pbt.perturb`. Every rank makes
/// the same draws; `local` are this rank's agents. Returns the (replaced,
/// source) pairs.
pub fn exploit(
    local: &mut [Box<dyn Backbone>],
    ranks: &Ranks,
    monitor: &mut Monitor,
    cfg: &TrainConfig,
    iteration: u64,
) -> Result<Vec<(usize, usize)>, String> {
    let n = ranks.n();
    let r = monitor.returns();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| r[b].total_cmp(&r[a]).then(a.cmp(&b)));
    let k = ((n as f64 * cfg.pbt.truncation.0).ceil() as usize).clamp(1, n / 2);
    let mut rng = rng_for(cfg.seed, &[4, iteration]);
    let factors = &cfg.pbt.perturb;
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
