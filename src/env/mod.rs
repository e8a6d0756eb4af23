//! Environments: one [`Env`] interface, a registry ([`make`], [`list`]),
//! a thread-parallel [`VecEnv`], the trainer's batch seam ([`EnvBatch`],
//! [`EnvSource`] for envs made outside the registry), and the built-in
//! pure-Rust environments.
//!
//! Every env exports its stream [`Schema`] through the constructor registered
//! in `schema::builtins`, so the `.bd` checker (`env NAME`) and the env agree
//! by construction. A step reports `obs` (the observation the action was
//! chosen in is the *previous* step's), `reward`, Gymnasium's
//! `terminated`/`truncated`, and the schema's other streams as named
//! [`StreamValue`]s in [`Step::info`].

#[cfg(feature = "atari")]
mod atari;
mod batch;
mod cartpole;
#[cfg(feature = "mujoco")]
mod mujoco;
mod registry;
mod saved;
mod stream;
mod torque;
mod tunnel;
mod vec_env;

#[cfg(feature = "atari")]
pub use atari::Atari;
pub use batch::{CustomEnvs, Each, EnvBatch, EnvSource};
pub use cartpole::CartPole;
#[cfg(feature = "mujoco")]
pub use mujoco::Mujoco;
pub use registry::{list, make, EnvInfo};
pub use saved::{StateReader, StateWriter};
pub use stream::{StepValue, StreamSource};
pub use torque::Torque;
pub use tunnel::Tunnel;
pub use vec_env::{VecEnv, VecStep};

use crate::schema::Schema;

/// An action: a discrete id (in the schema's id order) or a continuous vector.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    Discrete(usize),
    Continuous(Vec<f64>),
}

/// An action or observation space, as Gymnasium's `Discrete` / 1-D `Box`.
#[derive(Debug, Clone, PartialEq)]
pub enum Space {
    /// Ids `0..names.len()`.
    Discrete { names: Vec<String> },
    /// Vectors of `low.len()` reals, entry `i` in `[low[i], high[i]]` (infinite = unbounded).
    Box { low: Vec<f64>, high: Vec<f64> },
}

impl Space {
    /// The number of actions (discrete) or the vector width (box).
    pub fn size(&self) -> usize {
        match self {
            Space::Discrete { names } => names.len(),
            Space::Box { low, .. } => low.len(),
        }
    }
}

/// One value of a per-step info stream, typed as the schema's stream.
#[derive(Debug, Clone, PartialEq)]
pub enum StreamValue {
    Number(f64),
    Bool(bool),
    Id(i64),
    Vector(Vec<f64>),
}

/// The result of one [`Env::step`].
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub obs: Vec<f64>,
    pub reward: f64,
    /// The episode ended inside the MDP (Gymnasium's `terminated`).
    pub terminated: bool,
    /// The episode was cut by the time limit (Gymnasium's `truncated`).
    pub truncated: bool,
    /// The schema's streams other than `obs` and `reward`, after the step.
    /// `action` is only here when the env reports the action differently
    /// from the id it was given (Atari: the ALE id of a minimal-set index);
    /// otherwise the recorded action is the one passed to `step`.
    pub info: Vec<(&'static str, StreamValue)>,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// Per-env options from the command line or a training config. Each env
/// documents which it honours; `make` rejects options an env does not take.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EnvOptions {
    /// Override the episode step limit (truncation).
    pub max_episode_steps: Option<usize>,
    /// Scale of the uniform reset noise (e.g. cartpole's 0.05).
    pub reset_noise: Option<f64>,
    /// Sticky-action probability (ALE only).
    pub sticky: Option<f64>,
    /// All 18 ALE actions instead of the game's minimal set (ALE only;
    /// Gymnasium's `full_action_space`).
    pub full_action_space: Option<bool>,
}

impl EnvOptions {
    /// These options, with `base`'s in place of any not set here.
    pub fn or(&self, base: &EnvOptions) -> EnvOptions {
        EnvOptions {
            max_episode_steps: self.max_episode_steps.or(base.max_episode_steps),
            reset_noise: self.reset_noise.or(base.reset_noise),
            sticky: self.sticky.or(base.sticky),
            full_action_space: self.full_action_space.or(base.full_action_space),
        }
    }

