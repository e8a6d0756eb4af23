//! End-to-end TD3 runs (`backbone: td3`) on `testbed/torque`: a valid
//! archive, determinism, PBT, resume, and located config errors.

#[path = "common/runs.rs"]
mod runs;

use qsd::train::Options;
use runs::{archive, resuming, run};
use std::path::Path;

/// The TD3 run of `runs::td3_config` with the λ schedule and PBT interval these tests use.
fn config(dir: &Path, method: &str, extra: &str) -> String {
    runs::td3_config(
        dir,
        method,
        &format!("lambda: {{ lambda0: 0.5, t0: 1000 }}\npbt: {{ interval: 200 }}\n{extra}"),
    )
}

#[test]
fn td3_runs_and_the_same_seed_gives_the_same_archive() {
    for method in ["qsd-pbt", "independent", "pbt"] {
        let d = tempfile::tempdir().unwrap();
        let src = config(d.path(), method, "");
        let a = run(d.path(), "a", &src, &Options::default()).unwrap();
        let b = run(d.path(), "b", &src, &Options::default()).unwrap();
        assert!(a.finished && b.finished, "{method}");
        assert_eq!(archive(&a), archive(&b), "{method}");
        let ar = qsd::score::read(&a.run_dir.join("archive.jsonl")).unwrap();
        // Archive points at 200, 400 and 600 env steps per agent, 2 agents.
        assert_eq!(ar.records.len(), 6, "{method}");
        for r in &ar.records {
            assert!(a.run_dir.join(r.checkpoint.as_ref().unwrap()).exists());
        }
    }
}

/// Interrupted after the archive point at 200 steps, a TD3 run resumes
/// with its replay buffers and finishes with a valid archive; a torn
/// buffer file stops the resume with an error naming the file.
#[test]
fn td3_resumes_with_its_replay_buffers() {
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", "");
    let stop = Options {
        stop_after: Some(3),
        ..Options::default()
    };
    let first = run(d.path(), "r", &src, &stop).unwrap();
    assert!(!first.finished);
    let sdir = first.run_dir.join("state");
    let replays: Vec<_> = std::fs::read_dir(&sdir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".replay.safetensors"))
        .collect();
    assert_eq!(replays.len(), 2, "one buffer per agent: {replays:?}");
    let resume = resuming(&first.run_dir);
    // A torn buffer: a clear error that names it, nothing trained.
    let victim = sdir.join(&replays[0]);
    let bytes = std::fs::read(&victim).unwrap();
    std::fs::write(&victim, &bytes[..bytes.len() / 2]).unwrap();
    let e = run(d.path(), "r", &src, &resume).unwrap_err().to_string();
    assert!(e.contains(&replays[0]) && e.contains("torn"), "{e}");
    std::fs::write(&victim, &bytes).unwrap();
    let resumed = run(d.path(), "r", &src, &resume).unwrap();
    assert!(resumed.finished);
    assert_eq!(resumed.steps, 600);
    let ar = qsd::score::read(&resumed.run_dir.join("archive.jsonl")).unwrap();
    let steps: Vec<u64> = ar.records.iter().map(|r| r.step).collect();
    assert_eq!(steps, [200, 200, 400, 400, 600, 600]);
}

#[test]
fn td3_on_a_discrete_env_is_a_located_error() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("c.bd"), "env cartpole\nbd x = mean(obs[0])\n").unwrap();
    let src = format!(
        "env: {{ id: cartpole }}\nbd: c.bd\ndiversity: {{ measure: mean_pairwise }}\nbackbone: td3\ntotal_steps: 20000\nout_dir: {}\n",
        d.path().join("runs").display()
    );
    let e = run(d.path(), "c", &src, &Options::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("c.yaml:4:") && e.contains("discrete") && e.contains("backbone: ppo"),
        "{e}"
    );
}

/// `qsd rollout --policy` plays a TD3 checkpoint with its deterministic
/// actor: twice the same file, and every recorded action is the actor's
/// action in the recorded observation.
#[test]
fn a_td3_checkpoint_plays_through_rollout() {
    use qsd::traj::ColumnData;
    use std::process::Command;
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "independent", "");
    let s = run(d.path(), "p", &src, &Options::default()).unwrap();
    let archive = qsd::score::read(&s.run_dir.join("archive.jsonl")).unwrap();
    let ck = s
        .run_dir
        .join(archive.records.last().unwrap().checkpoint.as_ref().unwrap());
    let play = |out: &str| {
        let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
            .args(["rollout", "testbed/torque", "--policy"])
            .arg(&ck)
            .args(["--episodes", "2", "--seed", "4", "--greedy", "--out"])
            .arg(d.path().join(out))
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    play("a.npz");
    play("b.npz");
    let a = std::fs::read(d.path().join("a.npz")).unwrap();
    assert_eq!(a, std::fs::read(d.path().join("b.npz")).unwrap());
    let policy = qsd::train::policy::Policy::load(&ck).unwrap();
    let schema = qsd::schema::builtin("testbed/torque").unwrap();
    let set = qsd::traj::read(&d.path().join("a.npz"), &schema, &["action", "obs"]).unwrap();
    let (ColumnData::F64(actions), ColumnData::F64(obs)) =
        (&set.columns["action"].data, &set.columns["obs"].data)
    else {
        panic!("column types")
    };
    let steps = obs.len() / 5;
    assert_eq!(steps, 100, "two 50-step episodes");
    let mut rng = qsd::train::nn::rng_for(0, &[]);
    for t in 0..steps {
        let qsd::env::Action::Continuous(want) = policy
            .act(&obs[t * 5..(t + 1) * 5], &mut rng, true)
            .unwrap()
        else {
            panic!("a continuous action")
        };
        for (k, w) in want.iter().enumerate() {
            assert!(
                (actions[t * 3 + k] - w.clamp(-1.0, 1.0)).abs() < 1e-6,
                "step {t}"
            );
        }
    }
}
