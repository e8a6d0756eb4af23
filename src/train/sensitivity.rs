//! The BDs' exact sensitivity to the action (`td3.action_gradient`,
//! `ppo.action_gradient`; docs/training.md "The push on the action").
//!
//! A BD is a function of whole streams. Its **direct** dependence on the
//! action — the part that flows through the `action` stream, the other
//! streams held as they were — is known exactly from the compiled spec, no
//! estimator needed: for `mean(action[j])` it is `1/T` on component j at
//! every step, for `count(action has FIRE) / len` it is `1/T` for every
//! FIRE action. What flows through the states the action leads to is left
//! to the learned estimator (Q_B, V_B).
//!
//! It is measured per episode from the spec itself: beside the episode's
//! encoder, one encoder per action component (continuous) or per action
//! (discrete) is fed the same steps with the action changed at *every*
//! step. At the end, `S` is the episode's mean per-step effect:
//!
//! - continuous, shifted by `ε` on component `k`:
//!   `S_{i,k} = (B_i(a + ε·e_k) − B_i(a)) / (ε·T)`, the mean of
//!   `∂B_i/∂a_{t,k}` (exact, up to rounding, for a BD linear in the action
//!   stream, such as a mean torque; the episode's average derivative for
//!   any other);
//! - discrete, every action replaced by `c`:
//!   `S_{i,c} = (B_i(c, c, …) − B_i(a)) / T`, which for a BD that is a mean
//!   over steps of `f(s_t, a_t)` (a rate of actions, also per state) is
//!   exactly the mean over steps of what choosing `c` at that one step
//!   would change; for a BD of consecutive actions (`changes(action)`) it
//!   is the all-`c` episode's, an approximation.
//!
//! A changed episode the spec cannot finish (non-finite) gives 0: no
//! information, no push.

use crate::compile::{Encoder, EncoderState};
use crate::env::{StateReader, StateWriter};
use crate::schema::{Schema, StreamType};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub mod step;
pub use step::{ActionEffect, StepEffects};

/// The source of the diversity term's gradient on the action
/// (`td3.action_gradient`, `ppo.action_gradient`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionGradient {
    /// The learned estimator: Q_B's `∂/∂a Σ_i w_i Q_{B,i}(s, a)` (TD3,
    /// eq. 8) or V_B's diversity advantage (PPO, eq. 6).
    #[default]
    Learned,
    /// `Σ_i w_i S_i`: the BDs' exact direct dependence on the action,
    /// measured from the spec on the agent's recent episodes
    /// (`train::sensitivity`); TD3's Q_B is not trained, PPO's V_B is
    /// (for its diagnostics) but does not push.
    Exact,
    /// The sum of the two: the exact direct part plus the estimator's (which
    /// also carries the action's effect through the states it leads to).
    Both,
    /// Per BD: the exact push for the BDs the action moves directly (the
    /// spec's `S` shows it), the estimator for the others (state BDs, or a
    /// BD of consecutive actions whose `S` no single choice changes).
    Split,
}

impl ActionGradient {
    pub fn is_learned(&self) -> bool {
        *self == ActionGradient::Learned
    }

    /// The learned estimator's gradient enters the push.
    pub fn uses_estimator(self) -> bool {
        self != ActionGradient::Exact
    }

    /// The exact sensitivity enters the push.
    pub fn uses_exact(self) -> bool {
        self != ActionGradient::Learned
    }

    /// The weights `grad` (`∂Div/∂B_i`) the learned estimator pushes with:
    /// all of them, or under `split` those of the BDs the action does not
    /// move directly by `s` (`L × width`, [`ActionSensitivity::finish`]'s
    /// layout; empty before the first episode, when every BD keeps its
    /// weight). A discrete action moves BD `i` directly when its `S_{i,c}`
    /// differ between actions, a continuous one when some `S_{i,k}` is not 0.
    pub fn estimator_weights(self, grad: &[f64], s: &[f64], discrete: bool) -> Vec<f64> {
        let l = grad.len();
        if self != ActionGradient::Split || l == 0 || s.is_empty() || !s.len().is_multiple_of(l) {
            return grad.to_vec();
        }
        let width = s.len() / l;
        let direct = |row: &[f64]| match discrete {
            true => row.iter().any(|&x| x != row[0]),
            false => row.iter().any(|&x| x != 0.0),
        };
        grad.iter()
            .enumerate()
            .map(|(i, &w)| match direct(&s[i * width..(i + 1) * width]) {
                true => 0.0,
                false => w,
            })
            .collect()
    }
}

