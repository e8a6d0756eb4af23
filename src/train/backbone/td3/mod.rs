//! TD3 (Fujimoto et al. 2018) with the state-action BD estimator Q_B and
//! the diversity gradient of eq. 8 (paper section 3.2, Table 9), per agent:
//! a replay buffer ([`replay`]), the networks by name ([`nets`]), Adam by
//! parameter name ([`optim`]) and the update ([`update`]).

pub mod agent;
pub mod backbone;
pub mod config;
pub mod nets;
pub mod optim;
pub mod replay;
pub mod replay_io;
pub mod state;
pub mod update;
#[cfg(test)]
mod update_tests;

pub use backbone::{Td3, Td3Policy};
pub use config::Td3Config;
#[cfg(test)]
mod agent_tests;
#[cfg(test)]
mod dvd_tests;
#[cfg(test)]
mod reach_tests;
#[cfg(test)]
mod torque_tests;
