//! The fused convolution layer, `act(conv(x, K) + b)` (no padding, one
//! stride for both axes, NCHW), as one candle custom op on im2col and the
//! `gemm` crate: per sample, the forward unfolds the input into a
//! `[C·k·k, P]` column matrix (P = output pixels) and makes one `gemm` call
//! onto the broadcast bias, then one pass for the activation; the backward
//! is one pass for the activation's derivative, then per sample one `gemm`
//! for ∂K (accumulated over the batch), one for the columns' gradient
//! folded back into ∂x (only when x needs one: never for the first layer,
//! whose input is the observation), and a row sum for ∂b.
//!
//! Why: candle's CPU conv2d backward goes through a transposed convolution
//! for ∂x and a second convolution over permuted copies for ∂K, with an
//! allocation and a pass per broadcast, bias and activation op; on the
//! Nature CNN that made PPO's learning step 95 % of a Boxing round
//! (issue 21). The matrix products here are the same `gemm` kernels
//! candle's matmul calls, with the same thread rule (`RAYON_NUM_THREADS`).

use super::dense::{gemm_into, pre_activation_grad};
use super::{with_slice, Act, Result, View};
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor, WithDType};

/// `act(conv2d(x, k, stride) + b)` for `x` `[B, C, H, W]`, `k`
/// `[O, C, kh, kw]` (square), `b` `[O]`, all f32 or all f64 on the CPU,
/// no padding. Differentiable in all three; `act` is `Linear` or `Relu`.
pub fn conv2d(x: &Tensor, k: &Tensor, b: &Tensor, stride: usize, act: Act) -> Result<Tensor> {
    if act == Act::Tanh {
        candle_core::bail!("conv2d: the fused convolution has no tanh");
    }
    if stride == 0 {
        candle_core::bail!("conv2d: stride 0");
    }
    // A strided view (a permuted or sliced input) is copied once here, by
    // candle's differentiable `contiguous`, so the kernels read rows.
    let (x, k, b) = (x.contiguous()?, k.contiguous()?, b.contiguous()?);
    x.apply_op3(&k, &b, Conv { stride, act })
}

struct Conv {
    stride: usize,
    act: Act,
}

/// One layer's sizes: input `[c, h, w]`, `o` kernels of `k × k`, stride `s`,
/// output `[o, oh, ow]`.
#[derive(Debug, Clone, Copy)]
struct Geom {
    batch: usize,
    c: usize,
    h: usize,
    w: usize,
    o: usize,
    k: usize,
    s: usize,
    oh: usize,
    ow: usize,
}

impl Geom {
    fn new(x: &[usize], k: &[usize], b: &[usize], s: usize) -> Result<Geom> {
        let (&[batch, c, h, w], &[o, kc, kh, kw], &[bo]) = (x, k, b) else {
            candle_core::bail!(
                "conv2d: expected x [B, C, H, W], kernel [O, C, k, k], bias [O]; got {x:?}, {k:?}, {b:?}"
            );
        };
        if kc != c || kh != kw || bo != o {
            candle_core::bail!("conv2d: input {x:?}, kernel {k:?} and bias {b:?} do not fit");
        }
        if c == 0 || o == 0 {
            candle_core::bail!("conv2d: no input or output channels ({x:?}, {k:?})");
        }
        if kh == 0 || h < kh || w < kw {
            candle_core::bail!("conv2d: a {kh}×{kw} kernel on a {h}×{w} input");
        }
        let (oh, ow) = ((h - kh) / s + 1, (w - kw) / s + 1);
        Ok(Geom {
            batch,
            c,
            h,
            w,
            o,
            k: kh,
            s,
            oh,
            ow,
        })
    }

    /// Output pixels per channel.
    fn pixels(&self) -> usize {
        self.oh * self.ow
    }

    /// Rows of the column matrix (one kernel's weights).
    fn patch(&self) -> usize {
        self.c * self.k * self.k
    }

    fn sample_in(&self) -> usize {
        self.c * self.h * self.w
    }

    fn sample_out(&self) -> usize {
        self.o * self.pixels()
    }

    /// For each column-matrix row `(c, ki, kj)` and output row `oh`: the
    /// offset of its first input element and of its first column entry;
    /// output column `ow` then reads input `src + ow·s`.
    fn runs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let (k, p) = (self.k, self.pixels());
        (0..self.patch()).flat_map(move |row| {
            let (c, ki, kj) = (row / (k * k), row / k % k, row % k);
            (0..self.oh).map(move |oh| {
                let src = (c * self.h + oh * self.s + ki) * self.w + kj;
                (src, row * p + oh * self.ow)
            })
        })
    }

    /// Unfolds one sample `x` (`[C, H, W]`) into `cols` (`[C·k·k, P]`).
    fn im2col<T: Copy>(&self, x: &[T], cols: &mut [T]) {
        let (ow, s) = (self.ow, self.s);
        for (src, dst) in self.runs() {
            let out = &mut cols[dst..dst + ow];
            if s == 1 {
                out.copy_from_slice(&x[src..src + ow]);
            } else {
                out.iter_mut()
                    .enumerate()
                    .for_each(|(j, v)| *v = x[src + j * s]);
            }
        }
    }

    /// Adds the column gradient `cols` back onto one sample's `dx`.
    fn col2im_add<T: WithDType>(&self, cols: &[T], dx: &mut [T]) {
        let (ow, s) = (self.ow, self.s);
        for (src, dst) in self.runs() {
            for (j, &g) in cols[dst..dst + ow].iter().enumerate() {
                dx[src + j * s] += g;
            }
        }
    }
}

