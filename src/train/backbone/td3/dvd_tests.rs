//! DvD's push through the TD3 actor loss, end to end in f64: the change it
//! makes to the actor's gradient is −factor · ∂ log det K / ∂θ_j at the
//! actor's current parameters, checked against central finite differences
//! of log det K through the actor.

use crate::train::population::methods::dvd::LogDetKernel;
use super::nets::{Shape, Td3Nets};
use super::update::{DvdTerm, Hyper, Learner, Signal};
use crate::diversity::kernel::{bandwidth, log_det_and_grad};
use crate::train::nn::rng_for;
use candle_core::{DType, Device, Tensor};

fn shape() -> Shape {
    Shape {
        obs: 3,
        feats: 1,
        bd: 1,
        low: vec![-1.0, -2.0],
        high: vec![1.0, 2.0],
        hidden: vec![5],
    }
}

fn embed(nets: &Td3Nets, probes: &Tensor) -> Vec<f64> {
    nets.act(probes)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

#[test]
fn the_dvd_term_adds_minus_factor_times_the_log_det_gradient() {
    let sh = shape();
    let nets: Vec<Td3Nets> = (0..3)
        .map(|s| Td3Nets::new(&sh, DType::F64, &mut rng_for(10 + s, &[])).unwrap())
        .collect();
    let probes: Vec<f64> = (0..12).map(|i| ((i * 7 % 11) as f64 - 5.0) / 3.0).collect();
    let p = Tensor::from_vec(probes, (4, 3), &Device::Cpu).unwrap();
    let e: Vec<Vec<f64>> = nets.iter().map(|n| embed(n, &p)).collect();
    let h = bandwidth(&e, None).unwrap();
    let factor = 0.7;
    let hyper = Hyper {
        gamma: 0.99,
        tau: 0.005,
        policy_noise: 0.1,
        noise_clip: 0.5,
        policy_delay: 1,
        normalize: true,
        train_q_bd: true,
    };
    let mut learner = Learner::new(
        Td3Nets::new(&sh, DType::F64, &mut rng_for(10, &[])).unwrap(),
        hyper,
        1e-3,
        1e-8,
    )
    .unwrap();
    let obs = Tensor::from_vec(vec![0.3, -0.2, 0.1, 0.5, 0.4, -0.6], (2, 3), &Device::Cpu).unwrap();
    let feats = Tensor::zeros((2, 1), DType::F64, &Device::Cpu).unwrap();
    let off = Signal {
        weights: &[0.0],
        lambda: 0.0,
    };
    let grads = |l: &Learner| {
        let loss = l.actor_loss(&obs, &feats, off, None).unwrap().loss;
        let store = loss.backward().unwrap();
        l.nets
            .params_of(&["actor"])
            .into_iter()
            .map(|(name, v)| {
                let g: Vec<f64> = store
                    .get(v.as_tensor())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap();
                (name, v, g)
            })
            .collect::<Vec<_>>()
    };
    let term = || DvdTerm {
        probes: p.clone(),
        objective: std::sync::Arc::new(LogDetKernel {
            embeddings: e.clone(),
            bandwidth: h,
        }),
        agent: 0,
        factor,
    };
    let step = 1e-6;
    let mut checked = 0;
    // At the round's parameters, and again after the actor has moved away
    // from them within the round (the push follows the current policy
    // against the others' embeddings as the round began).
    for pass in 0..2 {
        if pass == 1 {
            for (_, var) in learner.nets.params_of(&["actor"]) {
                let v: Vec<f64> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
                let moved: Vec<f64> = v
                    .iter()
                    .enumerate()
                    .map(|(i, x)| x + 0.1 * (i as f64).sin())
                    .collect();
                var.set(&Tensor::from_vec(moved, var.dims(), &Device::Cpu).unwrap())
                    .unwrap();
            }
        }
        learner.dvd = None;
        let without = grads(&learner);
        learner.dvd = Some(term());
        let with = grads(&learner);
        for ((name, var, g0), (_, _, g1)) in without.iter().zip(&with) {
            let base: Vec<f64> = var.as_tensor().flatten_all().unwrap().to_vec1().unwrap();
            for x in 0..base.len() {
                let at = |d: f64| {
                    let mut v = base.clone();
                    v[x] += d;
                    var.set(&Tensor::from_vec(v, var.dims(), &Device::Cpu).unwrap())
                        .unwrap();
                    let mut pe = e.clone();
                    pe[0] = embed(&learner.nets, &p);
                    log_det_and_grad(&pe, h).unwrap().0
                };
                let fd = (at(step) - at(-step)) / (2.0 * step);
                var.set(&Tensor::from_vec(base.clone(), var.dims(), &Device::Cpu).unwrap())
                    .unwrap();
                let push = g1[x] - g0[x];
                assert!(
                    (push + factor * fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "pass {pass} {name}[{x}]: push {push}, −factor·fd {}",
                    -factor * fd
                );
                checked += 1;
            }
        }
    }
    assert!(checked > 40, "{checked}");
}
