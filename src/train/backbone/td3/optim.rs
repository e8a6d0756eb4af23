//! The trainer's Adam ([`crate::train::nn::Adam`], whose moments are
//! saved so a resume is exact) over parameters chosen by name, with its
//! state exported and restored by parameter name: a checkpoint or a PBT
//! copy never depends on the order parameters were listed in.

use crate::train::nn::{Adam, Result};
use candle_core::{Tensor, Var};
use std::collections::HashMap;

pub struct NamedAdam {
    /// The parameter names, in the order of `adam.vars`.
    pub names: Vec<String>,
    pub adam: Adam,
}

/// An optimizer's state by parameter name.
#[derive(Debug, Clone)]
pub struct AdamState {
    /// name → (first moment, second moment).
    pub moments: HashMap<String, (Tensor, Tensor)>,
    pub t: u64,
    pub lr: f64,
}

impl NamedAdam {
    pub fn new(params: Vec<(String, Var)>, lr: f64, eps: f64) -> Result<NamedAdam> {
        let names = params.iter().map(|(n, _)| n.clone()).collect();
        Ok(NamedAdam {
            names,
            adam: Adam::new(params, lr, eps)?,
        })
    }

    /// One step on `loss` (no gradient clipping: TD3 uses none).
    pub fn step(&mut self, loss: &Tensor) -> Result<()> {
        self.adam.step(loss, 0.0).map(|_| ())
    }

    pub fn state(&self) -> Result<AdamState> {
        let moments = self
            .names
            .iter()
            .zip(self.adam.m.iter().zip(&self.adam.v))
            .map(|(n, (m, v))| Ok((n.clone(), (m.copy()?, v.copy()?))))
            .collect::<Result<_>>()?;
        Ok(AdamState {
            moments,
            t: self.adam.t,
            lr: self.adam.lr,
        })
    }

    /// Restores moments, step count and learning rate by name; every
    /// parameter of this optimizer must be in `state`, with its shape.
    pub fn load_state(&mut self, state: &AdamState) -> Result<()> {
        for (k, name) in self.names.iter().enumerate() {
            let (m, v) = state.moments.get(name).ok_or_else(|| {
                candle_core::Error::Msg(format!("the optimizer state of `{name}` is missing"))
            })?;
            if m.dims() != self.adam.m[k].dims() || v.dims() != self.adam.v[k].dims() {
                candle_core::bail!("the optimizer state of `{name}` has the wrong shape");
            }
            self.adam.m[k] = m.to_dtype(self.adam.m[k].dtype())?;
            self.adam.v[k] = v.to_dtype(self.adam.v[k].dtype())?;
        }
        self.adam.t = state.t;
        self.adam.lr = state.lr;
        Ok(())
    }
}
