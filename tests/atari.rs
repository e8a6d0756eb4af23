//! Atari parity with ale-py 0.12.1 (feature `atari`; run scripts/setup.sh
//! first). Replays tests/data/atari_ref.json, made by tests/gen_atari_ref.py.
#![cfg(feature = "atari")]

use qsd::env::{self, Action, Atari, Env, EnvError, EnvOptions, Space, StreamValue};
use serde_json::Value;

mod common;
use std::process::Command;

fn ints(v: &Value) -> Vec<i64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_i64().unwrap())
        .collect()
}

fn bools(v: &Value) -> Vec<bool> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_bool().unwrap())
        .collect()
}

fn info<'a>(step: &'a env::Step, name: &str) -> &'a StreamValue {
    &step.info.iter().find(|(n, _)| *n == name).unwrap().1
}

#[test]
fn atari_matches_ale_py() {
    let refs = common::reference("atari_ref.json");
    assert_eq!(refs["ale_py"], "0.12.1");
    for (name, case) in refs["cases"].as_object().unwrap() {
        let id = format!("atari/{}", case["game"].as_str().unwrap());
        let sticky = case["sticky"].as_f64().unwrap();
        let opts = EnvOptions {
            sticky: Some(sticky),
            ..EnvOptions::default()
        };
        let mut e = Atari::new(&id, &opts).unwrap();
        let minimal: Vec<usize> = ints(&case["minimal"]).iter().map(|&a| a as usize).collect();
        assert_eq!(e.ale_actions(), minimal.as_slice(), "{name}: minimal set");
        e.reset(Some(case["seed"].as_u64().unwrap())).unwrap();
        let (actions, ale_ids) = (ints(&case["actions"]), ints(&case["ale_ids"]));
        let (rewards, lives) = (ints(&case["rewards"]), ints(&case["lives"]));
        let (terms, truncs) = (bools(&case["terminated"]), bools(&case["truncated"]));
        let (mut rams, mut frames, mut obs_diff, mut obs_off) = (0, 0, 0u8, 0usize);
        for t in 0..actions.len() {
            let s = e.step(&Action::Discrete(actions[t] as usize)).unwrap();
            assert_eq!(
                info(&s, "action"),
                &StreamValue::Id(ale_ids[t]),
                "{name} step {t}"
            );
            assert_eq!(s.reward, rewards[t] as f64, "{name} step {t}: reward");
            assert_eq!(
                info(&s, "lives"),
                &StreamValue::Number(lives[t] as f64),
                "{name} step {t}: lives"
            );
            assert_eq!(s.terminated, terms[t], "{name} step {t}: terminated");
            assert_eq!(s.truncated, truncs[t], "{name} step {t}: truncated");
            if let Some(want) = case["ram"].get(t.to_string()) {
                let want: Vec<f64> = ints(want).iter().map(|&b| b as f64).collect();
                assert_eq!(
                    info(&s, "ram"),
                    &StreamValue::Vector(want),
                    "{name} step {t}: RAM"
                );
                rams += 1;
            }
            if let Some(hex) = case["obs"].get(t.to_string()).and_then(|h| h.as_str()) {
                let want: Vec<u8> = (0..hex.len() / 2)
                    .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
                    .collect();
                let newest = &s.obs[3 * 84 * 84..];
                assert_eq!(newest.len(), want.len());
                for (a, &b) in newest.iter().zip(&want) {
                    let d = (*a as i64 - b as i64).unsigned_abs() as u8;
                    obs_diff = obs_diff.max(d);
                    obs_off += usize::from(d > 0);
                }
                frames += 1;
            }
            if s.done() {
                e.reset(None).unwrap();
            }
        }
        eprintln!(
            "atari parity {name}: {} steps, return {}, {rams} RAM snapshots equal, \
             {frames} 84x84 frames vs OpenCV INTER_AREA: {obs_off} pixels differ, max |diff| {obs_diff}",
            actions.len(),
            rewards.iter().sum::<i64>()
        );
        assert!(rams > 0 && frames > 0);
        // Area weights are computed in f64 here, in OpenCV in f32.
        assert!(obs_diff <= 1, "{name}: observation off by {obs_diff}");
    }
}

#[test]
fn atari_schema_spaces_and_games() {
    for (id, n) in [
        ("atari/ms_pacman", 9),
        ("atari/boxing", 18),
        ("atari/fishing_derby", 18),
        ("atari/ice_hockey", 18),
        ("atari/riverraid", 18),
    ] {
        let mut e = env::make(id, &EnvOptions::default()).unwrap();
        assert_eq!(e.schema(), qsd::schema::builtin("atari").unwrap());
        let Space::Discrete { names } = e.action_space() else {
            panic!("{id}: discrete actions")
        };
        assert_eq!(names.len(), n, "{id}");
        assert_eq!(names[0], "NOOP");
        assert_eq!(e.observation_space().size(), 4 * 84 * 84);
        let obs = e.reset(Some(1)).unwrap();
        assert_eq!(obs.len(), 4 * 84 * 84);
        assert!(obs.iter().all(|v| (0.0..=255.0).contains(v)));
        let s = e.step(&Action::Discrete(n - 1)).unwrap();
        let names: Vec<&str> = s.info.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, ["action", "lives", "ram"]);
    }
}

#[test]
fn atari_seeded_resets_repeat_with_sticky_actions() {
    let mut e = env::make("atari/boxing", &EnvOptions::default()).unwrap();
    let mut play = |seed| {
        let mut out = vec![e.reset(Some(seed)).unwrap()];
        for t in 0..200 {
            let s = e.step(&Action::Discrete(t % 18)).unwrap();
            out.push(s.obs);
        }
        out
    };
    let a = play(5);
    assert_eq!(a, play(5));
    assert_ne!(a, play(6));
}

