//! Archive-shaped methods end to end (issue 25): EDO-CS on the torque
//! testbed with small TD3 actors — deterministic for a seed, exact after a
//! stop and resume (what kill -9 leaves), the QD metrics in every metrics
//! line, every evaluated worker in `archive.jsonl`, and its settings
//! checked against the spec with located errors.

#[path = "common/reference.rs"]
mod reference;
#[path = "common/runs.rs"]
mod runs;

use qsd::train::Options;
use runs::{resuming, run};
use std::path::Path;

/// EDO-CS, 2 clusters of 3 workers (a parent and 2 perturbations), rounds
/// of 10 vector steps on 2 envs, each round an archive point: 10
/// generations.
fn edo_cs(dir: &Path, extra: &str) -> String {
    runs::td3_config(
        dir,
        "edo-cs",
        &format!("edo_cs: {{ clusters: 2, sigma: 0.05 }}\n{extra}"),
    )
    .replace("population: 2", "population: 6")
    .replace("total_steps: 600", "total_steps: 200")
    .replace("round_steps: 50", "round_steps: 10")
    // learning_starts stays at the whole budget (200): EDO-CS runs no TD3
    // learner, so `--check` must not ask for a shorter warm-up.
    .replace("every: 200", "every: 20")
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// Two runs of `src` give the same archive, of `records` records; the
/// first run and its metrics lines.
fn deterministic(
    dir: &Path,
    src: &str,
    records: usize,
) -> (qsd::train::Summary, Vec<serde_json::Value>) {
    let a = run(dir, "a", src, &Options::default()).unwrap();
    let b = run(dir, "b", src, &Options::default()).unwrap();
    assert!(
        a.finished && a.archive_records == records,
        "{}",
        a.archive_records
    );
    assert_eq!(
        runs::archive(&a),
        runs::archive(&b),
        "same seed, same archive"
    );
    let m = lines(&a.run_dir.join("metrics.jsonl"));
    (a, m)
}

#[test]
fn edo_cs_is_deterministic_and_reports_the_qd_metrics() {
    let d = tempfile::tempdir().unwrap();
    let (a, m) = deterministic(d.path(), &edo_cs(d.path(), "qd: { grid: [4, 4, 4] }\n"), 60);
    assert_eq!(m.len(), 10);
    let last = &m[9];
    // Each line follows its generation's archive point: the first already
    // has elites (the QD metrics do not lag a generation).
    assert!(m[0]["qd"]["elites"].as_u64().unwrap() >= 1, "{}", m[0]);
    let (qd, es) = (&last["qd"], &last["edo_cs"]);
    let elites = qd["elites"].as_u64().unwrap();
    assert!((1..=60).contains(&elites), "{qd}");
    assert_eq!(qd["coverage"].as_f64().unwrap(), elites as f64 / 64.0);
    assert!(qd["max_fitness"].as_f64().is_some(), "{qd}");
    assert_eq!(es["generation"], 9, "{es}");
    let survivors = es["survivors"].as_array().unwrap().len();
    assert!(
        (1..=2).contains(&survivors),
        "at most one per cluster: {es}"
    );
    // The agents do not learn: no losses; the parameters move between
    // generations (the ES step and the new perturbations).
    assert_eq!(
        last["losses"],
        serde_json::json!([{}, {}, {}, {}, {}, {}]),
        "{last}"
    );
    let ck = |s: u64| std::fs::read(a.run_dir.join(format!("ckpt/a1_s{s}.safetensors"))).unwrap();
    assert_ne!(ck(20), ck(40));
}

/// `qd.count_evaluation`: the budget counts each agent's share of the
/// evaluation episodes, so the run stops at the first generation whose
/// training and evaluation steps per agent reach `total_steps` (200), long
/// before the 10 generations of training steps alone.
#[test]
fn edo_cs_can_count_its_evaluation_episodes_in_the_budget() {
    let d = tempfile::tempdir().unwrap();
    let src = edo_cs(
        d.path(),
        "qd: { grid: [4, 4, 4], count_evaluation: true }\n",
    );
    let a = run(d.path(), "a", &src, &Options::default()).unwrap();
    assert!(a.finished);
    let generations = (a.steps / 20) as usize;
    assert!((1..10).contains(&generations), "{generations}");
    let spent = a.steps + a.eval_env_steps / 6;
    assert!(spent >= 200, "{spent}");
    // Each metrics line holds its own generation's evaluation: the last
    // is the run's, the one before it was still under the budget.
    let m = lines(&a.run_dir.join("metrics.jsonl"));
    assert_eq!(m.len(), generations);
    let spent_at = |line: &serde_json::Value| {
        line["step"].as_u64().unwrap() + line["eval_env_steps"].as_u64().unwrap() / 6
    };
    assert_eq!(spent_at(&m[generations - 1]), spent);
    assert!(generations >= 2, "{generations}");
    assert!(
        spent_at(&m[generations - 2]) < 200,
        "{}",
        spent_at(&m[generations - 2])
    );
}

/// The run of `src` stopped after `stops[0]` updates, resumed and stopped
/// after `stops[1]` more, then resumed to the end equals the uninterrupted
/// run: archive, metrics, checkpoints.
fn resumes_exactly(dir: &Path, src: &str, stops: [u64; 2], method: &str) {
    let a = run(dir, "a", src, &Options::default()).unwrap();
    let mut opts = Options::default();
    for k in stops {
        let s = run(
            dir,
            "b",
            src,
            &Options {
                stop_after: Some(k),
                ..opts.clone()
            },
        )
        .unwrap();
        assert!(!s.finished);
        opts = resuming(&s.run_dir);
    }
    let b = run(dir, "b", src, &opts).unwrap();
    assert!(b.finished && b.updates < a.updates);
    reference::compare_runs(&a.run_dir, &b.run_dir, method);
}

#[test]
fn edo_cs_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let src = edo_cs(d.path(), "qd: { cvt: 8 }\n");
    resumes_exactly(d.path(), &src, [3, 4], "edo-cs");
}

