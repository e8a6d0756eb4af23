//! The networks (MLPs on candle, CPU, f32, optionally on top of the
//! Nature-DQN CNN trunk for stacked frames), their seeded initialization, a
//! small Adam whose state can be saved (so `--resume` restores it exactly),
//! and safetensors I/O.
//!
//! candle's CPU random tensors are not seedable, so every weight is drawn
//! from a ChaCha8 stream seeded from the run's seed.

use candle_core::{DType, Device, Tensor, Var};
use rand::rngs::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};

/// The seeded draws every network and policy uses (defined once, in
/// [`crate::seeded`]).
pub use crate::seeded::{normal, rng_for, splitmix, unit_f32};

/// The hidden layers' activation (`network.activation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Activation {
    #[default]
    Tanh,
    Relu,
}

pub type Result<T> = candle_core::Result<T>;

/// A `Var` of `shape` uniform with variance `gain² / fan_in` (LeCun).
fn uniform_var(shape: &[usize], fan_in: usize, gain: f32, rng: &mut ChaCha8Rng) -> Result<Var> {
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
    /// [`crate::train::fused`] (equal up to float rounding; several times
    /// cheaper to differentiate). `frozen` detaches the weights, so a
    /// gradient reaches the input only.
    pub fn forward_fused(&self, x: &Tensor, frozen: bool) -> Result<Tensor> {
        use crate::train::fused::{dense, Act};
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

/// The Nature-DQN trunk (Mnih et al. 2015): `[C, H, W]` frames in 0–255
/// (scaled by 1/255 here) → conv 32 8×8 /4 → ReLU → conv 64 4×4 /2 → ReLU →
/// conv 64 3×3 /1 → ReLU → flatten → linear 512 → ReLU.
#[derive(Debug)]
pub struct NatureCnn {
    pub frame: [usize; 3],
    /// (kernel `[out, in, k, k]`, bias `[out]`, stride) per conv layer.
    pub convs: Vec<(Var, Var, usize)>,
    /// The 512-unit layer: weight `[flat, 512]`, bias `[512]`.
    pub fc: (Var, Var),
}

/// The conv layers' (out channels, kernel, stride).
const NATURE_CONVS: [(usize, usize, usize); 3] = [(32, 8, 4), (64, 4, 2), (64, 3, 1)];
/// The trunk's output width.
pub const NATURE_FEATURES: usize = 512;

impl NatureCnn {
    /// The flattened conv output size for `[C, H, W]` frames, `None` when a
    /// frame is too small for the kernels (H and W must be at least 36).
    pub fn flat_size(frame: [usize; 3]) -> Option<usize> {
        let (mut h, mut w) = (frame[1], frame[2]);
        for (_, k, s) in NATURE_CONVS {
            if h < k || w < k {
                return None;
            }
            (h, w) = ((h - k) / s + 1, (w - k) / s + 1);
        }
        Some(64 * h * w)
    }

    /// He-scaled (gain √2) uniform weights, biases 0.
    pub fn new(frame: [usize; 3], rng: &mut ChaCha8Rng) -> Result<NatureCnn> {
        let flat = Self::flat_size(frame)
            .ok_or_else(|| candle_core::Error::Msg(format!("frame {frame:?} is too small")))?;
        let gain = std::f32::consts::SQRT_2;
        let mut convs = Vec::new();
        let mut c_in = frame[0];
        for (c_out, k, s) in NATURE_CONVS {
            let w = uniform_var(&[c_out, c_in, k, k], c_in * k * k, gain, rng)?;
            let b = Var::zeros(c_out, DType::F32, &Device::Cpu)?;
            convs.push((w, b, s));
            c_in = c_out;
        }
        let fc = (
            uniform_var(&[flat, NATURE_FEATURES], flat, gain, rng)?,
            Var::zeros(NATURE_FEATURES, DType::F32, &Device::Cpu)?,
        );
        Ok(NatureCnn { frame, convs, fc })
    }

    /// `x`: `[B, C·H·W]` (frame-major, then rows) → `[B, 512]`.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let [c, h, w] = self.frame;
        let mut h = (x.reshape((x.dim(0)?, c, h, w))? * (1.0 / 255.0))?;
        for (k, b, s) in &self.convs {
            h = h
                .conv2d(k.as_tensor(), 0, *s, 1, 1)?
                .broadcast_add(&b.as_tensor().reshape((1, (), 1, 1))?)?
                .relu()?;
        }
        h.flatten_from(1)?
            .matmul(self.fc.0.as_tensor())?
            .broadcast_add(self.fc.1.as_tensor())?
            .relu()
    }

    pub fn vars(&self) -> Vec<Var> {
        let mut out: Vec<Var> = self
            .convs
            .iter()
            .flat_map(|(w, b, _)| [w.clone(), b.clone()])
            .collect();
        out.extend([self.fc.0.clone(), self.fc.1.clone()]);
        out
    }

    /// `{prefix}.conv{k}.w` / `.b` (kernels `[out, in, k, k]`), `{prefix}.fc.w` / `.b`.
    pub fn named(&self, prefix: &str, out: &mut Vec<(String, Var)>) {
        for (k, (w, b, _)) in self.convs.iter().enumerate() {
            out.push((format!("{prefix}.conv{k}.w"), w.clone()));
            out.push((format!("{prefix}.conv{k}.b"), b.clone()));
        }
        out.push((format!("{prefix}.fc.w"), self.fc.0.clone()));
        out.push((format!("{prefix}.fc.b"), self.fc.1.clone()));
    }
}

/// What a network applies to the observation before its MLP head.
#[derive(Debug)]
pub enum Trunk {
    /// Nothing: the head sees the observation vector.
    Flat,
    NatureCnn(NatureCnn),
}

/// The network kind, as [`super::config::NetworkConfig`] gives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NetKind {
    Mlp,
    /// `shared`: one CNN under all of an agent's heads (the agent holds it;
    /// its nets are heads on the CNN features), else one CNN per net.
    NatureCnn {
        frame: [usize; 3],
        shared: bool,
    },
}

