//! MuJoCo parity with Gymnasium 1.4.0 (feature `mujoco`; run scripts/setup.sh
//! first). Replays tests/data/mujoco_ref.json, made by tests/gen_mujoco_ref.py.
#![cfg(feature = "mujoco")]

use qsd::env::{self, Action, Env, EnvError, EnvOptions, Mujoco};
mod common;
use common::floats;

#[test]
fn mujoco_matches_gymnasium() {
    let refs = common::reference("mujoco_ref.json");
    let mut worst = 0.0f64;
    for (name, case) in refs["cases"].as_object().unwrap() {
        let id = match case["env"].as_str().unwrap() {
            "Hopper-v5" => "mujoco/hopper",
            "Walker2d-v5" => "mujoco/walker2d",
            _ => "mujoco/humanoid",
        };
        let boxed = env::make(id, &EnvOptions::default()).unwrap();
        assert_eq!(boxed.schema(), qsd::schema::builtin(id).unwrap());
        drop(boxed);
        let mut e = Mujoco::from_id(id).unwrap();
        let obs0 = e
            .reset_to(
                &floats(&case["start"]["qpos"]),
                &floats(&case["start"]["qvel"]),
            )
            .unwrap();
        assert_eq!(
            obs0.len(),
            qsd::schema::builtin(id)
                .unwrap()
                .stream("obs")
                .unwrap()
                .ty
                .width()
        );
        for (t, s) in case["steps"].as_array().unwrap().iter().enumerate() {
            let step = e.step(&Action::Continuous(floats(&s["action"]))).unwrap();
            let want = floats(&s["obs"]);
            assert_eq!(step.obs.len(), want.len(), "{name}");
            for (i, (a, b)) in step.obs.iter().zip(&want).enumerate() {
                let d = (a - b).abs() / b.abs().max(1.0);
                worst = worst.max(d);
                assert!(d <= 1e-8, "{name} step {t} obs[{i}]: {a} vs {b}");
            }
            let (r, wr) = (step.reward, s["reward"].as_f64().unwrap());
            worst = worst.max((r - wr).abs() / wr.abs().max(1.0));
            assert!(
                (r - wr).abs() <= 1e-8 * wr.abs().max(1.0),
                "{name} step {t} reward {r} vs {wr}"
            );
            common::assert_flags(&step, s, &format!("{name} step {t}"));
        }
    }
    eprintln!("mujoco parity: worst relative difference {worst:e}");
}

#[test]
fn mujoco_bad_actions_and_seeds() {
    let mut e = env::make("mujoco/hopper", &EnvOptions::default()).unwrap();
    assert!(matches!(
        e.step(&Action::Continuous(vec![0.0; 3])),
        Err(EnvError::NeedsReset { .. })
    ));
    let a = e.reset(Some(1)).unwrap();
    assert_eq!(a, e.reset(Some(1)).unwrap());
    assert_ne!(a, e.reset(Some(2)).unwrap());
    assert!(matches!(
        e.step(&Action::Continuous(vec![0.0; 2])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        e.step(&Action::Continuous(vec![f64::NAN, 0.0, 0.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        e.step(&Action::Discrete(0)),
        Err(EnvError::InvalidAction { .. })
    ));
    let mut steps = 0;
    loop {
        let s = e.step(&Action::Continuous(vec![0.0; 3])).unwrap();
        steps += 1;
        if s.done() {
            break;
        }
    }
    assert!(steps <= 1000);
}
