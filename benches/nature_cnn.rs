//! The Nature CNN's convolutions, each beside its baseline from the same run
//! (one thread, f32, a PPO mini-batch of 256 and an inference batch of 4):
//!
//! - the fused layer (`nn::fused::conv2d_ordered`, im2col + `gemm`) in the
//!   orders the trunk runs it (NCHW frames in, NHWC between the layers, NCHW
//!   out of the last; the first layer on the shifted path) against the
//!   im2col layer NCHW in and out (the layer before session 13's changes)
//!   and against candle's own graph (`conv2d` + broadcast
//!   bias + ReLU), forward and forward + backward, in ms and GFLOP/s;
//! - the `gemm` crate's own rate on one large square product and on each
//!   layer's per-sample product shape, the ceiling the fused layer runs on.
//!
//! `cargo bench --bench nature_cnn` (repetitions: `QSD_BENCH_REPS`, default 5;
//! `QSD_BENCH_GRAPH=0` skips candle's graph, e.g. under `perf`).

use candle_core::{DType, Device, Tensor, Var};
use qsd::train::nn::fused::{conv2d_im2col, conv2d_ordered, Act, Order};
use std::time::Instant;

/// (in channels, input side, out channels, kernel, stride, needs ∂x).
const LAYERS: [(usize, usize, usize, usize, usize, bool); 3] = [
    (4, 84, 32, 8, 4, false),
    (32, 20, 64, 4, 2, true),
    (64, 9, 64, 3, 1, true),
];

/// Each layer's (input, output) order in `NatureCnn::forward`.
const TRUNK_ORDERS: [[Order; 2]; 3] = [
    [Order::Nchw, Order::Nhwc],
    [Order::Nhwc, Order::Nhwc],
    [Order::Nhwc, Order::Nchw],
];

/// What a timed run computes the layer with.
#[derive(Clone, Copy)]
enum Path {
    /// The fused layer in these orders.
    Fused([Order; 2]),
    /// The fused layer on its im2col path, NCHW in and out.
    Im2colNchw,
    /// candle's conv2d, bias and ReLU.
    Graph,
}

fn filled(shape: &[usize], phase: f32) -> Tensor {
    let n: usize = shape.iter().product();
    let data: Vec<f32> = (0..n).map(|i| ((i as f32 + phase) * 0.37).sin()).collect();
    Tensor::from_vec(data, shape, &Device::Cpu).unwrap()
}

/// The fastest of `reps` timings of `f`, in seconds.
fn best(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn graph(x: &Tensor, k: &Tensor, b: &Tensor, s: usize) -> Tensor {
    x.conv2d(k, 0, s, 1, 1)
        .unwrap()
        .broadcast_add(&b.reshape((1, (), 1, 1)).unwrap())
        .unwrap()
        .relu()
        .unwrap()
}

/// Seconds `gemm` takes for an `m × k` by `k × n` product, one thread,
/// row-major operands (the best of `reps`).
fn gemm_secs(m: usize, n: usize, k: usize, reps: usize) -> f64 {
    let (a, b) = (vec![0.5f32; m * k], vec![0.25f32; k * n]);
    let mut c = vec![0f32; m * n];
    best(reps, || unsafe {
        // SAFETY: row-major buffers of exactly m×k, k×n and m×n elements.
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            k as isize,
            b.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        )
    })
}