/// A trunk on the observation, then an MLP head on the trunk's output
/// concatenated with optional extra inputs (the BD estimator's encoder
/// features).
#[derive(Debug)]
pub struct Net {
    pub trunk: Trunk,
    pub head: Mlp,
}

impl Net {
    /// `obs` observation values and `extra` extra inputs → `output`, the
    /// head with `hidden` layers.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        kind: NetKind,
        obs: usize,
        extra: usize,
        hidden: &[usize],
        output: usize,
        act: Activation,
        out_gain: f32,
        rng: &mut ChaCha8Rng,
    ) -> Result<Net> {
        let (trunk, width) = match kind {
            NetKind::Mlp => (Trunk::Flat, obs),
            NetKind::NatureCnn { frame, .. } => (
                Trunk::NatureCnn(NatureCnn::new(frame, rng)?),
                NATURE_FEATURES,
            ),
        };
        let head = Mlp::new(width + extra, hidden, output, act, out_gain, rng)?;
        Ok(Net { trunk, head })
    }

    /// `obs`: `[B, obs]`, `extra`: `[B, extra]` or `None` when there are none.
    pub fn forward(&self, obs: &Tensor, extra: Option<&Tensor>) -> Result<Tensor> {
        let h = match &self.trunk {
            Trunk::Flat => obs.clone(),
            Trunk::NatureCnn(cnn) => cnn.forward(obs)?,
        };
        match extra {
            Some(x) => self.head.forward(&Tensor::cat(&[&h, x], 1)?),
            None => self.head.forward(&h),
        }
    }

    pub fn vars(&self) -> Vec<Var> {
        let mut out = match &self.trunk {
            Trunk::Flat => vec![],
            Trunk::NatureCnn(cnn) => cnn.vars(),
        };
        out.extend(self.head.vars());
        out
    }

    /// The head's tensors as [`Mlp::named`] (so MLP checkpoints keep their
    /// names), after the trunk's.
    pub fn named(&self, prefix: &str, out: &mut Vec<(String, Var)>) {
        if let Trunk::NatureCnn(cnn) = &self.trunk {
            cnn.named(prefix, out);
        }
        self.head.named(prefix, out);
    }
}

