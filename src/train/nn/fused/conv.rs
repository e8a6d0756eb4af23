//! The fused convolution layer, `act(conv(x, K) + b)` (no padding, one
//! stride for both axes, NCHW), as one candle custom op on im2col and the
//! `gemm` crate, a block of samples per `gemm` call.
//!
//! Forward, per block of `nb` samples: im2col writes one row per output
//! pixel (`[nb·P, C·k·k]`, P = output pixels per sample; each row is C·k
//! runs of k consecutive input elements, copied as fixed-size moves for the
//! Nature CNN's k = 8, 4, 3), one `gemm` multiplies it by Kᵀ into a
//! pixel-major `[nb·P, O]` block, and one pass writes the NCHW output from
//! that block with the bias and the activation applied. Backward, per
//! block: one pass turns ∂y (NCHW) into the pre-activation gradient in the
//! same pixel-major layout and sums ∂b; ∂K is one `gemm` per block
//! (`[O, nb·P] · [nb·P, C·k·k]`, accumulated), and only when x needs a
//! gradient (never for the first layer, whose input is the observation)
//! one `gemm` (`[nb·P, O] · K`) whose rows col2im adds back into ∂x.
//!
//! The block is sized so that its column matrix, its `[nb·P, O]` block and
//! (backward) the columns' gradient stay in the core's L2 cache, and those
//! buffers are a per-thread scratch reused across calls, so a call
//! allocates only its outputs.
//!
//! Why: candle's CPU conv2d backward goes through a transposed convolution
//! for ∂x and a second convolution over permuted copies for ∂K, with an
//! allocation and a pass per broadcast, bias and activation op; on the
//! Nature CNN that made PPO's learning step 95 % of a Boxing round
//! (issue 21). A first fused version (one `gemm` per sample, separate bias
//! and ReLU passes, fresh buffers) reached 29 % of the `gemm` crate's
//! peak: memory traffic, not the products, was the limit. The matrix
//! products are the same `gemm` kernels candle's matmul calls, with the
//! same thread rule (`RAYON_NUM_THREADS`).

use super::dense::gemm_into;
use super::{with_slice, Act, Result, View};
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor, WithDType};
use std::cell::Cell;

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

/// The bytes a block's buffers may take: within the L2 cache (1.25 MiB a
/// core on the Xeons we measure on, 1–2 MiB on current x86 and ARM cores).
const BLOCK_BYTES: usize = 1 << 20;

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

    /// Columns of the column matrix (one kernel's weights).
    fn patch(&self) -> usize {
        self.c * self.k * self.k
    }

    fn sample_in(&self) -> usize {
        self.c * self.h * self.w
    }

    fn sample_out(&self) -> usize {
        self.o * self.pixels()
    }

    /// Samples per block: the backward's column matrix, its gradient and
    /// the `[nb·P, O]` block within [`BLOCK_BYTES`], at least one.
    fn block(&self, elem_bytes: usize) -> usize {
        let per_sample = self.pixels() * (2 * self.patch() + self.o) * elem_bytes;
        (BLOCK_BYTES / per_sample.max(1)).clamp(1, self.batch.max(1))
    }

    /// Calls `f(src, dst, len)` for each run of `len` = k consecutive
    /// input elements of one sample (offset `src` in `[C, H, W]`) and its
    /// place in the pixel-major column matrix (offset `dst` in
    /// `[P, C·k·k]`). `K` is k when known at compile time (then `len` is a
    /// constant and the copies are fixed-size moves), 0 otherwise.
    #[inline(always)]
    fn runs<const K: usize>(&self, mut f: impl FnMut(usize, usize, usize)) {
        let k = if K == 0 { self.k } else { K };
        let (plane, patch) = (self.h * self.w, self.patch());
        for oh in 0..self.oh {
            for ow in 0..self.ow {
                let corner = (oh * self.w + ow) * self.s;
                let row = (oh * self.ow + ow) * patch;
                for c in 0..self.c {
                    for ki in 0..k {
                        f(c * plane + corner + ki * self.w, row + (c * k + ki) * k, k);
                    }
                }
            }
        }
    }

    fn im2col_k<T: Copy, const K: usize>(&self, x: &[T], cols: &mut [T]) {
        self.runs::<K>(|src, dst, k| cols[dst..dst + k].copy_from_slice(&x[src..src + k]));
    }

    fn col2im_add_k<T: WithDType, const K: usize>(&self, cols: &[T], dx: &mut [T]) {
        self.runs::<K>(|src, dst, k| {
            let to = &mut dx[src..src + k];
            to.iter_mut()
                .zip(&cols[dst..dst + k])
                .for_each(|(d, &g)| *d += g);
        });
    }

    /// Unfolds one sample `x` (`[C, H, W]`) into `cols` (`[P, C·k·k]`).
    fn im2col<T: Copy>(&self, x: &[T], cols: &mut [T]) {
        match self.k {
            8 => self.im2col_k::<T, 8>(x, cols),
            4 => self.im2col_k::<T, 4>(x, cols),
            3 => self.im2col_k::<T, 3>(x, cols),
            _ => self.im2col_k::<T, 0>(x, cols),
        }
    }

    /// Adds one sample's column gradient `cols` (`[P, C·k·k]`) onto its `dx`.
    fn col2im_add<T: WithDType>(&self, cols: &[T], dx: &mut [T]) {
        match self.k {
            8 => self.col2im_add_k::<T, 8>(cols, dx),
            4 => self.col2im_add_k::<T, 4>(cols, dx),
            3 => self.col2im_add_k::<T, 3>(cols, dx),
            _ => self.col2im_add_k::<T, 0>(cols, dx),
        }
    }
}

