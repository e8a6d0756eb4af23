//! Many envs stepped in parallel on a rayon pool. Each env owns its RNG and
//! is seeded `seed + i`, so results are identical for any thread count.
//!
//! Waking the pool costs microseconds, more than a whole batch of the
//! built-in envs' steps (tens of nanoseconds each): stepped in parallel they
//! ran 25-30× slower than in one thread. So the first [`PROBE_STEPS`] steps
//! run sequentially and are timed, and the batch goes parallel only when it
//! costs more than [`PARALLEL_ABOVE`]. The choice changes speed, never
//! results.

use super::{Action, Env, EnvError, Step};
use rayon::prelude::*;
use std::time::{Duration, Instant};

/// Sequential steps timed before choosing how to step.
pub const PROBE_STEPS: u32 = 4;
/// A batch step slower than this (sequentially) is worth the pool.
pub const PARALLEL_ABOVE: Duration = Duration::from_micros(50);

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mode {
    Probe { steps: u32, spent: Duration },
    Sequential,
    Parallel,
}

/// One env's result of a vectorized step.
#[derive(Debug, Clone, PartialEq)]
pub struct VecStep {
    pub step: Step,
    /// When the episode ended, the env was reset (continuing its RNG) and
    /// this is the first observation of the next episode.
    pub reset_obs: Option<Vec<f64>>,
}

pub struct VecEnv {
    envs: Vec<Box<dyn Env>>,
    pool: rayon::ThreadPool,
    mode: Mode,
}

impl VecEnv {
    /// `threads = 0` uses rayon's default (one per core).
    pub fn new(
        envs: Vec<Box<dyn Env>>,
        threads: usize,
    ) -> Result<Self, rayon::ThreadPoolBuildError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()?;
        let mode = if pool.current_num_threads() > 1 {
            Mode::Probe {
                steps: 0,
                spent: Duration::ZERO,
            }
        } else {
            Mode::Sequential
        };
        Ok(VecEnv { envs, pool, mode })
    }

    /// Fixes how steps run (`true`: on the pool) instead of timing the first
    /// steps; results are the same either way.
    pub fn set_parallel(&mut self, parallel: bool) {
        self.mode = if parallel {
            Mode::Parallel
        } else {
            Mode::Sequential
        };
    }

    /// Whether steps run on the pool: `None` while the first steps are
    /// still being timed.
    pub fn parallel(&self) -> Option<bool> {
        match self.mode {
            Mode::Probe { .. } => None,
            Mode::Sequential => Some(false),
            Mode::Parallel => Some(true),
        }
    }

    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[Box<dyn Env>] {
        &self.envs
    }

    /// Resets env `i` with seed `seed + i` (wrapping); returns the observations.
    pub fn reset(&mut self, seed: u64) -> Result<Vec<Vec<f64>>, EnvError> {
        let envs = &mut self.envs;
        self.pool.install(|| {
            envs.par_iter_mut()
                .enumerate()
                .map(|(i, e)| e.reset(Some(seed.wrapping_add(i as u64))))
                .collect()
        })
    }

    /// Steps every env with its action; an env whose episode ends is reset
    /// at once (Gymnasium's "next-step" autoreset, without the extra step).
    pub fn step(&mut self, actions: &[Action]) -> Result<Vec<VecStep>, EnvError> {
        if actions.len() != self.envs.len() {
            return Err(EnvError::BatchSize {
                got: actions.len(),
                envs: self.envs.len(),
            });
        }
        let one = |(e, a): (&mut Box<dyn Env>, &Action)| {
            let step = e.step(a)?;
            let reset_obs = if step.done() {
                Some(e.reset(None)?)
            } else {
                None
            };
            Ok(VecStep { step, reset_obs })
        };
        let envs = &mut self.envs;
        match self.mode {
            Mode::Parallel => self.pool.install(|| {
                envs.par_iter_mut()
                    .zip(actions.par_iter())
                    .map(one)
                    .collect()
            }),
            Mode::Sequential => envs.iter_mut().zip(actions).map(one).collect(),
            Mode::Probe { steps, spent } => {
                let t0 = Instant::now();
                let out = envs.iter_mut().zip(actions).map(one).collect();
                let (steps, spent) = (steps + 1, spent + t0.elapsed());
                self.mode = if steps < PROBE_STEPS {
                    Mode::Probe { steps, spent }
                } else if spent / steps > PARALLEL_ABOVE {
                    Mode::Parallel
                } else {
                    Mode::Sequential
                };
                out
            }
        }
    }
}