fn main() {
    // The fused ops follow candle's thread rule; one thread unless told.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let reps: usize = std::env::var("QSD_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5);
    let with_graph = std::env::var("QSD_BENCH_GRAPH").map_or(true, |v| v != "0");
    let peak = 2.0 * 1024f64.powi(3) / gemm_secs(1024, 1024, 1024, reps) / 1e9;
    println!("gemm crate, 1024³ f32, 1 thread: {peak:.1} GFLOP/s");
    println!(
        "(gemm: the gemm crate alone on each layer's per-sample products — forward, ∂K and, \
         where the trunk needs it, ∂x — times the batch, hot cache; loss: the backward's start, \
         ∂y = 1 of y's shape, timed alone and taken off the fused fwd+bwd for the % column)"
    );
    for batch in [256usize, 4] {
        println!("\nbatch {batch}:");
        println!("| layer | gemm fwd+bwd | loss | fused fwd | fused fwd+bwd (GFLOP/s less the loss) | gemm / fused | im2col NCHW fwd, fwd+bwd | im2col NCHW / fused, fwd and fwd+bwd | candle fwd | candle fwd+bwd | fwd+bwd speed-up |");
        println!("|---|---|---|---|---|---|---|---|---|---|---|");
        let (mut fused_total, mut graph_total, mut gemm_total, mut loss_total) =
            (0.0, 0.0, 0.0, 0.0);
        let (mut flops_total, mut nchw_total) = (0.0, 0.0);
        let (mut nchw_fwd_total, mut fused_fwd_total) = (0.0, 0.0);
        for (i, &(c, side, o, k, s, dx)) in LAYERS.iter().enumerate() {
            let out = (side - k) / s + 1;
            let (p, patch) = (out * out, c * k * k);
            let input = |order: Order| {
                let shape = match order {
                    Order::Nchw => [batch, c, side, side],
                    Order::Nhwc => [batch, side, side, c],
                };
                let x = Var::from_tensor(&filled(&shape, 0.1)).unwrap();
                match dx {
                    true => x.as_tensor().clone(),
                    false => x.as_detached_tensor(),
                }
            };
            let (x_nchw, x_trunk) = (input(Order::Nchw), input(TRUNK_ORDERS[i][0]));
            let kern = Var::from_tensor(&(filled(&[o, c, k, k], 0.2) * 0.05).unwrap()).unwrap();
            let b = Var::from_tensor(&Tensor::zeros(o, DType::F32, &Device::Cpu).unwrap()).unwrap();
            let fwd_flops = 2.0 * (batch * o * p * patch) as f64;
            let bwd_flops = fwd_flops * if dx { 2.0 } else { 1.0 };
            // ∂y = 1 (candle's backward from a non-scalar): the cheapest
            // loss, so the timings are the layer's.
            let loss = |y: Tensor| y.backward().unwrap();
            let run = |path: Path, backward: bool| {
                best(reps, || {
                    let (kt, bt) = (kern.as_tensor(), b.as_tensor());
                    let y = match path {
                        Path::Fused(orders) => {
                            let x = match orders[0] {
                                Order::Nchw => &x_nchw,
                                Order::Nhwc => &x_trunk,
                            };
                            conv2d_ordered(x, kt, bt, s, Act::Relu, orders).unwrap()
                        }
                        Path::Im2colNchw => {
                            let orders = [Order::Nchw, Order::Nchw];
                            conv2d_im2col(&x_nchw, kt, bt, s, Act::Relu, orders).unwrap()
                        }
                        Path::Graph => graph(&x_nchw, kt, bt, s),
                    };
                    if backward {
                        assert!(loss(y).get(kern.as_tensor()).is_some());
                    }
                })
            };
            let trunk = Path::Fused(TRUNK_ORDERS[i]);
            let (ff, fb) = (run(trunk, false), run(trunk, true));
            let (nf, nb) = (run(Path::Im2colNchw, false), run(Path::Im2colNchw, true));
            let (gf, gb) = match with_graph {
                true => (run(Path::Graph, false), run(Path::Graph, true)),
                false => (f64::NAN, f64::NAN),
            };
            let y = Var::from_tensor(&filled(&[batch, o, out, out], 0.3)).unwrap();
            let lt = best(reps, || {
                loss(y.as_tensor().clone());
            });
            let gemm_t = batch as f64
                * (gemm_secs(p, o, patch, reps)
                    + gemm_secs(o, patch, p, reps)
                    + if dx {
                        gemm_secs(p, patch, o, reps)
                    } else {
                        0.0
                    });
            let rate = |flops: f64, secs: f64| flops / secs / 1e9;
            println!(
                "| conv{i} {o}×{c}×{k}×{k} /{s} {:?} | {:.2} ms, {:.1} GFLOP/s | {:.2} ms | {:.2} ms, {:.1} GFLOP/s | {:.2} ms, {:.1} GFLOP/s | {:.0} % | {:.2} ms, {:.2} ms | {:.2}×, {:.2}× | {:.2} ms | {:.2} ms | {:.1}× |",
                TRUNK_ORDERS[i],
                gemm_t * 1e3,
                rate(fwd_flops + bwd_flops, gemm_t),
                lt * 1e3,
                ff * 1e3,
                rate(fwd_flops, ff),
                fb * 1e3,
                rate(fwd_flops + bwd_flops, fb - lt),
                100.0 * gemm_t / (fb - lt),
                nf * 1e3,
                nb * 1e3,
                nf / ff,
                nb / fb,
                gf * 1e3,
                gb * 1e3,
                gb / fb
            );
            fused_total += fb;
            nchw_total += nb;
            nchw_fwd_total += nf;
            fused_fwd_total += ff;
            graph_total += gb;
            gemm_total += gemm_t;
            loss_total += lt;
            flops_total += fwd_flops + bwd_flops;
        }
        println!(
            "| all three | {:.2} ms, {:.1} GFLOP/s | {:.2} ms | | {:.2} ms, {:.1} GFLOP/s ({:.0} % of 1024³) | {:.0} % | {:.2} ms, {:.2} ms | {:.2}×, {:.2}× | | {:.2} ms | {:.1}× |",
            gemm_total * 1e3,
            flops_total / gemm_total / 1e9,
            loss_total * 1e3,
            fused_total * 1e3,
            flops_total / (fused_total - loss_total) / 1e9,
            100.0 * flops_total / (fused_total - loss_total) / 1e9 / peak,
            100.0 * gemm_total / (fused_total - loss_total),
            nchw_fwd_total * 1e3,
            nchw_total * 1e3,
            nchw_fwd_total / fused_fwd_total,
            nchw_total / fused_total,
            graph_total * 1e3,
            graph_total / fused_total
        );
    }
}