/// The layer's float types, each with its per-thread scratch.
trait Float: WithDType {
    /// Runs `f` on this thread's scratch (grown as needed, contents left
    /// from earlier calls: every use writes before it reads).
    fn with_scratch<R>(f: impl FnOnce(&mut Vec<Self>) -> R) -> R;
}

thread_local! {
    static SCRATCH_F32: Cell<Vec<f32>> = const { Cell::new(Vec::new()) };
    static SCRATCH_F64: Cell<Vec<f64>> = const { Cell::new(Vec::new()) };
}

/// Takes the scratch out of its cell while `f` runs, so a nested call
/// (none today) would get a fresh one instead of aliasing it.
fn lend<T, R>(cell: &Cell<Vec<T>>, f: impl FnOnce(&mut Vec<T>) -> R) -> R {
    let mut v = cell.take();
    let r = f(&mut v);
    cell.set(v);
    r
}

impl Float for f32 {
    fn with_scratch<R>(f: impl FnOnce(&mut Vec<f32>) -> R) -> R {
        SCRATCH_F32.with(|c| lend(c, f))
    }
}

impl Float for f64 {
    fn with_scratch<R>(f: impl FnOnce(&mut Vec<f64>) -> R) -> R {
        SCRATCH_F64.with(|c| lend(c, f))
    }
}

/// Splits this thread's scratch into buffers of the given lengths.
fn scratch<T: Float, R, const N: usize>(lens: [usize; N], f: impl FnOnce([&mut [T]; N]) -> R) -> R {
    T::with_scratch(|v| {
        let total = lens.iter().sum();
        if v.len() < total {
            v.resize(total, T::from_f64(0.0));
        }
        let mut rest = &mut v[..];
        let parts = lens.map(|n| {
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(n);
            rest = tail;
            head
        });
        f(parts)
    })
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
        let args = Args { x, k, b, y, dy };
        match x.dtype() {
            DType::F32 => backward::<f32>(g, self.act, args),
            DType::F64 => backward::<f64>(g, self.act, args),
            d => candle_core::bail!("conv2d: unsupported dtype {d:?}"),
        }
    }
}

fn forward<T: Float>(g: Geom, act: Act, x: &[T], k: &[T], b: &[T]) -> Result<Vec<T>> {
    let (p, patch, o) = (g.pixels(), g.patch(), g.o);
    let nb = g.block(std::mem::size_of::<T>());
    let kernels_t = View::row_major(k, o, patch).t();
    let zero = T::from_f64(0.0);
    let mut y = Vec::with_capacity(g.batch * g.sample_out());
    scratch::<T, _, 2>([nb * p * patch, nb * p * o], |[cols, z]| {
        for xs in x.chunks(nb * g.sample_in()) {
            let n = xs.len() / g.sample_in();
            let (cols, z) = (&mut cols[..n * p * patch], &mut z[..n * p * o]);
            for (xs, cs) in xs
                .chunks_exact(g.sample_in())
                .zip(cols.chunks_exact_mut(p * patch))
            {
                g.im2col(xs, cs);
            }
            gemm_into(z, View::row_major(cols, n * p, patch), kernels_t, false)?;
            // z is pixel-major ([n·P, O]); y is NCHW: one transposing pass
            // that adds the bias and applies the activation (a select, not
            // a branch, so it vectorizes; NaN stays NaN).
            for zs in z.chunks_exact(p * o) {
                let start = y.len();
                y.resize(start + p * o, zero);
                let ys = &mut y[start..];
                for (q, zq) in zs.chunks_exact(o).enumerate() {
                    for ((&v, &bias), ch) in zq.iter().zip(b).zip(0..) {
                        let v = v + bias;
                        ys[ch * p + q] = match act {
                            Act::Relu if v < zero => zero,
                            _ => v,
                        };
                    }
                }
            }
        }
        Ok(y)
    })
}

