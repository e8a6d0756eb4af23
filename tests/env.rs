//! Environments: Gymnasium parity (CartPole), schema single source of truth,
//! registry errors, bad actions, determinism of the vectorized runner, and
//! the testbeds' equal-return property.

use qsd::env::{self, Action, CartPole, Env, EnvError, EnvOptions, Space, StreamValue, VecEnv};
use qsd::schema::{self, StreamType};
use serde_json::Value;

mod common;

fn opts() -> EnvOptions {
    EnvOptions::default()
}

#[test]
fn cartpole_matches_gymnasium() {
    let cases = common::reference("cartpole_ref.json");
    let f = |v: &Value| v.as_f64().unwrap();
    let mut compared = 0;
    let mut max_diff = 0.0f64;
    for (name, case) in cases.as_object().unwrap() {
        let mut e = CartPole::new(&opts()).unwrap();
        let start: Vec<f64> = case["start"].as_array().unwrap().iter().map(f).collect();
        e.reset_to([start[0], start[1], start[2], start[3]]);
        for (t, s) in case["steps"].as_array().unwrap().iter().enumerate() {
            let a = s["action"].as_u64().unwrap() as usize;
            let step = e.step(&Action::Discrete(a)).unwrap();
            let state = e.state();
            for (i, want) in s["state"].as_array().unwrap().iter().enumerate() {
                max_diff = max_diff.max((state[i] - f(want)).abs());
                assert!(
                    (state[i] - f(want)).abs() <= 1e-12,
                    "{name} step {t} state[{i}]: {} vs {}",
                    state[i],
                    f(want)
                );
            }
            for (i, want) in s["obs"].as_array().unwrap().iter().enumerate() {
                // float32 rounding of states equal to 1e-12 can differ by one ulp of f32.
                assert!(
                    (step.obs[i] - f(want)).abs() <= 1e-6 * f(want).abs().max(1.0),
                    "{name} step {t} obs[{i}]"
                );
            }
            assert_eq!(step.reward, f(&s["reward"]), "{name} step {t}");
            common::assert_flags(&step, s, &format!("{name} step {t}"));
            compared += 1;
        }
        assert!(matches!(
            e.step(&Action::Discrete(0)),
            Err(EnvError::NeedsReset { .. })
        ));
    }
    assert!(compared > 500, "the reference covers truncation at 500");
    eprintln!("cartpole parity: {compared} steps, max |state - gymnasium| = {max_diff:e}");
}

#[test]
fn every_env_exports_its_registered_schema() {
    let infos = env::list();
    for id in ["cartpole", "testbed/tunnel", "testbed/torque"] {
        let info = infos.iter().find(|i| i.id == id).expect(id);
        assert!(info.built);
    }
    for info in &infos {
        assert_eq!(
            Some(&info.schema),
            schema::builtin(info.schema.name.as_str()).as_ref()
        );
        if !info.built {
            continue;
        }
        let mut e = env::make(info.id, &opts()).unwrap();
        let s = e.schema();
        assert_eq!(s, schema::builtin(info.id).unwrap(), "{}", info.id);
        // Action stream vs action space.
        match (&s.stream("action").unwrap().ty, e.action_space()) {
            (StreamType::Discrete(d), Space::Discrete { names }) => assert_eq!(d.names, names),
            (StreamType::Vector { len, .. }, Space::Box { low, .. }) => assert_eq!(*len, low.len()),
            other => panic!("{}: action stream and space disagree: {other:?}", info.id),
        }
        let obs_w = s.stream("obs").unwrap().ty.width();
        assert_eq!(obs_w, e.observation_space().size());
        let obs = e.reset(Some(3)).unwrap();
        assert_eq!(obs.len(), obs_w);
        let action = match e.action_space() {
            Space::Discrete { .. } => Action::Discrete(0),
            Space::Box { low, .. } => Action::Continuous(vec![0.0; low.len()]),
        };
        let step = e.step(&action).unwrap();
        assert_eq!(step.obs.len(), obs_w);
        // The info streams are exactly the schema's other streams, typed alike.
        let others: Vec<&str> = s
            .streams
            .iter()
            .map(|st| st.name.as_str())
            .filter(|n| !["action", "obs", "reward"].contains(n))
            .collect();
        let names: Vec<&str> = step.info.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, others, "{}", info.id);
        for (n, v) in &step.info {
            let ty = &s.stream(n).unwrap().ty;
            let ok = matches!(
                (ty, v),
                (StreamType::Number(_), StreamValue::Number(_))
                    | (StreamType::Bool, StreamValue::Bool(_))
                    | (StreamType::Discrete(_), StreamValue::Id(_))
                    | (StreamType::Vector { .. }, StreamValue::Vector(_))
            );
            assert!(ok, "{}: {n} is {v:?} but the schema says {ty:?}", info.id);
        }
    }
}

