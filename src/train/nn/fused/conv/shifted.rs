//! The path without a column matrix, for an NCHW input whose stride s > 1
//! divides the kernel and the image (the Nature CNN's first layer: 8×8 /4
//! on 84×84 frames).
//!
//! Space-to-depth turns each s×s block of pixels into one pixel of C·s²
//! channels, so the layer becomes a (k/s)×(k/s) convolution at stride 1 on
//! an (H/s)×(W/s) image. Laid out pixel-major (`[H/s·W/s, C·s²]` a sample,
//! samples one after another), that convolution is a sum over the (k/s)²
//! kernel offsets of one `gemm` each: the rows a kernel offset reads are
//! the same rows shifted by `ki·W/s + kj`. The products are computed for
//! every block pixel, so each sample yields H/s·W/s rows of which the
//! (H/s − k/s + 1)·(W/s − k/s + 1) at valid corners are kept (400 of 441
//! for the Nature CNN), and the input is copied once (1×) instead of
//! unfolded (3.6× for that layer, twice per mini-batch).
//!
//! Why: on that layer the im2col path ran at 50 % of the `gemm` crate's
//! ceiling (benches/nature_cnn.rs), the column matrix's traffic being the
//! rest; it was the slowest of the three.
//!
//! The rows past a sample's valid corners read finite numbers of the same
//! or the next sample (or the zeroed pad rows at the end); their products
//! are dropped in the forward, and their gradient rows are zero in the
//! backward, so they change nothing (for finite inputs).

use super::{
    bias_act_rows, bias_act_transposed, masked_grad, pixel_major_grad, scratch, Float, Geom, Grads,
    Inputs, Order, BLOCK_BYTES,
};
use crate::train::nn::fused::dense::gemm_into;
use crate::train::nn::fused::{Act, Result, View};

/// The space-to-depth shape of one layer.
pub(super) struct Plan {
    /// Stride (the block side).
    s: usize,
    /// Kernel side in blocks (k/s).
    kb: usize,
    /// Image width in blocks (W/s).
    wb: usize,
    /// Channels of a block pixel (C·s²).
    ch: usize,
    /// Block pixels a sample (H/s · W/s).
    rows: usize,
    /// Zeroed rows after the last sample, read by the largest offset.
    pad: usize,
}

impl Plan {
    /// The plan where this path applies, `None` where im2col is used.
    pub(super) fn of(g: &Geom) -> Option<Plan> {
        let s = g.s;
        let divides = |n: usize| n.is_multiple_of(s);
        let fits = g.input == Order::Nchw && s > 1 && divides(g.k) && divides(g.h) && divides(g.w);
        fits.then(|| {
            let (kb, wb) = (g.k / s, g.w / s);
            Plan {
                s,
                kb,
                wb,
                ch: g.c * s * s,
                rows: (g.h / s) * wb,
                pad: (kb - 1) * wb + kb - 1,
            }
        })
    }

