//! A recorded trajectory replays as it was: `qsd rollout --actions REC.npz`
//! reads the recording's `action` stream (schema ids: ALE ids on Atari) and
//! maps it back to the env's action set, so replaying with the recording's
//! seed writes the same trajectory again.

use std::path::Path;
use std::process::{Command, Output};

fn rollout(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .arg("rollout")
        .args(args)
        .output()
        .expect("run qsd")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Records `extra` play of `env` with `seed`, replays it, and compares the
/// two files byte for byte (every stream, every episode boundary).
fn record_and_replay(dir: &Path, env: &str, seed: &str, extra: &[&str]) {
    let rec = dir.join(format!("{}-rec.npz", env.replace('/', "_")));
    let rep = dir.join(format!("{}-rep.npz", env.replace('/', "_")));
    let (rec_s, rep_s) = (rec.display().to_string(), rep.display().to_string());
    let mut args = vec![env, "--seed", seed, "--out", &rec_s];
    args.extend(extra);
    ok(&rollout(&args));
    let mut args = vec![env, "--seed", seed, "--actions", &rec_s, "--out", &rep_s];
    // Env options are the caller's to repeat (they are not in the file).
    args.extend(extra.iter().filter(|a| !a.starts_with("--random")));
    let args: Vec<&str> = args
        .into_iter()
        .scan(false, |skip, a| {
            // Drop --episodes N / --steps N: a recording replays whole.
            let drop = *skip || a == "--episodes" || a == "--steps";
            *skip = a == "--episodes" || a == "--steps";
            Some((a, drop))
        })
        .filter(|(_, d)| !d)
        .map(|(a, _)| a)
        .collect();
    ok(&rollout(&args));
    assert_eq!(
        std::fs::read(&rec).expect("recording"),
        std::fs::read(&rep).expect("replay"),
        "{env}: the replay differs from the recording"
    );
}

#[test]
fn builtin_recordings_replay_as_recorded() {
    let d = tempfile::tempdir().expect("tempdir");
    record_and_replay(d.path(), "cartpole", "11", &["--random", "--episodes", "3"]);
    record_and_replay(
        d.path(),
        "testbed/tunnel",
        "5",
        &["--random", "--episodes", "2"],
    );
    record_and_replay(
        d.path(),
        "testbed/torque",
        "2",
        &["--random", "--episodes", "2"],
    );
}

#[test]
fn a_recording_of_another_env_is_refused_with_a_reason() {
    let d = tempfile::tempdir().expect("tempdir");
    let rec = d.path().join("torque.npz").display().to_string();
    ok(&rollout(&["testbed/torque", "--random", "--out", &rec]));
    let out = d.path().join("x.npz").display().to_string();
    let o = rollout(&["cartpole", "--actions", &rec, "--out", &out]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("torque.npz"), "{err}");
}

/// Atari: the recording holds ALE ids (Boxing's minimal set is all 18, so
/// MsPacMan, with 9, is where indices and ids differ); the replay maps them
/// back and plays the same game, sticky actions included.
#[cfg(feature = "atari")]
#[test]
fn atari_recordings_replay_as_recorded() {
    let d = tempfile::tempdir().expect("tempdir");
    record_and_replay(
        d.path(),
        "atari/ms_pacman",
        "3",
        &["--random", "--steps", "400", "--sticky", "0.25"],
    );
    // A recording with the full action space holds ids outside the minimal
    // set: replaying it on the minimal set is refused with the hint.
    let rec = d.path().join("full.npz").display().to_string();
    ok(&rollout(&[
        "atari/ms_pacman",
        "--random",
        "--steps",
        "300",
        "--full-action-space",
        "--out",
        &rec,
    ]));
    let out = d.path().join("y.npz").display().to_string();
    let o = rollout(&["atari/ms_pacman", "--actions", &rec, "--out", &out]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--full-action-space"), "{err}");
    let o = rollout(&[
        "atari/ms_pacman",
        "--actions",
        &rec,
        "--full-action-space",
        "--out",
        &out,
    ]);
    ok(&o);
}
