//! Each step's action effect on real specs and envs, against a second
//! implementation: the exact batch evaluator on the recorded episode's
//! prefix with that one step's action changed.

use super::*;
use crate::compile::Evaluator;
use crate::env::Action;
use crate::train::experience::Timing;
use crate::train::nn::{rng_for, unit_f32};
use crate::train::rows::RowLayout;
use crate::train::sensitivity::tests::{fixture, Fixture};
use crate::train::sensitivity::ActionGradient;

/// A played episode: its step rows and each step's reported effect.
struct Played {
    rows: Vec<f64>,
    effects: Vec<Vec<f64>>,
}

/// Plays `episodes` episodes of `env` under the spec file `spec` with
/// seeded random actions from `draw`, the envs measuring each step's effect.
fn play(
    env: &str,
    spec: &str,
    episodes: usize,
    draw: impl Fn(&mut rand::rngs::ChaCha8Rng) -> Action,
) -> (Vec<Played>, RowLayout, crate::ir::Program) {
    let Fixture {
        program,
        layout,
        encoder,
        envs,
        mut twin,
        mut obs,
    } = fixture(env, spec);
    let mut envs = envs.with_step_effects(&program.schema, &encoder).unwrap();
    let mut row = vec![0.0; layout.width];
    let (mut rows, mut effects, mut out) = (Vec::new(), Vec::new(), Vec::new());
    let mut rng = rng_for(9, &[]);
    while out.len() < episodes {
        let a = draw(&mut rng);
        let (step, _) = envs
            .step(vec![a.clone()], &layout, &mut Timing::default())
            .unwrap();
        let s = twin.step(&a).unwrap();
        layout.fill(&mut row, &a, &obs, &s).unwrap();
        rows.extend_from_slice(&row);
        effects.push(step.action_effect[0].clone());
        obs = s.obs.clone();
        if step.done(0) {
            out.push(Played {
                rows: std::mem::take(&mut rows),
                effects: std::mem::take(&mut effects),
            });
            obs = twin.reset(None).unwrap();
        }
    }
    (out, layout, program)
}

/// The evaluator's BDs of the episode's first `t + 1` rows, with `change`
/// applied to step `t`'s row only.
fn prefix_changed(
    layout: &RowLayout,
    ev: &Evaluator,
    rows: &[f64],
    t: usize,
    change: impl Fn(&mut [f64]),
) -> Vec<f64> {
    let w = layout.width;
    let mut prefix = rows[..(t + 1) * w].to_vec();
    change(&mut prefix[t * w..]);
    layout.evaluate(ev, &prefix, &[t + 1]).unwrap().remove(0)
}

/// Every step's effect against the evaluator's: `(t + 1) · ΔB / unit`.
fn check_against_evaluator(
    played: &[Played],
    layout: &RowLayout,
    program: &crate::ir::Program,
    change: impl Fn(&mut [f64], usize),
    unit: f64,
    tolerance: f64,
) {
    let ev = Evaluator::new(program.clone());
    let names = program.entry_names();
    for (e, p) in played.iter().enumerate() {
        for (t, x) in p.effects.iter().enumerate() {
            let base = prefix_changed(layout, &ev, &p.rows, t, |_| {});
            let width = x.len() / base.len();
            for c in 0..width {
                let b1 = prefix_changed(layout, &ev, &p.rows, t, |r| change(r, c));
                for i in 0..base.len() {
                    let want = (t + 1) as f64 * (b1[i] - base[i]) / unit;
                    let got = x[i * width + c];
                    assert!(
                        (got - want).abs() < tolerance,
                        "episode {e}, step {t}, {} on choice {c}: {got} vs {want}",
                        names[i]
                    );
                }
            }
        }
    }
}

#[test]
fn a_discrete_steps_effect_is_the_evaluators_and_a_switch_with_the_previous_action() {
    let draw = |rng: &mut rand::rngs::ChaCha8Rng| Action::Discrete((unit_f32(rng) < 0.5) as usize);
    let (played, layout, program) = play("cartpole", "bd_specs/cartpole_style.bd", 4, draw);
    let (off, _) = action_field(&program.schema).unwrap();
    let set = |r: &mut [f64], c: usize| r[off] = c as f64;
    check_against_evaluator(&played, &layout, &program, set, 1.0, 1e-9);
    // In closed form: the position (a mean of the state the action was
    // chosen in) does not move; the switch count moves by
    // 1[c ≠ a_{t−1}] − 1[a_t ≠ a_{t−1}], nothing at the first step.
    let names = program.entry_names();
    let (pos, switch) = (
        names.iter().position(|n| n == "position").unwrap(),
        names.iter().position(|n| n == "switch_rate").unwrap(),
    );
    let w = layout.width;
    let mut switches = 0;
    for p in &played {
        for (t, x) in p.effects.iter().enumerate() {
            let a = |t: usize| p.rows[t * w + off];
            for c in 0..2 {
                assert_eq!(x[pos * 2 + c], 0.0);
                let want = match t {
                    0 => 0.0,
                    _ => ((c as f64 != a(t - 1)) as i32 - (a(t) != a(t - 1)) as i32) as f64,
                };
                assert!((x[switch * 2 + c] - want).abs() < 1e-9, "step {t}: {x:?}");
                switches += (want != 0.0) as usize;
            }
        }
    }
    assert!(switches > 10, "the episodes hold switches to measure");
}

#[test]
fn a_continuous_steps_effect_is_the_evaluators_shifted_difference() {
    let draw = |rng: &mut rand::rngs::ChaCha8Rng| {
        Action::Continuous((0..3).map(|_| 2.0 * unit_f32(rng) as f64 - 1.0).collect())
    };
    let (played, layout, program) = play("testbed/torque", "bd_specs/torque.bd", 2, draw);
    let (off, change) = action_field(&program.schema).unwrap();
    let Change::Shift { eps, .. } = change else {
        panic!("a continuous action")
    };
    let shift = |r: &mut [f64], c: usize| r[off + c] += eps;
    check_against_evaluator(&played, &layout, &program, shift, eps, 1e-6);
    // A mean torque's sum moves by the BD's scale on its own motor only,
    // the same at every step.
    let names = program.entry_names();
    let first = &played[0].effects[0];
    let at =
        |x: &[f64], name: &str, c: usize| x[names.iter().position(|n| n == name).unwrap() * 3 + c];
    for x in played.iter().flat_map(|p| &p.effects) {
        for c in 0..3 {
            assert_eq!(at(x, "speed_score", c), 0.0);
            for j in 0..3 {
                let v = at(x, &format!("torque[{j}]"), c);
                match j == c {
                    true => assert!((v - at(first, "torque[0]", 0)).abs() < 1e-6 && v > 0.0),
                    false => assert!(v.abs() < 1e-9, "torque[{j}] on a{c}: {v}"),
                }
            }
        }
    }
}

#[test]
fn the_spread_marks_a_bd_direct_when_some_steps_choice_moves_it() {
    // Two samples, two BDs, two actions: BD 0 never moves; BD 1 moves
    // only at the second sample, and by opposite signs, so its mean over
    // samples is 0 but the BD is direct all the same.
    let x = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0, 1.0];
    let s = spread(&x, 2, 2, true);
    assert_eq!(s, vec![0.0, 0.0, 0.0, 2.0]);
    let w = ActionGradient::Split.estimator_weights(&[0.5, 0.7], &s, true);
    assert_eq!(w, vec![0.5, 0.0], "V_B keeps the BD no step moves");
    assert_eq!(spread(&[0.0, 0.25], 1, 2, false), vec![0.0, 0.25]);
}
