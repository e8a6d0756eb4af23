//! End-to-end runs of the trainer on tiny configs: determinism, resume after
//! an interruption, and clear errors.

#[path = "common/runs.rs"]
mod runs;

use qsd::train::{self, Options};
use runs::{resuming, run};
use std::path::Path;

/// The tunnel PPO run of `runs::ppo_config` with the λ schedule and PBT interval these tests use.
fn config(dir: &Path, method: &str, spec: &str) -> String {
    runs::ppo_config(
        dir,
        method,
        spec,
        "lambda: { lambda0: 0.5, t0: 1000 }\npbt: { interval: 256 }\n",
    )
}

const SPEC: &str = runs::TUNNEL_SPEC;

#[test]
fn same_seed_same_archive() {
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC);
    let a = run(d.path(), "a", &src, &Options::default()).unwrap();
    let b = run(d.path(), "b", &src, &Options::default()).unwrap();
    assert!(a.finished && b.finished);
    let read =
        |s: &train::Summary| std::fs::read_to_string(s.run_dir.join("archive.jsonl")).unwrap();
    assert_eq!(read(&a), read(&b));
    let archive = qsd::score::read(&a.run_dir.join("archive.jsonl")).unwrap();
    // 768 / 128 = 6 updates, archive at 256, 512, 768: 3 points x 3 agents.
    assert_eq!(archive.records.len(), 9);
    for r in &archive.records {
        let ck = a.run_dir.join(r.checkpoint.as_ref().unwrap());
        assert!(ck.exists(), "{}", ck.display());
    }
}

/// Guidance on: agents behind the best are pulled toward it (the loss
/// shows in metrics.jsonl), the run finishes, and it is still deterministic.
#[test]
fn guidance_runs_and_is_logged() {
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC) + "guidance: { weight: 1.0, below: 0.99 }\n";
    let a = run(d.path(), "g", &src, &Options::default()).unwrap();
    let b = run(d.path(), "h", &src, &Options::default()).unwrap();
    assert!(a.finished);
    let metrics = std::fs::read_to_string(a.run_dir.join("metrics.jsonl")).unwrap();
    let guided = metrics
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .flat_map(|v| v["losses"].as_array().unwrap().clone())
        .filter(|l| l["guidance"].as_f64().unwrap() > 0.0)
        .count();
    assert!(guided > 0, "some agent was guided:\n{metrics}");
    let read =
        |s: &train::Summary| std::fs::read_to_string(s.run_dir.join("archive.jsonl")).unwrap();
    assert_eq!(read(&a), read(&b));
}

#[test]
fn resume_after_interruption_gives_a_valid_run() {
    for method in ["qsd-pbt", "pbt", "independent"] {
        let d = tempfile::tempdir().unwrap();
        let src = config(d.path(), method, SPEC);
        let stop = Options {
            stop_after: Some(3),
            ..Options::default()
        };
        let first = run(d.path(), "r", &src, &stop).unwrap();
        assert!(!first.finished);
        assert_eq!(first.steps, 384);
        // A fresh start on the same directory is refused.
        let again = run(d.path(), "r", &src, &Options::default()).unwrap_err();
        assert!(again.to_string().contains("--resume"), "{again}");
        let resumed = run(d.path(), "r", &src, &resuming(&first.run_dir)).unwrap();
        assert!(resumed.finished);
        assert_eq!(resumed.steps, 768);
        // Resumed from the checkpoint at 256: 4 more updates.
        assert_eq!(resumed.updates, 4);
        let archive = qsd::score::read(&resumed.run_dir.join("archive.jsonl")).unwrap();
        let steps: Vec<u64> = archive.records.iter().map(|r| r.step).collect();
        assert_eq!(
            steps,
            [256, 256, 256, 512, 512, 512, 768, 768, 768],
            "{method}"
        );
        let metrics = std::fs::read_to_string(resumed.run_dir.join("metrics.jsonl")).unwrap();
        let msteps: Vec<u64> = metrics
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(msteps, [128, 256, 384, 512, 640, 768]);
        assert!(!resumed.run_dir.join("lock").exists());
    }
}

