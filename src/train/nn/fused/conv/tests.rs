//! The fused convolution against candle's own conv2d graph (values and
//! gradients, f64, strided input), and its gradients against central
//! finite differences. Small shapes with the Nature CNN's kernel/stride
//! pairs (8/4, 4/2, 3/1), so the suite takes well under a second in debug.

use super::*;
use candle_core::{Device, Var};

/// A deterministic, non-trivial tensor (no RNG needed).
fn filled(shape: &[usize], phase: f64) -> Tensor {
    let n: usize = shape.iter().product();
    let data: Vec<f64> = (0..n)
        .map(|i| ((i as f64 + phase) * 0.7).sin() * 0.9)
        .collect();
    Tensor::from_vec(data, shape, &Device::Cpu).unwrap()
}

/// The same layer through candle's generic ops.
fn graph(x: &Tensor, k: &Tensor, b: &Tensor, stride: usize, act: Act) -> Tensor {
    let z = x
        .conv2d(k, 0, stride, 1, 1)
        .unwrap()
        .broadcast_add(&b.reshape((1, (), 1, 1)).unwrap())
        .unwrap();
    match act {
        Act::Relu => z.relu().unwrap(),
        _ => z,
    }
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f64>()
        .unwrap()
}

/// (x, K, b) as variables for a `[batch, c, hw, hw]` input and `o` kernels
/// of `k × k`, and a loss weighting each output differently.
fn setup(batch: usize, c: usize, hw: usize, o: usize, k: usize, s: usize) -> [Tensor; 4] {
    let x = Var::from_tensor(&filled(&[batch, c, hw, hw], 0.3)).unwrap();
    let kern = Var::from_tensor(&filled(&[o, c, k, k], 1.1)).unwrap();
    let b = Var::from_tensor(&filled(&[o], 2.0)).unwrap();
    let out = (hw - k) / s + 1;
    let weights = filled(&[batch, o, out, out], 5.0);
    [
        x.as_tensor().clone(),
        kern.as_tensor().clone(),
        b.as_tensor().clone(),
        weights,
    ]
}

/// The Nature CNN's (kernel, stride) pairs on inputs a little larger than
/// the kernel, so the outputs are 2×2 to 4×4 pixels. From an NCHW input,
/// 8/4 on 16 and 4/2 on 10 and 6/2 on 12 take the shifted path (the stride
/// divides kernel and image; k/s = 2, 2, 3), the others im2col.
const CASES: [(usize, usize, usize); 6] = [
    (8, 4, 16),
    (8, 4, 18),
    (4, 2, 9),
    (4, 2, 10),
    (6, 2, 12),
    (3, 1, 5),
];

#[test]
fn the_cases_cover_both_paths() {
    let shifted = |(k, s, hw): (usize, usize, usize)| {
        let g = Geom::new(&[1, 2, hw, hw], &[3, 2, k, k], &[3], s, [Order::Nchw; 2]).unwrap();
        shifted::Plan::of(&g).is_some()
    };
    let taken: Vec<bool> = CASES.into_iter().map(shifted).collect();
    assert_eq!(taken, [true, false, false, true, true, false]);
}

#[test]
fn values_and_gradients_equal_candles_graph() {
    for (k, s, hw) in CASES {
        for act in [Act::Linear, Act::Relu] {
            let [x, kern, b, weights] = setup(3, 2, hw, 4, k, s);
            let fused = conv2d(&x, &kern, &b, s, act).unwrap();
            let reference = graph(&x, &kern, &b, s, act);
            assert_eq!(fused.dims(), reference.dims());
            assert!(max_abs_diff(&fused, &reference) < 1e-12, "{k}/{s} {act:?}");
            let loss = |y: &Tensor| (y * &weights).unwrap().sum_all().unwrap();
            let g_fused = loss(&fused).backward().unwrap();
            let g_ref = loss(&reference).backward().unwrap();
            for (name, v) in [("x", &x), ("K", &kern), ("b", &b)] {
                let (f, r) = (g_fused.get(v).unwrap(), g_ref.get(v).unwrap());
                assert_eq!(f.dims(), r.dims(), "{k}/{s} {act:?} ∂{name}");
                assert!(max_abs_diff(f, r) < 1e-12, "{k}/{s} {act:?} ∂{name}");
            }
        }
    }
}

/// The four (input, output) order pairs.
const ORDERS: [[Order; 2]; 4] = [
    [Order::Nchw, Order::Nchw],
    [Order::Nchw, Order::Nhwc],
    [Order::Nhwc, Order::Nhwc],
    [Order::Nhwc, Order::Nchw],
];