#[test]
fn atari_bad_input() {
    let mut e = env::make("atari/ms_pacman", &EnvOptions::default()).unwrap();
    assert!(matches!(
        e.step(&Action::Discrete(0)),
        Err(EnvError::NeedsReset { .. })
    ));
    e.reset(Some(0)).unwrap();
    assert!(matches!(
        e.step(&Action::Discrete(9)),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        e.step(&Action::Discrete(usize::MAX)),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        e.step(&Action::Continuous(vec![0.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    // A rejected action leaves the episode playable.
    e.step(&Action::Discrete(8)).unwrap();
    for sticky in [-0.1, 1.5, f64::NAN] {
        let o = EnvOptions {
            sticky: Some(sticky),
            ..EnvOptions::default()
        };
        assert!(matches!(
            env::make("atari/boxing", &o),
            Err(EnvError::InvalidOption { .. })
        ));
    }
    let o = EnvOptions {
        reset_noise: Some(0.1),
        ..EnvOptions::default()
    };
    assert!(matches!(
        env::make("atari/boxing", &o),
        Err(EnvError::UnsupportedOption { .. })
    ));
    let o = EnvOptions {
        max_episode_steps: Some(3),
        ..EnvOptions::default()
    };
    let mut e = env::make("atari/boxing", &o).unwrap();
    e.reset(Some(0)).unwrap();
    let done: Vec<bool> = (0..3)
        .map(|_| e.step(&Action::Discrete(0)).unwrap().truncated)
        .collect();
    assert_eq!(done, [false, false, true]);
}

/// `full_action_space`: MsPacMan's 9 minimal actions become all 18 in ALE
/// order, and the `action` stream reports the ALE id played (FIRE = 1, which
/// the minimal set does not have); the same ids replay the same game.
#[test]
fn full_action_space_plays_every_ale_id() {
    let full = EnvOptions {
        full_action_space: Some(true),
        sticky: Some(0.0),
        ..EnvOptions::default()
    };
    let mut e = env::make("atari/ms_pacman", &full).unwrap();
    let Space::Discrete { names } = e.action_space() else {
        panic!("discrete")
    };
    assert_eq!(names, qsd::schema::builtins::ALE_ACTIONS.map(String::from));
    let Space::Discrete { names: minimal } = env::make("atari/ms_pacman", &EnvOptions::default())
        .unwrap()
        .action_space()
    else {
        panic!("discrete")
    };
    assert_eq!(minimal.len(), 9);
    assert!(!minimal.iter().any(|n| n == "FIRE"));
    e.reset(Some(3)).unwrap();
    for id in 0..18 {
        let step = e.step(&Action::Discrete(id)).unwrap();
        let reported = step.info.iter().find(|(k, _)| *k == "action").map(|x| &x.1);
        assert_eq!(reported, Some(&StreamValue::Id(id as i64)), "id {id}");
    }
    assert!(matches!(
        e.step(&Action::Discrete(18)),
        Err(EnvError::InvalidAction { .. })
    ));
    // Minimal index 3 is LEFT (ALE id 4): the same game as full id 4.
    let minimal_opts = EnvOptions {
        sticky: Some(0.0),
        ..EnvOptions::default()
    };
    let mut m = env::make("atari/ms_pacman", &minimal_opts).unwrap();
    let (a, b) = (e.reset(Some(5)).unwrap(), m.reset(Some(5)).unwrap());
    assert_eq!(a, b);
    for _ in 0..40 {
        let (x, y) = (
            e.step(&Action::Discrete(4)).unwrap(),
            m.step(&Action::Discrete(3)).unwrap(),
        );
        assert_eq!((x.obs, x.reward), (y.obs, y.reward));
    }
    let refused = env::make(
        "cartpole",
        &EnvOptions {
            full_action_space: Some(true),
            ..EnvOptions::default()
        },
    );
    assert!(matches!(refused, Err(EnvError::UnsupportedOption { .. })));
}

fn qsd(args: &[&str], roms: Option<&str>) -> std::process::Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_qsd"));
    c.args(args);
    if let Some(r) = roms {
        c.env("QSD_ATARI_ROMS", r);
    }
    c.output().unwrap()
}

#[test]
fn atari_missing_rom_names_setup_script() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("x.npz");
    let o = qsd(
        &[
            "rollout",
            "atari/boxing",
            "--random",
            "--steps",
            "5",
            "--out",
            out.to_str().unwrap(),
        ],
        dir.path().to_str(),
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("missing ROM") && err.contains("scripts/setup.sh"),
        "{err}"
    );
}

#[test]
fn atari_bd_specs_evaluate_on_a_rollout() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("x.npz");
    let traj = traj.to_str().unwrap();
    let o = qsd(
        &[
            "rollout",
            "atari/ms_pacman",
            "--random",
            "--steps",
            "500",
            "--out",
            traj,
        ],
        None,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let root = env!("CARGO_MANIFEST_DIR");
    for spec in ["atari.bd", "ms_pacman_style.bd"] {
        let spec = format!("{root}/bd_specs/{spec}");
        let o = qsd(&["check", &spec], None);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let o = qsd(&["eval", &spec, traj, "--format", "json"], None);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: Value = serde_json::from_slice(&o.stdout).unwrap();
        let text = v.to_string();
        assert!(
            !text.contains("null") && !text.contains("NaN"),
            "{spec}: {text}"
        );
        eprintln!("{spec}: {text}");
    }
}