#[test]
fn non_finite_bd_stops_with_a_located_error() {
    let d = tempfile::tempdir().unwrap();
    let spec =
        "env testbed/tunnel\nbd bad = log(count(action has NOOP) - count(action has NOOP))\n";
    let src = config(d.path(), "qsd-pbt", spec);
    let e = run(d.path(), "n", &src, &Options::default()).unwrap_err();
    let m = e.to_string();
    assert!(
        m.contains("BD `bad` is NaN or infinite") && m.contains("t.bd"),
        "{m}"
    );
    assert_eq!(e.exit_code(), 1);
}

#[test]
fn env_not_built_names_the_feature() {
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC)
        .replace("testbed/tunnel, num_envs", "mujoco/hopper, num_envs");
    let e = run(d.path(), "h", &src, &Options::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("--features mujoco") && e.contains("h.yaml:1:"),
        "{e}"
    );
}

#[test]
fn cnn_frame_not_matching_the_env_is_a_located_error() {
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC).replace(
        "network: { hidden: [8] }",
        "network: { kind: nature_cnn, frame: [4, 84, 84] }",
    );
    let e = run(d.path(), "c", &src, &Options::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("c.yaml:11:") && e.contains("28224") && e.contains("testbed/tunnel"),
        "{e}"
    );
}

#[test]
fn examples_parse() {
    for f in ["testbed", "cartpole", "torque", "hopper", "ms_pacman"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("examples/{f}.yaml"));
        train::load(&p).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
}