/// The layer in the given orders on an NCHW `x`, its output back in NCHW:
/// the input is permuted into place (a strided view, which the layer copies)
/// and an NHWC output permuted back, so every order is compared in one
/// frame and the gradients reach the same variables.
fn ordered_nchw(
    x: &Tensor,
    k: &Tensor,
    b: &Tensor,
    s: usize,
    act: Act,
    orders: [Order; 2],
) -> Tensor {
    let x = match orders[0] {
        Order::Nchw => x.clone(),
        Order::Nhwc => x.permute((0, 2, 3, 1)).unwrap(),
    };
    let y = conv2d_ordered(&x, k, b, s, act, orders).unwrap();
    match orders[1] {
        Order::Nchw => y,
        Order::Nhwc => y.permute((0, 3, 1, 2)).unwrap(),
    }
}

#[test]
fn every_order_gives_candles_values_and_gradients() {
    for (k, s, hw) in CASES {
        for orders in ORDERS {
            for batch in [1, remainder_batch(3, hw, 4, k, s)] {
                let [x, kern, b, weights] = setup(batch, 3, hw, 4, k, s);
                let fused = ordered_nchw(&x, &kern, &b, s, Act::Relu, orders);
                let reference = graph(&x, &kern, &b, s, Act::Relu);
                let at = format!("{k}/{s} {orders:?} batch {batch}");
                assert_eq!(fused.dims(), reference.dims(), "{at}");
                assert!(max_abs_diff(&fused, &reference) < 1e-12, "{at}");
                let loss = |y: &Tensor| (y * &weights).unwrap().sum_all().unwrap();
                let (g_fused, g_ref) = (
                    loss(&fused).backward().unwrap(),
                    loss(&reference).backward().unwrap(),
                );
                for (name, v) in [("x", &x), ("K", &kern), ("b", &b)] {
                    let (f, r) = (g_fused.get(v).unwrap(), g_ref.get(v).unwrap());
                    assert_eq!(f.dims(), r.dims(), "{at} ∂{name}");
                    assert!(max_abs_diff(f, r) < 1e-10, "{at} ∂{name}");
                }
            }
        }
    }
}

type ConvFn = fn(&Tensor, &Tensor, &Tensor, usize, Act, [Order; 2]) -> Result<Tensor>;

#[test]
fn the_shifted_path_equals_im2col() {
    // Two implementations of the same layer, in every output order, f64:
    // values and all three gradients.
    for (k, s, hw) in [(8, 4, 16), (4, 2, 10), (6, 2, 12)] {
        for out in [Order::Nchw, Order::Nhwc] {
            let [x, kern, b, _] = setup(3, 3, hw, 4, k, s);
            let orders = [Order::Nchw, out];
            let run = |f: ConvFn| {
                let y = f(&x, &kern, &b, s, Act::Relu, orders).unwrap();
                let weights = filled(y.dims(), 5.0);
                let g = (&y * &weights)
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .backward()
                    .unwrap();
                let grads = [&x, &kern, &b].map(|v| g.get(v).unwrap().clone());
                (y, grads)
            };
            let (ys, gs) = run(conv2d_ordered);
            let (yi, gi) = run(conv2d_im2col);
            assert!(max_abs_diff(&ys, &yi) < 1e-12, "{k}/{s} {out:?}");
            for (a, b) in gs.iter().zip(&gi) {
                assert!(max_abs_diff(a, b) < 1e-10, "{k}/{s} {out:?}");
            }
        }
    }
}

#[test]
fn an_nhwc_output_has_the_nhwc_shape() {
    let (x, kern, b) = (
        filled(&[2, 9, 9, 3], 0.0),
        filled(&[5, 3, 4, 4], 1.0),
        filled(&[5], 2.0),
    );
    let nhwc = conv2d_ordered(&x, &kern, &b, 2, Act::Relu, [Order::Nhwc, Order::Nhwc]).unwrap();
    assert_eq!(nhwc.dims(), &[2, 3, 3, 5]);
    let nchw = conv2d_ordered(&x, &kern, &b, 2, Act::Relu, [Order::Nhwc, Order::Nchw]).unwrap();
    assert_eq!(nchw.dims(), &[2, 5, 3, 3]);
    let same = nhwc.permute((0, 3, 1, 2)).unwrap();
    assert!(max_abs_diff(&same, &nchw) < 1e-12);
    // An NCHW-shaped input read as NHWC: 9 channels of a 3×9 image do not
    // fit a kernel over 3 channels.
    let nchw_x = filled(&[2, 3, 9, 9], 0.0);
    assert!(conv2d_ordered(&nchw_x, &kern, &b, 2, Act::Relu, [Order::Nhwc, Order::Nhwc]).is_err());
}

