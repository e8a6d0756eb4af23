//! The learning backbones behind the population loop.

pub mod td3;