/// The backward's tensors: the op's three inputs, its output and ∂y.
struct Args<'a> {
    x: &'a Tensor,
    k: &'a Tensor,
    b: &'a Tensor,
    y: &'a Tensor,
    dy: &'a Tensor,
}

type Grads = (Option<Tensor>, Option<Tensor>, Option<Tensor>);

fn backward<T: Float>(g: Geom, act: Act, a: Args) -> Result<Grads> {
    let (want_dx, want_dk) = (a.x.track_op(), a.k.track_op());
    let (p, patch, o, zero) = (g.pixels(), g.patch(), g.o, T::from_f64(0.0));
    let nb = g.block(std::mem::size_of::<T>());
    let mut db = vec![zero; o];
    let mut dk = vec![zero; if want_dk { o * patch } else { 0 }];
    let mut dx = vec![zero; if want_dx { g.batch * g.sample_in() } else { 0 }];
    with_slice::<T, _>(a.dy, |dy| {
        with_slice::<T, _>(a.y, |y| {
            with_slice::<T, _>(a.x, |x| {
                with_slice::<T, _>(a.k, |k| {
                    let lens = [nb * p * o, nb * p * patch, nb * p * patch];
                    scratch::<T, _, 3>(lens, |[dz, cols, dcols]| {
                        let per_out = nb * g.sample_out();
                        let blocks = dy.chunks(per_out).zip(y.chunks(per_out));
                        for (i, (dys, ys)) in blocks.enumerate() {
                            let n = dys.len() / g.sample_out();
                            let dz = &mut dz[..n * p * o];
                            pixel_major_grad(act, o, p, (dys, ys), dz, &mut db);
                            let dz_rows = View::row_major(dz, n * p, o);
                            let first = i * nb;
                            if want_dk {
                                let xs = &x[first * g.sample_in()..(first + n) * g.sample_in()];
                                let cols = &mut cols[..n * p * patch];
                                for (xs, cs) in xs
                                    .chunks_exact(g.sample_in())
                                    .zip(cols.chunks_exact_mut(p * patch))
                                {
                                    g.im2col(xs, cs);
                                }
                                let cols = View::row_major(cols, n * p, patch);
                                gemm_into(&mut dk, dz_rows.t(), cols, i > 0)?;
                            }
                            if want_dx {
                                let dcols = &mut dcols[..n * p * patch];
                                gemm_into(dcols, dz_rows, View::row_major(k, o, patch), false)?;
                                let dxs =
                                    &mut dx[first * g.sample_in()..(first + n) * g.sample_in()];
                                for (dxs, cs) in dxs
                                    .chunks_exact_mut(g.sample_in())
                                    .zip(dcols.chunks_exact(p * patch))
                                {
                                    g.col2im_add(cs, dxs);
                                }
                            }
                        }
                        Ok(())
                    })
                })
            })
        })
    })?;
    let dev = a.x.device();
    let dx = match want_dx {
        true => Some(Tensor::from_vec(dx, a.x.shape().clone(), dev)?),
        false => None,
    };
    let dk = match want_dk {
        true => Some(Tensor::from_vec(dk, a.k.shape().clone(), dev)?),
        false => None,
    };
    let db = match a.b.track_op() {
        true => Some(Tensor::from_vec(db, o, dev)?),
        false => None,
    };
    Ok((dx, dk, db))
}

/// Writes a block's pre-activation gradient pixel-major (`dz` `[n·P, O]`)
/// from its NCHW ∂y and output y (relu' = [y > 0]), adding each channel's
/// sum onto `db`.
fn pixel_major_grad<T: WithDType>(
    act: Act,
    o: usize,
    p: usize,
    (dy, y): (&[T], &[T]),
    dz: &mut [T],
    db: &mut [T],
) {
    let zero = T::from_f64(0.0);
    let samples = dy.chunks_exact(o * p).zip(y.chunks_exact(o * p));
    for ((dys, ys), dzs) in samples.zip(dz.chunks_exact_mut(o * p)) {
        let channels = dys.chunks_exact(p).zip(ys.chunks_exact(p));
        for (ch, (dyc, yc)) in channels.enumerate() {
            let mut sum = zero;
            for (q, (&d, &v)) in dyc.iter().zip(yc).enumerate() {
                let d = match act {
                    Act::Relu if v > zero => d,
                    Act::Relu => zero,
                    _ => d,
                };
                dzs[q * o + ch] = d;
                sum += d;
            }
            db[ch] += sum;
        }
    }
}

#[cfg(test)]
#[path = "conv_tests.rs"]
mod tests;