#[test]
fn gradients_agree_with_finite_differences() {
    for ((k, s, hw), orders) in CASES.into_iter().flat_map(|c| ORDERS.map(|o| (c, o))) {
        let [x, kern, b, weights] = setup(2, 2, hw, 3, k, s);
        let loss = |args: &[Tensor]| -> Tensor {
            let y = ordered_nchw(&args[0], &args[1], &args[2], s, Act::Relu, orders);
            (y * &weights).unwrap().sum_all().unwrap()
        };
        let vars = [x.clone(), kern.clone(), b.clone()];
        let grads = loss(&vars).backward().unwrap();
        let h = 1e-6;
        for which in 0..3 {
            let base: Vec<f64> = vars[which].flatten_all().unwrap().to_vec1().unwrap();
            let analytic: Vec<f64> = grads
                .get(&vars[which])
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap();
            // Every 7th entry keeps it quick; the strides cover each kernel
            // position and channel.
            for i in (0..base.len()).step_by(7) {
                let at = |d: f64| {
                    let mut v = base.clone();
                    v[i] += d;
                    let mut args = vars.clone();
                    args[which] = Tensor::from_vec(v, vars[which].shape(), &Device::Cpu).unwrap();
                    loss(&args).to_scalar::<f64>().unwrap()
                };
                let numeric = (at(h) - at(-h)) / (2.0 * h);
                assert!(
                    (numeric - analytic[i]).abs() < 1e-6,
                    "{k}/{s} {orders:?} arg {which} entry {i}: {numeric} vs {}",
                    analytic[i]
                );
            }
        }
    }
}

#[test]
fn a_strided_input_gives_candles_values_and_gradients() {
    // A permuted (non-contiguous) view of [B, H, W, C] data as [B, C, H, W].
    let nhwc = Var::from_tensor(&filled(&[2, 9, 9, 3], 0.4)).unwrap();
    let x = nhwc.as_tensor().permute((0, 3, 1, 2)).unwrap();
    assert!(!x.is_contiguous());
    let (kern, b) = (filled(&[2, 3, 4, 4], 0.9), filled(&[2], 0.2));
    let fused = conv2d(&x, &kern, &b, 2, Act::Relu).unwrap();
    let reference = graph(&x, &kern, &b, 2, Act::Relu);
    assert!(max_abs_diff(&fused, &reference) < 1e-12);
    let gf = fused.sqr().unwrap().sum_all().unwrap().backward().unwrap();
    let gr = reference
        .sqr()
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let (gf, gr) = (gf.get(&nhwc).unwrap(), gr.get(&nhwc).unwrap());
    assert_eq!(gf.dims(), &[2, 9, 9, 3]);
    assert!(max_abs_diff(gf, gr) < 1e-12);
}

#[test]
fn only_the_arguments_that_need_a_gradient_get_one_and_f32_works() {
    let x = Var::from_tensor(&filled(&[2, 2, 9, 9], 0.0)).unwrap();
    let kern = Var::from_tensor(&filled(&[3, 2, 4, 4], 1.0)).unwrap();
    let b = Var::from_tensor(&filled(&[3], 2.0)).unwrap();
    // The first layer: its input is the observation, no gradient.
    let y = conv2d(&x.as_detached_tensor(), &kern, &b, 2, Act::Relu).unwrap();
    let g = y.sum_all().unwrap().backward().unwrap();
    assert!(g.get(&x).is_none());
    assert!(g.get(&kern).is_some() && g.get(&b).is_some());
    let y = conv2d(
        &x,
        &kern.as_detached_tensor(),
        &b.as_detached_tensor(),
        2,
        Act::Relu,
    )
    .unwrap();
    let g = y.sum_all().unwrap().backward().unwrap();
    assert!(g.get(&x).is_some() && g.get(&kern).is_none() && g.get(&b).is_none());
    let as32 = |t: &Tensor| t.to_dtype(DType::F32).unwrap();
    let y64 = conv2d(&x, &kern, &b, 2, Act::Relu).unwrap();
    let y32 = conv2d(&as32(&x), &as32(&kern), &as32(&b), 2, Act::Relu).unwrap();
    assert!(max_abs_diff(&y32.to_dtype(DType::F64).unwrap(), &y64) < 1e-5);
}

