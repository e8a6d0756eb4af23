//! `Env::save_state` / `load_state` (issue 26): an env restored from a
//! state saved mid-episode continues exactly as the original does, through
//! episode ends and the resets after them (which continue the env's RNG);
//! a state of another env, of other options, or a damaged one is refused
//! and leaves the env as it was. For every built-in env, and the MuJoCo
//! and Atari envs when their features are built.

use qsd::env::{make, Action, Env, EnvOptions, Space};

/// A fixed, varied action for step `t`.
fn action(space: &Space, t: usize) -> Action {
    match space {
        Space::Discrete { names } => Action::Discrete((t * 7 + t / 5) % names.len()),
        Space::Box { low, high } => Action::Continuous(
            low.iter()
                .zip(high)
                .enumerate()
                .map(|(i, (l, h))| {
                    let (l, h) = (l.max(-1.0), h.min(1.0));
                    l + (h - l) * (0.5 + 0.5 * ((t * 3 + i) as f64 * 0.7).sin())
                })
                .collect(),
        ),
    }
}

/// Steps `env` with `action(t)` for t in `from..to`, resetting (continuing
/// its RNG) where an episode ends; returns every step and reset.
fn play(env: &mut dyn Env, from: usize, to: usize) -> Vec<String> {
    let space = env.action_space();
    let mut out = Vec::new();
    for t in from..to {
        let s = env.step(&action(&space, t)).unwrap();
        let done = s.done();
        out.push(format!("{s:?}"));
        if done {
            out.push(format!("reset {:?}", env.reset(None).unwrap()));
        }
    }
    out
}

fn roundtrip(id: &str, opts: &EnvOptions, before: usize, after: usize) {
    let mut a = make(id, opts).unwrap();
    a.reset(Some(11)).unwrap();
    play(a.as_mut(), 0, before);
    let state = a
        .save_state()
        .unwrap_or_else(|| panic!("{id} saves its state"));
    let mut b = make(id, opts).unwrap();
    b.reset(Some(99)).unwrap();
    play(b.as_mut(), 0, 3);
    b.load_state(&state).unwrap();
    assert_eq!(b.save_state().unwrap(), state, "{id}: the state reads back");
    let (x, y) = (
        play(a.as_mut(), before, after),
        play(b.as_mut(), before, after),
    );
    assert!(
        x.iter().any(|s| s.starts_with("reset")),
        "{id}: no episode ended"
    );
    for (k, (x, y)) in x.iter().zip(&y).enumerate() {
        assert_eq!(x, y, "{id}: entry {k} after the restore");
    }
    // Refused whole: damaged, and under other options; the env is unchanged.
    let kept = b.save_state().unwrap();
    let mut bad = state.clone();
    let mid = bad.len() / 2;
    bad[mid] ^= 0x40;
    let e = b.load_state(&bad).unwrap_err().to_string();
    assert!(e.contains("damaged"), "{id}: {e}");
    let other = EnvOptions {
        max_episode_steps: Some(opts.max_episode_steps.unwrap_or(1000) + 1),
        ..opts.clone()
    };
    let mut c = make(id, &other).unwrap();
    let e = c.load_state(&state).unwrap_err().to_string();
    assert!(e.contains("max_episode_steps"), "{id}: {e}");
    assert_eq!(
        b.save_state().unwrap(),
        kept,
        "{id}: a refused state changed the env"
    );
}

fn short(steps: usize) -> EnvOptions {
    EnvOptions {
        max_episode_steps: Some(steps),
        ..EnvOptions::default()
    }
}

#[test]
fn the_built_in_envs_continue_exactly_from_a_saved_state() {
    roundtrip("testbed/tunnel", &short(40), 25, 130);
    roundtrip("testbed/torque", &short(30), 17, 100);
    roundtrip("cartpole", &EnvOptions::default(), 5, 120);
}

#[test]
fn a_state_of_another_env_is_refused() {
    let mut t = make("testbed/torque", &EnvOptions::default()).unwrap();
    t.reset(Some(1)).unwrap();
    let s = t.save_state().unwrap();
    let mut u = make("testbed/tunnel", &EnvOptions::default()).unwrap();
    let e = u.load_state(&s).unwrap_err().to_string();
    assert!(e.contains("`testbed/torque`'s"), "{e}");
}

#[cfg(feature = "mujoco")]
#[test]
fn mujoco_envs_continue_exactly_from_a_saved_state() {
    for id in ["mujoco/hopper", "mujoco/walker2d", "mujoco/humanoid"] {
        roundtrip(id, &short(60), 23, 150);
    }
}

#[cfg(feature = "atari")]
#[test]
fn atari_envs_continue_exactly_from_a_saved_state() {
    roundtrip("atari/boxing", &short(120), 37, 300);
}