/// `qsd train --check`'s located error for `src` (empty when it checks),
/// from the config's own checks or from those against the spec.
fn check(dir: &Path, src: &str) -> String {
    let path = dir.join("c.yaml");
    std::fs::write(&path, src).unwrap();
    let opts = Options {
        check_only: true,
        ..Options::default()
    };
    match qsd::train::load(&path) {
        Err(e) => e.to_string(),
        Ok(l) => qsd::train::train(&l, &opts)
            .err()
            .map_or(String::new(), |e| e.to_string()),
    }
}

/// [`check`] on the test's EDO-CS config with `extra` and `population`, on
/// the torque spec (3 BD entries, each in [-1, 1]).
fn check_error(extra: &str, population: usize) -> String {
    let d = tempfile::tempdir().unwrap();
    let src =
        edo_cs(d.path(), extra).replace("population: 6", &format!("population: {population}"));
    check(d.path(), &src)
}

#[test]
fn bad_archive_and_es_settings_are_located_errors() {
    assert_eq!(check_error("", 6), "", "the base config checks");
    // (extra section, population, the error's place, what it says)
    let cases = [
        (
            "qd: { grid: [4, 4] }\n",
            6,
            "c.yaml:14:",
            "2 grid dimensions for the spec's 3",
        ),
        (
            "qd: { grid: [100, 100, 100] }\n",
            6,
            "c.yaml:14:",
            "more than 100000 cells",
        ),
        (
            "qd: { grid: [4, 4, 4], cvt: 8 }\n",
            6,
            "c.yaml:14:",
            "not both",
        ),
        ("", 4, "c.yaml:13:", "at least 2 perturbations"),
        (
            "qd: { bounds: [[0, 1], [1, 1], [0, 1]] }\n",
            6,
            "c.yaml:14:",
            "finite lo < hi",
        ),
    ];
    for (extra, population, at, what) in cases {
        let e = check_error(extra, population);
        assert!(e.contains(at) && e.contains(what), "{extra}: {e}");
    }
    let d = tempfile::tempdir().unwrap();
    let e = check(
        d.path(),
        &edo_cs(d.path(), "").replace("every: 20", "every: 40"),
    );
    assert!(e.contains("`archive.every` to at most 20"), "{e}");
    let e = check(
        d.path(),
        &runs::td3_config(d.path(), "pbt", "edo_cs: { clusters: 1 }\n"),
    );
    assert!(e.contains("`edo_cs:` configures `method: edo-cs`"), "{e}");
    let e = check(
        d.path(),
        &runs::td3_config(d.path(), "pbt", "qd: { cvt: 4 }\n"),
    );
    assert!(e.contains("`qd:` configures an archive method"), "{e}");
}

