//! The optimizer's per-parameter updates as one pass each: Adam's moment
//! and weight update, and Polyak averaging of a target network.
//!
//! [`adam`] performs exactly the f32 (or f64) operations, in the same
//! order, that [`crate::train::nn::Adam`] performed as a chain of candle
//! ops (each scalar cast from f64 the way candle's `affine` casts it), so
//! the floats are bit-identical: `tests/train_reference.rs` pins PPO's
//! archives made before this kernel existed.

use super::{with_slice, Result};
use candle_core::{DType, Tensor, Var, WithDType};

/// One step's Adam coefficients, in f64 as the optimizer holds them.
#[derive(Debug, Clone, Copy)]
pub struct AdamCoefs {
    pub beta1: f64,
    pub beta2: f64,
    /// Bias corrections 1 / (1 − βᵗ).
    pub c1: f64,
    pub c2: f64,
    pub lr: f64,
    pub eps: f64,
    /// The gradient's clipping factor (1 when not clipping).
    pub scale: f64,
}

/// Updates `w` in place from its gradient `g` and returns the new moments
/// (m, v): `m ← β1·m + (1−β1)·g`, `v ← β2·v + (1−β2)·g²`,
/// `w ← w − (c1·lr·m) / (sqrt(c2·v) + eps)`.
pub fn adam(w: &Var, g: &Tensor, m: &Tensor, v: &Tensor, k: AdamCoefs) -> Result<(Tensor, Tensor)> {
    match w.dtype() {
        DType::F32 => adam_typed::<f32>(w, g, m, v, k),
        DType::F64 => adam_typed::<f64>(w, g, m, v, k),
        d => candle_core::bail!("fused Adam: unsupported dtype {d:?}"),
    }
}

fn adam_typed<T: Float>(
    w: &Var,
    g: &Tensor,
    m: &Tensor,
    v: &Tensor,
    k: AdamCoefs,
) -> Result<(Tensor, Tensor)> {
    let n = w.elem_count();
    if [g, m, v].iter().any(|t| t.elem_count() != n) {
        candle_core::bail!("fused Adam: a gradient or moment of the wrong size");
    }
    // candle's `x * c` is `affine(c, 0)`, i.e. `x * T(c) + T(0)`; the `+ 0`
    // is kept (it turns −0 into +0, as candle's did). Scaling g by 1 when
    // not clipping changes no bit of the result: g enters only through
    // `g * (1 − β1) + 0` and `g² * (1 − β2) + 0`, where ±0 give +0 alike.
    let c = T::from_f64;
    let (zero, one) = (c(0.0), c(1.0));
    let (b1, nb1, b2, nb2) = (c(k.beta1), c(1.0 - k.beta1), c(k.beta2), c(1.0 - k.beta2));
    let (c2, step, eps, scale) = (c(k.c2), c(k.c1 * k.lr), c(k.eps), c(k.scale));
    let mut m_new = with_slice::<T, _>(m, |m| Ok(m.to_vec()))?;
    let mut v_new = with_slice::<T, _>(v, |v| Ok(v.to_vec()))?;
    let mut w_new = with_slice::<T, _>(w.as_tensor(), |w| Ok(w.to_vec()))?;
    // One loop of selects and arithmetic over four slices: it vectorizes
    // (sqrt and division included), which is what makes it cheap.
    with_slice::<T, _>(g, |g| {
        let moments = m_new.iter_mut().zip(v_new.iter_mut());
        for (((m, v), w), &g) in moments.zip(w_new.iter_mut()).zip(g) {
            let g = g * scale + zero;
            *m = (*m * b1 + zero) + (g * nb1 + zero);
            *v = (*v * b2 + zero) + ((g * g) * nb2 + zero);
            let denom = (*v * c2 + zero).sqrt() * one + eps;
            *w -= (*m * step + zero) / denom;
        }
        Ok(())
    })?;
    let shape = w.shape().clone();
    w.set(&Tensor::from_vec(w_new, shape.clone(), w.device())?)?;
    Ok((
        Tensor::from_vec(m_new, shape.clone(), w.device())?,
        Tensor::from_vec(v_new, shape, w.device())?,
    ))
}

/// The float types the kernels run in, with their own `sqrt` (f32's is
/// the one candle's `sqrt` op calls, so results stay bit-identical).
trait Float: WithDType {
    fn sqrt(self) -> Self;
}

impl Float for f32 {
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }
}

impl Float for f64 {
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
}

/// Polyak averaging in one pass: `target ← τ·online + (1 − τ)·target`.
pub fn polyak(target: &Var, online: &Tensor, tau: f64) -> Result<()> {
    match target.dtype() {
        DType::F32 => polyak_typed::<f32>(target, online, tau),
        DType::F64 => polyak_typed::<f64>(target, online, tau),
        d => candle_core::bail!("fused Polyak: unsupported dtype {d:?}"),
    }
}

