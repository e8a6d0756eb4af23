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
    .replace("learning_starts: 200", "learning_starts: 100")
    .replace("every: 200", "every: 20")
}

fn lines(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn edo_cs_is_deterministic_and_reports_the_qd_metrics() {
    let d = tempfile::tempdir().unwrap();
    let src = edo_cs(d.path(), "qd: { grid: [4, 4, 4] }\n");
    let a = run(d.path(), "a", &src, &Options::default()).unwrap();
    let b = run(d.path(), "b", &src, &Options::default()).unwrap();
    assert!(
        a.finished && a.archive_records == 60,
        "{}",
        a.archive_records
    );
    assert_eq!(
        runs::archive(&a),
        runs::archive(&b),
        "same seed, same archive"
    );
    let m = lines(&a.run_dir.join("metrics.jsonl"));
    assert_eq!(m.len(), 10);
    let last = &m[9];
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

#[test]
fn edo_cs_resumes_exactly() {
    let d = tempfile::tempdir().unwrap();
    let src = edo_cs(d.path(), "qd: { cvt: 8 }\n");
    let a = run(d.path(), "a", &src, &Options::default()).unwrap();
    let mut opts = Options::default();
    for k in [3, 4] {
        let s = run(
            d.path(),
            "b",
            &src,
            &Options {
                stop_after: Some(k),
                ..opts.clone()
            },
        )
        .unwrap();
        assert!(!s.finished);
        opts = resuming(&s.run_dir);
    }
    let b = run(d.path(), "b", &src, &opts).unwrap();
    assert!(b.finished && b.updates < a.updates);
    reference::compare_runs(&a.run_dir, &b.run_dir, "edo-cs");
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
