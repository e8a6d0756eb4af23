//! `qsd envs` and `qsd rollout` end to end, through the built binary.

use qsd::traj::{self, ColumnData};
use std::path::Path;
use std::process::Command;

fn qsd(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A minimal `.npy` (version 1.0, C order).
fn write_npy(path: &Path, descr: &str, shape: &[usize], bytes: &[u8]) {
    let dims: Vec<String> = shape.iter().map(|d| format!("{d},")).collect();
    let head = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({}), }}",
        dims.join(" ")
    );
    let pad = (64 - (10 + head.len() + 1) % 64) % 64;
    let head = format!("{head}{}\n", " ".repeat(pad));
    let mut all = b"\x93NUMPY\x01\x00".to_vec();
    all.extend((head.len() as u16).to_le_bytes());
    all.extend(head.as_bytes());
    all.extend(bytes);
    std::fs::write(path, all).unwrap();
}

#[test]
fn envs_lists_ids_schemas_and_build_status() {
    let (code, out, _) = qsd(&["envs"]);
    assert_eq!(code, 0);
    for needle in [
        "cartpole  [built in]",
        "testbed/tunnel",
        "testbed/torque",
        if cfg!(feature = "mujoco") {
            "mujoco/hopper  [feature `mujoco`, included]"
        } else {
            "mujoco/hopper  [not in this build (feature `mujoco`)]"
        },
        "atari/ms_pacman  [not in this build (feature `atari`)]",
        "discrete { NOOP, FIRE, UP",
    ] {
        assert!(out.contains(needle), "missing {needle:?} in\n{out}");
    }
    let (code, _, err) = qsd(&["envs", "cartpol"]);
    assert_eq!(code, 1);
    assert!(err.contains("did you mean `cartpole`"), "{err}");
}

#[test]
fn rollout_plays_an_action_file_and_writes_every_stream() {
    let dir = tempfile::tempdir().unwrap();
    let actions = dir.path().join("a.npy");
    // 300 LEFT moves: the tunnel's 128-step episodes give 2 full episodes + 44 steps.
    let ids: Vec<u8> = (0..300).flat_map(|_| 4i64.to_le_bytes()).collect();
    write_npy(&actions, "<i8", &[300], &ids);
    let out = dir.path().join("t.npz");
    let (code, stdout, err) = qsd(&[
        "rollout",
        "testbed/tunnel",
        "--seed",
        "1",
        "--episodes",
        "5",
        "--actions",
        actions.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(stdout.contains("3 episodes, 300 steps"), "{stdout}");
    let schema = qsd::schema::builtin("testbed/tunnel").unwrap();
    let names: Vec<&str> = schema.streams.iter().map(|s| s.name.as_str()).collect();
    let set = traj::read(&out, &schema, &names).unwrap();
    assert_eq!(set.episode_lengths, vec![128, 128, 44]);
    assert_eq!(set.columns["action"].data, ColumnData::I64(vec![4; 300]));
    let ColumnData::F64(r) = &set.columns["reward"].data else {
        panic!()
    };
    assert_eq!(r[..256].iter().sum::<f64>(), 256.0);
    assert_eq!(set.columns["obs"].width, 11);
}

#[test]
fn rollout_random_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let run = |name: &str| {
        let p = dir.path().join(name);
        let (code, _, err) = qsd(&[
            "rollout",
            "testbed/torque",
            "--random",
            "--seed",
            "9",
            "--steps",
            "150",
            "--out",
            p.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let schema = qsd::schema::builtin("testbed/torque").unwrap();
        traj::read(
            &p,
            &schema,
            &["action", "obs", "reward", "speed", "x_position"],
        )
        .unwrap()
    };
    let (a, b) = (run("a.npz"), run("b.npz"));
    assert_eq!(a, b);
    assert_eq!(a.episode_lengths, vec![100, 50]);
}

#[cfg(feature = "mujoco")]
#[test]
fn rollout_mujoco_hopper() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("h.npz");
    let (code, out, err) = qsd(&[
        "rollout",
        "mujoco/hopper",
        "--episodes",
        "2",
        "--out",
        p.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("2 episodes"), "{out}");
    let schema = qsd::schema::builtin("mujoco/hopper").unwrap();
    let set = traj::read(
        &p,
        &schema,
        &["action", "obs", "reward", "x_position", "x_velocity"],
    )
    .unwrap();
    assert_eq!(set.episode_lengths.len(), 2);
    assert_eq!(set.columns["obs"].width, 11);
    // Missing assets: an error that names scripts/setup.sh.
    let out = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["rollout", "mujoco/walker2d", "--out", p.to_str().unwrap()])
        .env("QSD_MUJOCO_ASSETS", dir.path().join("none"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("scripts/setup.sh"));
}

#[test]
fn rollout_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o.npz");
    let o = out.to_str().unwrap();
    let (code, _, err) = qsd(&["rollout", "cartpol", "--out", o]);
    assert_eq!(code, 1);
    assert!(err.contains("did you mean `cartpole`"), "{err}");
    let (code, _, err) = qsd(&["rollout", "atari/boxing", "--out", o]);
    assert_eq!(code, 1);
    assert!(err.contains("--features atari"), "{err}");
    let (code, _, _) = qsd(&["rollout", "cartpole", "--out", "x.csv"]);
    assert_eq!(code, 2);
    // A recording is held whole until written: --steps is bounded by 2^30 values.
    let (code, _, err) = qsd(&["rollout", "cartpole", "--steps", "10000000000", "--out", o]);
    assert_eq!(code, 2);
    assert!(
        err.contains("--steps 10000000000 is past the limit of")
            && err.contains("steps for `cartpole`: a recording holds at most 1073741824 values"),
        "{err}"
    );
    assert!(!out.exists());
    let (code, _, _) = qsd(&[
        "rollout",
        "cartpole",
        "--actions",
        "/nonexistent.npy",
        "--out",
        o,
    ]);
    assert_eq!(code, 2);
    let bad = dir.path().join("bad.npy");
    write_npy(
        &bad,
        "<i8",
        &[2],
        &[0, 0, 0, 0, 0, 0, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0],
    );
    let (code, _, err) = qsd(&[
        "rollout",
        "cartpole",
        "--actions",
        bad.to_str().unwrap(),
        "--out",
        o,
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("action 1 is 7"), "{err}");
    let floats = dir.path().join("f.npy");
    let nan: Vec<u8> = [0.0f64, f64::NAN, 0.0]
        .iter()
        .flat_map(|x| x.to_le_bytes())
        .collect();
    write_npy(&floats, "<f8", &[1, 3], &nan);
    let (code, _, err) = qsd(&[
        "rollout",
        "testbed/torque",
        "--actions",
        floats.to_str().unwrap(),
        "--out",
        o,
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("step 0") && err.contains("NaN"), "{err}");
    let (code, _, err) = qsd(&[
        "rollout",
        "cartpole",
        "--actions",
        floats.to_str().unwrap(),
        "--out",
        o,
    ]);
    assert_eq!(code, 1, "{err}");
    assert!(!out.exists());
}
