//! The action sensitivity on a real spec and env, against a second
//! implementation: the exact batch evaluator on the recorded episode with
//! the action stream shifted.

use super::*;
use crate::compile::Evaluator;
use crate::env::{make, Action, EnvOptions};
use crate::train::experience::{Envs, Timing};
use crate::train::nn::{rng_for, unit_f32};
use crate::train::rows::RowLayout;

const T: usize = 12;

/// Per finished episode: its step rows and the `S` the envs reported.
type Played = Vec<(Vec<f64>, Vec<f64>)>;

/// Plays `episodes` episodes of `testbed/torque` under `torque.bd` with
/// seeded random actions; returns per finished episode (its rows, the S
/// the envs reported).
fn play(episodes: usize) -> (Played, RowLayout, crate::ir::Program) {
    let opts = EnvOptions {
        max_episode_steps: Some(T),
        ..EnvOptions::default()
    };
    let src = std::fs::read_to_string("bd_specs/torque.bd").unwrap();
    let program = crate::lang::check_source(&src).program.expect("valid");
    let encoder = Encoder::new(program.clone(), T);
    let layout = RowLayout::new(&program.schema);
    let env = make("testbed/torque", &opts).unwrap();
    let mut twin = make("testbed/torque", &opts).unwrap();
    let envs = Envs::new(Box::new(crate::env::Each(vec![env])), &encoder, &[5]).unwrap();
    let mut envs = envs
        .with_action_sensitivity(&program.schema, &encoder)
        .unwrap();
    let mut obs = twin.reset(Some(5)).unwrap();
    let (mut rows, mut row, mut out) = (Vec::new(), vec![0.0; layout.width], Vec::new());
    let mut rng = rng_for(9, &[]);
    while out.len() < episodes {
        let a: Vec<f64> = (0..3)
            .map(|_| 2.0 * unit_f32(&mut rng) as f64 - 1.0)
            .collect();
        let (step, _) = envs
            .step(
                vec![Action::Continuous(a.clone())],
                &layout,
                &mut Timing::default(),
            )
            .unwrap();
        let s = twin.step(&Action::Continuous(a.clone())).unwrap();
        layout
            .fill(&mut row, &Action::Continuous(a), &obs, &s)
            .unwrap();
        rows.extend_from_slice(&row);
        obs = s.obs.clone();
        if let Some(sens) = &step.sensitivity[0] {
            out.push((std::mem::take(&mut rows), sens.clone()));
            obs = twin.reset(None).unwrap();
        }
    }
    (out, layout, program)
}

#[test]
fn the_sensitivity_is_the_evaluators_shifted_difference_and_exact_for_a_mean() {
    let (episodes, layout, program) = play(3);
    let (off, width, _) = action_field(&program.schema).unwrap();
    let ev = Evaluator::new(program.clone());
    let names = program.entry_names();
    let eps = 1e-4;
    for (e, (rows, s)) in episodes.iter().enumerate() {
        let steps = rows.len() / layout.width;
        let base = layout.evaluate(&ev, rows, &[steps]).unwrap().remove(0);
        assert_eq!(s.len(), base.len() * width);
        for c in 0..width {
            let mut shifted = rows.clone();
            for t in 0..steps {
                shifted[t * layout.width + off + c] += eps;
            }
            let b1 = layout.evaluate(&ev, &shifted, &[steps]).unwrap().remove(0);
            for i in 0..base.len() {
                let want = (b1[i] - base[i]) / (eps * steps as f64);
                let got = s[i * width + c];
                assert!(
                    (got - want).abs() < 1e-6,
                    "episode {e}, {} on a{c}: {got} vs {want}",
                    names[i]
                );
            }
        }
        // The reward-only BD has no direct dependence on the action; each
        // mean torque depends on its own motor only, by the same 1/T
        // times the BD's scale at every step.
        let at =
            |name: &str, c: usize| s[names.iter().position(|n| n == name).unwrap() * width + c];
        for c in 0..width {
            assert_eq!(at("speed_score", c), 0.0, "episode {e}");
            for j in 0..width {
                let v = at(&format!("torque[{j}]"), c);
                match j == c {
                    true => assert!((v - at("torque[0]", 0)).abs() < 1e-9 && v > 0.0, "{v}"),
                    false => assert!(v.abs() < 1e-9, "torque[{j}] on a{c}: {v}"),
                }
            }
        }
    }
}

#[test]
fn the_running_mean_follows_the_last_window_and_pushes_along_the_weights() {
    let mut r = RunningSensitivity::new(2);
    assert_eq!(r.push_on_action(&[1.0]), None);
    // One BD, two action components.
    r.push(&[1.0, 0.0]);
    r.push(&[3.0, 2.0]);
    assert_eq!(r.mean, [2.0, 1.0]);
    // Past the window: weight 1/2 on the newest.
    r.push(&[4.0, 1.0]);
    assert_eq!(r.mean, [3.0, 1.0]);
    assert_eq!(r.push_on_action(&[-2.0]), Some(vec![-6.0, -2.0]));
    // Two BDs: Σ_i w_i S_i.
    let mut r = RunningSensitivity::new(20);
    r.push(&[1.0, 0.0, 0.0, 1.0]);
    assert_eq!(r.push_on_action(&[0.5, -1.0]), Some(vec![0.5, -1.0]));
    // A width that does not match the weights gives no push.
    assert_eq!(r.push_on_action(&[1.0, 1.0, 1.0]), None);
}

#[test]
fn a_discrete_action_has_no_sensitivity() {
    let schema = crate::schema::builtin("cartpole").unwrap();
    let e = action_field(&schema).unwrap_err();
    assert!(e.contains("not a number or a vector"), "{e}");
}
