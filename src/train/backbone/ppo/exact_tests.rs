//! The exact push's surrogate against its closed-form gradient and central
//! finite differences, and its normalization.

use super::*;
use candle_core::Var;

fn signal(lambda: f64, grad: Vec<f64>) -> DiversitySignal {
    DiversitySignal { lambda, grad }
}

/// The loss and its gradient in the raw outputs `out` (`[b, w]`).
fn loss_and_grad(push: &ExactPush, space: &ActSpace, out: &[f32], b: usize) -> (f64, Vec<f32>) {
    let w = out.len() / b;
    let v = Var::from_vec(out.to_vec(), (b, w), &Device::Cpu).unwrap();
    let rows: Vec<usize> = (0..b).collect();
    let loss = push.loss(space, v.as_tensor(), &rows).unwrap();
    let grads = loss.backward().unwrap();
    let g = grads.get(v.as_tensor()).unwrap().flatten_all().unwrap();
    (
        loss.to_scalar::<f32>().unwrap() as f64,
        g.to_vec1::<f32>().unwrap(),
    )
}

/// Central differences of the loss in each output.
fn finite_differences(push: &ExactPush, space: &ActSpace, out: &[f32], b: usize) -> Vec<f64> {
    let h = 1e-2f32;
    (0..out.len())
        .map(|j| {
            let mut o = out.to_vec();
            o[j] += h;
            let up = loss_and_grad(push, space, &o, b).0;
            o[j] -= 2.0 * h;
            let down = loss_and_grad(push, space, &o, b).0;
            (up - down) / (2.0 * h as f64)
        })
        .collect()
}

#[test]
fn the_discrete_gradient_is_the_expected_score_function_push() {
    let space = ActSpace::Discrete(3);
    // Two BDs, three actions: S is BD-major, G = Σ_i w_i S_{i,·}.
    let s = [0.5, -1.0, 0.25, 1.0, 0.0, -0.5];
    let sig = signal(0.7, vec![2.0, -1.0]);
    let g = [0.0, -2.0, 1.0];
    let logits = [0.3f32, -0.2, 0.9, -1.0, 0.4, 0.1];
    let actions = [2.0f32, 0.0];
    let mut push = ExactPush::new(&space, Effect::Episode(&s), &sig, &logits, &actions)
        .unwrap()
        .expect("a push");
    // sd: the spread over the samples of x = G(a_t) − E_π[G].
    let x: Vec<f64> = (0..2)
        .map(|t| {
            let l = &logits[t * 3..t * 3 + 3];
            let z: f64 = l.iter().map(|&v| (v as f64).exp()).sum();
            let mean: f64 = l
                .iter()
                .zip(g)
                .map(|(&v, g)| (v as f64).exp() / z * g)
                .sum();
            g[actions[t] as usize] - mean
        })
        .collect();
    let sd = (x[0] - x[1]).abs() / 2.0;
    assert!((push.sd - sd).abs() < 1e-6, "{} vs {sd}", push.sd);
    for (got, want) in push.x.iter().zip(&x) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
    push.normalize();
    let (_, grad) = loss_and_grad(&push, &space, &logits, 2);
    let fd = finite_differences(&push, &space, &logits, 2);
    for t in 0..2 {
        let l = &logits[t * 3..t * 3 + 3];
        let z: f64 = l.iter().map(|&v| (v as f64).exp()).sum();
        let p: Vec<f64> = l.iter().map(|&v| (v as f64).exp() / z).collect();
        let mean: f64 = p.iter().zip(g).map(|(p, g)| p * g).sum();
        for c in 0..3 {
            // ∂/∂logit_c of −(λ/sd)·mean_b Σ_c p_c G_c.
            let want = -0.7 / sd / 2.0 * p[c] * (g[c] - mean);
            let j = t * 3 + c;
            assert!(
                (grad[j] as f64 - want).abs() < 1e-5,
                "{j}: {} vs {want}",
                grad[j]
            );
            assert!((fd[j] - want).abs() < 2e-3, "{j}: fd {} vs {want}", fd[j]);
        }
    }
}