/// A spec whose BD has no declared range cannot bound the archive.
#[test]
fn an_unbounded_bd_needs_qd_bounds() {
    let d = tempfile::tempdir().unwrap();
    let src = edo_cs(d.path(), "");
    std::fs::write(
        d.path().join("t.bd"),
        "env testbed/torque\nbd s = sum(action)\n",
    )
    .unwrap();
    let opts = Options {
        check_only: true,
        ..Options::default()
    };
    let e = run(d.path(), "c", &src, &opts).unwrap_err().to_string();
    assert!(e.contains("range is [") && e.contains("qd.bounds"), "{e}");
    let with = src.clone() + "qd: { bounds: [[-50, 50], [-50, 50], [-50, 50]] }\n";
    assert!(run(d.path(), "c", &with, &opts).is_ok());
}

/// EDO-CS on PPO policies too (the tunnel's discrete actions; the
/// policies act by their argmax).
#[test]
fn edo_cs_runs_on_ppo_policies() {
    let d = tempfile::tempdir().unwrap();
    let src = runs::ppo_config(
        d.path(),
        "edo-cs",
        runs::TUNNEL_SPEC,
        "edo_cs: { clusters: 1 }\n",
    )
    .replace("total_steps: 768", "total_steps: 64")
    .replace("rollout_steps: 64", "rollout_steps: 8")
    .replace("every: 256", "every: 16");
    let a = run(d.path(), "a", &src, &Options::default()).unwrap();
    assert!(
        a.finished && a.archive_records == 12,
        "{}",
        a.archive_records
    );
    let m = lines(&a.run_dir.join("metrics.jsonl"));
    assert_eq!(m.last().unwrap()["edo_cs"]["generation"], 3);
    assert!(m.last().unwrap()["qd"]["elites"].as_u64().unwrap() >= 1);
}

/// The MuJoCo examples check (spec against env, the archive's CVT over the
/// spec's ranges), and the Hopper one trains a few generations with a
/// smaller population and nets.
#[cfg(feature = "mujoco")]
#[test]
fn the_mujoco_edo_cs_examples_check_and_hopper_trains() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let d = tempfile::tempdir().unwrap();
    for task in ["hopper", "walker2d"] {
        let path = root.join(format!("{task}_edo_cs.yaml"));
        let src = std::fs::read_to_string(&path).unwrap();
        // A smaller CVT: its k-means is slow in a debug build.
        let src = src
            .replace("bd: ../", &format!("bd: {}/../", root.display()))
            .replace("cvt: 256", "cvt: 32");
        assert_eq!(check(d.path(), &src), "", "{task}");
    }
    let src = std::fs::read_to_string(root.join("hopper_edo_cs.yaml"))
        .unwrap()
        .replace("bd: ../", &format!("bd: {}/../", root.display()))
        .replace("population: 20", "population: 6")
        .replace("clusters: 4", "clusters: 2")
        .replace("hidden: [256, 256]", "hidden: [16]")
        .replace("cvt: 256", "cvt: 32")
        .replace("total_steps: 50", "total_steps: 3")
        + &format!("out_dir: {}\n", d.path().join("runs").display());
    let a = run(d.path(), "h", &src, &Options::default()).unwrap();
    assert!(
        a.finished && a.archive_records == 18,
        "{}",
        a.archive_records
    );
    let m = lines(&a.run_dir.join("metrics.jsonl"));
    assert!(m[2]["qd"]["elites"].as_u64().unwrap() >= 1, "{}", m[2]);
}

