#![doc = include_str!("../ARCHITECTURE.md")]

pub mod cli;
pub mod compile;
pub mod diag;
pub mod diversity;
pub mod env;
pub mod fsio;
pub mod ir;
pub mod lang;
pub mod schema;
pub mod score;
pub mod suggest;
pub mod train;
pub mod traj;
pub mod yaml;