/// `qsd rollout --policy`: an archived checkpoint plays again. Greedy play is
/// reproducible, every recorded action is the policy's greedy action in the
/// recorded observation, and a checkpoint for another env or a file outside
/// a run directory is refused with a clear message.
#[test]
fn an_archived_policy_plays_again_through_rollout() {
    use qsd::traj::ColumnData;
    use std::process::Command;
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC);
    let s = run(d.path(), "p", &src, &Options::default()).unwrap();
    let archive = qsd::score::read(&s.run_dir.join("archive.jsonl")).unwrap();
    let last = archive.records.last().unwrap();
    let ck = s.run_dir.join(last.checkpoint.as_ref().unwrap());
    let play = |out: &str, extra: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
            .args(["rollout", "testbed/tunnel", "--policy"])
            .arg(&ck)
            .args(["--episodes", "2", "--seed", "4", "--out"])
            .arg(d.path().join(out))
            .args(extra)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    assert_eq!(play("a.npz", &["--greedy"]).0, Some(0));
    assert_eq!(play("b.npz", &["--greedy"]).0, Some(0));
    assert_eq!(play("c.npz", &[]).0, Some(0), "sampled play works too");
    let a = std::fs::read(d.path().join("a.npz")).unwrap();
    assert_eq!(a, std::fs::read(d.path().join("b.npz")).unwrap());

    let policy = qsd::train::policy::Policy::load(&ck).unwrap();
    let schema = qsd::schema::builtin("testbed/tunnel").unwrap();
    let set = qsd::traj::read(&d.path().join("a.npz"), &schema, &["action", "obs"]).unwrap();
    let (ColumnData::I64(actions), ColumnData::F64(obs)) =
        (&set.columns["action"].data, &set.columns["obs"].data)
    else {
        panic!("column types")
    };
    let w = obs.len() / actions.len();
    let mut rng = qsd::train::nn::rng_for(0, &[]);
    for (t, a) in actions.iter().enumerate() {
        let want = policy
            .act(&obs[t * w..(t + 1) * w], &mut rng, true)
            .unwrap();
        assert_eq!(want, qsd::env::Action::Discrete(*a as usize), "step {t}");
    }

    let (code, err) = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["rollout", "cartpole", "--policy"])
        .arg(&ck)
        .args(["--out", "/dev/null.npz"])
        .output()
        .map(|o| {
            (
                o.status.code(),
                String::from_utf8_lossy(&o.stderr).into_owned(),
            )
        })
        .unwrap();
    assert_eq!(code, Some(2));
    assert!(err.contains("was trained on `testbed/tunnel`"), "{err}");
    let stray = d.path().join("a.npz");
    let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["rollout", "testbed/tunnel", "--policy"])
        .arg(&stray)
        .args(["--out"])
        .arg(d.path().join("y.npz"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a checkpoint of a run directory"));
}

/// Registry envs handed to the trainer through the `EnvSource` seam (as
/// `qsd.train(env_fn=…)` hands it Python envs), counting what it makes.
struct Counted {
    made: std::sync::atomic::AtomicUsize,
    batches: std::sync::atomic::AtomicUsize,
}

impl qsd::env::EnvSource for Counted {
    fn label(&self) -> String {
        "counted".into()
    }
    fn make(&self, _: &qsd::schema::Schema) -> Result<Box<dyn qsd::env::Env>, qsd::env::EnvError> {
        use std::sync::atomic::Ordering;
        self.made.fetch_add(1, Ordering::Relaxed);
        qsd::env::make("testbed/tunnel", &Default::default())
    }
    fn make_batch(
        &self,
        n: usize,
        schema: &qsd::schema::Schema,
    ) -> Result<Box<dyn qsd::env::EnvBatch>, qsd::env::EnvError> {
        use std::sync::atomic::Ordering;
        self.batches.fetch_add(1, Ordering::Relaxed);
        let envs = (0..n)
            .map(|_| self.make(schema))
            .collect::<Result<_, _>>()?;
        Ok(Box::new(qsd::env::Each(envs)))
    }
}

/// A run on envs from a custom source is the run on the registry's envs,
/// and options that only registry envs take are refused for it.
#[test]
fn a_custom_env_source_trains_as_the_registry_does() {
    use std::sync::{atomic::AtomicUsize, Arc};
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC);
    let source = Arc::new(Counted {
        made: AtomicUsize::new(0),
        batches: AtomicUsize::new(0),
    });
    let custom = Options {
        envs: Some(qsd::env::CustomEnvs(source.clone())),
        ..Options::default()
    };
    let a = run(d.path(), "reg", &src, &Options::default()).unwrap();
    let b = run(d.path(), "custom", &src, &custom).unwrap();
    let read =
        |s: &train::Summary| std::fs::read_to_string(s.run_dir.join("archive.jsonl")).unwrap();
    assert!(b.finished);
    assert_eq!(read(&a), read(&b));
    // 3 agents: a batch of 2 each, an evaluation env each, and the probe
    let count = |c: &AtomicUsize| c.load(std::sync::atomic::Ordering::Relaxed);
    assert_eq!(count(&source.batches), 3);
    assert_eq!(count(&source.made), 3 * 2 + 3 + 1);
    let noisy = src.replace("num_envs: 2", "num_envs: 2, reset_noise: 0.1");
    let e = run(d.path(), "noisy", &noisy, &custom).unwrap_err();
    assert!(
        e.to_string()
            .contains("`counted` does not take option `reset_noise`"),
        "{e}"
    );
}

