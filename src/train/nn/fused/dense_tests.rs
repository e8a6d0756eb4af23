//! The fused layer against candle's own graph (values and gradients, f64),
//! and its gradients against central finite differences.

use super::*;
use candle_core::{Device, Var};

/// A deterministic, non-trivial matrix (no RNG needed).
fn filled(rows: usize, cols: usize, phase: f64) -> Tensor {
    let data: Vec<f64> = (0..rows * cols)
        .map(|i| ((i as f64 + phase) * 0.7).sin() * 0.9)
        .collect();
    Tensor::from_vec(data, (rows, cols), &Device::Cpu).unwrap()
}

/// The same layer through candle's generic ops.
fn graph(x: &Tensor, w: &Tensor, b: &Tensor, act: Act) -> Tensor {
    let z = x.matmul(w).unwrap().broadcast_add(b).unwrap();
    match act {
        Act::Linear => z,
        Act::Relu => z.relu().unwrap(),
        Act::Tanh => z.tanh().unwrap(),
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

/// (x, W, b) as variables, and a loss weighting each output differently.
fn setup(batch: usize, input: usize, output: usize) -> (Var, Var, Var, Tensor) {
    let x = Var::from_tensor(&filled(batch, input, 0.3)).unwrap();
    let w = Var::from_tensor(&filled(input, output, 1.1)).unwrap();
    let b = Var::from_tensor(&filled(1, output, 2.0).flatten_all().unwrap()).unwrap();
    let weights = filled(batch, output, 5.0);
    (x, w, b, weights)
}

#[test]
fn values_and_gradients_equal_candles_graph() {
    for act in [Act::Linear, Act::Relu, Act::Tanh] {
        let (x, w, b, weights) = setup(7, 5, 4);
        let fused = dense(&x, &w, &b, act).unwrap();
        let reference = graph(&x, &w, &b, act);
        assert!(max_abs_diff(&fused, &reference) < 1e-12, "{act:?} forward");
        let g_fused = (&fused * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let g_ref = (&reference * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for (name, v) in [("x", &x), ("W", &w), ("b", &b)] {
            let (f, r) = (g_fused.get(v).unwrap(), g_ref.get(v).unwrap());
            assert_eq!(f.dims(), r.dims(), "{act:?} ∂{name}");
            assert!(max_abs_diff(f, r) < 1e-12, "{act:?} ∂{name}");
        }
    }
}

#[test]
fn gradients_agree_with_finite_differences() {
    let (x, w, b, weights) = setup(3, 4, 3);
    let loss = |x: &Tensor, w: &Tensor, b: &Tensor| -> f64 {
        let y = dense(x, w, b, Act::Tanh).unwrap();
        (y * &weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
    };
    let grads = (dense(&x, &w, &b, Act::Tanh).unwrap() * &weights)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let h = 1e-6;
    for which in 0..3 {
        let var = [&x, &w, &b][which];
        let base: Vec<f64> = var.flatten_all().unwrap().to_vec1().unwrap();
        let analytic: Vec<f64> = grads
            .get(var)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        for i in 0..base.len() {
            let at = |d: f64| {
                let mut v = base.clone();
                v[i] += d;
                let t = Tensor::from_vec(v, var.shape(), &Device::Cpu).unwrap();
                let mut args = [
                    x.as_tensor().clone(),
                    w.as_tensor().clone(),
                    b.as_tensor().clone(),
                ];
                args[which] = t;
                loss(&args[0], &args[1], &args[2])
            };
            let numeric = (at(h) - at(-h)) / (2.0 * h);
            assert!(
                (numeric - analytic[i]).abs() < 1e-7,
                "arg {which} entry {i}: {numeric} vs {}",
                analytic[i]
            );
        }
    }
}

#[test]
fn only_the_arguments_that_need_a_gradient_get_one() {
    let (x, w, b, _) = setup(4, 3, 2);
    // Frozen weights (a critic differentiated in its input only).
    let y = dense(
        &x,
        &w.as_detached_tensor(),
        &b.as_detached_tensor(),
        Act::Relu,
    )
    .unwrap();
    let g = y.sum_all().unwrap().backward().unwrap();
    assert!(g.get(&x).is_some());
    assert!(g.get(&w).is_none() && g.get(&b).is_none());
    // A constant input (a critic trained on stored states).
    let y = dense(&x.as_detached_tensor(), &w, &b, Act::Relu).unwrap();
    let g = y.sum_all().unwrap().backward().unwrap();
    assert!(g.get(&x).is_none());
    assert!(g.get(&w).is_some() && g.get(&b).is_some());
}

#[test]
fn strided_inputs_and_f32_work() {
    // A transposed (non-contiguous) input.
    let xt = filled(5, 6, 0.1).t().unwrap();
    let (w, b) = (filled(5, 3, 0.4), filled(1, 3, 0.8).flatten_all().unwrap());
    let fused = dense(&xt, &w, &b, Act::Relu).unwrap();
    assert!(max_abs_diff(&fused, &graph(&xt, &w, &b, Act::Relu)) < 1e-12);
    let as32 = |t: &Tensor| t.to_dtype(DType::F32).unwrap();
    let fused32 = dense(&as32(&xt), &as32(&w), &as32(&b), Act::Relu).unwrap();
    let diff = max_abs_diff(&fused32.to_dtype(DType::F64).unwrap(), &fused);
    assert!(diff < 1e-5, "{diff}");
}

#[test]
fn mismatched_arguments_are_errors_not_panics() {
    let (x, w, b) = (
        filled(2, 3, 0.0),
        filled(4, 2, 0.0),
        filled(1, 2, 0.0).flatten_all().unwrap(),
    );
    assert!(dense(&x, &w, &b, Act::Linear).is_err(), "inner dims 3 vs 4");
    let w = filled(3, 2, 0.0);
    let wrong_bias = filled(1, 3, 0.0).flatten_all().unwrap();
    assert!(
        dense(&x, &w, &wrong_bias, Act::Linear).is_err(),
        "bias of 3 for 2 outputs"
    );
    assert!(
        dense(&x, &w.to_dtype(DType::F32).unwrap(), &b, Act::Linear).is_err(),
        "mixed dtypes"
    );
}

#[test]
fn f32_tanh_is_within_5e_7_of_libms_and_keeps_nan() {
    let grid: Vec<f32> = (-200_000..=200_000).map(|i| i as f32 * 5e-5).collect();
    let mut y = grid.clone();
    <f32 as super::Tanh>::tanh_in_place(&mut y);
    for (&x, &t) in grid.iter().zip(&y) {
        let exact = (x as f64).tanh();
        assert!(
            (t as f64 - exact).abs() < 5e-7,
            "tanh({x}) = {t}, libm {exact}"
        );
        assert!(t.abs() <= 1.0);
    }
    let mut far = [-1e30f32, -20.0, 20.0, 1e30, f32::NAN];
    <f32 as super::Tanh>::tanh_in_place(&mut far);
    for (t, sign) in far[..4].iter().zip([-1.0, -1.0, 1.0, 1.0]) {
        assert!((t - sign).abs() < 1e-7, "{t} at the clamp");
    }
    assert!(far[4].is_nan(), "a diverged network shows as one");
}