/// The step size of a continuous action's shift in units of the action's half range (or of
/// 1 for an unbounded action): small enough that a nonlinear BD is nearly
/// linear over it, large enough that the difference is far above f64's
/// rounding of a mean of ~10³ steps.
const RELATIVE_EPS: f64 = 1e-4;

/// How the changed encoders change the action at every step.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Change {
    /// Continuous: component `c` of `width` shifted by `eps`.
    Shift { width: usize, eps: f64 },
    /// Discrete: the action replaced by each of `actions` ids.
    Substitute { actions: usize },
}

impl Change {
    /// Encoders per env: one per action component or per action.
    fn width(self) -> usize {
        match self {
            Change::Shift { width, .. } => width,
            Change::Substitute { actions } => actions,
        }
    }
}

/// Per env, the changed encoders of one agent's envs.
#[derive(Debug, Clone)]
pub struct ActionSensitivity {
    /// The action stream's offset in the step row.
    offset: usize,
    change: Change,
    /// `envs × width` encoders, env-major.
    changed: Vec<Encoder>,
    row: Vec<f64>,
}

/// Where the schema's `action` stream lies in a step row and how its
/// encoders change it; why not where the env has no such stream.
fn action_field(schema: &Schema) -> Result<(usize, Change), String> {
    let mut offset = 0;
    for s in &schema.streams {
        if s.name == "action" {
            let eps = |b: &Option<crate::schema::Bounds>| {
                RELATIVE_EPS * b.as_ref().map_or(1.0, |b| ((b.hi - b.lo) / 2.0).max(1e-12))
            };
            let change = match &s.ty {
                StreamType::Vector { len, bounds } => Change::Shift {
                    width: *len,
                    eps: eps(bounds),
                },
                StreamType::Number(bounds) => Change::Shift {
                    width: 1,
                    eps: eps(bounds),
                },
                StreamType::Discrete(d) => Change::Substitute {
                    actions: d.names.len(),
                },
                other => {
                    return Err(format!(
                        "env `{}`'s action is {}, not a number, a vector or a discrete \
                         choice: the BDs have no sensitivity to it",
                        schema.name,
                        other.describe()
                    ))
                }
            };
            return Ok((offset, change));
        }
        offset += s.ty.width();
    }
    Err(format!("env `{}` has no `action` stream", schema.name))
}

impl ActionSensitivity {
    /// For `envs` envs of `schema`, each changed encoder a fresh copy of `encoder`.
    pub fn new(schema: &Schema, encoder: &Encoder, envs: usize) -> Result<Self, String> {
        let (offset, change) = action_field(schema)?;
        let mut fresh = encoder.clone();
        fresh.reset();
        Ok(ActionSensitivity {
            offset,
            change,
            changed: vec![fresh; envs * change.width()],
            row: vec![0.0; encoder.row_width()],
        })
    }

    /// Entries per BD in `S`: the action's width (continuous) or its number
    /// of actions (discrete).
    pub fn width(&self) -> usize {
        self.change.width()
    }

    fn encoders(&mut self, k: usize) -> &mut [Encoder] {
        let w = self.width();
        &mut self.changed[k * w..(k + 1) * w]
    }

    /// Folds env `k`'s step `row` into its changed encoders.
    pub fn update(&mut self, k: usize, row: &[f64]) {
        self.row.copy_from_slice(row);
        let (offset, change) = (self.offset, self.change);
        let mut changed_row = std::mem::take(&mut self.row);
        for (c, enc) in self.encoders(k).iter_mut().enumerate() {
            match change {
                Change::Shift { eps, .. } => {
                    changed_row[offset + c] += eps;
                    enc.update(&changed_row);
                    changed_row[offset + c] -= eps;
                }
                Change::Substitute { .. } => {
                    changed_row[offset] = c as f64;
                    enc.update(&changed_row);
                }
            }
        }
        self.row = changed_row;
    }

    /// Env `k`'s episode ended with BDs `bd` after `steps` steps: its
    /// `S` (`L × width`, BD-major), and the changed encoders reset.
    pub fn finish(&mut self, k: usize, bd: &[f64], steps: usize) -> Vec<f64> {
        let per_unit = match self.change {
            Change::Shift { eps, .. } => eps,
            Change::Substitute { .. } => 1.0,
        };
        let scale = 1.0 / (per_unit * steps.max(1) as f64);
        let width = self.width();
        let mut s = vec![0.0; bd.len() * width];
        for (c, enc) in self.encoders(k).iter_mut().enumerate() {
            if let Ok(changed) = enc.bd_so_far() {
                for (i, (&b1, &b0)) in changed.iter().zip(bd).enumerate() {
                    s[i * width + c] = (b1 - b0) * scale;
                }
            }
            enc.reset();
        }
        s
    }

