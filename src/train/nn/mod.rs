//! Neural-network parts every backbone shares, on candle (CPU): the MLP
//! and its seeded initialization ([`mlp`]), Adam whose moments are saved by
//! parameter name so `--resume` restores them exactly ([`adam`]),
//! safetensors I/O ([`io`]) and the fused CPU kernels ([`fused`]).
//! Backbone-only networks live with their backbone (PPO's Nature CNN in
//! `backbone::ppo::nets`, TD3's actor and critics in `backbone::td3`).
//!
//! candle's CPU random tensors are not seedable, so every weight is drawn
//! from a ChaCha8 stream seeded from the run's seed.

pub mod adam;
pub mod fused;
pub mod io;
pub mod mlp;

pub use adam::{Adam, OptimizerState};
pub use io::{load_tensors, save_tensors};
pub use mlp::{uniform_var, Activation, Mlp};

/// The seeded draws every network and policy uses (defined once, in
/// [`crate::seeded`]).
pub use crate::seeded::{normal, rng_for, splitmix, unit_f32};

pub type Result<T> = candle_core::Result<T>;
