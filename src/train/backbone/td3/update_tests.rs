//! The TD3 update against hand-computed targets and central finite
//! differences (f64 networks): eq. 8's gradient, the scaling of its terms,
//! guidance's pull and DvD's push.

use super::config::ActionGradient;
use super::nets::{q, q_bd, Shape, Td3Nets};
use super::update::{self, actor_loss, Diversity, Dvd, Hyper, Optimizers, Terms};
use super::Td3Policy;
use crate::diversity::kernel::{bandwidth, log_det_and_grad};
use crate::train::backbone::{Actor, EmbeddingPush, Guide};
use crate::train::nn::rng_for;
use crate::train::population::methods::dvd::LogDetKernel;
use crate::train::replay::Batch;
use candle_core::{DType, Device, Tensor};

fn t(data: &[f64], dims: (usize, usize), dtype: DType) -> Tensor {
    Tensor::from_vec(data.to_vec(), dims, &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap()
}

fn set(nets: &Td3Nets, name: &str, data: &[f64]) {
    let var = nets
        .var(name)
        .unwrap_or_else(|| panic!("no parameter {name}"));
    let v = Tensor::from_vec(data.to_vec(), var.dims(), &Device::Cpu)
        .unwrap()
        .to_dtype(nets.dtype)
        .unwrap();
    var.set(&v).unwrap();
}

fn col(x: &Tensor) -> Vec<f64> {
    x.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

fn hyper(normalize: bool) -> Hyper {
    Hyper {
        gamma: 0.9,
        tau: 0.25,
        policy_noise: 0.5,
        noise_clip: 0.5,
        policy_delay: 2,
        normalize,
        train_q_bd: true,
        action_gradient: ActionGradient::Learned,
    }
}

/// Eq. 8's push with the weights `w` and λ.
fn push(weights: &[f64], lambda: f64) -> Terms<'_> {
    Terms {
        diversity: Some(Diversity {
            weights,
            lambda,
            exact: None,
            q_bd_weights: None,
        }),
        ..Terms::default()
    }
}

/// Linear networks (no hidden layer) on 1-d obs, features and actions in
/// [−2, 2], with target weights set so the targets can be worked by hand:
/// π'(s) = 2·tanh(0.5·s), Q1'(s, a) = a, Q2'(s, a) = 1.5 − a,
/// Q_B'(s, f, a) = [s + a, f + a].
fn hand_nets() -> Td3Nets {
    let shape = Shape {
        obs: 1,
        feats: 1,
        bd: 2,
        low: vec![-2.0],
        high: vec![2.0],
        hidden: vec![],
    };
    let nets = Td3Nets::new(&shape, DType::F32, &mut rng_for(1, &[])).unwrap();
    set(&nets, "target.actor.0.w", &[0.5]);
    set(&nets, "target.actor.0.b", &[0.0]);
    set(&nets, "target.critic1.0.w", &[0.0, 1.0]);
    set(&nets, "target.critic1.0.b", &[0.0]);
    set(&nets, "target.critic2.0.w", &[0.0, -1.0]);
    set(&nets, "target.critic2.0.b", &[1.5]);
    set(&nets, "target.q_bd.0.w", &[1.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    set(&nets, "target.q_bd.0.b", &[0.0, 0.0]);
    nets
}

/// Four transitions: 0 runs on, 1 is cut by the time limit (truncated),
/// 2 terminates, 3 runs on.
fn hand_batch() -> Batch {
    let f = DType::F32;
    let zeros = t(&[0.0; 4], (4, 1), f);
    Batch {
        obs: zeros.clone(),
        feats: zeros.clone(),
        action: zeros,
        reward: t(&[1.0, 2.0, 3.0, 4.0], (4, 1), f),
        terminated: t(&[0.0, 0.0, 1.0, 0.0], (4, 1), f),
        ended: t(&[0.0, 1.0, 1.0, 0.0], (4, 1), f),
        // tanh(±20) is ±1 in f32: π'(±40) = ±2 exactly, π'(0) = 0.
        next_obs: t(&[0.0, 0.0, 40.0, -40.0], (4, 1), f),
        next_feats: t(&[10.0, 20.0, 30.0, 40.0], (4, 1), f),
        final_bd: t(&[0.0, 0.0, 7.0, -7.0, 8.0, -8.0, 0.0, 0.0], (4, 2), f),
    }
}

fn close(got: &[f64], want: &[f64], tol: f64) {
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() <= tol, "{got:?} vs {want:?}");
    }
}

#[test]
fn td3_targets_on_a_hand_computed_batch() {
    let (n, h) = (hand_nets(), hyper(true));
    let b = hand_batch();
    // σ·ε = 0.2 (inside the clip), 1.5 → 0.5 (clipped), 0.5, −1 → −0.5; ×2 (scale).
    let eps = t(&[0.4, 3.0, 1.0, -2.0], (4, 1), DType::F32);
    // a' = 0 + 0.4, 0 + 1, 2 + 1 → 2 (bound), −2 − 1 → −2 (bound).
    close(
        &col(&update::target_action(&n, &h, &b.next_obs, &eps).unwrap()),
        &[0.4, 1.0, 2.0, -2.0],
        1e-6,
    );
    let (y_r, y_b) = update::targets(&n, &h, &b, &eps).unwrap();
    // min(Q1', Q2') = min(a', 1.5 − a') = 0.4 (Q1'), 0.5 (Q2'), −0.5, −2 (Q1').
    // y = r + 0.9·(1 − terminated)·min: 1.36; 2.45 (truncated still
    // bootstraps: 2 if the cut stopped it, 1.55 without the noise clip);
    // exactly 3 (terminated); 2.2 (1.3 without the action bounds).
    let y = col(&y_r);
    close(&y, &[1.36, 2.45, 3.0, 2.2], 1e-6);
    assert_eq!(
        y[2], 3.0,
        "a terminated step's target is exactly its reward"
    );
    // Q_B: bootstrapped [s' + a', f' + a'] where the episode runs on,
    // exactly the final BD where it ended (truncated or terminated).
    let yb = y_b
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
        .to_vec2::<f64>()
        .unwrap();
    close(&yb[0], &[0.4, 10.4], 1e-6);
    assert_eq!(yb[1], [7.0, -7.0]);
    assert_eq!(yb[2], [8.0, -8.0]);
    close(&yb[3], &[-42.0, 38.0], 1e-6);
}

#[test]
fn delayed_actor_and_polyak_targets() {
    let (n, h) = (hand_nets(), hyper(true));
    let mut opt = Optimizers::new(&n, 1e-3, 1e-8).unwrap();
    let b = hand_batch();
    let value = |name: &str| col(&n.var(name).unwrap().as_detached_tensor());
    let before = value("target.critic1.0.w");
    let mut rng = rng_for(2, &[]);
    let off = Terms::default();
    let first = update::update(&n, &mut opt, &h, &b, &mut rng, &off).unwrap();
    let names: Vec<&str> = first.0.iter().map(|(k, _)| *k).collect();
    assert_eq!(names, ["critic", "q_bd"], "no actor step yet");
    assert_eq!(value("target.critic1.0.w"), before);
    let second = update::update(&n, &mut opt, &h, &b, &mut rng, &off).unwrap();
    assert!(second.get("actor").is_some());
    assert_eq!((opt.critic.t, opt.actor.t), (2, 1));
    let want: Vec<f64> = value("critic1.0.w")
        .iter()
        .zip(&before)
        .map(|(o, t)| 0.25 * o + 0.75 * t)
        .collect();
    close(&value("target.critic1.0.w"), &want, 1e-6);
}

/// Small f64 networks with a hidden layer, a batch of 5 and a teacher.
fn fd_setup() -> (Td3Nets, Td3Policy, Tensor, Tensor) {
    let shape = Shape {
        obs: 2,
        feats: 1,
        bd: 2,
        low: vec![-1.0, -0.5],
        high: vec![1.0, 1.5],
        hidden: vec![4],
    };
    let nets = Td3Nets::new(&shape, DType::F64, &mut rng_for(3, &[])).unwrap();
    let teacher = Td3Nets::new(&shape, DType::F64, &mut rng_for(4, &[])).unwrap();
    let mut rng = rng_for(5, &[]);
    let obs = update::standard_normal(&[5, 2], DType::F64, &mut rng).unwrap();
    let feats = update::standard_normal(&[5, 1], DType::F64, &mut rng).unwrap();
    (nets, Td3Policy { nets: teacher }, obs, feats)
}

/// The actor's parameters' gradients of the actor loss, flattened in name order.
fn actor_grads(n: &Td3Nets, h: &Hyper, obs: &Tensor, feats: &Tensor, terms: &Terms) -> Vec<f64> {
    let al = actor_loss(n, h, obs, feats, terms).unwrap();
    let grads = al.loss.backward().unwrap();
    n.params_of(&["actor"])
        .iter()
        .flat_map(|(_, v)| col(grads.get(v).unwrap()))
        .collect()
}

/// The teacher's actions on `obs` as the update sees them (through the
/// guide: f32 observations in, f32 actions out).
fn teacher_targets(teacher: &Td3Policy, obs: &Tensor) -> Tensor {
    let flat = obs.to_dtype(DType::F32).unwrap().flatten_all().unwrap();
    let n = obs.dim(0).unwrap();
    let a = teacher.guide_targets(&flat.to_vec1().unwrap(), n).unwrap();
    Tensor::from_vec(a, (n, 2), &Device::Cpu)
        .unwrap()
        .to_dtype(DType::F64)
        .unwrap()
}

#[test]
fn actor_loss_gradient_matches_central_finite_differences() {
    for normalize in [true, false] {
        let (n, teacher, obs, feats) = fd_setup();
        let h = hyper(normalize);
        let weights = [0.7, -1.3];
        let guide = Guide {
            coef: 0.3,
            actor: &teacher,
        };
        let terms = Terms {
            guide: Some(&guide),
            ..push(&weights, 0.4)
        };
        let al = actor_loss(&n, &h, &obs, &feats, &terms).unwrap();
        let (c_r, c_d) = al.scales;
        assert!(c_r > 0.0 && c_d > 0.0);
        // L with the scales held at their values (they are detached).
        let w = t(&weights, (2, 1), DType::F64);
        let targets = teacher_targets(&teacher, &obs);
        let loss = || -> f64 {
            let a = n.act(&obs).unwrap();
            let qr = q(&n.critic1, &obs, &a).unwrap().mean_all().unwrap();
            let d = q_bd(&n.q_bd, &obs, &feats, &a)
                .unwrap()
                .matmul(&w)
                .unwrap()
                .mean_all()
                .unwrap();
            let pull = (&a - &targets).unwrap().sqr().unwrap().mean_all().unwrap();
            let s = |x: Tensor| x.to_scalar::<f64>().unwrap();
            -c_r * s(qr) - 0.4 * c_d * s(d) + guide.coef * s(pull)
        };
        assert!(
            (al.value - loss()).abs() < 1e-12,
            "{} vs {}",
            al.value,
            loss()
        );
        let analytic = actor_grads(&n, &h, &obs, &feats, &terms);
        assert_matches_central_differences(&n, &analytic, &loss);
    }
}

/// `analytic` (the actor's gradients in name order) against central
/// differences of `loss` in each actor parameter.
fn assert_matches_central_differences(n: &Td3Nets, analytic: &[f64], loss: &dyn Fn() -> f64) {
    let mut k = 0;
    let step = 1e-6;
    for (name, var) in n.params_of(&["actor"]) {
        let base = col(var.as_tensor());
        for i in 0..base.len() {
            let shifted = |d: f64| {
                let mut v = base.clone();
                v[i] += d;
                var.set(&Tensor::from_vec(v, var.dims(), &Device::Cpu).unwrap())
                    .unwrap();
                loss()
            };
            let fd = (shifted(step) - shifted(-step)) / (2.0 * step);
            shifted(0.0);
            let g = analytic[k];
            assert!(
                (g - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                "{name}[{i}]: autograd {g}, central difference {fd}"
            );
            k += 1;
        }
    }
    assert_eq!(k, analytic.len());
}

/// `td3.action_gradient: exact | both | split`: the push on the action is
/// the exact `p = Σ_i w_i S_i` (alone, or added to Q_B's; under `split`
/// Q_B's weights leave out the BDs `p` carries), so the actor descends
/// `−c_R·Q_R − λ·c_D·(mean_b p·π(s_b) [+ Σ_i w'_i Q_{B,i}])`.
#[test]
fn the_exact_action_push_is_the_gradient_of_its_surrogate() {
    for how in [
        ActionGradient::Exact,
        ActionGradient::Both,
        ActionGradient::Split,
    ] {
        for normalize in [true, false] {
            let (n, _, obs, feats) = fd_setup();
            let h = Hyper {
                action_gradient: how,
                ..hyper(normalize)
            };
            let weights = [0.7, -1.3];
            let p = vec![0.25, -0.6];
            // Split: BD 0 is carried exactly, BD 1 by Q_B.
            let q_bd_weights = (how == ActionGradient::Split).then(|| vec![0.0, -1.3]);
            let terms = Terms {
                diversity: Some(Diversity {
                    weights: &weights,
                    lambda: 0.4,
                    exact: Some(p.clone()),
                    q_bd_weights: q_bd_weights.clone(),
                }),
                ..Terms::default()
            };
            let al = actor_loss(&n, &h, &obs, &feats, &terms).unwrap();
            let (c_r, c_d) = al.scales;
            assert!(c_d > 0.0, "{how:?}");
            // Both: how far Q_B's push agrees with the exact one, a cosine.
            match how {
                ActionGradient::Both | ActionGradient::Split => {
                    let cos = al.q_bd_alignment.expect("an alignment");
                    assert!((-1.0..=1.0).contains(&cos) && cos != 0.0, "{cos}");
                }
                _ => assert_eq!(al.q_bd_alignment, None),
            }
            let w = t(
                q_bd_weights.as_deref().unwrap_or(&weights),
                (2, 1),
                DType::F64,
            );
            let pt = t(&p, (2, 1), DType::F64);
            let loss = || -> f64 {
                let s = |x: Tensor| x.mean_all().unwrap().to_scalar::<f64>().unwrap();
                let a = n.act(&obs).unwrap();
                let qr = s(q(&n.critic1, &obs, &a).unwrap());
                let mut d = s(a.matmul(&pt).unwrap());
                if how != ActionGradient::Exact {
                    d += s(q_bd(&n.q_bd, &obs, &feats, &a).unwrap().matmul(&w).unwrap());
                }
                -c_r * qr - 0.4 * c_d * d
            };
            assert!(
                (al.value - loss()).abs() < 1e-12,
                "{how:?}: {} vs {}",
                al.value,
                loss()
            );
            let analytic = actor_grads(&n, &h, &obs, &feats, &terms);
            assert_matches_central_differences(&n, &analytic, &loss);
            // Exact alone ignores Q_B: another Q_B gives the same gradient.
            if how == ActionGradient::Exact {
                scale_last_layer(&n, "q_bd", 3.0, 1.0);
                assert_eq!(actor_grads(&n, &h, &obs, &feats, &terms), analytic);
            }
        }
    }
}

fn scale_last_layer(nets: &Td3Nets, net: &str, mul: f64, add: f64) {
    let (w, b) = (format!("{net}.1.w"), format!("{net}.1.b"));
    let wv = col(nets.var(&w).unwrap().as_tensor());
    let bv = col(nets.var(&b).unwrap().as_tensor());
    set(nets, &w, &wv.iter().map(|x| x * mul).collect::<Vec<_>>());
    set(
        nets,
        &b,
        &bv.iter().map(|x| x * mul + add).collect::<Vec<_>>(),
    );
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum();
    let den: f64 = b.iter().map(|y| y * y).sum();
    (num / den).sqrt()
}

#[test]
fn normalized_terms_ignore_the_units_of_rewards_and_bds() {
    let (n, _, obs, feats) = fd_setup();
    let h = hyper(true);
    let sig = push(&[0.7, -1.3], 0.4);
    let base = actor_grads(&n, &h, &obs, &feats, &sig);
    // Rewards ×100 (+ an offset) and BDs ×1000 (+ an offset): Q_R and Q_B
    // scale with them; the normalized actor gradient does not move.
    scale_last_layer(&n, "critic1", 100.0, 7.0);
    scale_last_layer(&n, "q_bd", 1000.0, -3.0);
    close(
        &actor_grads(&n, &h, &obs, &feats, &sig),
        &base,
        1e-9 * (1.0 + base.iter().map(|x| x.abs()).sum::<f64>()),
    );
    // So does a larger ∂f/∂B̂ (only λ sets the diversity term's weight).
    let big = push(&[7.0, -13.0], 0.4);
    assert!(rel_diff(&actor_grads(&n, &h, &obs, &feats, &big), &base) < 1e-9);
    // Without normalization the same rescaling changes the gradient.
    let (raw, _, obs, feats) = fd_setup();
    let h = hyper(false);
    let raw_base = actor_grads(&raw, &h, &obs, &feats, &sig);
    scale_last_layer(&raw, "critic1", 100.0, 7.0);
    assert!(rel_diff(&actor_grads(&raw, &h, &obs, &feats, &sig), &raw_base) > 1.0);
}

#[test]
fn without_a_push_q_bd_does_not_touch_the_actor() {
    let (n, _, obs, feats) = fd_setup();
    let h = hyper(true);
    let (none, zero) = (push(&[0.7, -1.3], 0.0), push(&[0.0, 0.0], 0.4));
    let base = actor_grads(&n, &h, &obs, &feats, &Terms::default());
    scale_last_layer(&n, "q_bd", -50.0, 1.0);
    assert_eq!(actor_grads(&n, &h, &obs, &feats, &none), base);
    assert_eq!(actor_grads(&n, &h, &obs, &feats, &zero), base);
    // With the push, λ sets the ratio of the two unit-RMS pushes: λ = 1
    // moves the gradient away from the quality-only one.
    let on = push(&[0.7, -1.3], 1.0);
    assert!(rel_diff(&actor_grads(&n, &h, &obs, &feats, &on), &base) > 0.1);
}

#[test]
fn an_untrained_q_bd_stays_put_and_changes_nothing_else() {
    let run = |train_q_bd: bool| {
        let (n, _, obs, feats) = fd_setup();
        let h = Hyper {
            train_q_bd,
            ..hyper(true)
        };
        let mut opt = Optimizers::new(&n, 1e-3, 1e-8).unwrap();
        let b = Batch {
            obs: obs.clone(),
            feats: feats.clone(),
            action: t(
                &[0.1, 0.2, -0.3, 0.4, 0.5, -0.6, 0.7, 0.8, -0.9, 1.0],
                (5, 2),
                DType::F64,
            ),
            reward: t(&[1.0, 0.5, -1.0, 2.0, 0.0], (5, 1), DType::F64),
            terminated: t(&[0.0, 0.0, 1.0, 0.0, 0.0], (5, 1), DType::F64),
            ended: t(&[0.0, 1.0, 1.0, 0.0, 0.0], (5, 1), DType::F64),
            next_obs: obs.affine(0.5, 0.1).unwrap(),
            next_feats: feats.affine(2.0, 0.0).unwrap(),
            final_bd: t(&[0.3; 10], (5, 2), DType::F64),
        };
        let mut rng = rng_for(8, &[]);
        let losses: Vec<_> = (0..4)
            .map(|_| update::update(&n, &mut opt, &h, &b, &mut rng, &Terms::default()).unwrap())
            .collect();
        (n, losses)
    };
    let (trained, with) = run(true);
    let (untrained, without) = run(false);
    let value = |n: &Td3Nets, name: &str| col(&n.var(name).unwrap().as_detached_tensor());
    let fresh = Td3Nets::new(&untrained.shape, DType::F64, &mut rng_for(3, &[])).unwrap();
    for name in ["q_bd.0.w", "q_bd.1.b", "target.q_bd.0.w"] {
        assert_eq!(value(&untrained, name), value(&fresh, name), "{name}");
        assert_ne!(
            value(&trained, name),
            value(&untrained, name),
            "{name} trains when asked"
        );
    }
    for name in [
        "critic1.0.w",
        "critic2.1.w",
        "actor.0.w",
        "target.actor.1.b",
        "target.critic1.0.w",
    ] {
        assert_eq!(value(&trained, name), value(&untrained, name), "{name}");
    }
    for (a, b) in with.iter().zip(&without) {
        assert_eq!(
            (a.get("critic"), a.get("actor")),
            (b.get("critic"), b.get("actor"))
        );
        assert!(a.get("q_bd").is_some() && b.get("q_bd").is_none());
    }
}

/// DvD's push through the actor loss: the change it makes to the actor's
/// gradient is −factor · ∂ log det K / ∂θ_j at the actor's current
/// parameters, against central finite differences of log det K through
/// the actor.
#[test]
fn the_dvd_term_adds_minus_factor_times_the_log_det_gradient() {
    let sh = Shape {
        obs: 3,
        feats: 1,
        bd: 1,
        low: vec![-1.0, -2.0],
        high: vec![1.0, 2.0],
        hidden: vec![5],
    };
    let embed = |nets: &Td3Nets, probes: &Tensor| col(&nets.act(probes).unwrap());
    let nets: Vec<Td3Nets> = (0..3)
        .map(|s| Td3Nets::new(&sh, DType::F64, &mut rng_for(10 + s, &[])).unwrap())
        .collect();
    let probes: Vec<f32> = (0..12).map(|i| ((i * 7 % 11) as f32 - 5.0) / 3.0).collect();
    let p = t(
        &probes.iter().map(|&x| x as f64).collect::<Vec<_>>(),
        (4, 3),
        DType::F64,
    );
    let e: Vec<Vec<f64>> = nets.iter().map(|n| embed(n, &p)).collect();
    let bw = bandwidth(&e, None).unwrap();
    let factor = 0.7;
    let h = Hyper {
        policy_delay: 1,
        ..hyper(true)
    };
    let own = &nets[0];
    let obs = t(&[0.3, -0.2, 0.1, 0.5, 0.4, -0.6], (2, 3), DType::F64);
    let feats = Tensor::zeros((2, 1), DType::F64, &Device::Cpu).unwrap();
    let dvd = EmbeddingPush {
        probes: &probes,
        n: 4,
        agent: 0,
        factor,
        objective: std::sync::Arc::new(LogDetKernel {
            embeddings: e.clone(),
            bandwidth: bw,
        }),
    };
    let with = Terms {
        dvd: Some(Dvd::new(dvd, 3, DType::F64).unwrap()),
        ..Terms::default()
    };
    let step = 1e-6;
    let mut checked = 0;
    // At the round's parameters, and again after the actor has moved away
    // from them within the round (the push follows the current policy
    // against the others' embeddings as the round began).
    for pass in 0..2 {
        if pass == 1 {
            for (_, var) in own.params_of(&["actor"]) {
                let moved: Vec<f64> = col(var.as_tensor())
                    .iter()
                    .enumerate()
                    .map(|(i, x)| x + 0.1 * (i as f64).sin())
                    .collect();
                var.set(&Tensor::from_vec(moved, var.dims(), &Device::Cpu).unwrap())
                    .unwrap();
            }
        }
        let g0 = actor_grads(own, &h, &obs, &feats, &Terms::default());
        let g1 = actor_grads(own, &h, &obs, &feats, &with);
        let mut k = 0;
        for (name, var) in own.params_of(&["actor"]) {
            let base = col(var.as_tensor());
            for x in 0..base.len() {
                let at = |d: f64| {
                    let mut v = base.clone();
                    v[x] += d;
                    var.set(&Tensor::from_vec(v, var.dims(), &Device::Cpu).unwrap())
                        .unwrap();
                    let mut pe = e.clone();
                    pe[0] = embed(own, &p);
                    log_det_and_grad(&pe, bw).unwrap().0
                };
                let fd = (at(step) - at(-step)) / (2.0 * step);
                var.set(&Tensor::from_vec(base.clone(), var.dims(), &Device::Cpu).unwrap())
                    .unwrap();
                let push = g1[k] - g0[k];
                assert!(
                    (push + factor * fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                    "pass {pass} {name}[{x}]: push {push}, −factor·fd {}",
                    -factor * fd
                );
                k += 1;
                checked += 1;
            }
        }
    }
    assert!(checked > 40, "{checked}");
}
