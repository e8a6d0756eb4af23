//! The fused dense layer, `act(x·W + b)`, as one candle custom op: the
//! forward is one `gemm` call onto the broadcast bias and one pass for the
//! activation; the backward is one pass for the activation's derivative,
//! two `gemm` calls (∂x, ∂W) and one column sum (∂b), each made only for an
//! argument that needs a gradient.
//!
//! Why: the same layer through candle's generic graph (matmul, broadcast
//! add, activation) costs about fifteen passes over the batch, each with an
//! allocation, and candle sums the bias gradient over the batch dimension
//! with a strided index loop (a division per element): `perf` put 38 % of a
//! TD3 update on Hopper in the gemm kernels and most of the rest in those
//! passes. TD3's networks and PPO's heads use this op.
//!
//! The matrix products are the `gemm` crate's, the one candle's own CPU
//! matmul calls, with the same thread rule (`RAYON_NUM_THREADS`).

use super::{with_slice, with_view, Result, View};
use crate::train::config::Activation;
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor, WithDType};

/// A layer's activation; `Linear` for an output layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    Linear,
    Relu,
    Tanh,
}

impl From<Activation> for Act {
    fn from(a: Activation) -> Act {
        match a {
            Activation::Relu => Act::Relu,
            Activation::Tanh => Act::Tanh,
        }
    }
}

/// `act(x·W + b)` for `x` `[B, in]`, `W` `[in, out]`, `b` `[out]`, all f32
/// or all f64 on the CPU. Differentiable in all three.
pub fn dense(x: &Tensor, w: &Tensor, b: &Tensor, act: Act) -> Result<Tensor> {
    x.apply_op3(w, b, Dense(act))
}

struct Dense(Act);

impl CustomOp3 for Dense {
    fn name(&self) -> &'static str {
        "dense"
    }

    fn cpu_fwd(
        &self,
        x: &CpuStorage,
        lx: &Layout,
        w: &CpuStorage,
        lw: &Layout,
        b: &CpuStorage,
        lb: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        match (x, w, b) {
            (CpuStorage::F32(x), CpuStorage::F32(w), CpuStorage::F32(b)) => {
                let (y, shape) = forward(self.0, (x, lx), (w, lw), (b, lb))?;
                Ok((CpuStorage::F32(y), shape))
            }
            (CpuStorage::F64(x), CpuStorage::F64(w), CpuStorage::F64(b)) => {
                let (y, shape) = forward(self.0, (x, lx), (w, lw), (b, lb))?;
                Ok((CpuStorage::F64(y), shape))
            }
            _ => candle_core::bail!("dense: x, W and b must all be f32 or all f64"),
        }
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        b: &Tensor,
        y: &Tensor,
        dy: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        match x.dtype() {
            DType::F32 => backward::<f32>(self.0, x, w, b, y, dy),
            DType::F64 => backward::<f64>(self.0, x, w, b, y, dy),
            d => candle_core::bail!("dense: unsupported dtype {d:?}"),
        }
    }
}

/// `dst` (row-major `lhs.rows × rhs.cols`) = `lhs · rhs`, or `dst + lhs · rhs`
/// when `accumulate`.
pub(super) fn gemm_into<T: WithDType>(
    dst: &mut [T],
    lhs: View<T>,
    rhs: View<T>,
    accumulate: bool,
) -> Result<()> {
    let (m, k, n) = (lhs.rows, lhs.cols, rhs.cols);
    if rhs.rows != k || dst.len() != m * n {
        candle_core::bail!("dense: shapes [{m}, {k}] · [{}, {n}]", rhs.rows);
    }
    if !matches!(T::DTYPE, DType::F32 | DType::F64) {
        candle_core::bail!("dense: unsupported dtype {:?}", T::DTYPE);
    }
    if m * n == 0 {
        return Ok(());
    }
    let threads = candle_core::utils::get_num_threads();
    let parallelism = if threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    let one = T::from_f64(1.0);
    let alpha = if accumulate { one } else { T::from_f64(0.0) };
    // SAFETY: `View::of` checked that every (row, col) of `lhs` and `rhs`
    // lies in its slice, `dst` holds exactly m × n elements written
    // row-major (row stride n, column stride 1), and T is f32 or f64, the
    // types `gemm` dispatches on.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.cs as isize,
            lhs.rs as isize,
            rhs.data.as_ptr(),
            rhs.cs as isize,
            rhs.rs as isize,
            alpha,
            one,
            false,
            false,
            false,
            parallelism,
        );
    }
    Ok(())
}

type Arg<'a, T> = (&'a [T], &'a Layout);

/// The layer's float types, each with its tanh over a slice.
pub trait Tanh: WithDType {
    fn tanh_in_place(y: &mut [Self]);
}