    /// The row shift of each kernel offset (ki, kj), in the order of
    /// [`Plan::kernels`].
    fn offsets(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.kb).flat_map(move |ki| (0..self.kb).map(move |kj| ki * self.wb + kj))
    }

    /// Samples per block: the block's input copy, its gradient and its
    /// `[n·rows, O]` products within [`BLOCK_BYTES`], at least one.
    pub(super) fn block(&self, g: &Geom, elem_bytes: usize) -> usize {
        let per_sample = self.rows * (2 * self.ch + g.o) * elem_bytes;
        (BLOCK_BYTES / per_sample.max(1)).clamp(1, g.batch.max(1))
    }

    /// The offset of input element (c, row r, column `col`) in a sample's
    /// space-to-depth copy: block pixel (r/s, col/s), channel
    /// (c, r mod s, col mod s).
    fn place(&self, c: usize, r: usize, col: usize) -> usize {
        let s = self.s;
        let pixel = (r / s) * self.wb + col / s;
        pixel * self.ch + (c * s + r % s) * s + col % s
    }

    /// Copies one NCHW sample into its space-to-depth rows `out`
    /// (`[rows, ch]`), a run of s elements at a time.
    fn space_to_depth<T: Copy>(&self, g: &Geom, x: &[T], out: &mut [T]) {
        let s = self.s;
        for (line, src) in x.chunks_exact(g.w).enumerate() {
            let (c, r) = (line / g.h, line % g.h);
            let start = self.place(c, r, 0);
            for (bw, run) in src.chunks_exact(s).enumerate() {
                let at = start + bw * self.ch;
                out[at..at + s].copy_from_slice(run);
            }
        }
    }

    /// The inverse of [`Plan::space_to_depth`], for ∂x.
    fn depth_to_space<T: Copy>(&self, g: &Geom, rows: &[T], dx: &mut [T]) {
        let s = self.s;
        for (line, dst) in dx.chunks_exact_mut(g.w).enumerate() {
            let (c, r) = (line / g.h, line % g.h);
            let start = self.place(c, r, 0);
            for (bw, run) in dst.chunks_exact_mut(s).enumerate() {
                let at = start + bw * self.ch;
                run.copy_from_slice(&rows[at..at + s]);
            }
        }
    }

    /// A block's space-to-depth copy: `n` samples, then the zeroed pad.
    fn fill<T: Float>(&self, g: &Geom, xs: &[T], out: &mut [T]) {
        let body = xs.len() / g.sample_in() * self.rows * self.ch;
        for (x, o) in xs
            .chunks_exact(g.sample_in())
            .zip(out[..body].chunks_exact_mut(self.rows * self.ch))
        {
            self.space_to_depth(g, x, o);
        }
        out[body..].fill(T::from_f64(0.0));
    }

    /// `[O, C, k, k]` kernels as one `[O, ch]` matrix per offset, in the
    /// order of [`Plan::offsets`]; `back` maps a gradient the other way.
    fn rearrange<T: Float>(&self, g: &Geom, from: &[T], back: bool) -> Vec<T> {
        let (s, k, o) = (self.s, g.k, g.o);
        let mut out = vec![T::from_f64(0.0); from.len()];
        for oo in 0..o {
            for c in 0..g.c {
                for r in 0..k {
                    for col in 0..k {
                        let at = ((oo * g.c + c) * k + r) * k + col;
                        let offset = (r / s) * self.kb + col / s;
                        let channel = (c * s + r % s) * s + col % s;
                        let to = (offset * o + oo) * self.ch + channel;
                        match back {
                            false => out[to] = from[at],
                            true => out[at] = from[to],
                        }
                    }
                }
            }
        }
        out
    }

    /// Calls `f(ext, compact, len)` for each output row's run of valid
    /// corners of `n` samples: its offset among the block's products
    /// (`[n·rows, O]`) and in the compact pixel-major output (`[n·P, O]`).
    fn valid_runs(&self, g: &Geom, n: usize, mut f: impl FnMut(usize, usize, usize)) {
        let (o, p) = (g.o, g.pixels());
        for sample in 0..n {
            for oh in 0..g.oh {
                let ext = (sample * self.rows + oh * self.wb) * o;
                f(ext, (sample * p + oh * g.ow) * o, g.ow * o);
            }
        }
    }
}

/// The layer's forward: per block of samples, the space-to-depth copy, one
/// `gemm` per kernel offset accumulating into the block's products, and the
/// valid rows written out with the bias and the activation.
pub(super) fn forward<T: Float>(
    g: Geom,
    plan: &Plan,
    act: Act,
    x: &[T],
    k: &[T],
    b: &[T],
) -> Result<Vec<T>> {
    let (p, o, ch) = (g.pixels(), g.o, plan.ch);
    let nb = plan.block(&g, std::mem::size_of::<T>());
    let kernels = plan.rearrange(&g, k, false);
    let mut y = Vec::with_capacity(g.batch * g.sample_out());
    let compact = match g.output {
        Order::Nchw => nb * p * o,
        Order::Nhwc => 0,
    };
    let lens = [
        (nb * plan.rows + plan.pad) * ch,
        nb * plan.rows * o,
        compact,
    ];
    scratch::<T, _, 3>(lens, |[rows, z, compact]| {
        for xs in x.chunks(nb * g.sample_in()) {
            let n = xs.len() / g.sample_in();
            let m = n * plan.rows;
            let rows = &mut rows[..(m + plan.pad) * ch];
            plan.fill(&g, xs, rows);
            let z = &mut z[..m * o];
            for (j, shift) in plan.offsets().enumerate() {
                let window = View::row_major(&rows[shift * ch..(shift + m) * ch], m, ch);
                let kernel = View::row_major(&kernels[j * o * ch..(j + 1) * o * ch], o, ch);
                gemm_into(z, window, kernel.t(), j > 0)?;
            }
            let start = y.len();
            y.resize(start + n * p * o, T::from_f64(0.0));
            let ys = &mut y[start..];
            let out = match g.output {
                Order::Nhwc => &mut *ys,
                Order::Nchw => &mut compact[..n * p * o],
            };
            plan.valid_runs(&g, n, |e, c, len| {
                out[c..c + len].copy_from_slice(&z[e..e + len])
            });
            match g.output {
                Order::Nhwc => bias_act_rows(act, b, ys),
                Order::Nchw => bias_act_transposed(act, b, p, &compact[..n * p * o], ys),
            }
        }
        Ok(y)
    })
}