/// Adam (as candle-nn's AdamW with weight decay 0), with global-norm
/// gradient clipping and moments that are saved, restored and copied by
/// parameter name ([`Adam::state`], [`Adam::load_state`]).
pub struct Adam {
    /// The parameters' names (as in checkpoints), one per variable.
    pub names: Vec<String>,
    pub vars: Vec<Var>,
    pub m: Vec<Tensor>,
    pub v: Vec<Tensor>,
    pub t: u64,
    pub lr: f64,
    pub eps: f64,
    pub beta1: f64,
    pub beta2: f64,
}

/// An optimizer's state by parameter name: step counts per optimizer and
/// the moments per parameter (`m.<param>`, `v.<param>`), so that a copy or
/// a restore never depends on the order the parameters were listed in;
/// and the backbone's own scalar counters by name (TD3: env steps, updates
/// owed), which travel with it (PBT copies, the resume state).
#[derive(Debug, Clone, Default)]
pub struct OptimizerState {
    /// (optimizer name, steps taken).
    pub steps: Vec<(String, u64)>,
    pub moments: Vec<(String, Tensor)>,
    /// Counter name → value. f64, so a fractional counter is kept exactly
    /// (the resume state stores each as an f64 tensor, not as JSON text);
    /// a count is exact below 2⁵³.
    pub counters: BTreeMap<String, f64>,
}

impl OptimizerState {
    /// Adds `other`'s entries (a backbone with several optimizers).
    pub fn extend(&mut self, other: OptimizerState) {
        self.steps.extend(other.steps);
        self.moments.extend(other.moments);
        self.counters.extend(other.counters);
    }

    /// The counter `name`; its absence is an error that names it.
    pub fn counter(&self, name: &str) -> std::result::Result<f64, String> {
        self.counters
            .get(name)
            .copied()
            .ok_or_else(|| format!("the optimizer state has no counter `{name}`"))
    }

    /// The counters as named one-element f64 tensors (`{prefix}{name}`),
    /// the form a tensors file or message carries them in, exactly.
    pub fn counter_tensors(&self, prefix: &str) -> Result<Vec<(String, Tensor)>> {
        self.counters
            .iter()
            .map(|(n, &v)| Ok((format!("{prefix}{n}"), Tensor::new(&[v], &Device::Cpu)?)))
            .collect()
    }

    /// Reads back one of [`OptimizerState::counter_tensors`].
    pub fn insert_counter(&mut self, name: &str, t: &Tensor) -> std::result::Result<(), String> {
        let v: Vec<f64> = t
            .to_dtype(DType::F64)
            .and_then(|t| t.flatten_all())
            .and_then(|t| t.to_vec1())
            .map_err(|e| format!("the counter `{name}`: {e}"))?;
        let [v] = v[..] else {
            return Err(format!(
                "the counter `{name}` has {} values, expected 1",
                v.len()
            ));
        };
        self.counters.insert(name.to_string(), v);
        Ok(())
    }
}

impl Adam {
    /// An optimizer over the named parameters `named`.
    pub fn new(named: Vec<(String, Var)>, lr: f64, eps: f64) -> Result<Adam> {
        let (names, vars): (Vec<String>, Vec<Var>) = named.into_iter().unzip();
        let m = vars
            .iter()
            .map(|v| v.zeros_like())
            .collect::<Result<Vec<_>>>()?;
        let v = m.clone();
        Ok(Adam {
            names,
            vars,
            m,
            v,
            t: 0,
            lr,
            eps,
            beta1: 0.9,
            beta2: 0.999,
        })
    }