/// Registry envs whose batches set `stop` (the flag Ctrl-C sets in
/// `qsd.train`) when one of them reaches vector step `at`.
struct StopAt {
    envs: Counted,
    at: u64,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

struct Stopping {
    inner: Box<dyn qsd::env::EnvBatch>,
    steps: u64,
    at: u64,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl qsd::env::EnvBatch for Stopping {
    fn len(&self) -> usize {
        self.inner.len()
    }
    fn reset(&mut self, seeds: &[u64]) -> Result<Vec<Vec<f64>>, qsd::env::EnvError> {
        self.inner.reset(seeds)
    }
    fn step(
        &mut self,
        actions: &[qsd::env::Action],
    ) -> Result<Vec<qsd::env::VecStep>, qsd::env::EnvError> {
        self.steps += 1;
        if self.steps == self.at {
            self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        self.inner.step(actions)
    }
}

impl qsd::env::EnvSource for StopAt {
    fn label(&self) -> String {
        "stop-at".into()
    }
    fn make(
        &self,
        schema: &qsd::schema::Schema,
    ) -> Result<Box<dyn qsd::env::Env>, qsd::env::EnvError> {
        self.envs.make(schema)
    }
    fn make_batch(
        &self,
        n: usize,
        schema: &qsd::schema::Schema,
    ) -> Result<Box<dyn qsd::env::EnvBatch>, qsd::env::EnvError> {
        Ok(Box::new(Stopping {
            inner: self.envs.make_batch(n, schema)?,
            steps: 0,
            at: self.at,
            stop: self.stop.clone(),
        }))
    }
}

/// `Options::interrupt` (Ctrl-C in `qsd.train`) set mid-round stops the run
/// at the next vector step: the round in progress is dropped, the summary
/// says where the last resume point is, and the run resumes from it to the
/// run an uninterrupted one resumed from there gives.
#[test]
fn an_interrupt_mid_round_stops_at_the_next_vector_step_and_resumes() {
    use std::sync::{atomic::AtomicBool, Arc};
    let d = tempfile::tempdir().unwrap();
    let src = config(d.path(), "qsd-pbt", SPEC);
    let stop = Arc::new(AtomicBool::new(false));
    // 64 vector steps per round: step 202 is in the fourth round.
    let source = Arc::new(StopAt {
        envs: Counted {
            made: Default::default(),
            batches: Default::default(),
        },
        at: 3 * 64 + 10,
        stop: stop.clone(),
    });
    let opts = Options {
        envs: Some(qsd::env::CustomEnvs(source)),
        interrupt: Some(stop.clone()),
        ..Options::default()
    };
    let first = run(d.path(), "i", &src, &opts).unwrap();
    assert!(first.interrupted && !first.finished);
    assert_eq!((first.steps, first.updates), (384, 3));
    assert_eq!(first.resume_point, Some(256));
    assert!(!first.run_dir.join("lock").exists());
    let metrics = std::fs::read_to_string(first.run_dir.join("metrics.jsonl")).unwrap();
    assert_eq!(
        metrics.lines().count(),
        3,
        "the dropped round wrote no line"
    );
    let resumed = run(d.path(), "i", &src, &resuming(&first.run_dir)).unwrap();
    assert!(resumed.finished && !resumed.interrupted);
    assert_eq!((resumed.steps, resumed.updates), (768, 4));
    assert_eq!(resumed.resume_point, Some(768));
    let archive = qsd::score::read(&resumed.run_dir.join("archive.jsonl")).unwrap();
    let steps: Vec<u64> = archive.records.iter().map(|r| r.step).collect();
    assert_eq!(steps, [256, 256, 256, 512, 512, 512, 768, 768, 768]);
}

/// `archive.points: N` spreads N archive points over `total_steps`: with 3
/// over 768 steps it is `every: 256`'s run record for record, and with 2 the
/// points fall at the first round ends at or past 384 and at the end.
#[test]
fn archive_points_spread_the_archive_over_the_budget() {
    let d = tempfile::tempdir().unwrap();
    let every = config(d.path(), "independent", SPEC);
    let points = |n: usize| {
        every.replace(
            "archive: { every: 256,",
            &format!("archive: {{ points: {n},"),
        )
    };
    assert_ne!(points(3), every);
    let steps = |s: &train::Summary| -> Vec<u64> {
        let archive = qsd::score::read(&s.run_dir.join("archive.jsonl")).unwrap();
        archive.records.iter().map(|r| r.step).collect()
    };
    let by_every = run(d.path(), "every", &every, &Options::default()).unwrap();
    let by_points = run(d.path(), "three", &points(3), &Options::default()).unwrap();
    assert_eq!(steps(&by_points), steps(&by_every));
    let bds = |s: &train::Summary| {
        let archive = qsd::score::read(&s.run_dir.join("archive.jsonl")).unwrap();
        let rows: Vec<_> = archive
            .records
            .iter()
            .map(|r| (r.quality, r.bd.clone()))
            .collect();
        format!("{rows:?}")
    };
    assert_eq!(bds(&by_points), bds(&by_every));
    let two = run(d.path(), "two", &points(2), &Options::default()).unwrap();
    // Rounds end every 128 steps (2 envs × 64); 768 / 2 = 384 is one.
    assert_eq!(steps(&two), [384, 384, 384, 768, 768, 768]);
}