#[test]
fn registry_errors() {
    let err = |id: &str| env::make(id, &opts()).err().unwrap();
    assert_eq!(
        err("cartpol"),
        EnvError::UnknownEnv {
            id: "cartpol".into(),
            suggestion: Some("cartpole".into())
        }
    );
    assert!(
        err("hopper")
            .to_string()
            .contains("did you mean `mujoco/hopper`"),
        "{}",
        err("hopper")
    );
    assert!(err("testbed/tunel").to_string().contains("testbed/tunnel"));
    assert!(matches!(
        err("zzzzzzzz"),
        EnvError::UnknownEnv {
            suggestion: None,
            ..
        }
    ));
    if cfg!(feature = "mujoco") {
        assert!(env::make("mujoco/hopper", &opts()).is_ok());
    } else {
        assert_eq!(
            err("mujoco/hopper"),
            EnvError::NotBuilt {
                id: "mujoco/hopper".into(),
                feature: "mujoco"
            }
        );
    }
    assert!(err("atari/boxing").to_string().contains("scripts/setup.sh"));
    let sticky = EnvOptions {
        sticky: Some(0.25),
        ..opts()
    };
    assert!(matches!(
        env::make("cartpole", &sticky),
        Err(EnvError::UnsupportedOption {
            option: "sticky",
            ..
        })
    ));
    let noise = EnvOptions {
        reset_noise: Some(f64::NAN),
        ..opts()
    };
    assert!(matches!(
        env::make("cartpole", &noise),
        Err(EnvError::InvalidOption { .. })
    ));
}