    /// The moments by parameter name and the step count under `optimizer`.
    pub fn state(&self, optimizer: &str) -> OptimizerState {
        let mut moments = Vec::with_capacity(2 * self.names.len());
        for (k, name) in self.names.iter().enumerate() {
            moments.push((format!("m.{name}"), self.m[k].clone()));
            moments.push((format!("v.{name}"), self.v[k].clone()));
        }
        OptimizerState {
            steps: vec![(optimizer.to_string(), self.t)],
            moments,
            counters: BTreeMap::new(),
        }
    }

    /// Restores this optimizer's part of `state` (its step count under
    /// `optimizer`, a moment pair per parameter); errors name what is
    /// missing or has the wrong shape.
    pub fn load_state(
        &mut self,
        optimizer: &str,
        state: &OptimizerState,
    ) -> std::result::Result<(), String> {
        let t = state
            .steps
            .iter()
            .find(|(n, _)| n == optimizer)
            .map(|(_, t)| *t)
            .ok_or_else(|| format!("the step count of optimizer `{optimizer}` is missing"))?;
        let find = |key: &str, like: &Tensor| -> std::result::Result<Tensor, String> {
            let t = state
                .moments
                .iter()
                .find(|(n, _)| n == key)
                .map(|(_, t)| t.clone())
                .ok_or_else(|| format!("optimizer moment `{key}` is missing"))?;
            if t.dims() != like.dims() {
                return Err(format!(
                    "optimizer moment `{key}` has shape {:?}, the parameter {:?}",
                    t.dims(),
                    like.dims()
                ));
            }
            Ok(t)
        };
        let mut m = Vec::with_capacity(self.names.len());
        let mut v = Vec::with_capacity(self.names.len());
        for (k, name) in self.names.iter().enumerate() {
            m.push(find(&format!("m.{name}"), &self.m[k])?);
            v.push(find(&format!("v.{name}"), &self.v[k])?);
        }
        (self.m, self.v, self.t) = (m, v, t);
        Ok(())
    }

