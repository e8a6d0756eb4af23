//! Named tensors to and from safetensors files.

use candle_core::{Device, Tensor};
use std::collections::HashMap;

/// Writes named tensors to a safetensors file atomically (temp + rename).
pub fn save_tensors(path: &std::path::Path, tensors: &[(String, Tensor)]) -> std::io::Result<()> {
    let map: HashMap<String, Tensor> = tensors.iter().cloned().collect();
    crate::fsio::write_atomic_with(path, ".safetensors", |_, tmp| {
        candle_core::safetensors::save(&map, tmp).map_err(std::io::Error::other)
    })
}

/// Reads a safetensors file written by [`save_tensors`].
pub fn load_tensors(path: &std::path::Path) -> std::io::Result<HashMap<String, Tensor>> {
    candle_core::safetensors::load(path, &Device::Cpu).map_err(std::io::Error::other)
}
