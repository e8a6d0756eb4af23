//! Fused CPU kernels for training: a dense layer (TD3's networks, PPO's
//! heads and the Nature CNN's 512-unit layer) whose forward and backward are
//! a few `gemm` calls and single passes ([`mod@dense`]), the Nature CNN's
//! convolutions on im2col and the same `gemm` ([`mod@conv`]), and the
//! optimizer's per-parameter updates (Adam for every
//! backbone, TD3's Polyak averaging) as one pass each over the raw data
//! ([`step`]) instead of a chain of candle ops that each allocate and sweep
//! the tensor.
//!
//! Measured on Hopper (`scripts/bench-td3`, issue 11): before these, `perf`
//! put 38 % of a TD3 update in the gemm kernels and the rest in candle's
//! elementwise passes, their allocations, and the bias gradient's strided
//! reduction over the batch.

pub mod conv;
pub mod dense;
pub mod step;

pub use conv::{conv2d, conv2d_im2col, conv2d_ordered, Order};
pub use dense::{dense, Act};

use candle_core::{Layout, Storage, Tensor, WithDType};

pub type Result<T> = candle_core::Result<T>;

/// A strided 2-D view of a slice (candle's strides are element counts).
#[derive(Clone, Copy)]
struct View<'a, T> {
    data: &'a [T],
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl<'a, T: Copy> View<'a, T> {
    /// The view of a 2-D (or, as one row, a 1-D) layout; checks that every
    /// element it names lies inside `data`, which is what makes
    /// [`dense`]'s `gemm` calls sound.
    fn of(data: &'a [T], l: &Layout) -> Result<View<'a, T>> {
        let (dims, strides) = (l.dims(), l.stride());
        let (rows, cols, rs, cs) = match (dims, strides) {
            ([r, c], [rs, cs]) => (*r, *c, *rs, *cs),
            ([c], [cs]) => (1, *c, 0, *cs),
            _ => candle_core::bail!("fused: expected a matrix, got shape {dims:?}"),
        };
        let Some(data) = data.get(l.start_offset()..) else {
            candle_core::bail!("fused: a layout past its storage");
        };
        let last = (rows.saturating_sub(1)) * rs + (cols.saturating_sub(1)) * cs;
        if rows * cols > 0 && last >= data.len() {
            candle_core::bail!("fused: a strided view past its storage");
        }
        Ok(View {
            data,
            rows,
            cols,
            rs,
            cs,
        })
    }

    /// A row-major `rows × cols` matrix held in `data`.
    fn row_major(data: &'a [T], rows: usize, cols: usize) -> View<'a, T> {
        View {
            data,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    fn t(self) -> View<'a, T> {
        View {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
            ..self
        }
    }

    fn at(&self, r: usize, c: usize) -> T {
        self.data[r * self.rs + c * self.cs]
    }

    /// The elements row by row.
    fn to_vec(self) -> Vec<T> {
        let mut out = Vec::with_capacity(self.rows * self.cols);
        for r in 0..self.rows {
            if self.cs == 1 {
                out.extend_from_slice(&self.data[r * self.rs..r * self.rs + self.cols]);
            } else {
                out.extend((0..self.cols).map(|c| self.at(r, c)));
            }
        }
        out
    }
}

/// Reads a CPU tensor's data through a view.
fn with_view<T: WithDType, R>(t: &Tensor, f: impl FnOnce(View<T>) -> Result<R>) -> Result<R> {
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(s) => f(View::of(T::cpu_storage_as_slice(s)?, layout)?),
        _ => candle_core::bail!("fused: CPU tensors only"),
    }
}

/// Reads a CPU tensor's elements in order (made contiguous first if needed).
fn with_slice<T: WithDType, R>(t: &Tensor, f: impl FnOnce(&[T]) -> Result<R>) -> Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    let Some((start, end)) = layout.contiguous_offsets() else {
        candle_core::bail!("fused: a tensor that contiguous() left strided");
    };
    match &*storage {
        Storage::Cpu(s) => match T::cpu_storage_as_slice(s)?.get(start..end) {
            Some(data) => f(data),
            None => candle_core::bail!("fused: a layout past its storage"),
        },
        _ => candle_core::bail!("fused: CPU tensors only"),
    }
}
