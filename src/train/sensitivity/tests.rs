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

/// One env of `env` with `T`-step episodes under the spec file `spec`, for
/// measuring against the evaluator: the spec's program, row layout and
/// encoder, the env as a one-env batch, and a twin of it reset with the same
/// seed (`obs` its first observation) that plays the same actions so the
/// test can record the step rows.
pub(super) struct Fixture {
    pub program: crate::ir::Program,
    pub layout: RowLayout,
    pub encoder: Encoder,
    pub envs: Envs,
    pub twin: Box<dyn crate::env::Env>,
    pub obs: Vec<f64>,
}

pub(super) fn fixture(env: &str, spec: &str) -> Fixture {
    let opts = EnvOptions {
        max_episode_steps: Some(T),
        ..EnvOptions::default()
    };
    let src = std::fs::read_to_string(spec).unwrap();
    let program = crate::lang::check_source(&src).program.expect("valid");
    let encoder = Encoder::new(program.clone(), T);
    let layout = RowLayout::new(&program.schema);
    let mut twin = make(env, &opts).unwrap();
    let batch = Box::new(crate::env::Each(vec![make(env, &opts).unwrap()]));
    let envs = Envs::new(batch, &encoder, &[5]).unwrap();
    let obs = twin.reset(Some(5)).unwrap();
    Fixture {
        program,
        layout,
        encoder,
        envs,
        twin,
        obs,
    }
}

/// Plays `episodes` episodes of `env` under the spec file `spec` with
/// seeded random actions from `draw`; returns per finished episode (its
/// rows, the S the envs reported).
fn play(
    env: &str,
    spec: &str,
    episodes: usize,
    draw: impl Fn(&mut rand::rngs::ChaCha8Rng) -> Action,
) -> (Played, RowLayout, crate::ir::Program) {
    let Fixture {
        program,
        layout,
        encoder,
        envs,
        mut twin,
        mut obs,
    } = fixture(env, spec);
    let mut envs = envs
        .with_action_sensitivity(&program.schema, &encoder)
        .unwrap();
    let (mut rows, mut row, mut out) = (Vec::new(), vec![0.0; layout.width], Vec::new());
    let mut rng = rng_for(9, &[]);
    while out.len() < episodes {
        let a = draw(&mut rng);
        let (step, _) = envs
            .step(vec![a.clone()], &layout, &mut Timing::default())
            .unwrap();
        let s = twin.step(&a).unwrap();
        layout.fill(&mut row, &a, &obs, &s).unwrap();
        rows.extend_from_slice(&row);
        obs = s.obs.clone();
        if let Some(sens) = &step.sensitivity[0] {
            out.push((std::mem::take(&mut rows), sens.clone()));
            obs = twin.reset(None).unwrap();
        }
    }
    (out, layout, program)
}

/// Random torques in [-1, 1]³ for `testbed/torque`.
fn torques(rng: &mut rand::rngs::ChaCha8Rng) -> Action {
    Action::Continuous((0..3).map(|_| 2.0 * unit_f32(rng) as f64 - 1.0).collect())
}

/// The evaluator's BDs of `rows` (one episode) with `change` applied to
/// the action field of every step.
fn evaluate_changed(
    layout: &RowLayout,
    ev: &Evaluator,
    rows: &[f64],
    change: impl Fn(&mut [f64]),
) -> Vec<f64> {
    let steps = rows.len() / layout.width;
    let mut changed = rows.to_vec();
    for t in 0..steps {
        change(&mut changed[t * layout.width..(t + 1) * layout.width]);
    }
    layout.evaluate(ev, &changed, &[steps]).unwrap().remove(0)
}

