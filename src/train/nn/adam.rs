//! Adam with moments by parameter name (saved, restored and copied by
//! name, never by position) and global-norm gradient clipping; its
//! per-parameter update is the fused one-pass kernel.

use super::Result;
use candle_core::{DType, Device, Tensor, Var};
use std::collections::BTreeMap;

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
        let coefs = super::fused::step::AdamCoefs {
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
                super::fused::step::adam(&self.vars[k], &g, &self.m[k], &self.v[k], coefs)?;
            self.m[k] = m;
            self.v[k] = v;
        }
        Ok(norm)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::nn::{rng_for, Activation, Mlp};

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
}
