//! The fused convolution layer, `act(conv(x, K) + b)` (no padding, one
//! stride for both axes), as one candle custom op on im2col and the `gemm`
//! crate, a block of samples per `gemm` call. Input and output are each
//! NCHW or NHWC ([`Order`]). Two paths: `shifted`, for an NCHW input
//! whose stride divides the kernel and the image (the Nature CNN's first
//! layer), and `im2col` for every other layer, described here.
//!
//! Forward, per block of `nb` samples: im2col writes one row per output
//! pixel (`[nb·P, C·k·k]`, P = output pixels per sample). From an NCHW
//! input each row is C·k runs of k consecutive elements (fixed-size moves
//! for the Nature CNN's k = 8, 4, 3); from an NHWC input it is k runs of
//! k·C (128 and 192 floats for the Nature CNN's second and third layers).
//! One `gemm` multiplies the columns by Kᵀ into a pixel-major `[nb·P, O]`
//! block, which *is* the NHWC output: for NHWC out the bias and activation
//! are applied in place, for NCHW out one transposing pass writes them.
//! Backward, per block: one pass turns ∂y into the pre-activation gradient
//! in the pixel-major layout (a transpose from NCHW, elementwise from NHWC)
//! and sums ∂b; ∂K is one `gemm` per block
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
//! same thread rule (`RAYON_NUM_THREADS`). NHWC between layers (issue 21)
//! removes the strided transposes of NCHW and lengthens im2col's and
//! col2im's runs from k to k·C elements.

mod im2col;
mod shifted;

use super::{with_slice, Act, Result};
use candle_core::{CpuStorage, CustomOp3, DType, Layout, Shape, Tensor, WithDType};
use std::cell::Cell;

/// How a batch of images lies in memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Order {
    /// `[B, C, H, W]`: a plane per channel (candle's and PyTorch's order).
    Nchw,
    /// `[B, H, W, C]`: each pixel's channels together (what the layer's
    /// `gemm` writes, so the cheapest order between two layers).
    Nhwc,
}

/// `act(conv2d(x, k, stride) + b)` for `x` `[B, C, H, W]`, `k`
/// `[O, C, kh, kw]` (square), `b` `[O]`, all f32 or all f64 on the CPU,
/// no padding, output `[B, O, OH, OW]`. Differentiable in all three; `act`
/// is `Linear` or `Relu`.
pub fn conv2d(x: &Tensor, k: &Tensor, b: &Tensor, stride: usize, act: Act) -> Result<Tensor> {
    conv2d_ordered(x, k, b, stride, act, [Order::Nchw, Order::Nchw])
}

/// [`conv2d`] with the input's and the output's [`Order`]: `x` is
/// `[B, C, H, W]` or `[B, H, W, C]`, the output `[B, O, OH, OW]` or
/// `[B, OH, OW, O]`. The kernel is `[O, C, kh, kw]` either way.
pub fn conv2d_ordered(
    x: &Tensor,
    k: &Tensor,
    b: &Tensor,
    stride: usize,
    act: Act,
    orders: [Order; 2],
) -> Result<Tensor> {
    conv(x, k, b, (stride, act, orders), true)
}

/// [`conv2d_ordered`] on the im2col path always: the baseline that
/// benches/nature_cnn.rs times the shifted path against.
#[doc(hidden)]
pub fn conv2d_im2col(
    x: &Tensor,
    k: &Tensor,
    b: &Tensor,
    stride: usize,
    act: Act,
    orders: [Order; 2],
) -> Result<Tensor> {
    conv(x, k, b, (stride, act, orders), false)
}

fn conv(
    x: &Tensor,
    k: &Tensor,
    b: &Tensor,
    (stride, act, [input, output]): (usize, Act, [Order; 2]),
    shifted_ok: bool,
) -> Result<Tensor> {
    if act == Act::Tanh {
        candle_core::bail!("conv2d: the fused convolution has no tanh");
    }
    if stride == 0 {
        candle_core::bail!("conv2d: stride 0");
    }
    if k.rank() != 4 {
        candle_core::bail!("conv2d: expected a kernel [O, C, k, k], got {:?}", k.dims());
    }
    // The kernel's columns must follow a patch's order in the input:
    // (c, ki, kj) from NCHW, (ki, kj, c) from NHWC. The permuted copy is
    // small (≤ 37k numbers for the Nature CNN) and differentiable, so the
    // parameter keeps one layout whatever the orders.
    let k = match input {
        Order::Nchw => k.contiguous()?,
        Order::Nhwc => k.permute((0, 2, 3, 1))?.contiguous()?,
    };
    // A strided view (a permuted or sliced input) is copied once here, by
    // candle's differentiable `contiguous`, so the kernels read rows.
    let (x, b) = (x.contiguous()?, b.contiguous()?);
    x.apply_op3(
        &k,
        &b,
        Conv {
            stride,
            act,
            input,
            output,
            shifted_ok,
        },
    )
}

