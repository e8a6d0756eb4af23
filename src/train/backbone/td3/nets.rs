//! One TD3 agent's networks, every parameter named in one candle `VarMap`:
//!
//! | name | network |
//! |---|---|
//! | `actor.{k}.w` / `.b` | π(s): MLP on the observation, `tanh`, scaled to the action bounds |
//! | `critic1.*`, `critic2.*` | the twin Q_R(s, a): MLP on [obs, action] → 1 |
//! | `q_bd.*` | Q_B(s, f, a): MLP on [obs, encoder features, action] → L (one per BD entry) |
//! | `target.{name}` | the Polyak-averaged copy of every parameter above |
//!
//! Optimizers, target updates, checkpoints and PBT copies all address
//! parameters by these names, never by position (candle's DDPG example
//! does the same through its `VarMap`). Weights are drawn from the run's
//! seeded ChaCha stream ([`Mlp::new`]), since candle's CPU RNG is not
//! seedable.

use crate::train::config::Activation;
use crate::train::nn::{Mlp, Result};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::rngs::ChaCha8Rng;
use std::collections::HashMap;

/// The online networks' name prefixes, in the order they are listed.
pub const NETS: [&str; 4] = ["actor", "critic1", "critic2", "q_bd"];
/// The prefix of a target copy's name.
pub const TARGET: &str = "target";

/// Input and output widths of one agent's networks.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    pub obs: usize,
    pub feats: usize,
    /// L.
    pub bd: usize,
    pub low: Vec<f64>,
    pub high: Vec<f64>,
    pub hidden: Vec<usize>,
}

impl Shape {
    /// The networks' shape for agents of `dims` with `hidden` layers;
    /// TD3 needs continuous actions.
    pub fn of(dims: &crate::train::backbone::Dims, hidden: &[usize]) -> Result<Shape> {
        let crate::train::backbone::ActSpace::Continuous { low, high } = dims.space.clone() else {
            candle_core::bail!("TD3 needs continuous actions");
        };
        Ok(Shape {
            obs: dims.obs,
            feats: dims.feats,
            bd: dims.bds,
            low,
            high,
            hidden: hidden.to_vec(),
        })
    }

    pub fn act(&self) -> usize {
        self.low.len()
    }
}

pub struct Td3Nets {
    /// Every parameter, online and target, by name.
    pub vars: VarMap,
    pub actor: Mlp,
    pub critic1: Mlp,
    pub critic2: Mlp,
    pub q_bd: Mlp,
    pub target_actor: Mlp,
    pub target_critic1: Mlp,
    pub target_critic2: Mlp,
    pub target_q_bd: Mlp,
    /// `[1, A]`: (high − low) / 2 and (high + low) / 2.
    pub scale: Tensor,
    pub offset: Tensor,
    pub low: Tensor,
    pub high: Tensor,
    pub shape: Shape,
    pub dtype: DType,
}

impl Td3Nets {
    /// Seeded networks (ReLU hidden layers, Table 9) in `dtype` (f32 for
    /// training; f64 lets tests check gradients by finite differences),
    /// with each target a copy of its online network.
    pub fn new(shape: &Shape, dtype: DType, rng: &mut ChaCha8Rng) -> Result<Td3Nets> {
        let a = shape.act();
        if a == 0 || shape.high.len() != a {
            candle_core::bail!("TD3 needs a box of >= 1 continuous actions");
        }
        let mut mlp = |input, output| -> Result<Mlp> {
            let m = Mlp::new(input, &shape.hidden, output, Activation::Relu, 1.0, rng)?;
            in_dtype(m, dtype)
        };
        let actor = mlp(shape.obs, a)?;
        let critic1 = mlp(shape.obs + a, 1)?;
        let critic2 = mlp(shape.obs + a, 1)?;
        let q_bd = mlp(shape.obs + shape.feats + a, shape.bd)?;
        let bound = |v: Vec<f64>| Tensor::from_vec(v, (1, a), &Device::Cpu)?.to_dtype(dtype);
        let (lo, hi) = (&shape.low, &shape.high);
        let nets = Td3Nets {
            vars: VarMap::new(),
            target_actor: copy(&actor)?,
            target_critic1: copy(&critic1)?,
            target_critic2: copy(&critic2)?,
            target_q_bd: copy(&q_bd)?,
            actor,
            critic1,
            critic2,
            q_bd,
            scale: bound(lo.iter().zip(hi).map(|(l, h)| (h - l) / 2.0).collect())?,
            offset: bound(lo.iter().zip(hi).map(|(l, h)| (h + l) / 2.0).collect())?,
            low: bound(lo.clone())?,
            high: bound(hi.clone())?,
            shape: shape.clone(),
            dtype,
        };
        nets.register();
        Ok(nets)
    }

