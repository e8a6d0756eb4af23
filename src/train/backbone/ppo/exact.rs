//! PPO's exact push on the policy (`ppo.action_gradient: exact | both`;
//! docs/training.md "The push on the action").
//!
//! The spec gives, per BD `i`, the mean per-step effect `S_{i,c}` of the
//! action (`train::sensitivity`: of choosing action `c`, or per unit of
//! component `c`). With the round's weights `w_i = ∂Div/∂B_i`, choosing `c`
//! at a step moves the diversity objective by `G_c = Σ_i w_i S_{i,c}`
//! directly, whatever the states that follow. The push raises the policy's
//! expected `G` at every sampled state:
//!
//! - discrete: `E_π[G] = Σ_c π_θ(c|s) G_c`;
//! - continuous (Gaussian): `E_π[G·a] = G·μ_θ(s)`.
//!
//! With `ppo.action_effect: step` the effect is each sample's own
//! (`train::sensitivity::step`), so `G` is too: the push sees what the
//! choice changes at that step (a switch from the previous action, an
//! action in this state) instead of the episodes' mean.
//!
//! Its gradient is the expectation of the score-function estimator with the
//! advantage `x = G(a) − E_π[G]`, computed over every action instead of the
//! one sampled, so it has none of V_B's noise, and like DvD's term it acts
//! outside PPO's clipped ratio. With `lambda.normalize_diversity` it is
//! divided by the standard deviation of `x` over the rollout (under the
//! policy that collected it; [`ExactPush::normalize`]), as V_B's
//! diversity advantage is by its own, so λ_j weighs each alike against the
//! quality signal.

use crate::train::backbone::{ActSpace, DiversitySignal};
use crate::train::nn::Result;
use candle_core::{Device, Tensor, D};