#[test]
fn bad_actions_are_errors() {
    let mut c = env::make("cartpole", &opts()).unwrap();
    assert!(matches!(
        c.step(&Action::Discrete(0)),
        Err(EnvError::NeedsReset { .. })
    ));
    c.reset(Some(0)).unwrap();
    assert!(matches!(
        c.step(&Action::Discrete(2)),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        c.step(&Action::Continuous(vec![1.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    let mut t = env::make("testbed/torque", &opts()).unwrap();
    t.reset(Some(0)).unwrap();
    assert!(matches!(
        t.step(&Action::Continuous(vec![0.0, f64::NAN, 0.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        t.step(&Action::Continuous(vec![0.0; 2])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        t.step(&Action::Discrete(1)),
        Err(EnvError::InvalidAction { .. })
    ));
    // Out-of-range torques are clipped, as MuJoCo clamps ctrl.
    let big = t.step(&Action::Continuous(vec![5.0, 0.0, 0.0])).unwrap();
    let mut t2 = env::make("testbed/torque", &opts()).unwrap();
    t2.reset(Some(0)).unwrap();
    assert_eq!(
        big,
        t2.step(&Action::Continuous(vec![1.0, 0.0, 0.0])).unwrap()
    );
}

/// A cheap deterministic action stream, the same for every thread count.
fn action_for(space: &Space, i: usize, t: usize) -> Action {
    let h = (i as u64 * 2654435761 + t as u64 * 40503).wrapping_mul(0x9E3779B97F4A7C15) >> 33;
    match space {
        Space::Discrete { names } => Action::Discrete(h as usize % names.len()),
        Space::Box { low, .. } => Action::Continuous(
            (0..low.len())
                .map(|k| ((h >> k) % 200) as f64 / 100.0 - 1.0)
                .collect(),
        ),
    }
}

#[test]
fn vec_env_is_deterministic_across_thread_counts() {
    for id in ["cartpole", "testbed/tunnel", "testbed/torque"] {
        // `forced`: Some(true) runs every step on the pool, None lets it choose.
        let run = |threads, forced: Option<bool>| {
            let envs = (0..6).map(|_| env::make(id, &opts()).unwrap()).collect();
            let mut v = VecEnv::new(envs, threads).unwrap();
            if let Some(p) = forced {
                v.set_parallel(p);
            }
            let space = v.envs()[0].action_space();
            let mut trace = vec![format!("{:?}", v.reset(11).unwrap())];
            for t in 0..300 {
                let actions: Vec<Action> = (0..v.len()).map(|i| action_for(&space, i, t)).collect();
                trace.push(format!("{:?}", v.step(&actions).unwrap()));
            }
            if forced.is_none() && threads > 1 {
                // Six of these envs step in well under a microsecond: the pool
                // would cost more than it saves.
                assert_eq!(v.parallel(), Some(false), "{id}");
            }
            trace
        };
        let one = run(1, None);
        assert_eq!(one, run(2, None), "{id}");
        assert_eq!(one, run(2, Some(true)), "{id}");
    }
    let mut v = VecEnv::new(vec![env::make("cartpole", &opts()).unwrap()], 1).unwrap();
    v.reset(0).unwrap();
    assert_eq!(v.step(&[]), Err(EnvError::BatchSize { got: 0, envs: 1 }));
}

#[test]
fn seeds_reproduce_and_differ() {
    for id in ["cartpole", "testbed/tunnel", "testbed/torque"] {
        let mut a = env::make(id, &opts()).unwrap();
        let mut b = env::make(id, &opts()).unwrap();
        assert_eq!(a.reset(Some(5)).unwrap(), b.reset(Some(5)).unwrap(), "{id}");
        let firsts: std::collections::BTreeSet<String> = (0..8)
            .map(|s| format!("{:?}", a.reset(Some(s)).unwrap()))
            .collect();
        assert!(firsts.len() > 1, "{id}: seeds give different starts");
    }
}

fn play(id: &str, seed: u64, policy: impl Fn(usize) -> Action) -> (f64, usize) {
    let mut e = env::make(id, &opts()).unwrap();
    e.reset(Some(seed)).unwrap();
    let (mut ret, mut t) = (0.0, 0);
    loop {
        let s = e.step(&policy(t)).unwrap();
        ret += s.reward;
        t += 1;
        if s.done() {
            return (ret, t);
        }
    }
}

#[test]
fn tunnel_left_and_right_score_alike() {
    use qsd::env::Action::Discrete as D;
    for seed in 0..5 {
        let left = play("testbed/tunnel", seed, |_| D(4));
        let right = play("testbed/tunnel", seed, |_| D(3));
        let left_fire = play("testbed/tunnel", seed, |t| {
            D(if t % 2 == 0 { 8 } else { 4 })
        });
        assert_eq!(left, (128.0, 128));
        assert_eq!(right, left);
        assert_eq!(left_fire, left);
        // Standing still scores nothing; bouncing back and forth only finds
        // its two cells regrown every 16 steps.
        assert_eq!(play("testbed/tunnel", seed, |_| D(0)).0, 0.0);
        let bounce = play("testbed/tunnel", seed, |t| {
            D(if t % 2 == 0 { 3 } else { 4 })
        })
        .0;
        assert!(bounce <= 18.0, "{bounce}");
    }
}

#[test]
fn torque_styles_score_alike() {
    let styles = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0 / 3.0; 3],
        [1.0, 1.0, -1.0],
    ];
    let returns: Vec<f64> = styles
        .iter()
        .map(|s| play("testbed/torque", 2, |_| Action::Continuous(s.to_vec())).0)
        .collect();
    for r in &returns {
        assert!((r - returns[0]).abs() < 1e-9, "{returns:?}");
    }
    let worse = play("testbed/torque", 2, |_| Action::Continuous(vec![0.0; 3])).0;
    assert!(worse < returns[0] - 10.0);
}