    /// One step on `loss`; returns the gradient norm before clipping when
    /// clipping (`max_grad_norm > 0`), else NaN (the norm is not computed).
    pub fn step(&mut self, loss: &Tensor, max_grad_norm: f64) -> Result<f64> {
        let grads = loss.backward()?;
        // A variable's gradient comes out of candle's backward still linked to
        // the forward graph (backward detaches only non-variable nodes), so a
        // moment built from it would keep every step's graph alive through
        // the m/v chain: 12 GB on the default run. Detach it first.
        let gs: Vec<Option<Tensor>> = self
            .vars
            .iter()
            .map(|v| grads.get(v).map(Tensor::detach))
            .collect();
        let mut norm = f64::NAN;
        let mut scale = 1.0;
        if max_grad_norm > 0.0 {
            let mut sq = 0.0f64;
            for g in gs.iter().flatten() {
                sq += g
                    .sqr()?
                    .sum_all()?
                    .to_dtype(DType::F64)?
                    .to_scalar::<f64>()?;
            }
            norm = sq.sqrt();
            if norm > max_grad_norm {
                scale = max_grad_norm / (norm + 1e-6);
            }
        }
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let coefs = crate::train::fused::step::AdamCoefs {
            beta1: b1,
            beta2: b2,
            c1: 1.0 / (1.0 - b1.powi(self.t as i32)),
            c2: 1.0 / (1.0 - b2.powi(self.t as i32)),
            lr: self.lr,
            eps: self.eps,
            scale,
        };
        for (k, g) in gs.into_iter().enumerate() {
            let Some(g) = g else { continue };
            let (m, v) =
                crate::train::fused::step::adam(&self.vars[k], &g, &self.m[k], &self.v[k], coefs)?;
            self.m[k] = m;
            self.v[k] = v;
        }
        Ok(norm)
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_fits_a_constant() {
        let mut rng = rng_for(1, &[]);
        let net = Mlp::new(2, &[8], 1, Activation::Tanh, 1.0, &mut rng).unwrap();
        let mut named = Vec::new();
        net.named("mlp", &mut named);
        let mut opt = Adam::new(named, 1e-2, 1e-8).unwrap();
        let x = Tensor::from_vec(vec![0.5f32, -0.5, 1.0, 0.0], (2, 2), &Device::Cpu).unwrap();
        let loss = |n: &Mlp| {
            n.forward(&x)
                .unwrap()
                .affine(1.0, -3.0)
                .unwrap()
                .sqr()
                .unwrap()
                .mean_all()
                .unwrap()
        };
        let first = loss(&net).to_scalar::<f32>().unwrap();
        for _ in 0..300 {
            let l = loss(&net);
            opt.step(&l, 0.0).unwrap();
        }
        let last = loss(&net).to_scalar::<f32>().unwrap();
        assert!(last < first * 0.01, "{first} -> {last}");
    }

    /// Moments go by parameter name: an optimizer that lists the same
    /// parameters in another order restores them to the right ones, and a
    /// missing or misshapen moment is an error that names it.
    #[test]
    fn adam_state_is_restored_by_name_not_position() {
        let mut rng = rng_for(2, &[]);
        let net = Mlp::new(2, &[3], 1, Activation::Tanh, 1.0, &mut rng).unwrap();
        let mut named = Vec::new();
        net.named("mlp", &mut named);
        let mut a = Adam::new(named.clone(), 1e-2, 1e-8).unwrap();
        let x = Tensor::from_vec(vec![0.5f32, -0.5], (1, 2), &Device::Cpu).unwrap();
        for _ in 0..3 {
            let l = net.forward(&x).unwrap().sqr().unwrap().mean_all().unwrap();
            a.step(&l, 0.0).unwrap();
        }
        let state = a.state("adam");
        assert_eq!(state.steps, [("adam".to_string(), 3)]);
        let mut reversed = named.clone();
        reversed.reverse();
        let mut b = Adam::new(reversed, 1e-2, 1e-8).unwrap();
        b.load_state("adam", &state).unwrap();
        assert_eq!(b.t, 3);
        for (k, name) in b.names.iter().enumerate() {
            let j = a.names.iter().position(|n| n == name).unwrap();
            let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            assert_eq!(flat(&b.m[k]), flat(&a.m[j]), "{name}");
            assert_eq!(flat(&b.v[k]), flat(&a.v[j]), "{name}");
        }
        let mut torn = state.clone();
        torn.moments.retain(|(n, _)| n != "v.mlp.1.b");
        let e = b.load_state("adam", &torn).unwrap_err();
        assert!(e.contains("`v.mlp.1.b` is missing"), "{e}");
        let mut bad = state.clone();
        bad.moments[0].1 = Tensor::zeros(7, DType::F32, &Device::Cpu).unwrap();
        let e = b.load_state("adam", &bad).unwrap_err();
        assert!(e.contains("shape"), "{e}");
        assert!(b
            .load_state("actor", &state)
            .unwrap_err()
            .contains("`actor`"));
    }

    #[test]
    fn seeded_init_is_reproducible() {
        let a = Mlp::new(3, &[4], 2, Activation::Relu, 1.0, &mut rng_for(7, &[1])).unwrap();
        let b = Mlp::new(3, &[4], 2, Activation::Relu, 1.0, &mut rng_for(7, &[1])).unwrap();
        let va = a.layers[0].0.as_tensor().to_vec2::<f32>().unwrap();
        let vb = b.layers[0].0.as_tensor().to_vec2::<f32>().unwrap();
        assert_eq!(va, vb);
    }

    fn frames(b: usize, rng: &mut ChaCha8Rng) -> Tensor {
        let data: Vec<f32> = (0..b * 4 * 84 * 84)
            .map(|_| (unit_f32(rng) * 256.0).floor())
            .collect();
        Tensor::from_vec(data, (b, 4 * 84 * 84), &Device::Cpu).unwrap()
    }

    fn cnn_net(extra: usize, rng: &mut ChaCha8Rng) -> Net {
        let kind = NetKind::NatureCnn {
            frame: [4, 84, 84],
            shared: false,
        };
        Net::new(kind, 4 * 84 * 84, extra, &[], 3, Activation::Relu, 1.0, rng).unwrap()
    }

    #[test]
    fn nature_cnn_shapes() {
        let mut rng = rng_for(2, &[]);
        assert_eq!(NatureCnn::flat_size([4, 84, 84]), Some(3136));
        assert_eq!(NatureCnn::flat_size([4, 35, 84]), None);
        let net = cnn_net(5, &mut rng);
        let x = frames(2, &mut rng);
        let Trunk::NatureCnn(cnn) = &net.trunk else {
            unreachable!()
        };
        assert_eq!(cnn.forward(&x).unwrap().dims(), &[2, 512]);
        let f = Tensor::zeros((2, 5), DType::F32, &Device::Cpu).unwrap();
        assert_eq!(net.forward(&x, Some(&f)).unwrap().dims(), &[2, 3]);
        let mut named = Vec::new();
        net.named("bd_estimator", &mut named);
        let names: Vec<&str> = named.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            [
                "bd_estimator.conv0.w",
                "bd_estimator.conv0.b",
                "bd_estimator.conv1.w",
                "bd_estimator.conv1.b",
                "bd_estimator.conv2.w",
                "bd_estimator.conv2.b",
                "bd_estimator.fc.w",
                "bd_estimator.fc.b",
                "bd_estimator.0.w",
                "bd_estimator.0.b",
            ]
        );
        assert_eq!(named[0].1.dims(), &[32, 4, 8, 8]);
        assert_eq!(named[6].1.dims(), &[3136, 512]);
        assert_eq!(named[8].1.dims(), &[517, 3]);
        assert_eq!(net.vars().len(), named.len());
    }

