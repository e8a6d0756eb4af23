//! The fully connected network every backbone builds its heads from, and
//! the seeded LeCun initialization.

use super::{unit_f32, Result};
use candle_core::{DType, Device, Tensor, Var};
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The hidden layers' activation (`network.activation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    #[default]
    Tanh,
    Relu,
}

/// A `Var` of `shape` uniform with variance `gain² / fan_in` (LeCun).
pub fn uniform_var(shape: &[usize], fan_in: usize, gain: f32, rng: &mut ChaCha8Rng) -> Result<Var> {
    let bound = (3.0 / fan_in.max(1) as f32).sqrt() * gain;
    let n = shape.iter().product();
    let data: Vec<f32> = (0..n)
        .map(|_| (2.0 * unit_f32(rng) - 1.0) * bound)
        .collect();
    Var::from_tensor(&Tensor::from_vec(data, shape, &Device::Cpu)?)
}

/// A fully connected network: hidden layers with `act`, a linear output.
#[derive(Debug)]
pub struct Mlp {
    /// (weight `[in, out]`, bias `[out]`) per layer.
    pub layers: Vec<(Var, Var)>,
    pub act: Activation,
}

impl Mlp {
    /// Weights uniform with variance 1/fan_in (LeCun), the last layer scaled
    /// by `out_gain`; biases 0.
    pub fn new(
        input: usize,
        hidden: &[usize],
        output: usize,
        act: Activation,
        out_gain: f32,
        rng: &mut ChaCha8Rng,
    ) -> Result<Mlp> {
        let mut dims = vec![input];
        dims.extend_from_slice(hidden);
        dims.push(output);
        let mut layers = Vec::new();
        for (k, w) in dims.windows(2).enumerate() {
            let (i, o) = (w[0], w[1]);
            let gain = if k + 2 == dims.len() { out_gain } else { 1.0 };
            let wt = uniform_var(&[i, o], i, gain, rng)?;
            let b = Var::zeros(o, DType::F32, &Device::Cpu)?;
            layers.push((wt, b));
        }
        Ok(Mlp { layers, act })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let mut h = x.clone();
        for (k, (w, b)) in self.layers.iter().enumerate() {
            h = h.matmul(w.as_tensor())?.broadcast_add(b.as_tensor())?;
            if k + 1 < self.layers.len() {
                h = match self.act {
                    Activation::Tanh => h.tanh()?,
                    Activation::Relu => h.relu()?,
                };
            }
        }
        Ok(h)
    }

    /// The same function as [`Mlp::forward`] through the fused layer of
    /// [`super::fused`] (equal up to float rounding; several times
    /// cheaper to differentiate). `frozen` detaches the weights, so a
    /// gradient reaches the input only.
    pub fn forward_fused(&self, x: &Tensor, frozen: bool) -> Result<Tensor> {
        use super::fused::{dense, Act};
        let mut h = x.clone();
        for (k, (w, b)) in self.layers.iter().enumerate() {
            let act = match k + 1 < self.layers.len() {
                true => Act::from(self.act),
                false => Act::Linear,
            };
            h = match frozen {
                true => dense(&h, &w.as_detached_tensor(), &b.as_detached_tensor(), act)?,
                false => dense(&h, w.as_tensor(), b.as_tensor(), act)?,
            };
        }
        Ok(h)
    }

    pub fn vars(&self) -> Vec<Var> {
        self.layers
            .iter()
            .flat_map(|(w, b)| [w.clone(), b.clone()])
            .collect()
    }

    /// Named tensors for safetensors: `{prefix}.{k}.w` / `.b`.
    pub fn named(&self, prefix: &str, out: &mut Vec<(String, Var)>) {
        for (k, (w, b)) in self.layers.iter().enumerate() {
            out.push((format!("{prefix}.{k}.w"), w.clone()));
            out.push((format!("{prefix}.{k}.b"), b.clone()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::nn::rng_for;

    #[test]
    fn seeded_init_is_reproducible() {
        let a = Mlp::new(3, &[4], 2, Activation::Relu, 1.0, &mut rng_for(7, &[1])).unwrap();
        let b = Mlp::new(3, &[4], 2, Activation::Relu, 1.0, &mut rng_for(7, &[1])).unwrap();
        let va = a.layers[0].0.as_tensor().to_vec2::<f32>().unwrap();
        let vb = b.layers[0].0.as_tensor().to_vec2::<f32>().unwrap();
        assert_eq!(va, vb);
    }
}