#[test]
fn the_sensitivity_is_the_evaluators_shifted_difference_and_exact_for_a_mean() {
    let (episodes, layout, program) = play("testbed/torque", "bd_specs/torque.bd", 3, torques);
    let (off, change) = action_field(&program.schema).unwrap();
    let width = change.width();
    let ev = Evaluator::new(program.clone());
    let names = program.entry_names();
    let eps = 1e-4;
    for (e, (rows, s)) in episodes.iter().enumerate() {
        let steps = rows.len() / layout.width;
        let base = evaluate_changed(&layout, &ev, rows, |_| {});
        assert_eq!(s.len(), base.len() * width);
        for c in 0..width {
            let b1 = evaluate_changed(&layout, &ev, rows, |r| r[off + c] += eps);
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
fn a_discrete_sensitivity_is_the_evaluators_substituted_difference() {
    // The tunnel's ten actions; its BDs: a direction and a FIRE rate
    // (rates of actions) and a mean row (a state BD).
    let (episodes, layout, program) =
        play("testbed/tunnel", "bd_specs/tunnel_style.bd", 3, |rng| {
            Action::Discrete((unit_f32(rng) * 10.0) as usize % 10)
        });
    let (off, change) = action_field(&program.schema).unwrap();
    let actions = change.width();
    let crate::schema::StreamType::Discrete(set) = &program.schema.stream("action").unwrap().ty
    else {
        panic!("the tunnel's action is discrete")
    };
    assert_eq!(actions, set.names.len());
    let ev = Evaluator::new(program.clone());
    let names = program.entry_names();
    let fire = names.iter().position(|n| n == "fire_rate").unwrap();
    let row = names.iter().position(|n| n == "row").unwrap();
    for (e, (rows, s)) in episodes.iter().enumerate() {
        let steps = rows.len() / layout.width;
        let base = evaluate_changed(&layout, &ev, rows, |_| {});
        assert_eq!(s.len(), base.len() * actions);
        for c in 0..actions {
            let b1 = evaluate_changed(&layout, &ev, rows, |r| r[off] = c as f64);
            for i in 0..base.len() {
                let want = (b1[i] - base[i]) / steps as f64;
                let got = s[i * actions + c];
                assert!(
                    (got - want).abs() < 1e-12,
                    "episode {e}, {} on {c}: {got} vs {want}",
                    names[i]
                );
            }
            // A rate of actions: what choosing `c` at one step changes, on
            // average over the episode's steps; a state BD: nothing.
            let is_fire = f64::from(u8::from(set.names[c].contains("FIRE")));
            let want = (is_fire - base[fire]) / steps as f64;
            assert!(
                (s[fire * actions + c] - want).abs() < 1e-12,
                "{} vs {want}",
                s[fire * actions + c]
            );
            assert_eq!(s[row * actions + c], 0.0);
        }
    }
}

#[test]
fn an_action_without_a_derivative_or_a_choice_has_no_sensitivity() {
    let mut schema = crate::schema::builtin("cartpole").unwrap();
    for s in &mut schema.streams {
        if s.name == "action" {
            s.ty = crate::schema::StreamType::Bool;
        }
    }
    let e = action_field(&schema).unwrap_err();
    assert!(
        e.contains("not a number, a vector or a discrete choice"),
        "{e}"
    );
    schema.streams.retain(|s| s.name != "action");
    let e = action_field(&schema).unwrap_err();
    assert!(e.contains("has no `action` stream"), "{e}");
}

#[test]
fn the_running_mean_survives_the_optimizer_counters() {
    let mut r = RunningSensitivity::new(3);
    let mut counters = BTreeMap::new();
    r.save_counters(&mut counters);
    assert!(counters.is_empty(), "nothing before the first episode");
    r.push(&[1.0, -2.0, 0.5]);
    r.push(&[0.0, 4.0, 1.5]);
    r.save_counters(&mut counters);
    let back = RunningSensitivity::from_counters(3, &counters);
    assert_eq!(back, r);
    back.clone().push(&[1.0, 1.0, 1.0]);
    assert_eq!(
        RunningSensitivity::from_counters(3, &BTreeMap::new()),
        RunningSensitivity::new(3)
    );
}

#[test]
fn split_leaves_the_estimator_the_bds_the_action_does_not_move_directly() {
    let grad = [2.0, -1.0, 0.5];
    // Discrete, 3 actions: BD 0 a rate of an action (S differs across
    // actions), BD 1 a state BD (0), BD 2 consecutive actions (the same S
    // whatever the action).
    let s = [0.1, -0.05, -0.05, 0.0, 0.0, 0.0, -0.02, -0.02, -0.02];
    let split = ActionGradient::Split;
    assert_eq!(split.estimator_weights(&grad, &s, true), [0.0, -1.0, 0.5]);
    // Continuous: a BD moves with the action where any S is not 0.
    assert_eq!(split.estimator_weights(&grad, &s, false), [0.0, -1.0, 0.0]);
    // Before the first episode, and for the other choices: every weight.
    assert_eq!(split.estimator_weights(&grad, &[], true), grad);
    for how in [ActionGradient::Learned, ActionGradient::Both] {
        assert_eq!(how.estimator_weights(&grad, &s, true), grad);
    }
}