    /// Refuses every option that is set but not in `allowed` (an env that has
    /// no reset noise or no sticky actions says so instead of ignoring it).
    pub fn only(&self, id: &str, allowed: &[&'static str]) -> Result<(), EnvError> {
        let set = [
            ("max_episode_steps", self.max_episode_steps.is_some()),
            ("reset_noise", self.reset_noise.is_some()),
            ("sticky", self.sticky.is_some()),
            ("full_action_space", self.full_action_space.is_some()),
        ];
        match set.iter().find(|(name, on)| *on && !allowed.contains(name)) {
            Some((option, _)) => Err(EnvError::UnsupportedOption {
                id: id.into(),
                option,
            }),
            None => Ok(()),
        }
    }
}

/// Everything that can go wrong creating or stepping an env.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("unknown environment `{id}`{}; `qsd envs` lists them", suggestion.as_ref().map(|s| format!(" (did you mean `{s}`?)")).unwrap_or_default())]
    UnknownEnv {
        id: String,
        suggestion: Option<String>,
    },
    #[error("environment `{id}` is not in this build: rebuild with `--features {feature}` after running scripts/setup.sh")]
    NotBuilt { id: String, feature: &'static str },
    #[error(
        "environment `{id}`: missing asset {path}; run scripts/setup.sh (or set QSD_MUJOCO_ASSETS)"
    )]
    MissingAsset { id: String, path: String },
    #[error(
        "environment `{id}`: missing ROM {path}; run scripts/setup.sh (it copies the ale-py wheel's ROMs), or set QSD_ATARI_ROMS"
    )]
    MissingRom { id: String, path: String },
    #[error("environment `{id}`: {message}")]
    Backend { id: String, message: String },
    #[error("environment `{id}` does not take option `{option}`")]
    UnsupportedOption { id: String, option: &'static str },
    #[error("environment `{id}`: invalid option `{option}`: {message}")]
    InvalidOption {
        id: String,
        option: &'static str,
        message: String,
    },
    #[error("environment `{id}`: action {action:?} is not valid: {message}")]
    InvalidAction {
        id: String,
        action: Action,
        message: String,
    },
    #[error(
        "environment `{id}`: step() called before reset() or after the episode ended; call reset()"
    )]
    NeedsReset { id: String },
    /// A saved state ([`StateReader`]) that does not fit.
    #[error("`{id}`'s saved state: {message}")]
    State { id: String, message: String },
    #[error("vectorized step: got {got} actions for {envs} environments")]
    BatchSize { got: usize, envs: usize },
}

/// A reinforcement-learning environment with Gymnasium's semantics.
pub trait Env: Send {
    /// The registry id (`cartpole`, `testbed/tunnel`, …).
    fn id(&self) -> &str;
    /// The stream schema, identical to `schema::builtin(self.id())`.
    fn schema(&self) -> Schema;
    fn action_space(&self) -> Space;
    fn observation_space(&self) -> Space;
    /// Starts an episode. `Some(seed)` reseeds the env's RNG (as Gymnasium's
    /// `reset(seed=…)`); `None` continues its stream.
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>, EnvError>;
    /// Advances one step. After `terminated` or `truncated`, `reset` must
    /// be called before the next `step`.
    fn step(&mut self, action: &Action) -> Result<Step, EnvError>;
    /// The env's whole state, mid-episode included (its RNG's position
    /// too), as a checked blob ([`StateWriter`]) for an exact `--resume`;
    /// `None` where the env cannot give it (the default: an env made
    /// outside qsd).
    fn save_state(&self) -> Option<Vec<u8>> {
        None
    }
    /// A picture of the current state for `qsd render` (`crate::render`):
    /// `None` where the env has none (the default: an env made outside qsd).
    fn frame(&mut self) -> Option<Result<crate::render::Frame, EnvError>> {
        None
    }
    /// Puts back a state from [`Env::save_state`] of an env of the same id,
    /// options and state version. Anything else is an error that leaves
    /// the env as it was.
    fn load_state(&mut self, _state: &[u8]) -> Result<(), EnvError> {
        Err(saved::state_error(
            self.id(),
            "this env cannot restore a saved state".into(),
        ))
    }
}

/// The seeded RNG every built-in env uses: ChaCha8, seeded from a `u64`.
/// (Bitwise parity with NumPy's PCG64 resets is not a goal; dynamics parity is.)
pub struct EnvRng(rand::rngs::ChaCha8Rng);

impl EnvRng {
    pub fn new(seed: u64) -> Self {
        use rand::SeedableRng;
        EnvRng(rand::rngs::ChaCha8Rng::seed_from_u64(seed))
    }
    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        crate::seeded::unit_f64(&mut self.0)
    }
    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// Uniform integer in `0..n` (`n > 0`), by rejection so it is unbiased.
    pub fn below(&mut self, n: u64) -> u64 {
        use rand::Rng;
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let x = self.0.next_u64();
            if x < zone {
                return x % n;
            }
        }
    }
}

/// `Err(NeedsReset)` unless an episode is running: every env's `step` guard.
pub(crate) fn ensure_live(live: bool, id: &str) -> Result<(), EnvError> {
    if live {
        Ok(())
    } else {
        Err(EnvError::NeedsReset { id: id.into() })
    }
}

/// Checks a continuous action: `n` finite torques (bounds are the env's to
/// clip, as Gymnasium's MuJoCo envs pass them on); shared by the continuous envs.
pub(crate) fn continuous_action<'a>(
    id: &str,
    action: &'a Action,
    n: usize,
) -> Result<&'a [f64], EnvError> {
    let bad = |message: String| EnvError::InvalidAction {
        id: id.into(),
        action: action.clone(),
        message,
    };
    let a = match action {
        Action::Continuous(a) if a.len() == n => a,
        Action::Continuous(a) => return Err(bad(format!("expected {n} torques, got {}", a.len()))),
        Action::Discrete(_) => return Err(bad(format!("expected a vector of {n} torques"))),
    };
    match a.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(bad(format!("torque {i} is {}", a[i]))),
        None => Ok(a),
    }
}

/// Checks a discrete action against `n` ids; shared by the discrete envs.
pub(crate) fn discrete_action(id: &str, action: &Action, n: usize) -> Result<usize, EnvError> {
    match action {
        Action::Discrete(a) if *a < n => Ok(*a),
        Action::Discrete(_) => Err(EnvError::InvalidAction {
            id: id.into(),
            action: action.clone(),
            message: format!("ids are 0..{n}"),
        }),
        Action::Continuous(_) => Err(EnvError::InvalidAction {
            id: id.into(),
            action: action.clone(),
            message: format!("expected a discrete action id in 0..{n}"),
        }),
    }
}
