//! The BDs' exact sensitivity to the action (`bd_estimator.action_gradient`,
//! docs/training.md "The push on the action").
//!
//! A BD is a function of whole streams. Its **direct** dependence on the
//! action — the part that flows through the `action` stream, the other
//! streams held as they were — is known exactly from the compiled spec, no
//! estimator needed: for `mean(action[j])` it is `1/T` on component j at
//! every step, for `count(...)` of a threshold it is 0 almost everywhere.
//! What flows through the states the action leads to is left to Q_B.
//!
//! It is measured per episode by finite differences of the spec itself:
//! beside the episode's encoder, one encoder per action component `k` is
//! fed the same steps with `action[k] + ε` at *every* step. At the end,
//!
//! `S_{i,k} = (B_i(a + ε·e_k) − B_i(a)) / (ε·T)`,
//!
//! the mean over the episode's steps of `∂B_i/∂a_{t,k}` (exact, up to
//! rounding, for a BD linear in the action stream, such as a mean torque;
//! the episode's average derivative for any other). A shifted value the
//! spec cannot finish (non-finite) gives 0: no information, no push.

use crate::compile::{Encoder, EncoderState};
use crate::env::{StateReader, StateWriter};
use crate::schema::{Schema, StreamType};

/// The step size of the shift in units of the action's half range (or of
/// 1 for an unbounded action): small enough that a nonlinear BD is nearly
/// linear over it, large enough that the difference is far above f64's
/// rounding of a mean of ~10³ steps.
const RELATIVE_EPS: f64 = 1e-4;

/// Per env, the shifted encoders of one agent's envs.
#[derive(Debug, Clone)]
pub struct ActionSensitivity {
    /// The action stream's offset and width in the step row.
    offset: usize,
    width: usize,
    eps: f64,
    /// `envs × width` encoders, env-major.
    shifted: Vec<Encoder>,
    row: Vec<f64>,
}

/// Where the schema's continuous `action` stream lies in a step row, and
/// its bounds' half range; why not where it has none.
pub fn action_field(schema: &Schema) -> Result<(usize, usize, f64), String> {
    let mut offset = 0;
    for s in &schema.streams {
        if s.name == "action" {
            let half = |b: &Option<crate::schema::Bounds>| {
                b.as_ref().map_or(1.0, |b| ((b.hi - b.lo) / 2.0).max(1e-12))
            };
            return match &s.ty {
                StreamType::Vector { len, bounds } => Ok((offset, *len, half(bounds))),
                StreamType::Number(bounds) => Ok((offset, 1, half(bounds))),
                other => Err(format!(
                    "env `{}`'s action is {}, not a number or a vector: the BDs have no \
                     derivative in it",
                    schema.name,
                    other.describe()
                )),
            };
        }
        offset += s.ty.width();
    }
    Err(format!("env `{}` has no `action` stream", schema.name))
}

impl ActionSensitivity {
    /// For `envs` envs of `schema`, each shifted encoder a fresh copy of `encoder`.
    pub fn new(schema: &Schema, encoder: &Encoder, envs: usize) -> Result<Self, String> {
        let (offset, width, half) = action_field(schema)?;
        let mut fresh = encoder.clone();
        fresh.reset();
        Ok(ActionSensitivity {
            offset,
            width,
            eps: RELATIVE_EPS * half,
            shifted: vec![fresh; envs * width],
            row: vec![0.0; encoder.row_width()],
        })
    }

    /// The action's width (`S` has `L × width` entries).
    pub fn width(&self) -> usize {
        self.width
    }

    fn encoders(&mut self, k: usize) -> &mut [Encoder] {
        &mut self.shifted[k * self.width..(k + 1) * self.width]
    }

    /// Folds env `k`'s step `row` into its shifted encoders.
    pub fn update(&mut self, k: usize, row: &[f64]) {
        self.row.copy_from_slice(row);
        let (offset, eps) = (self.offset, self.eps);
        let mut shifted_row = std::mem::take(&mut self.row);
        for (c, enc) in self.encoders(k).iter_mut().enumerate() {
            shifted_row[offset + c] += eps;
            enc.update(&shifted_row);
            shifted_row[offset + c] -= eps;
        }
        self.row = shifted_row;
    }

    /// Env `k`'s episode ended with BDs `bd` after `steps` steps: its
    /// `S` (`L × width`, BD-major), and the shifted encoders reset.
    pub fn finish(&mut self, k: usize, bd: &[f64], steps: usize) -> Vec<f64> {
        let scale = 1.0 / (self.eps * steps.max(1) as f64);
        let width = self.width;
        let mut s = vec![0.0; bd.len() * width];
        for (c, enc) in self.encoders(k).iter_mut().enumerate() {
            if let Ok(shifted) = enc.bd_so_far() {
                for (i, (&b1, &b0)) in shifted.iter().zip(bd).enumerate() {
                    s[i * width + c] = (b1 - b0) * scale;
                }
            }
            enc.reset();
        }
        s
    }

    /// Env `k`'s shifted encoders' states, for an exact resume.
    pub fn save(&self, k: usize, w: &mut StateWriter) {
        for enc in &self.shifted[k * self.width..(k + 1) * self.width] {
            let s = enc.save_state();
            w.usize(s.steps).f64s(&s.acc).f64s(&s.arena);
        }
    }

    /// Puts back [`ActionSensitivity::save`] of env `k` into `self`.
    pub fn load(&mut self, k: usize, r: &mut StateReader) -> Result<(), crate::env::EnvError> {
        for c in 0..self.width {
            let s = EncoderState {
                steps: r.usize()?,
                acc: r.f64s()?,
                arena: r.f64s()?,
            };
            self.shifted[k * self.width + c]
                .load_state(&s)
                .map_err(|e| r.invalid(format!("for env {k}'s shifted encoder {c} {e}")))?;
        }
        Ok(())
    }
}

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

#[cfg(test)]
mod tests;