    /// Env `k`'s changed encoders' states, for an exact resume.
    pub fn save(&self, k: usize, w: &mut StateWriter) {
        let width = self.width();
        for enc in &self.changed[k * width..(k + 1) * width] {
            let s = enc.save_state();
            w.usize(s.steps).f64s(&s.acc).f64s(&s.arena);
        }
    }

    /// Puts back [`ActionSensitivity::save`] of env `k` into `self`.
    pub fn load(&mut self, k: usize, r: &mut StateReader) -> Result<(), crate::env::EnvError> {
        let width = self.width();
        for c in 0..width {
            let s = EncoderState {
                steps: r.usize()?,
                acc: r.f64s()?,
                arena: r.f64s()?,
            };
            self.changed[k * width + c]
                .load_state(&s)
                .map_err(|e| r.invalid(format!("for env {k}'s changed encoder {c} {e}")))?;
        }
        Ok(())
    }
}

/// Episodes in a backbone's [`RunningSensitivity`]: the monitor's default
/// window, so `S` follows the policy as B̂ does.
pub const WINDOW: usize = 20;

/// An agent's running mean of its episodes' `S` over (about) its last
/// `window` episodes: the plain mean of the first `window`, then an
/// exponential average with weight `1/window`, so it follows the policy as
/// the monitor's B̂ does without keeping the episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningSensitivity {
    pub mean: Vec<f64>,
    pub episodes: u64,
    window: u64,
}

impl RunningSensitivity {
    pub fn new(window: usize) -> RunningSensitivity {
        RunningSensitivity {
            mean: Vec::new(),
            episodes: 0,
            window: window.max(1) as u64,
        }
    }

    pub fn push(&mut self, s: &[f64]) {
        if self.mean.len() != s.len() {
            self.mean = vec![0.0; s.len()];
            self.episodes = 0;
        }
        self.episodes += 1;
        let w = 1.0 / self.episodes.min(self.window) as f64;
        for (m, x) in self.mean.iter_mut().zip(s) {
            *m += w * (x - *m);
        }
    }

    /// `Σ_i grad_i · S_i`: the exact direct push on the action (one entry per
    /// component), `None` before the first episode.
    pub fn push_on_action(&self, grad: &[f64]) -> Option<Vec<f64>> {
        if self.episodes == 0 || grad.is_empty() || !self.mean.len().is_multiple_of(grad.len()) {
            return None;
        }
        let width = self.mean.len() / grad.len();
        let mut p = vec![0.0; width];
        for (i, g) in grad.iter().enumerate() {
            for (c, pc) in p.iter_mut().enumerate() {
                *pc += g * self.mean[i * width + c];
            }
        }
        Some(p)
    }
}

/// The counters that keep a [`RunningSensitivity`] in a backbone's
/// optimizer state: its episode count, and `sensitivity.I` per entry.
const EPISODES_COUNTER: &str = "sensitivity.episodes";
const ENTRY_COUNTER: &str = "sensitivity.";

impl RunningSensitivity {
    /// Into `counters` (nothing before the first episode, so a run that
    /// never measured keeps the state it had without the push).
    pub fn save_counters(&self, counters: &mut BTreeMap<String, f64>) {
        if self.episodes == 0 {
            return;
        }
        counters.insert(EPISODES_COUNTER.into(), self.episodes as f64);
        for (i, &x) in self.mean.iter().enumerate() {
            counters.insert(format!("{ENTRY_COUNTER}{i}"), x);
        }
    }

    /// From [`RunningSensitivity::save_counters`]' `counters`; empty
    /// where they hold none.
    pub fn from_counters(window: usize, counters: &BTreeMap<String, f64>) -> RunningSensitivity {
        let mut r = RunningSensitivity::new(window);
        if let Some(&n) = counters.get(EPISODES_COUNTER) {
            r.episodes = n as u64;
            r.mean = (0..)
                .map_while(|i| counters.get(&format!("{ENTRY_COUNTER}{i}")).copied())
                .collect();
        }
        r
    }
}

#[cfg(test)]
mod tests;