struct Conv {
    stride: usize,
    act: Act,
    input: Order,
    output: Order,
    /// Whether the shifted path may be taken where it applies.
    shifted_ok: bool,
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
    input: Order,
    output: Order,
}

impl Geom {
    /// The sizes from the op's arguments: `x` in the input order, `k` in
    /// the matching column order (`[O, C, k, k]` or `[O, k, k, C]`).
    fn new(
        x: &[usize],
        k: &[usize],
        b: &[usize],
        s: usize,
        [input, output]: [Order; 2],
    ) -> Result<Geom> {
        let dims = match (input, x, k) {
            (Order::Nchw, &[batch, c, h, w], &[o, kc, kh, kw]) => {
                Some((batch, c, h, w, o, kc, kh, kw))
            }
            (Order::Nhwc, &[batch, h, w, c], &[o, kh, kw, kc]) => {
                Some((batch, c, h, w, o, kc, kh, kw))
            }
            _ => None,
        };
        let (Some((batch, c, h, w, o, kc, kh, kw)), &[bo]) = (dims, b) else {
            candle_core::bail!(
                "conv2d: expected x {}, kernel [O, C, k, k], bias [O]; got {x:?}, {k:?}, {b:?}",
                match input {
                    Order::Nchw => "[B, C, H, W]",
                    Order::Nhwc => "[B, H, W, C]",
                }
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
            input,
            output,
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

impl Conv {
    fn orders(&self) -> [Order; 2] {
        [self.input, self.output]
    }

    /// The shifted path's plan where it applies and is allowed.
    fn plan(&self, g: &Geom) -> Option<shifted::Plan> {
        shifted::Plan::of(g).filter(|_| self.shifted_ok)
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
        let g = Geom::new(lx.dims(), lk.dims(), lb.dims(), self.stride, self.orders())?;
        let shape = match g.output {
            Order::Nchw => Shape::from((g.batch, g.o, g.oh, g.ow)),
            Order::Nhwc => Shape::from((g.batch, g.oh, g.ow, g.o)),
        };
        match (x, k, b) {
            (CpuStorage::F32(x), CpuStorage::F32(k), CpuStorage::F32(b)) => {
                let (x, k, b) = (ordered(x, lx)?, ordered(k, lk)?, ordered(b, lb)?);
                Ok((
                    CpuStorage::F32(forward(g, self.plan(&g), self.act, x, k, b)?),
                    shape,
                ))
            }
            (CpuStorage::F64(x), CpuStorage::F64(k), CpuStorage::F64(b)) => {
                let (x, k, b) = (ordered(x, lx)?, ordered(k, lk)?, ordered(b, lb)?);
                Ok((
                    CpuStorage::F64(forward(g, self.plan(&g), self.act, x, k, b)?),
                    shape,
                ))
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
        let g = Geom::new(x.dims(), k.dims(), b.dims(), self.stride, self.orders())?;
        let args = Args { x, k, b, y, dy };
        match x.dtype() {
            DType::F32 => backward::<f32>(g, self.plan(&g), self.act, args),
            DType::F64 => backward::<f64>(g, self.plan(&g), self.act, args),
            d => candle_core::bail!("conv2d: unsupported dtype {d:?}"),
        }
    }
}

/// Adds the bias to each pixel-major row of `ys` (`[n·P, O]`) and applies
/// the activation, in place (a select, not a branch, so it vectorizes;
/// NaN stays NaN).
fn bias_act_rows<T: WithDType>(act: Act, b: &[T], ys: &mut [T]) {
    let zero = T::from_f64(0.0);
    for row in ys.chunks_exact_mut(b.len()) {
        for (v, &bias) in row.iter_mut().zip(b) {
            let z = *v + bias;
            *v = match act {
                Act::Relu if z < zero => zero,
                _ => z,
            };
        }
    }
}

/// Writes the NCHW output `ys` from the pixel-major block `z` (`[n·P, O]`)
/// in one transposing pass that adds the bias and applies the activation.
fn bias_act_transposed<T: WithDType>(act: Act, b: &[T], p: usize, z: &[T], ys: &mut [T]) {
    let (o, zero) = (b.len(), T::from_f64(0.0));
    for (zs, ys) in z.chunks_exact(p * o).zip(ys.chunks_exact_mut(p * o)) {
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

/// The backward's tensors: the op's three inputs, its output and ∂y.
struct Args<'a> {
    x: &'a Tensor,
    k: &'a Tensor,
    b: &'a Tensor,
    y: &'a Tensor,
    dy: &'a Tensor,
}

/// The forward on the path that suits the layer: [`shifted`] where the
/// stride divides the kernel and the NCHW image, [`im2col`] otherwise.
fn forward<T: Float>(
    g: Geom,
    plan: Option<shifted::Plan>,
    act: Act,
    x: &[T],
    k: &[T],
    b: &[T],
) -> Result<Vec<T>> {
    match plan {
        Some(plan) => shifted::forward(g, &plan, act, x, k, b),
        None => im2col::forward(g, act, x, k, b),
    }
}

/// The backward's data, read from its tensors, and which gradients to make.
struct Inputs<'a, T> {
    dy: &'a [T],
    y: &'a [T],
    x: &'a [T],
    k: &'a [T],
    want_dx: bool,
    want_dk: bool,
}

/// The gradients as plain data; ∂x and ∂K are empty where not wanted.
struct Grads<T> {
    db: Vec<T>,
    dk: Vec<T>,
    dx: Vec<T>,
}

impl<T: WithDType> Grads<T> {
    fn zeros(g: &Geom, want_dx: bool, want_dk: bool) -> Grads<T> {
        let zero = T::from_f64(0.0);
        Grads {
            db: vec![zero; g.o],
            dk: vec![zero; if want_dk { g.o * g.patch() } else { 0 }],
            dx: vec![zero; if want_dx { g.batch * g.sample_in() } else { 0 }],
        }
    }
}

fn backward<T: Float>(
    g: Geom,
    plan: Option<shifted::Plan>,
    act: Act,
    a: Args,
) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
    let (want_dx, want_dk) = (a.x.track_op(), a.k.track_op());
    let d = with_slice::<T, _>(a.dy, |dy| {
        with_slice::<T, _>(a.y, |y| {
            with_slice::<T, _>(a.x, |x| {
                with_slice::<T, _>(a.k, |k| {
                    let s = Inputs {
                        dy,
                        y,
                        x,
                        k,
                        want_dx,
                        want_dk,
                    };
                    match &plan {
                        Some(plan) => shifted::backward(g, plan, act, s),
                        None => im2col::backward(g, act, s),
                    }
                })
            })
        })
    })?;
    let dev = a.x.device();
    let dx = match want_dx {
        true => Some(Tensor::from_vec(d.dx, a.x.shape().clone(), dev)?),
        false => None,
    };
    let dk = match want_dk {
        true => Some(Tensor::from_vec(d.dk, a.k.shape().clone(), dev)?),
        false => None,
    };
    let db = match a.b.track_op() {
        true => Some(Tensor::from_vec(d.db, g.o, dev)?),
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

/// [`pixel_major_grad`] for an NHWC output, which is pixel-major already:
/// an elementwise mask, with each row's entries added onto `db`.
fn masked_grad<T: WithDType>(act: Act, (dy, y): (&[T], &[T]), dz: &mut [T], db: &mut [T]) {
    let zero = T::from_f64(0.0);
    let o = db.len();
    let rows = dz
        .chunks_exact_mut(o)
        .zip(dy.chunks_exact(o))
        .zip(y.chunks_exact(o));
    for ((dzr, dyr), yr) in rows {
        for (((d, &g), &v), sum) in dzr.iter_mut().zip(dyr).zip(yr).zip(db.iter_mut()) {
            *d = match act {
                Act::Relu if v > zero => g,
                Act::Relu => zero,
                _ => g,
            };
            *sum += *d;
        }
    }
}

#[cfg(test)]
mod tests;