fn polyak_typed<T: WithDType>(target: &Var, online: &Tensor, tau: f64) -> Result<()> {
    if online.elem_count() != target.elem_count() {
        candle_core::bail!("Polyak averaging of differently sized parameters");
    }
    let (a, b) = (T::from_f64(tau), T::from_f64(1.0 - tau));
    let mixed = with_slice::<T, _>(online, |o| {
        with_slice::<T, _>(target.as_tensor(), |t| {
            Ok(o.iter()
                .zip(t)
                .map(|(&o, &t)| o * a + t * b)
                .collect::<Vec<T>>())
        })
    })?;
    target.set(&Tensor::from_vec(
        mixed,
        target.shape().clone(),
        target.device(),
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn tensor(n: usize, phase: f64, dtype: DType) -> Tensor {
        let data: Vec<f64> = (0..n).map(|i| ((i as f64 + phase) * 1.3).sin()).collect();
        Tensor::from_vec(data, (n / 4, 4), &Device::Cpu)
            .unwrap()
            .to_dtype(dtype)
            .unwrap()
    }

    /// Adam's update as the chain of candle ops it was before this kernel.
    fn candle_chain(w: &Var, g: &Tensor, m: &Tensor, v: &Tensor, k: AdamCoefs) -> (Tensor, Tensor) {
        let g = if k.scale != 1.0 {
            g.affine(k.scale, 0.0).unwrap()
        } else {
            g.clone()
        };
        let m = ((m * k.beta1).unwrap() + (&g * (1.0 - k.beta1)).unwrap()).unwrap();
        let v = ((v * k.beta2).unwrap() + (g.sqr().unwrap() * (1.0 - k.beta2)).unwrap()).unwrap();
        let denom = ((&v * k.c2).unwrap().sqrt().unwrap() + k.eps).unwrap();
        let upd = ((&m * (k.c1 * k.lr)).unwrap() / denom).unwrap();
        w.set(&w.as_tensor().sub(&upd).unwrap()).unwrap();
        (m, v)
    }

    fn bits(t: &Tensor) -> Vec<u64> {
        let t = t.flatten_all().unwrap();
        match t.dtype() {
            DType::F32 => t
                .to_vec1::<f32>()
                .unwrap()
                .iter()
                .map(|x| x.to_bits() as u64)
                .collect(),
            _ => t
                .to_vec1::<f64>()
                .unwrap()
                .iter()
                .map(|x| x.to_bits())
                .collect(),
        }
    }

    #[test]
    fn adam_is_bit_identical_to_the_candle_op_chain() {
        for dtype in [DType::F32, DType::F64] {
            for scale in [1.0, 0.37] {
                let k = AdamCoefs {
                    beta1: 0.9,
                    beta2: 0.999,
                    c1: 1.0 / (1.0 - 0.9f64.powi(3)),
                    c2: 1.0 / (1.0 - 0.999f64.powi(3)),
                    lr: 3e-4,
                    eps: 1e-8,
                    scale,
                };
                let (g, m, v) = (
                    tensor(64, 0.0, dtype),
                    tensor(64, 1.0, dtype),
                    tensor(64, 2.0, dtype).sqr().unwrap(),
                );
                let w_fused = Var::from_tensor(&tensor(64, 3.0, dtype)).unwrap();
                let w_chain = Var::from_tensor(&tensor(64, 3.0, dtype)).unwrap();
                let (m1, v1) = adam(&w_fused, &g, &m, &v, k).unwrap();
                let (m2, v2) = candle_chain(&w_chain, &g, &m, &v, k);
                assert_eq!(bits(&m1), bits(&m2), "{dtype:?} m");
                assert_eq!(bits(&v1), bits(&v2), "{dtype:?} v");
                assert_eq!(
                    bits(w_fused.as_tensor()),
                    bits(w_chain.as_tensor()),
                    "{dtype:?} w"
                );
                assert_ne!(
                    bits(w_fused.as_tensor()),
                    bits(&tensor(64, 3.0, dtype)),
                    "w moved"
                );
            }
        }
    }

    #[test]
    fn polyak_mixes_and_rejects_a_size_mismatch() {
        let target = Var::from_tensor(&tensor(8, 0.0, DType::F64)).unwrap();
        let online = tensor(8, 5.0, DType::F64);
        let before: Vec<f64> = target.flatten_all().unwrap().to_vec1().unwrap();
        polyak(&target, &online, 0.25).unwrap();
        let after: Vec<f64> = target.flatten_all().unwrap().to_vec1().unwrap();
        let o: Vec<f64> = online.flatten_all().unwrap().to_vec1().unwrap();
        for i in 0..8 {
            assert!((after[i] - (0.25 * o[i] + 0.75 * before[i])).abs() < 1e-15);
        }
        assert!(polyak(&target, &tensor(4, 0.0, DType::F64), 0.5).is_err());
        let w = Var::from_tensor(&tensor(8, 0.0, DType::F64)).unwrap();
        let k = AdamCoefs {
            beta1: 0.9,
            beta2: 0.999,
            c1: 1.0,
            c2: 1.0,
            lr: 1.0,
            eps: 1e-8,
            scale: 1.0,
        };
        assert!(adam(&w, &tensor(4, 0.0, DType::F64), &online, &online, k).is_err());
    }
}