/// The layer's backward: per block, the pre-activation gradient on the
/// valid rows (zero elsewhere), then per kernel offset one `gemm` for ∂K
/// (against the shifted input rows) and one for ∂x (added onto the shifted
/// rows of the input's gradient), each only where wanted.
pub(super) fn backward<T: Float>(g: Geom, plan: &Plan, act: Act, s: Inputs<T>) -> Result<Grads<T>> {
    let (p, o, ch) = (g.pixels(), g.o, plan.ch);
    let nb = plan.block(&g, std::mem::size_of::<T>());
    let zero = T::from_f64(0.0);
    let kernels = match s.want_dx {
        true => plan.rearrange(&g, s.k, false),
        false => Vec::new(),
    };
    let mut d = Grads::zeros(&g, s.want_dx, s.want_dk);
    let Grads { db, dk, dx } = &mut d;
    // ∂K per offset, mapped back to [O, C, k, k] at the end.
    let mut dk_shifted = vec![zero; dk.len()];
    let compact = match g.output {
        Order::Nchw => nb * p * o,
        Order::Nhwc => 0,
    };
    let rows_len = (nb * plan.rows + plan.pad) * ch;
    let lens = [rows_len, rows_len, nb * plan.rows * o, compact];
    scratch::<T, Result<()>, 4>(lens, |[rows, drows, dz, compact]| {
        let per_out = nb * g.sample_out();
        for (i, (dys, ys)) in s.dy.chunks(per_out).zip(s.y.chunks(per_out)).enumerate() {
            let n = dys.len() / g.sample_out();
            let m = n * plan.rows;
            let dz = &mut dz[..m * o];
            dz.fill(zero);
            match g.output {
                Order::Nhwc => plan.valid_runs(&g, n, |e, c, len| {
                    masked_grad(
                        act,
                        (&dys[c..c + len], &ys[c..c + len]),
                        &mut dz[e..e + len],
                        db,
                    )
                }),
                Order::Nchw => {
                    let compact = &mut compact[..n * p * o];
                    pixel_major_grad(act, o, p, (dys, ys), compact, db);
                    plan.valid_runs(&g, n, |e, c, len| {
                        dz[e..e + len].copy_from_slice(&compact[c..c + len])
                    });
                }
            }
            let dz_rows = View::row_major(&*dz, m, o);
            let first = i * nb;
            if s.want_dk {
                let xs = &s.x[first * g.sample_in()..(first + n) * g.sample_in()];
                let rows = &mut rows[..(m + plan.pad) * ch];
                plan.fill(&g, xs, rows);
                for (j, shift) in plan.offsets().enumerate() {
                    let window = View::row_major(&rows[shift * ch..(shift + m) * ch], m, ch);
                    let to = &mut dk_shifted[j * o * ch..(j + 1) * o * ch];
                    gemm_into(to, dz_rows.t(), window, i > 0)?;
                }
            }
            if s.want_dx {
                let drows = &mut drows[..(m + plan.pad) * ch];
                drows.fill(zero);
                for (j, shift) in plan.offsets().enumerate() {
                    let kernel = View::row_major(&kernels[j * o * ch..(j + 1) * o * ch], o, ch);
                    gemm_into(
                        &mut drows[shift * ch..(shift + m) * ch],
                        dz_rows,
                        kernel,
                        true,
                    )?;
                }
                let dxs = &mut dx[first * g.sample_in()..(first + n) * g.sample_in()];
                for (dxs, rs) in dxs
                    .chunks_exact_mut(g.sample_in())
                    .zip(drows.chunks_exact(plan.rows * ch))
                {
                    plan.depth_to_space(&g, rs, dxs);
                }
            }
        }
        Ok(())
    })?;
    if s.want_dk {
        *dk = plan.rearrange(&g, &dk_shifted, true);
    }
    Ok(d)
}