/// QD-PG, 4 offspring (2 along each shared critic), rounds of 10 vector
/// steps on 2 envs, each round an archive point: 4 generations.
fn qd_pg(dir: &Path, extra: &str) -> String {
    runs::td3_config(
        dir,
        "qd-pg",
        &format!("qd_pg: {{ critic_steps: 4, pg_steps: 3, descriptor_capacity: 200 }}\n{extra}"),
    )
    .replace("population: 2", "population: 4")
    .replace("total_steps: 600", "total_steps: 80")
    .replace("round_steps: 50", "round_steps: 10")
    // learning_starts stays 200, past the 80-step budget: it is read only
    // by the per-agent TD3 learner, which qd-pg does not run.
    .replace("every: 200", "every: 20")
}

#[test]
fn qd_pg_is_deterministic_and_its_critics_learn_from_every_offspring() {
    let d = tempfile::tempdir().unwrap();
    let (a, m) = deterministic(d.path(), &qd_pg(d.path(), "qd: { grid: [4, 4, 4] }\n"), 16);
    assert_eq!(m.len(), 4);
    let (first, last) = (&m[0]["qd_pg"], &m[3]["qd_pg"]);
    // ONE buffer: every offspring's 2 envs × 10 steps each generation.
    assert_eq!(first["replay"], 4 * 2 * 10, "{first}");
    assert_eq!(last["replay"], 4 * 2 * 10 * 4, "{last}");
    assert_eq!(last["generation"], 4, "{last}");
    assert_eq!(last["critic_steps"], 4 * 4, "{last}");
    for loss in ["quality_critic", "diversity_critic"] {
        assert!(last["losses"][loss].as_f64().unwrap().is_finite(), "{last}");
    }
    assert!(last["descriptors"].as_u64().unwrap() >= 1, "{last}");
    let qd = &m[3]["qd"];
    let elites = qd["elites"].as_u64().unwrap();
    assert!((1..=16).contains(&elites), "{qd}");
    assert_eq!(qd["coverage"].as_f64().unwrap(), elites as f64 / 64.0);
    // The agents do not learn themselves: the offspring change.
    assert_eq!(m[3]["losses"], serde_json::json!([{}, {}, {}, {}]));
    // The evaluations' env steps are counted: 1 episode of the torque
    // testbed's 50 steps per offspring per generation (each line: its own
    // generation's archive point included).
    assert_eq!(a.eval_env_steps, 4 * 4 * 50);
    for (k, line) in m.iter().enumerate() {
        assert_eq!(line["eval_env_steps"], (k + 1) * 4 * 50, "{line}");
    }
    let train_steps = 4 * 4 * 2 * 10;
    let rate = (train_steps + a.eval_env_steps) as f64 / a.seconds;
    assert!(
        (a.env_steps_per_s - rate).abs() < 1e-6 * rate,
        "{}",
        a.env_steps_per_s
    );
    let ck = |s: u64| std::fs::read(a.run_dir.join(format!("ckpt/a3_s{s}.safetensors"))).unwrap();
    assert_ne!(ck(20), ck(40));
    // `qsd score --format json` reports the last line's QD metrics per run.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_qsd"))
        .arg("score")
        .arg(&a.run_dir)
        .args(["--format", "json"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["tables"][0]["tasks"][0]["runs"][0]["qd"], *qd, "{v}");
}

#[test]
fn qd_pg_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let src = qd_pg(d.path(), "qd: { cvt: 8 }\n");
    resumes_exactly(d.path(), &src, [1, 2], "qd-pg");
}

