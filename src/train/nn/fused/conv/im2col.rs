//! The general path: im2col into L2-sized blocks of a column matrix and
//! one `gemm` per block (the module docs above), for any stride, kernel and
//! order.

use super::{
    bias_act_rows, bias_act_transposed, masked_grad, pixel_major_grad, scratch, Float, Geom, Grads,
    Inputs, Order, BLOCK_BYTES,
};
use crate::train::nn::fused::dense::gemm_into;
use crate::train::nn::fused::{Act, Result, View};
use candle_core::WithDType;

impl Geom {
    /// Samples per block: the backward's column matrix, its gradient and
    /// the `[nb·P, O]` block within [`BLOCK_BYTES`], at least one.
    pub(super) fn block(&self, elem_bytes: usize) -> usize {
        let per_sample = self.pixels() * (2 * self.patch() + self.o) * elem_bytes;
        (BLOCK_BYTES / per_sample.max(1)).clamp(1, self.batch.max(1))
    }

    /// Calls `f(src, dst, len)` for each run of `len` = k consecutive
    /// input elements of one NCHW sample (offset `src` in `[C, H, W]`) and
    /// its place in the pixel-major column matrix (offset `dst` in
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

    /// [`Geom::runs`] for an NHWC sample (`[H, W, C]`): a patch is k runs
    /// of k·C consecutive elements, one per kernel row.
    fn runs_nhwc(&self, mut f: impl FnMut(usize, usize, usize)) {
        let (run, patch) = (self.k * self.c, self.patch());
        for oh in 0..self.oh {
            for ow in 0..self.ow {
                let row = (oh * self.ow + ow) * patch;
                for ki in 0..self.k {
                    let src = ((oh * self.s + ki) * self.w + ow * self.s) * self.c;
                    f(src, row + ki * run, run);
                }
            }
        }
    }

    /// Calls `f` on every run of one sample in the input's order, with k
    /// a compile-time constant for the Nature CNN's NCHW kernels.
    #[inline(always)]
    fn each_run(&self, f: impl FnMut(usize, usize, usize)) {
        match (self.input, self.k) {
            (Order::Nhwc, _) => self.runs_nhwc(f),
            (Order::Nchw, 8) => self.runs::<8>(f),
            (Order::Nchw, 4) => self.runs::<4>(f),
            (Order::Nchw, 3) => self.runs::<3>(f),
            (Order::Nchw, _) => self.runs::<0>(f),
        }
    }

    /// Unfolds a block of samples `xs` into `cols`, one `[P, C·k·k]`
    /// matrix a sample, and views the result as one `[n·P, C·k·k]` matrix.
    fn unfold<'a, T: Copy>(&self, xs: &[T], cols: &'a mut [T]) -> View<'a, T> {
        let (p, patch) = (self.pixels(), self.patch());
        for (x, c) in xs
            .chunks_exact(self.sample_in())
            .zip(cols.chunks_exact_mut(p * patch))
        {
            self.im2col(x, c);
        }
        View::row_major(cols, cols.len() / patch, patch)
    }

    /// Unfolds one sample `x` into `cols` (`[P, C·k·k]`).
    fn im2col<T: Copy>(&self, x: &[T], cols: &mut [T]) {
        self.each_run(|src, dst, n| cols[dst..dst + n].copy_from_slice(&x[src..src + n]));
    }

    /// Adds one sample's column gradient `cols` (`[P, C·k·k]`) onto its `dx`.
    fn col2im_add<T: WithDType>(&self, cols: &[T], dx: &mut [T]) {
        self.each_run(|src, dst, n| {
            dx[src..src + n]
                .iter_mut()
                .zip(&cols[dst..dst + n])
                .for_each(|(d, &g)| *d += g);
        });
    }
}

pub(super) fn forward<T: Float>(g: Geom, act: Act, x: &[T], k: &[T], b: &[T]) -> Result<Vec<T>> {
    let (p, patch, o) = (g.pixels(), g.patch(), g.o);
    let nb = g.block(std::mem::size_of::<T>());
    let kernels_t = View::row_major(k, o, patch).t();
    let zero = T::from_f64(0.0);
    let mut y = Vec::with_capacity(g.batch * g.sample_out());
    // NHWC out needs no pixel-major scratch: `gemm` writes the output.
    let z_len = match g.output {
        Order::Nchw => nb * p * o,
        Order::Nhwc => 0,
    };
    scratch::<T, _, 2>([nb * p * patch, z_len], |[cols, z]| {
        for xs in x.chunks(nb * g.sample_in()) {
            let n = xs.len() / g.sample_in();
            let cols = g.unfold(xs, &mut cols[..n * p * patch]);
            let start = y.len();
            y.resize(start + n * p * o, zero);
            let ys = &mut y[start..];
            match g.output {
                Order::Nhwc => {
                    gemm_into(ys, cols, kernels_t, false)?;
                    bias_act_rows(act, b, ys);
                }
                Order::Nchw => {
                    let z = &mut z[..n * p * o];
                    gemm_into(z, cols, kernels_t, false)?;
                    bias_act_transposed(act, b, p, z, ys);
                }
            }
        }
        Ok(y)
    })
}

/// ∂x, ∂K and ∂b from ∂y (each only where wanted; ∂b always).
pub(super) fn backward<T: Float>(g: Geom, act: Act, s: Inputs<T>) -> Result<Grads<T>> {
    let (p, patch, o) = (g.pixels(), g.patch(), g.o);
    let nb = g.block(std::mem::size_of::<T>());
    let mut d = Grads::zeros(&g, s.want_dx, s.want_dk);
    let Inputs {
        dy,
        y,
        x,
        k,
        want_dx,
        want_dk,
    } = s;
    let Grads { db, dk, dx } = &mut d;
    let lens = [nb * p * o, nb * p * patch, nb * p * patch];
    scratch::<T, Result<()>, 3>(lens, |[dz, cols, dcols]| {
        let per_out = nb * g.sample_out();
        let blocks = dy.chunks(per_out).zip(y.chunks(per_out));
        for (i, (dys, ys)) in blocks.enumerate() {
            let n = dys.len() / g.sample_out();
            let dz = &mut dz[..n * p * o];
            match g.output {
                Order::Nchw => pixel_major_grad(act, o, p, (dys, ys), dz, db),
                Order::Nhwc => masked_grad(act, (dys, ys), dz, db),
            }
            let dz_rows = View::row_major(dz, n * p, o);
            let first = i * nb;
            if want_dk {
                let xs = &x[first * g.sample_in()..(first + n) * g.sample_in()];
                let cols = g.unfold(xs, &mut cols[..n * p * patch]);
                gemm_into(dk, dz_rows.t(), cols, i > 0)?;
            }
            if want_dx {
                let dcols = &mut dcols[..n * p * patch];
                gemm_into(dcols, dz_rows, View::row_major(k, o, patch), false)?;
                let dxs = &mut dx[first * g.sample_in()..(first + n) * g.sample_in()];
                for (dxs, cs) in dxs
                    .chunks_exact_mut(g.sample_in())
                    .zip(dcols.chunks_exact(p * patch))
                {
                    g.col2im_add(cs, dxs);
                }
            }
        }
        Ok(())
    })?;
    Ok(d)
}
