//! Population training (paper section 3, Algorithm 1) on candle (CPU): a
//! population of N agents, each a backbone (`backbone`: PPO with V_B, TD3
//! with Q_B, over [observation, encoder features]), trained in rounds by
//! the population loop (`population`) under one population method
//! (`population::methods`: QSD-PBT with the diversity gradient ∂f/∂B and
//! per-agent λ of eq. 9, and the baselines `independent`, `pbt`, `dvd`).
//! Shared network parts are in `nn`; `docs/training.md` documents the
//! config and the run directory.
//!
//! ```no_run
//! let loaded = qsd::train::load(std::path::Path::new("examples/testbed.yaml")).unwrap();
//! let summary = qsd::train::train(&loaded, &qsd::train::Options::default()).unwrap();
//! println!("{} steps in {:.1}s", summary.steps, summary.seconds);
//! ```

pub mod backbone;
pub mod budget;
pub mod config;
pub mod experience;
pub mod limits;
pub mod nn;
pub mod policy;
pub mod population;
pub mod replay;
pub mod rows;
pub mod rundir;
pub mod sensitivity;
pub mod setup;

pub use backbone::ppo::returns::gae;
pub use config::{load, parse, Loaded, Method, TrainConfig};
pub use population::methods::qsd_pbt::lambdas;
pub use population::{train, train_on, Options, Summary};

/// Everything that stops a run; each knows its exit code.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Config(#[from] crate::diversity::ConfigError),
    /// The `.bd` spec has errors (rendered diagnostics).
    #[error("{0}")]
    Spec(String),
    #[error("{0}")]
    Env(String),
    /// A BD was not finite on a training or evaluation episode (rendered).
    #[error("{0}")]
    Bd(String),
    #[error("{0}")]
    Io(String),
    #[error("{0}")]
    Locked(String),
    /// A loss became NaN or infinite.
    #[error("training diverged: {0}")]
    Diverged(String),
    /// The ranks of a run across processes disagree, or cannot split the
    /// population (every rank sees the same error).
    #[error("{0}")]
    Ranks(String),
    #[error("internal error: {0}")]
    Internal(String),
}

impl TrainError {
    /// 2 for unreadable / unwritable files and a locked run, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            TrainError::Config(e) => e.exit_code(),
            TrainError::Io(_) | TrainError::Locked(_) | TrainError::Ranks(_) => 2,
            _ => 1,
        }
    }
}