/// The Hopper and Walker2d QD-PG examples check, and train a few short
/// generations with smaller nets and steps.
#[cfg(feature = "mujoco")]
#[test]
fn the_mujoco_qd_pg_examples_check_and_train() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    for task in ["hopper", "walker2d"] {
        let d = tempfile::tempdir().unwrap();
        let src = std::fs::read_to_string(root.join(format!("{task}_qd_pg.yaml")))
            .unwrap()
            .replace("bd: ../", &format!("bd: {}/../", root.display()));
        assert_eq!(
            check(d.path(), &src.replace("cvt: 256", "cvt: 32")),
            "",
            "{task}"
        );
        let src = src
            .replace("population: 8", "population: 4")
            .replace("hidden: [256, 256]", "hidden: [16]")
            .replace("batch_size: 256", "batch_size: 32")
            .replace("cvt: 256", "cvt: 32")
            .replace("critic_steps: 300", "critic_steps: 4")
            .replace("pg_steps: 100", "pg_steps: 2")
            .replace("round_steps: 1000", "round_steps: 40")
            .replace("every: 1000", "every: 40")
            .replace("total_steps: 50000", "total_steps: 120")
            + &format!("out_dir: {}\n", d.path().join("runs").display());
        let a = run(d.path(), task, &src, &Options::default()).unwrap();
        assert!(
            a.finished && a.archive_records == 12,
            "{task}: {}",
            a.archive_records
        );
        let m = lines(&a.run_dir.join("metrics.jsonl"));
        assert_eq!(m[2]["qd_pg"]["replay"], 4 * 40 * 3, "{task}");
        assert!(m[2]["qd"]["elites"].as_u64().unwrap() >= 1, "{task}");
    }
}

#[test]
fn bad_qd_pg_settings_are_located_errors() {
    let d = tempfile::tempdir().unwrap();
    let base = qd_pg(d.path(), "");
    assert_eq!(check(d.path(), &base), "", "the base config checks");
    // (the config, the error's place, what it says)
    let cases = [
        (
            base.replace("critic_steps: 4", "critic_steps: 0"),
            "c.yaml:13:",
            "expected an integer >= 1",
        ),
        (
            base.replace("pg_steps: 3", "pg_steps: 3, policy_learning_rate: -1"),
            "c.yaml:13:40:",
            "expected a finite number > 0, got -1",
        ),
        (
            base.replace("population: 4", "population: 1"),
            "c.yaml:6:",
            "needs a population of at least 2",
        ),
        (
            base.replace("every: 20", "every: 40"),
            "c.yaml:12:",
            "`archive.every` to at most 20",
        ),
        (
            // 80 steps over 2 points: every 40, past the round's 20.
            base.replace("every: 20", "points: 2"),
            "c.yaml:12:",
            "leave `archive.points` out and set `archive.every` to at most 20",
        ),
        (
            runs::td3_config(d.path(), "pbt", "qd_pg: { pg_steps: 1 }\n"),
            "c.yaml:13:",
            "`qd_pg:` configures `method: qd-pg`",
        ),
        (
            runs::ppo_config(d.path(), "qd-pg", runs::TUNNEL_SPEC, "")
                .replace("every: 256", "every: 64"),
            "c.yaml:",
            "needs `backbone: td3`",
        ),
    ];
    let wrong: Vec<String> = cases
        .iter()
        .map(|(src, at, what)| (at, what, check(d.path(), src)))
        .filter(|(at, what, e)| !(e.contains(*at) && e.contains(*what)))
        .map(|(_, what, e)| format!("{what}: {e}"))
        .collect();
    assert!(wrong.is_empty(), "{wrong:#?}");
}
