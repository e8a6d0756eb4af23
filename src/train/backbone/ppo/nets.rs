//! PPO's networks: an MLP head on a trunk, the trunk either nothing (the
//! observation vector) or the Nature-DQN CNN for stacked frames.

use crate::train::backbone::{ActSpace, Dims};
use crate::train::config::TrainConfig;
use crate::train::nn::fused::{conv2d_ordered, dense, Act, Order};
use crate::train::nn::{uniform_var, Activation, Mlp, Result};
use candle_core::{DType, Device, Tensor, Var};
use rand::rngs::ChaCha8Rng;

/// One PPO agent's network shapes: the run's [`Dims`] and the sizes of
/// `network:` (policy and value) and `bd_estimator:` (V_B).
#[derive(Debug, Clone)]
pub struct AgentShape {
    pub obs: usize,
    /// Encoder features.
    pub feats: usize,
    /// BD entries (L).
    pub bds: usize,
    pub space: ActSpace,
    /// Hidden widths and activation of the policy and value heads.
    pub hidden: Vec<usize>,
    pub act: Activation,
    /// Hidden widths and activation of V_B (`bd_estimator:`; the
    /// network's when absent).
    pub bd_hidden: Vec<usize>,
    pub bd_act: Activation,
    pub kind: NetKind,
}

impl AgentShape {
    pub fn new(dims: Dims, cfg: &TrainConfig) -> AgentShape {
        let hidden: Vec<usize> = cfg.network.hidden.iter().map(|c| c.0).collect();
        let bd = &cfg.bd_estimator;
        AgentShape {
            obs: dims.obs,
            feats: dims.feats,
            bds: dims.bds,
            space: dims.space,
            bd_hidden: bd
                .hidden
                .as_ref()
                .map_or_else(|| hidden.clone(), |h| h.iter().map(|c| c.0).collect()),
            bd_act: bd.activation.unwrap_or(cfg.network.activation),
            hidden,
            act: cfg.network.activation,
            kind: cfg.network.net_kind(),
        }
    }
}

/// The Nature-DQN trunk (Mnih et al. 2015): `[C, H, W]` frames in 0–255
/// (scaled by 1/255 here) → conv 32 8×8 /4 → ReLU → conv 64 4×4 /2 → ReLU →
/// conv 64 3×3 /1 → ReLU → flatten → linear 512 → ReLU, each layer one
/// fused op (`nn::fused::conv2d_ordered`, `nn::fused::dense`). Between the
/// convolutions the activations are NHWC, the order the fused layer writes
/// and reads fastest; the frames come in NCHW and the last convolution
/// writes NCHW, so the 512-unit layer's weight rows (and the checkpoints
/// that hold them) keep the (channel, row, column) order.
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
        let mut h = x.reshape((x.dim(0)?, c, h, w))?;
        let last = self.convs.len() - 1;
        let mut order = Order::Nchw;
        for (i, (k, b, s)) in self.convs.iter().enumerate() {
            // conv(x/255, K) = conv(x, K/255): the frames' scale goes onto
            // the first kernel (8k numbers, differentiable) instead of a
            // pass over the batch of frames (7M numbers at mini-batch 256).
            let k = match i {
                0 => (k.as_tensor() * (1.0 / 255.0))?,
                _ => k.as_tensor().clone(),
            };
            let out = if i == last { Order::Nchw } else { Order::Nhwc };
            h = conv2d_ordered(&h, &k, b.as_tensor(), *s, Act::Relu, [order, out])?;
            order = out;
        }
        dense(
            &h.flatten_from(1)?,
            self.fc.0.as_tensor(),
            self.fc.1.as_tensor(),
            Act::Relu,
        )
    }

    /// [`NatureCnn::forward`] through candle's generic ops (its conv2d,
    /// matmul and broadcasts): the fused layers' reference in tests.
    #[cfg(test)]
    pub fn forward_graph(&self, x: &Tensor) -> Result<Tensor> {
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

/// The network kind, as [`crate::train::config::NetworkConfig`] gives it.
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
    /// The head runs on the fused dense layer (`nn::fused`): a few `gemm`
    /// calls and single passes per layer instead of candle's generic graph.
    pub fn forward(&self, obs: &Tensor, extra: Option<&Tensor>) -> Result<Tensor> {
        let h = match &self.trunk {
            Trunk::Flat => obs.clone(),
            Trunk::NatureCnn(cnn) => cnn.forward(obs)?,
        };
        match extra {
            Some(x) => self.head.forward_fused(&Tensor::cat(&[&h, x], 1)?, false),
            None => self.head.forward_fused(&h, false),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::nn::{load_tensors, rng_for, save_tensors, unit_f32, Adam};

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
    fn the_fused_trunk_equals_candles_graph_in_values_and_gradients() {
        let mut rng = rng_for(8, &[]);
        let Trunk::NatureCnn(cnn) = cnn_net(0, &mut rng).trunk else {
            unreachable!()
        };
        let x = frames(2, &mut rng);
        let (fused, graph) = (cnn.forward(&x).unwrap(), cnn.forward_graph(&x).unwrap());
        let rel = |a: &Tensor, b: &Tensor| -> f32 {
            let scale = b
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            let d = (a - b).unwrap().abs().unwrap().max_all().unwrap();
            d.to_scalar::<f32>().unwrap() / scale.max(1e-12)
        };
        assert!(rel(&fused, &graph) < 1e-5, "forward");
        let weights = Tensor::from_vec(
            (0..2 * NATURE_FEATURES)
                .map(|i| (i as f32 * 0.37).sin())
                .collect(),
            (2, NATURE_FEATURES),
            &Device::Cpu,
        )
        .unwrap();
        let loss = |y: Tensor| (y * &weights).unwrap().sum_all().unwrap();
        let (gf, gg) = (
            loss(fused).backward().unwrap(),
            loss(graph).backward().unwrap(),
        );
        for v in cnn.vars() {
            let (a, b) = (gf.get(&v).unwrap(), gg.get(&v).unwrap());
            assert!(rel(a, b) < 1e-4, "gradient of {:?}", v.dims());
        }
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