    /// Puts every parameter into the `VarMap` under its name.
    fn register(&self) {
        let mut data = self.vars.data().lock().expect("the VarMap lock");
        for (name, var) in self.named_vars() {
            data.insert(name, var);
        }
    }

    /// (name, parameter) for the online networks then their targets, each
    /// network's layers in order.
    pub fn named_vars(&self) -> Vec<(String, Var)> {
        let mut out = Vec::new();
        for (prefix, net) in NETS.iter().zip(self.online()) {
            net.named(prefix, &mut out);
        }
        for (prefix, net) in NETS.iter().zip(self.targets()) {
            net.named(&format!("{TARGET}.{prefix}"), &mut out);
        }
        out
    }

    fn online(&self) -> [&Mlp; 4] {
        [&self.actor, &self.critic1, &self.critic2, &self.q_bd]
    }

    fn targets(&self) -> [&Mlp; 4] {
        [
            &self.target_actor,
            &self.target_critic1,
            &self.target_critic2,
            &self.target_q_bd,
        ]
    }

    /// The parameter called `name`.
    pub fn var(&self, name: &str) -> Option<Var> {
        self.vars
            .data()
            .lock()
            .expect("the VarMap lock")
            .get(name)
            .cloned()
    }

    /// The online parameters whose network is one of `nets`, by name
    /// (sorted, so an optimizer built from them is the same every run).
    pub fn params_of(&self, nets: &[&str]) -> Vec<(String, Var)> {
        let mut out: Vec<(String, Var)> = self
            .named_vars()
            .into_iter()
            .filter(|(n, _)| nets.iter().any(|p| n.split('.').next() == Some(p)))
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0));
        out
    }

    /// Every parameter's current value by name (checkpoints, PBT).
    pub fn named_tensors(&self) -> Vec<(String, Tensor)> {
        self.named_vars()
            .into_iter()
            .map(|(n, v)| (n, v.as_detached_tensor().copy().expect("a CPU copy")))
            .collect()
    }

    /// Sets every parameter from `tensors` by name; a missing name or a
    /// different shape is an error that names the parameter.
    pub fn load(&self, tensors: &HashMap<String, Tensor>) -> Result<()> {
        for (name, var) in self.named_vars() {
            set_from(&name, &var, tensors, self.dtype)?;
        }
        Ok(())
    }

    /// Polyak averaging, target ← τ·online + (1 − τ)·target, by name, of
    /// the networks in `nets` (a network that does not train keeps its
    /// target as it is).
    pub fn update_targets(&self, tau: f64, nets: &[&str]) -> Result<()> {
        let data = self.vars.data().lock().expect("the VarMap lock");
        for (name, online) in data.iter().filter(|(n, _)| !n.starts_with(TARGET)) {
            if !nets.iter().any(|p| name.split('.').next() == Some(p)) {
                continue;
            }
            let target = &data[&format!("{TARGET}.{name}")];
            crate::train::nn::fused::step::polyak(target, online.as_tensor(), tau)?;
        }
        Ok(())
    }

    /// These networks with another actor: a fresh copy of the actor set
    /// from `actor` (its tensors by name, `actor.*` as [`Self::named_tensors`]
    /// gives them); every other network is shared with `self`, storage and
    /// all. QD-PG moves an archive policy along a critic shared by the
    /// archive this way: an optimizer over the view's actor steps it, and
    /// the actor's loss reads the shared critics.
    pub fn with_actor(&self, actor: &HashMap<String, Tensor>) -> Result<Td3Nets> {
        let shared = |m: &Mlp| Mlp {
            layers: m.layers.clone(),
            act: m.act,
        };
        let view = Td3Nets {
            vars: VarMap::new(),
            actor: copy(&self.actor)?,
            critic1: shared(&self.critic1),
            critic2: shared(&self.critic2),
            q_bd: shared(&self.q_bd),
            target_actor: shared(&self.target_actor),
            target_critic1: shared(&self.target_critic1),
            target_critic2: shared(&self.target_critic2),
            target_q_bd: shared(&self.target_q_bd),
            scale: self.scale.clone(),
            offset: self.offset.clone(),
            low: self.low.clone(),
            high: self.high.clone(),
            shape: self.shape.clone(),
            dtype: self.dtype,
        };
        view.register();
        for (name, var) in view.params_of(&["actor"]) {
            set_from(&name, &var, actor, self.dtype)?;
        }
        Ok(view)
    }

    /// π(s) = tanh(MLP(s)) · scale + offset: `[B, obs]` → `[B, A]` in bounds.
    pub fn act(&self, obs: &Tensor) -> Result<Tensor> {
        squash(
            &self.actor.forward_fused(obs, false)?,
            &self.scale,
            &self.offset,
        )
    }

    pub fn target_act(&self, obs: &Tensor) -> Result<Tensor> {
        squash(
            &self.target_actor.forward_fused(obs, false)?,
            &self.scale,
            &self.offset,
        )
    }

    /// Clamps actions to the bounds.
    pub fn clamp(&self, a: &Tensor) -> Result<Tensor> {
        a.broadcast_maximum(&self.low)?
            .broadcast_minimum(&self.high)
    }
}

