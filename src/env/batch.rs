//! Envs stepped together, one call per vector step ([`EnvBatch`]), and
//! where a training run gets its envs from ([`EnvSource`]).
//!
//! The trainer steps an agent's `num_envs` envs through an [`EnvBatch`]:
//! for the built-in envs that is [`Each`], a loop over `Box<dyn Env>`; an
//! env made outside Rust (a Gymnasium env behind the Python binding) steps
//! the whole batch in one crossing instead of one per env.

use super::{Action, Env, EnvError, VecStep};
use crate::schema::Schema;
use std::sync::Arc;

/// `len()` envs stepped together, with Gymnasium's autoreset: an env whose
/// episode ends is reset at once, continuing its RNG (as [`super::VecEnv`]).
pub trait EnvBatch: Send {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Resets env `k` with `seeds[k]`; returns the first observations.
    fn reset(&mut self, seeds: &[u64]) -> Result<Vec<Vec<f64>>, EnvError>;
    /// Steps env `k` with `actions[k]`; `reset_obs` is set where it ended.
    fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError>;
    /// Every env's [`Env::save_state`], in env order; `None` when some env
    /// cannot save its state (the default: envs made outside qsd).
    fn save_states(&self) -> Option<Vec<Vec<u8>>> {
        None
    }
    /// Puts back [`EnvBatch::save_states`]: one state per env, each checked
    /// before any env changes.
    fn load_states(&mut self, _states: &[Vec<u8>]) -> Result<(), EnvError> {
        Err(EnvError::State {
            id: "env batch".into(),
            message: "these envs cannot restore a saved state".into(),
        })
    }
}

/// Separate envs stepped one after another in this thread.
pub struct Each(pub Vec<Box<dyn Env>>);

impl EnvBatch for Each {
    fn len(&self) -> usize {
        self.0.len()
    }

    fn reset(&mut self, seeds: &[u64]) -> Result<Vec<Vec<f64>>, EnvError> {
        self.0
            .iter_mut()
            .zip(seeds)
            .map(|(e, &s)| e.reset(Some(s)))
            .collect()
    }

    fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError> {
        if actions.len() != self.0.len() {
            return Err(EnvError::BatchSize {
                got: actions.len(),
                envs: self.0.len(),
            });
        }
        self.0
            .iter_mut()
            .zip(actions)
            .map(|(e, a)| {
                let step = e.step(a)?;
                let reset_obs = match step.done() {
                    true => Some(e.reset(None)?),
                    false => None,
                };
                Ok(VecStep { step, reset_obs })
            })
            .collect()
    }

    fn save_states(&self) -> Option<Vec<Vec<u8>>> {
        self.0.iter().map(|e| e.save_state()).collect()
    }

    /// All or nothing: a state that one env refuses leaves the others'
    /// restores undone (they are put back from their own saved states).
    fn load_states(&mut self, states: &[Vec<u8>]) -> Result<(), EnvError> {
        if states.len() != self.0.len() {
            return Err(EnvError::BatchSize {
                got: states.len(),
                envs: self.0.len(),
            });
        }
        let before = self.save_states();
        for (k, (e, s)) in self.0.iter_mut().zip(states).enumerate() {
            if let Err(err) = e.load_state(s) {
                if let Some(before) = &before {
                    for (e, b) in self.0.iter_mut().zip(before).take(k) {
                        e.load_state(b)?;
                    }
                }
                return Err(err);
            }
        }
        Ok(())
    }
}

/// Makes the envs of a run whose envs do not come from the registry. Both
/// get the spec's schema: such an env reports exactly the spec's streams.
pub trait EnvSource: Send + Sync {
    /// What errors call these envs (e.g. `python:CartPole-v1`).
    fn label(&self) -> String;
    /// One env: the run's probe and every agent's evaluation env.
    fn make(&self, schema: &Schema) -> Result<Box<dyn Env>, EnvError>;
    /// An agent's `n` training envs.
    fn make_batch(&self, n: usize, schema: &Schema) -> Result<Box<dyn EnvBatch>, EnvError>;
}

/// An [`EnvSource`] a run can carry in its options (cloned, printed).
#[derive(Clone)]
pub struct CustomEnvs(pub Arc<dyn EnvSource>);

impl std::fmt::Debug for CustomEnvs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CustomEnvs({})", self.0.label())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{make, EnvOptions, VecEnv};

    fn cartpoles(n: usize) -> Vec<Box<dyn Env>> {
        (0..n)
            .map(|_| make("cartpole", &EnvOptions::default()).unwrap())
            .collect()
    }

    /// `Each` steps and autoresets exactly as the parallel `VecEnv` does.
    #[test]
    fn each_matches_vec_env() {
        let mut each = Each(cartpoles(3));
        let mut vec = VecEnv::new(cartpoles(3), 1).unwrap();
        let seeds = [7, 8, 9];
        assert_eq!(each.reset(&seeds).unwrap(), vec.reset(7).unwrap());
        let mut resets = 0;
        for t in 0..300 {
            let a: Vec<Action> = (0..3).map(|k| Action::Discrete((t + k) % 2)).collect();
            let (x, y) = (each.step(&a).unwrap(), vec.step(&a).unwrap());
            resets += x.iter().filter(|s| s.reset_obs.is_some()).count();
            assert_eq!(x, y, "step {t}");
        }
        assert!(resets > 0, "no episode ended: the autoreset went untested");
        let err = each.step(&[Action::Discrete(0)]).unwrap_err();
        assert_eq!(err, EnvError::BatchSize { got: 1, envs: 3 });
    }
}