/// A contiguous layout's elements (`conv2d` made every argument contiguous).
fn ordered<'a, T: Copy>(data: &'a [T], l: &Layout) -> Result<&'a [T]> {
    let Some((start, end)) = l.contiguous_offsets() else {
        candle_core::bail!("conv2d: a strided argument reached the kernel");
    };
    match data.get(start..end) {
        Some(d) => Ok(d),
        None => candle_core::bail!("conv2d: a layout past its storage"),
    }
}

impl CustomOp3 for Conv {
    fn name(&self) -> &'static str {
        "conv2d"
    }

    fn cpu_fwd(
        &self,
        x: &CpuStorage,
        lx: &Layout,
        k: &CpuStorage,
        lk: &Layout,
        b: &CpuStorage,
        lb: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let g = Geom::new(lx.dims(), lk.dims(), lb.dims(), self.stride)?;
        let shape = Shape::from((g.batch, g.o, g.oh, g.ow));
        match (x, k, b) {
            (CpuStorage::F32(x), CpuStorage::F32(k), CpuStorage::F32(b)) => {
                let (x, k, b) = (ordered(x, lx)?, ordered(k, lk)?, ordered(b, lb)?);
                Ok((CpuStorage::F32(forward(g, self.act, x, k, b)?), shape))
            }
            (CpuStorage::F64(x), CpuStorage::F64(k), CpuStorage::F64(b)) => {
                let (x, k, b) = (ordered(x, lx)?, ordered(k, lk)?, ordered(b, lb)?);
                Ok((CpuStorage::F64(forward(g, self.act, x, k, b)?), shape))
            }
            _ => candle_core::bail!("conv2d: x, kernel and bias must all be f32 or all f64"),
        }
    }

    fn bwd(
        &self,
        x: &Tensor,
        k: &Tensor,
        b: &Tensor,
        y: &Tensor,
        dy: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let g = Geom::new(x.dims(), k.dims(), b.dims(), self.stride)?;
        match x.dtype() {
            DType::F32 => backward::<f32>(g, self.act, x, k, b, y, dy),
            DType::F64 => backward::<f64>(g, self.act, x, k, b, y, dy),
            d => candle_core::bail!("conv2d: unsupported dtype {d:?}"),
        }
    }
}

fn forward<T: WithDType>(g: Geom, act: Act, x: &[T], k: &[T], b: &[T]) -> Result<Vec<T>> {
    let (p, patch) = (g.pixels(), g.patch());
    let kernels = View::row_major(k, g.o, patch);
    let mut cols = vec![T::from_f64(0.0); patch * p];
    let mut y = Vec::with_capacity(g.batch * g.sample_out());
    for &bias in b.iter().cycle().take(g.batch * g.o) {
        y.extend(std::iter::repeat_n(bias, p));
    }
    let chunks = y.chunks_exact_mut(g.sample_out());
    for (xs, ys) in x.chunks_exact(g.sample_in()).zip(chunks) {
        g.im2col(xs, &mut cols);
        gemm_into(ys, kernels, View::row_major(&cols, patch, p), true)?;
    }
    if act == Act::Relu {
        // A select, not a branch (it vectorizes); NaN stays NaN.
        let zero = T::from_f64(0.0);
        y.iter_mut()
            .for_each(|v| *v = if *v < zero { zero } else { *v });
    }
    Ok(y)
}

fn backward<T: WithDType>(
    g: Geom,
    act: Act,
    x: &Tensor,
    k: &Tensor,
    b: &Tensor,
    y: &Tensor,
    dy: &Tensor,
) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
    let (p, patch, zero) = (g.pixels(), g.patch(), T::from_f64(0.0));
    let dz = pre_activation_grad::<T>(act, y, dy)?;
    let samples = dz.chunks_exact(g.sample_out());
    let db = match b.track_op() {
        true => {
            let mut db = vec![zero; g.o];
            // dz is [B, O, P]: row i is channel i mod O of some sample.
            for (i, row) in dz.chunks_exact(p).enumerate() {
                db[i % g.o] += row.iter().fold(zero, |a, &v| a + v);
            }
            Some(Tensor::from_vec(db, g.o, b.device())?)
        }
        false => None,
    };
    let dk = match k.track_op() {
        true => Some(with_slice::<T, _>(x, |x| {
            let mut dk = vec![zero; g.o * patch];
            let mut cols = vec![zero; patch * p];
            for (i, (xs, dzs)) in x
                .chunks_exact(g.sample_in())
                .zip(samples.clone())
                .enumerate()
            {
                g.im2col(xs, &mut cols);
                let cols_t = View::row_major(&cols, patch, p).t();
                gemm_into(&mut dk, View::row_major(dzs, g.o, p), cols_t, i > 0)?;
            }
            Tensor::from_vec(dk, k.shape().clone(), k.device())
        })?),
        false => None,
    };
    let dx = match x.track_op() {
        true => Some(with_slice::<T, _>(k, |k| {
            let kernels_t = View::row_major(k, g.o, patch).t();
            let mut dx = vec![zero; g.batch * g.sample_in()];
            let mut cols = vec![zero; patch * p];
            for (dxs, dzs) in dx.chunks_exact_mut(g.sample_in()).zip(samples) {
                gemm_into(&mut cols, kernels_t, View::row_major(dzs, g.o, p), false)?;
                g.col2im_add(&cols, dxs);
            }
            Tensor::from_vec(dx, x.shape().clone(), x.device())
        })?),
        false => None,
    };
    Ok((dx, dk, db))
}

#[cfg(test)]
#[path = "conv_tests.rs"]
mod tests;