/// Sets `var` to `tensors[name]` in `dtype`; a missing name or a
/// different shape is an error that names the parameter.
fn set_from(name: &str, var: &Var, tensors: &HashMap<String, Tensor>, dtype: DType) -> Result<()> {
    let t = tensors
        .get(name)
        .ok_or_else(|| candle_core::Error::Msg(format!("the parameter `{name}` is missing")))?;
    if t.dims() != var.dims() {
        candle_core::bail!(
            "the parameter `{name}` has shape {:?}, expected {:?}",
            t.dims(),
            var.dims()
        );
    }
    var.set(&t.to_dtype(dtype)?)
}

fn squash(h: &Tensor, scale: &Tensor, offset: &Tensor) -> Result<Tensor> {
    h.tanh()?.broadcast_mul(scale)?.broadcast_add(offset)
}

/// Q(s, a) of a critic: `[B, obs]`, `[B, A]` → `[B, 1]`.
pub fn q(net: &Mlp, obs: &Tensor, a: &Tensor) -> Result<Tensor> {
    net.forward_fused(&Tensor::cat(&[obs, a], 1)?, false)
}

/// Q_B(s, f, a): `[B, obs]`, `[B, F]`, `[B, A]` → `[B, L]`.
pub fn q_bd(net: &Mlp, obs: &Tensor, feats: &Tensor, a: &Tensor) -> Result<Tensor> {
    net.forward_fused(&Tensor::cat(&[obs, feats, a], 1)?, false)
}

/// `net`'s forward pass with its weights detached: gradients flow to the
/// input only (the actor's update differentiates the critics with respect
/// to the action, never their weights, so it skips their weight gradients).
pub fn forward_frozen(net: &Mlp, x: &Tensor) -> Result<Tensor> {
    net.forward_fused(x, true)
}

/// A deep copy (fresh storage).
fn copy(net: &Mlp) -> Result<Mlp> {
    let layers = net
        .layers
        .iter()
        .map(|(w, b)| {
            Ok((
                Var::from_tensor(&w.as_tensor().copy()?)?,
                Var::from_tensor(&b.as_tensor().copy()?)?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Mlp {
        layers,
        act: net.act,
    })
}

fn in_dtype(net: Mlp, dtype: DType) -> Result<Mlp> {
    if dtype == DType::F32 {
        return Ok(net);
    }
    let layers = net
        .layers
        .iter()
        .map(|(w, b)| {
            Ok((
                Var::from_tensor(&w.as_tensor().to_dtype(dtype)?)?,
                Var::from_tensor(&b.as_tensor().to_dtype(dtype)?)?,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Mlp {
        layers,
        act: net.act,
    })
}