    #[test]
    fn nature_cnn_adam_step_decreases_a_loss() {
        let mut rng = rng_for(3, &[]);
        let net = cnn_net(0, &mut rng);
        let x = frames(2, &mut rng);
        let mut named = Vec::new();
        net.named("net", &mut named);
        let mut opt = Adam::new(named, 1e-5, 1e-8).unwrap();
        let loss = |n: &Net| {
            n.forward(&x, None)
                .unwrap()
                .affine(1.0, -1.0)
                .unwrap()
                .sqr()
                .unwrap()
                .mean_all()
                .unwrap()
        };
        let first = loss(&net);
        let norm = opt.step(&first, 0.5).unwrap();
        assert!(norm > 0.0);
        // Every parameter, the conv kernels included, got a gradient.
        assert!(opt.m.iter().all(|m| m
            .abs()
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
            > 0.0));
        let (first, second) = (
            first.to_scalar::<f32>().unwrap(),
            loss(&net).to_scalar::<f32>().unwrap(),
        );
        assert!(second < first, "{first} -> {second}");
    }

    #[test]
    fn nature_cnn_checkpoint_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("n.safetensors");
        let a = cnn_net(0, &mut rng_for(4, &[]));
        let b = cnn_net(0, &mut rng_for(5, &[]));
        let mut named = Vec::new();
        a.named("policy", &mut named);
        let tensors: Vec<(String, Tensor)> = named
            .iter()
            .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
            .collect();
        save_tensors(&path, &tensors).unwrap();
        let map = load_tensors(&path).unwrap();
        let mut named_b = Vec::new();
        b.named("policy", &mut named_b);
        for (n, v) in &named_b {
            v.set(&map[n]).unwrap();
        }
        let x = frames(2, &mut rng_for(6, &[]));
        let ya = a.forward(&x, None).unwrap().to_vec2::<f32>().unwrap();
        let yb = b.forward(&x, None).unwrap().to_vec2::<f32>().unwrap();
        assert_eq!(ya, yb);
    }
}