/// Where the push reads the action's effect from (`ppo.action_effect`).
#[derive(Debug, Clone, Copy)]
pub enum Effect<'a> {
    /// One `S` for the whole rollout, `L × width` (BD-major): the running
    /// mean over the agent's recent episodes.
    Episode(&'a [f64]),
    /// Each sample's own, `n × L × width` (`train::sensitivity::step`).
    PerSample(&'a [f64]),
}

/// One update's exact push: `G` and the weight of the surrogate.
#[derive(Debug, Clone)]
pub struct ExactPush {
    /// `G`, `width` values a row (the number of actions, discrete, or the
    /// action's dimension, continuous): one row for the rollout, or one
    /// per sample ([`Effect`]).
    g: Vec<f32>,
    width: usize,
    /// One row of `g` per rollout sample (`Effect::PerSample`).
    per_sample: bool,
    lambda: f64,
    /// λ_j, or λ_j / sd after [`ExactPush::normalize`].
    scale: f64,
    /// Per rollout sample, `x = G(a) − E_π[G]`.
    pub x: Vec<f64>,
    /// The standard deviation of `x` over the rollout: what normalizes the
    /// push, and `metrics.jsonl`'s `exact_sd`.
    pub sd: f64,
}

impl ExactPush {
    /// From the action's `effect`, the round's signal and, per rollout
    /// sample, the policy's raw outputs (logits or means, `width` each) and
    /// stored actions (ids, or raw Gaussian samples). `None` when the push
    /// is empty: λ_j 0, an effect of another width, or `G` that no action
    /// choice changes.
    pub fn new(
        space: &ActSpace,
        effect: Effect<'_>,
        signal: &DiversitySignal,
        outputs: &[f32],
        actions: &[f32],
    ) -> Result<Option<ExactPush>> {
        let (l, width) = (signal.grad.len(), space.width());
        if signal.lambda == 0.0 || l == 0 || width == 0 {
            return Ok(None);
        }
        let n = actions.len() / action_width(space, width);
        let (effects, per_sample) = match effect {
            Effect::Episode(s) => (s, false),
            Effect::PerSample(x) => (x, true),
        };
        let rows = if per_sample { n } else { 1 };
        if effects.len() != rows * l * width || outputs.len() != n * width {
            return Ok(None);
        }
        // G_c = Σ_i w_i S_{i,c}, per row.
        let g: Vec<f64> = effects
            .chunks_exact(l * width)
            .flat_map(|s| {
                (0..width).map(move |c| (0..l).map(|i| signal.grad[i] * s[i * width + c]).sum())
            })
            .collect();
        let x = advantages(space, (&g, per_sample), width, outputs, actions, n);
        // The spread that normalizes the push decides whether there is one:
        // an `x` the same at every sample has none to normalize by.
        let sd = population_sd(&x);
        if sd.is_nan() || sd <= 1e-12 {
            return Ok(None);
        }
        Ok(Some(ExactPush {
            g: g.iter().map(|&v| v as f32).collect(),
            width,
            per_sample,
            lambda: signal.lambda,
            scale: signal.lambda,
            x,
            sd,
        }))
    }

    /// Weighs the surrogate `λ_j / sd(x)` (`lambda.normalize_diversity`).
    pub fn normalize(&mut self) {
        self.scale = self.lambda / (self.sd + 1e-8);
    }

    /// `−scale · mean_b E_π[G]` on a mini-batch's raw policy outputs
    /// (`[b, width]`, with gradients) of the rollout samples `rows`: the
    /// term the policy loss adds.
    pub fn loss(&self, space: &ActSpace, out: &Tensor, rows: &[usize]) -> Result<Tensor> {
        let along = match space {
            ActSpace::Discrete(_) => candle_nn::ops::softmax(out, D::Minus1)?,
            ActSpace::Continuous { .. } => out.clone(),
        };
        let w = self.width;
        let expected = match self.per_sample {
            false => along.matmul(&Tensor::from_vec(self.g.clone(), (w, 1), &Device::Cpu)?)?,
            true => {
                let g: Vec<f32> = rows
                    .iter()
                    .flat_map(|&r| self.g[r * w..(r + 1) * w].iter().copied())
                    .collect();
                (along * Tensor::from_vec(g, (rows.len(), w), &Device::Cpu)?)?.sum(1)?
            }
        };
        expected.mean_all()? * (-self.scale)
    }
}

/// The standard deviation of `values` (over all of them, not a sample's).
pub fn population_sd(values: &[f64]) -> f64 {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    (values.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt()
}

/// Stored values per sample: one id (discrete) or the action vector.
fn action_width(space: &ActSpace, width: usize) -> usize {
    match space {
        ActSpace::Discrete(_) => 1,
        ActSpace::Continuous { .. } => width,
    }
}

/// Per sample, `x = G(a) − E_π[G]` for the action it took, `G` the
/// sample's row of `g` (`width` a row; one row for all, or one each when
/// `per_sample`).
fn advantages(
    space: &ActSpace,
    (g, per_sample): (&[f64], bool),
    w: usize,
    outputs: &[f32],
    actions: &[f32],
    n: usize,
) -> Vec<f64> {
    (0..n)
        .map(|t| {
            let out = &outputs[t * w..(t + 1) * w];
            let g = match per_sample {
                true => &g[t * w..(t + 1) * w],
                false => g,
            };
            match space {
                ActSpace::Discrete(_) => {
                    let max = out.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                    let p: Vec<f64> = out.iter().map(|&o| ((o - max) as f64).exp()).collect();
                    let z: f64 = p.iter().sum();
                    let mean: f64 = p.iter().zip(g).map(|(p, g)| p * g).sum::<f64>() / z;
                    g.get(actions[t] as usize).copied().unwrap_or(0.0) - mean
                }
                ActSpace::Continuous { .. } => (0..w)
                    .map(|k| g[k] * (actions[t * w + k] - out[k]) as f64)
                    .sum(),
            }
        })
        .collect()
}

#[cfg(test)]
#[path = "exact_tests.rs"]
mod tests;