#[test]
fn the_continuous_gradient_moves_the_means_along_g() {
    let space = ActSpace::Continuous {
        low: vec![-1.0; 2],
        high: vec![1.0; 2],
    };
    // One BD per motor (a mean torque's 1/T on its own component), the
    // weights favour motor 0 up and motor 1 down.
    let s = [0.01, 0.0, 0.0, 0.01];
    let sig = signal(0.5, vec![3.0, -1.0]);
    let means = [0.1f32, -0.2, 0.0, 0.5, 0.3, 0.3];
    let actions = [0.4f32, -0.1, -0.5, 0.5, 0.3, 1.3];
    let push = ExactPush::new(&space, Effect::Episode(&s), &sig, &means, &actions)
        .unwrap()
        .expect("a push");
    let (_, grad) = loss_and_grad(&push, &space, &means, 3);
    let fd = finite_differences(&push, &space, &means, 3);
    let g = [0.03, -0.01];
    for (j, (&got, fd)) in grad.iter().zip(&fd).enumerate() {
        // Without normalization the weight is λ itself.
        let want = -0.5 / 3.0 * g[j % 2];
        assert!((got as f64 - want).abs() < 1e-7, "{j}: {got} vs {want}");
        assert!((fd - want).abs() < 1e-4, "{j}: fd {fd} vs {want}");
    }
    // sd(x), x = G·(a − μ).
    let x: Vec<f64> = (0..3)
        .map(|t| {
            (0..2)
                .map(|k| g[k] * (actions[t * 2 + k] - means[t * 2 + k]) as f64)
                .sum()
        })
        .collect();
    let mean = x.iter().sum::<f64>() / 3.0;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / 3.0).sqrt();
    assert!((push.sd - sd).abs() < 1e-7, "{} vs {sd}", push.sd);
}

#[test]
fn no_push_without_weight_or_without_a_choice_that_matters() {
    let space = ActSpace::Discrete(2);
    // Two samples of one state that took different actions.
    let logits = [0.0f32; 4];
    let at = |lambda: f64, s: &[f64]| {
        ExactPush::new(
            &space,
            Effect::Episode(s),
            &signal(lambda, vec![1.0]),
            &logits,
            &[1.0, 0.0],
        )
        .unwrap()
    };
    assert!(at(1.0, &[0.0, 1.0]).is_some());
    assert!(at(0.0, &[0.0, 1.0]).is_none(), "λ_j = 0");
    // Every action moves the BD alike: nothing to choose between.
    assert!(at(1.0, &[0.5, 0.5]).is_none());
    // Every sample's x alike (two samples of one state and action): no
    // spread to normalize by, so no push rather than a weight λ/1e-8.
    let same = ExactPush::new(
        &space,
        Effect::Episode(&[0.0, 1.0]),
        &signal(1.0, vec![1.0]),
        &[0.0; 4],
        &[1.0, 1.0],
    );
    assert!(same.unwrap().is_none());
    // S measured for another width than the policy's.
    assert!(at(1.0, &[0.0, 1.0, 2.0]).is_none());
}

#[test]
fn a_per_sample_push_is_each_samples_own_score_function_push() {
    let space = ActSpace::Discrete(2);
    // One BD (a switch count), three samples: after a 0 the step's effect
    // favours 1, after a 1 it favours 0, at the first step nothing.
    let x = [0.0, 0.0, 0.0, 1.0, 1.0, 0.0];
    let sig = signal(0.4, vec![2.0]);
    let logits = [0.2f32, -0.1, 0.5, 0.0, -0.3, 0.6];
    let actions = [0.0f32, 0.0, 1.0];
    let mut push = ExactPush::new(&space, Effect::PerSample(&x), &sig, &logits, &actions)
        .unwrap()
        .expect("a push");
    push.normalize();
    let g = [[0.0, 0.0], [0.0, 2.0], [2.0, 0.0]];
    let p = |t: usize| {
        let l = &logits[t * 2..t * 2 + 2];
        let z: f64 = l.iter().map(|&v| (v as f64).exp()).sum();
        [(l[0] as f64).exp() / z, (l[1] as f64).exp() / z]
    };
    let xs: Vec<f64> = (0..3)
        .map(|t| g[t][actions[t] as usize] - (p(t)[0] * g[t][0] + p(t)[1] * g[t][1]))
        .collect();
    for (got, want) in push.x.iter().zip(&xs) {
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
    }
    let sd = population_sd(&xs);
    let (_, grad) = loss_and_grad(&push, &space, &logits, 3);
    let fd = finite_differences(&push, &space, &logits, 3);
    for (t, gt) in g.iter().enumerate() {
        let (pt, mean) = (p(t), p(t)[0] * gt[0] + p(t)[1] * gt[1]);
        for c in 0..2 {
            let want = -0.4 / sd / 3.0 * pt[c] * (gt[c] - mean);
            let j = t * 2 + c;
            assert!(
                (grad[j] as f64 - want).abs() < 1e-5,
                "{j}: {} vs {want}",
                grad[j]
            );
            assert!((fd[j] - want).abs() < 2e-3, "{j}: fd {} vs {want}", fd[j]);
        }
    }
    // A mini-batch of some samples reads their own rows of G.
    let v = Var::from_vec(vec![logits[4], logits[5]], (1, 2), &Device::Cpu).unwrap();
    let loss = push.loss(&space, v.as_tensor(), &[2]).unwrap();
    let want = -0.4 / (sd + 1e-8) * (p(2)[0] * g[2][0] + p(2)[1] * g[2][1]);
    assert!((loss.to_scalar::<f32>().unwrap() as f64 - want).abs() < 1e-5);
    // Effects for another number of samples: no push.
    let short = ExactPush::new(&space, Effect::PerSample(&x[..4]), &sig, &logits, &actions);
    assert!(short.unwrap().is_none());
}