/// f32: the ratio of an odd degree-13 and an even degree-6 polynomial on
/// x clamped to ±7.9053 (where it is an ulp from ±1), Eigen's and ONNX
/// Runtime's float tanh: within 5e-7 of the true value (checked over a
/// dense grid in the tests), and plain arithmetic and selects, so it
/// vectorizes. Why: libm's scalar tanh (through expm1) was half of a
/// CartPole PPO update's time (`perf`, 64-64 tanh heads).
impl Tanh for f32 {
    fn tanh_in_place(y: &mut [f32]) {
        const CLAMP: f32 = 7.905_311;
        const P: [f32; 7] = [
            -2.760_768_5e-16,
            2.000_188e-13,
            -8.604_672e-11,
            5.122_297e-8,
            1.485_722_4e-5,
            6.372_619e-4,
            4.893_524_6e-3,
        ];
        const Q: [f32; 4] = [1.198_258_4e-6, 1.185_347_1e-4, 2.268_434_6e-3, 4.893_525e-3];
        for v in y.iter_mut() {
            // clamp keeps NaN, so a diverged network shows as one.
            let x = v.clamp(-CLAMP, CLAMP);
            let x2 = x * x;
            let p = P[1..].iter().fold(P[0], |acc, &c| acc * x2 + c) * x;
            let q = Q[1..].iter().fold(Q[0], |acc, &c| acc * x2 + c);
            *v = p / q;
        }
    }
}

/// f64 (the tests' reference precision): libm's.
impl Tanh for f64 {
    fn tanh_in_place(y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = v.tanh());
    }
}

fn forward<T: Tanh>(act: Act, x: Arg<T>, w: Arg<T>, b: Arg<T>) -> Result<(Vec<T>, Shape)> {
    let (x, w, b) = (
        View::of(x.0, x.1)?,
        View::of(w.0, w.1)?,
        View::of(b.0, b.1)?,
    );
    if b.rows != 1 || b.cols != w.cols {
        candle_core::bail!("dense: bias of {} for {} outputs", b.rows * b.cols, w.cols);
    }
    let bias = b.to_vec();
    let mut y = Vec::with_capacity(x.rows * w.cols);
    for _ in 0..x.rows {
        y.extend_from_slice(&bias);
    }
    gemm_into(&mut y, x, w, true)?;
    let zero = T::from_f64(0.0);
    match act {
        Act::Linear => {}
        // A select, not a branch, so that it vectorizes (a branch on the
        // sign mispredicts half the time); NaN stays NaN, so a diverged
        // network shows as one.
        Act::Relu => y
            .iter_mut()
            .for_each(|v| *v = if *v < zero { zero } else { *v }),
        Act::Tanh => T::tanh_in_place(&mut y),
    }
    Ok((y, Shape::from((x.rows, w.cols))))
}

/// ∂L/∂z from ∂L/∂y and the output y (each activation's derivative is a
/// function of its output: relu' = [y > 0], tanh' = 1 − y²).
fn pre_activation_grad<T: WithDType>(act: Act, y: &Tensor, dy: &Tensor) -> Result<Vec<T>> {
    if act == Act::Linear {
        return with_slice::<T, _>(dy, |v| Ok(v.to_vec()));
    }
    // One pass reading dy and y in place (both are contiguous in practice),
    // selects and products only, so it vectorizes.
    let (zero, one) = (T::from_f64(0.0), T::from_f64(1.0));
    with_slice::<T, _>(dy, |dy| {
        with_slice::<T, _>(y, |y| {
            let pairs = dy.iter().zip(y);
            Ok(match act {
                Act::Relu => pairs
                    .map(|(&g, &y)| if y > zero { g } else { zero })
                    .collect(),
                _ => pairs.map(|(&g, &y)| g * (one - y * y)).collect(),
            })
        })
    })
}

fn backward<T: WithDType>(
    act: Act,
    x: &Tensor,
    w: &Tensor,
    b: &Tensor,
    y: &Tensor,
    dy: &Tensor,
) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
    let (batch, out) = y.dims2()?;
    let dz = pre_activation_grad::<T>(act, y, dy)?;
    let dz_view = View::row_major(&dz, batch, out);
    let dx = match x.track_op() {
        true => Some(with_view::<T, _>(w, |w| {
            let mut dx = vec![T::from_f64(0.0); batch * w.rows];
            gemm_into(&mut dx, dz_view, w.t(), false)?;
            Tensor::from_vec(dx, (batch, w.rows), x.device())
        })?),
        false => None,
    };
    let dw = match w.track_op() {
        true => Some(with_view::<T, _>(x, |x| {
            let mut dw = vec![T::from_f64(0.0); x.cols * out];
            gemm_into(&mut dw, x.t(), dz_view, false)?;
            Tensor::from_vec(dw, (x.cols, out), w.device())
        })?),
        false => None,
    };
    let db = match b.track_op() {
        true => {
            let mut db = vec![T::from_f64(0.0); out];
            for row in dz.chunks_exact(out) {
                db.iter_mut().zip(row).for_each(|(s, &g)| *s += g);
            }
            Some(Tensor::from_vec(db, out, b.device())?)
        }
        false => None,
    };
    Ok((dx, dw, db))
}

#[cfg(test)]
#[path = "dense_tests.rs"]
mod tests;
