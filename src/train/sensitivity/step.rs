//! The action's effect at each step (`ppo.action_effect: step`;
//! docs/training.md "The push on the action").
//!
//! The episode's `S` ([`super::ActionSensitivity`]) is one mean effect for
//! the whole episode, measured with the action changed at *every* step. It
//! cannot see what depends on the step it is taken at: for
//! `changes(action)` every all-`c` episode has no change at all, so `S`
//! is the same for every `c` and the push has nothing to go on; for a rate
//! of an action in some states it averages the states away.
//!
//! Here each step is measured on its own: before the real step is folded,
//! a scratch encoder takes the episode so far and is fed the same step row
//! with the action changed (to each action `c`, or shifted by `ε` on
//! component `k`). The step's effect on BD `i` is
//!
//! `x_{i,c} = t · (B_i(τ_{0:t} with a_t = c) − B_i(τ_{0:t}))` (÷ `ε` when shifted),
//!
//! `t` the steps so far: for a BD that is a sum over steps divided by
//! `len` (a rate, a mean of a per-step term of the state, the action and the
//! actions before it) this is exactly the change of the sum, i.e. `T` times
//! the change of the final BD, whatever `T` turns out to be. For
//! `changes(action)` it is `1[c ≠ a_{t−1}] − 1[a_t ≠ a_{t−1}]`: the change
//! this step makes with the one before, not yet with the one after (which
//! is not known when the step is taken). Since `T` is unknown mid-episode,
//! the unit is the BD's sum over steps, so the push is only defined
//! normalized by its spread (`lambda.normalize_diversity`, checked).
//!
//! A changed or real prefix whose BD is not defined or not finite gives 0:
//! no information, no push.

use super::{action_field, Change};
use crate::compile::Encoder;
use crate::schema::Schema;
use serde::{Deserialize, Serialize};

/// What the exact push reads as the action's effect (`ppo.action_effect`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionEffect {
    /// The mean effect over the agent's recent episodes, measured with the
    /// action changed at every step (`train::sensitivity`).
    #[default]
    Episode,
    /// Each step's own effect on its episode so far ([`StepEffects`]).
    Step,
}

impl ActionEffect {
    pub fn is_episode(&self) -> bool {
        *self == ActionEffect::Episode
    }
}

/// Measures each step's action effect for one agent's envs: one scratch
/// encoder, overwritten per alternative, so it keeps no state between steps
/// (nothing to save for a resume).
#[derive(Debug, Clone)]
pub struct StepEffects {
    /// The action stream's offset in the step row.
    offset: usize,
    change: Change,
    scratch: Encoder,
    row: Vec<f64>,
    /// Per alternative, the changed prefix's BDs (`width × L`) and whether
    /// they were defined.
    changed: Vec<f64>,
    defined: Vec<bool>,
}

impl StepEffects {
    pub fn new(schema: &Schema, encoder: &Encoder) -> Result<StepEffects, String> {
        let (offset, change) = action_field(schema)?;
        let l = encoder.program().entry_names().len();
        Ok(StepEffects {
            offset,
            change,
            scratch: encoder.clone(),
            row: vec![0.0; encoder.row_width()],
            changed: vec![0.0; change.width() * l],
            defined: vec![false; change.width()],
        })
    }

    /// Entries per BD: the action's width (continuous) or its number of
    /// actions (discrete).
    pub fn width(&self) -> usize {
        self.change.width()
    }

    /// Folds the step `row` into `enc` (the episode's own encoder) and
    /// returns the step's effect `x` (`L × width`, BD-major; the module
    /// docs).
    pub fn fold(&mut self, enc: &mut Encoder, row: &[f64]) -> Vec<f64> {
        let (width, offset) = (self.width(), self.offset);
        let l = self.changed.len() / width.max(1);
        for c in 0..width {
            self.scratch.copy_episode_from(enc);
            self.row.copy_from_slice(row);
            match self.change {
                Change::Shift { eps, .. } => self.row[offset + c] += eps,
                Change::Substitute { .. } => self.row[offset] = c as f64,
            }
            self.scratch.update(&self.row);
            self.defined[c] = match self.scratch.bd_so_far() {
                Ok(b) => {
                    self.changed[c * l..(c + 1) * l].copy_from_slice(b);
                    true
                }
                Err(_) => false,
            };
        }
        enc.update(row);
        let mut x = vec![0.0; l * width];
        let scale = enc.steps() as f64
            / match self.change {
                Change::Shift { eps, .. } => eps,
                Change::Substitute { .. } => 1.0,
            };
        let Ok(base) = enc.bd_so_far() else {
            return x;
        };
        for c in (0..width).filter(|&c| self.defined[c]) {
            for (i, &b0) in base.iter().enumerate() {
                x[i * width + c] = (self.changed[c * l + i] - b0) * scale;
            }
        }
        x
    }
}

/// Over a rollout's per-sample effects (`n × L × width`), per BD and
/// alternative how far any sample's effect departs from the reference: from
/// the first action's (discrete), or from 0 (continuous). An `S`-shaped
/// summary (`L × width`) for [`super::ActionGradient::estimator_weights`],
/// which then calls a BD direct exactly when some step's choice moves it.
pub fn spread(effects: &[f64], l: usize, width: usize, discrete: bool) -> Vec<f64> {
    let mut s = vec![0.0f64; l * width];
    if l * width == 0 {
        return s;
    }
    for x in effects.chunks_exact(l * width) {
        for i in 0..l {
            let row = &x[i * width..(i + 1) * width];
            let reference = if discrete { row[0] } else { 0.0 };
            for (c, &v) in row.iter().enumerate() {
                s[i * width + c] = s[i * width + c].max((v - reference).abs());
            }
        }
    }
    s
}

#[cfg(test)]
#[path = "step_tests.rs"]
mod tests;