#[test]
fn mismatched_arguments_are_errors_not_panics() {
    let (x, kern, b) = (
        filled(&[1, 2, 9, 9], 0.0),
        filled(&[3, 2, 4, 4], 0.0),
        filled(&[3], 0.0),
    );
    assert!(conv2d(&x, &kern, &b, 2, Act::Relu).is_ok());
    let bad_channels = filled(&[3, 1, 4, 4], 0.0);
    assert!(
        conv2d(&x, &bad_channels, &b, 2, Act::Relu).is_err(),
        "C 2 vs 1"
    );
    assert!(
        conv2d(&x, &kern, &filled(&[2], 0.0), 2, Act::Relu).is_err(),
        "bias of 2 for 3 kernels"
    );
    assert!(
        conv2d(&filled(&[1, 2, 3, 3], 0.0), &kern, &b, 2, Act::Relu).is_err(),
        "input under the kernel"
    );
    assert!(
        conv2d(&x.flatten_from(1).unwrap(), &kern, &b, 2, Act::Relu).is_err(),
        "a matrix input"
    );
    assert!(conv2d(&x, &kern, &b, 0, Act::Relu).is_err(), "stride 0");
    assert!(conv2d(&x, &kern, &b, 2, Act::Tanh).is_err(), "tanh");
    assert!(
        conv2d(&x, &kern.to_dtype(DType::F32).unwrap(), &b, 2, Act::Relu).is_err(),
        "mixed dtypes"
    );
}

/// A batch of `2·nb + 1` samples for the block size `nb` the layer picks at
/// this shape in f64: two full blocks and a remainder of one.
fn remainder_batch(c: usize, hw: usize, o: usize, k: usize, s: usize) -> usize {
    let orders = [Order::Nchw, Order::Nchw];
    let g = Geom::new(&[1, c, hw, hw], &[o, c, k, k], &[o], s, orders).unwrap();
    let g = Geom {
        batch: usize::MAX,
        ..g
    };
    let block = match shifted::Plan::of(&g) {
        Some(plan) => plan.block(&g, 8),
        None => g.block(8),
    };
    2 * block + 1
}

#[test]
fn blocks_with_a_remainder_and_batch_1_equal_candles_graph() {
    for (k, s, hw) in CASES {
        let (c, o) = (4, 5);
        for batch in [1, remainder_batch(c, hw, o, k, s)] {
            let [x, kern, b, weights] = setup(batch, c, hw, o, k, s);
            let fused = conv2d(&x, &kern, &b, s, Act::Relu).unwrap();
            let reference = graph(&x, &kern, &b, s, Act::Relu);
            assert!(
                max_abs_diff(&fused, &reference) < 1e-12,
                "{k}/{s} batch {batch}"
            );
            let loss = |y: &Tensor| (y * &weights).unwrap().sum_all().unwrap();
            let g_fused = loss(&fused).backward().unwrap();
            let g_ref = loss(&reference).backward().unwrap();
            for (name, v) in [("x", &x), ("K", &kern), ("b", &b)] {
                let (f, r) = (g_fused.get(v).unwrap(), g_ref.get(v).unwrap());
                assert!(max_abs_diff(f, r) < 1e-10, "{k}/{s} batch {batch} ∂{name}");
            }
        }
    }
}

/// The layer's output and gradients as plain numbers, for exact comparison.
fn run_exactly(batch: usize, k: usize, s: usize, hw: usize) -> Vec<Vec<f64>> {
    let [x, kern, b, weights] = setup(batch, 4, hw, 5, k, s);
    let y = conv2d(&x, &kern, &b, s, Act::Relu).unwrap();
    let grads = (&y * &weights)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let flat = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f64>().unwrap();
    let mut out = vec![flat(&y)];
    out.extend([&x, &kern, &b].map(|v| flat(grads.get(v).unwrap())));
    out
}

#[test]
fn a_reused_scratch_gives_a_fresh_threads_values() {
    for (k, s, hw) in CASES {
        let big = remainder_batch(4, hw, 5, k, s);
        // This thread's scratch first holds a larger call's numbers.
        let after_big = {
            run_exactly(big, k, s, hw);
            run_exactly(3, k, s, hw)
        };
        let fresh = std::thread::spawn(move || run_exactly(3, k, s, hw))
            .join()
            .unwrap();
        assert_eq!(after_big, fresh, "{k}/{s}");
        let big_again = run_exactly(big, k, s, hw);
        let big_fresh = std::thread::spawn(move || run_exactly(big, k, s, hw))
            .join()
            .unwrap();
        assert_eq!(big_again, big_fresh, "{k}/{s} batch {big}");
    }
}
