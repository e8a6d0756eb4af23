//! End-to-end DvD runs (`method: dvd`) on both backbones: PPO on
//! `testbed/tunnel`, TD3 on `testbed/torque`; determinism, resume with the
//! probe batch, the spread of the agents' policies on probe states against
//! `independent`, and located config errors.

use qsd::env::{Action, EnvOptions};
#[path = "common/runs.rs"]
mod runs;

use qsd::train::{self, Options};
use runs::{archive, resuming, run, td3_config};
use std::path::Path;

fn ppo_config(dir: &Path, method: &str, extra: &str) -> String {
    runs::ppo_config(dir, method, runs::TUNNEL_SPEC, extra)
}

/// `metrics.jsonl`'s `dvd.log_det` per update (None before the first
/// probe batch).
fn log_dets(s: &train::Summary) -> Vec<Option<f64>> {
    std::fs::read_to_string(s.run_dir.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            v["dvd"]["log_det"].as_f64()
        })
        .collect()
}

#[test]
fn dvd_runs_on_both_backbones_and_the_same_seed_gives_the_same_archive() {
    type Make = fn(&Path, &str, &str) -> String;
    for (backbone, make, records) in [
        ("ppo", ppo_config as Make, 9usize),
        ("td3", td3_config as Make, 6),
    ] {
        let d = tempfile::tempdir().unwrap();
        let src = make(d.path(), "dvd", "");
        let a = run(d.path(), "a", &src, &Options::default()).unwrap();
        let b = run(d.path(), "b", &src, &Options::default()).unwrap();
        assert!(a.finished && b.finished, "{backbone}");
        assert_eq!(archive(&a), archive(&b), "{backbone}");
        let ar = qsd::score::read(&a.run_dir.join("archive.jsonl")).unwrap();
        assert_eq!(ar.records.len(), records, "{backbone}");
        // No probes before the first round; a finite log det K every round
        // after it.
        let ld = log_dets(&a);
        assert_eq!(ld[0], None, "{backbone}");
        assert!(
            ld[1..].iter().all(|x| x.is_some_and(f64::is_finite)),
            "{backbone}: {ld:?}"
        );
        // DvD trains with no QSD diversity term: λ = 0 throughout.
        let metrics = std::fs::read_to_string(a.run_dir.join("metrics.jsonl")).unwrap();
        for l in metrics.lines() {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let lam: Vec<f64> = serde_json::from_value(v["lambda"].clone()).unwrap();
            assert!(lam.iter().all(|&x| x == 0.0), "{backbone}: {lam:?}");
        }
    }
}

/// A different factor changes the run (the push reaches the policies), and
/// factor 0 is `independent` with the same seed, archive for archive.
#[test]
fn the_dvd_factor_moves_the_policies_and_zero_is_independent() {
    let d = tempfile::tempdir().unwrap();
    let zero = run(
        d.path(),
        "z",
        &ppo_config(d.path(), "dvd", "dvd: { factor: 0.0 }\n"),
        &Options::default(),
    )
    .unwrap();
    let ind = run(
        d.path(),
        "i",
        &ppo_config(d.path(), "independent", ""),
        &Options::default(),
    )
    .unwrap();
    let on = run(
        d.path(),
        "o",
        &ppo_config(d.path(), "dvd", "dvd: { factor: 1.0 }\n"),
        &Options::default(),
    )
    .unwrap();
    assert_eq!(archive(&zero), archive(&ind));
    assert_ne!(archive(&on), archive(&ind));
}

/// Interrupted after the archive point at 256 steps, a DvD run resumes
/// with its probe batch (the first round after the resume pushes, as the
/// uninterrupted run's does) and finishes with a valid archive.
#[test]
fn a_dvd_run_resumes_with_its_probe_batch() {
    let d = tempfile::tempdir().unwrap();
    let src = ppo_config(d.path(), "dvd", "");
    let stop = Options {
        stop_after: Some(3),
        ..Options::default()
    };
    let first = run(d.path(), "r", &src, &stop).unwrap();
    assert!(!first.finished);
    let state: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(first.run_dir.join("state").join("state.json")).unwrap(),
    )
    .unwrap();
    let tensors = first
        .run_dir
        .join("state")
        .join(state["tensors"].as_str().unwrap());
    let bytes = std::fs::read(&tensors).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let probes = st.tensor("dvd.probes").unwrap();
    // 512 probe states (PPO's default) of the tunnel's observation.
    assert_eq!(probes.shape()[0], 512);
    let resumed = run(d.path(), "r", &src, &resuming(&first.run_dir)).unwrap();
    assert!(resumed.finished);
    assert_eq!(resumed.updates, 4);
    let ld = log_dets(&resumed);
    assert_eq!(ld.len(), 6);
    assert!(ld[1..].iter().all(Option::is_some), "{ld:?}");
    let ar = qsd::score::read(&resumed.run_dir.join("archive.jsonl")).unwrap();
    let steps: Vec<u64> = ar.records.iter().map(|r| r.step).collect();
    assert_eq!(steps, [256, 256, 256, 512, 512, 512, 768, 768, 768]);
}

/// Tunnel states from seeded random play: the probe states of the spread
/// measurement, the same for every run measured.
fn tunnel_states(n: usize) -> Vec<f32> {
    let mut env = qsd::env::make("testbed/tunnel", &EnvOptions::default()).unwrap();
    let actions = match env.action_space() {
        qsd::env::Space::Discrete { names } => names.len(),
        _ => unreachable!("the tunnel is discrete"),
    };
    let mut out = Vec::new();
    let mut obs = env.reset(Some(11)).unwrap();
    let mut k = 0u64;
    while out.len() < n * obs.len() {
        out.extend(obs.iter().map(|&x| x as f32));
        k += 1;
        let a = (qsd::seeded::splitmix(k) % actions as u64) as usize;
        let s = env.step(&Action::Discrete(a)).unwrap();
        obs = if s.terminated || s.truncated {
            env.reset(None).unwrap()
        } else {
            s.obs
        };
    }
    out
}

/// Mean pairwise distance between the final agents' action
/// distributions on the same probe states.
fn spread(s: &train::Summary, probes: &[f32], n: usize) -> f64 {
    let ar = qsd::score::read(&s.run_dir.join("archive.jsonl")).unwrap();
    let last = ar.records.iter().map(|r| r.step).max().unwrap();
    let embeddings: Vec<Vec<f64>> = ar
        .records
        .iter()
        .filter(|r| r.step == last)
        .map(|r| {
            let p =
                qsd::train::policy::Policy::load(&s.run_dir.join(r.checkpoint.as_ref().unwrap()))
                    .unwrap();
            let e = p.agent.embed(probes, n).unwrap();
            e.into_iter().map(f64::from).collect()
        })
        .collect();
    qsd::diversity::kernel::mean_pairwise_distance(&embeddings)
}

/// DvD spreads the agents' action distributions apart on the tunnel where
/// `independent` (same seed, same budget) does not: fixed seeds, 3 agents,
/// 1536 steps each.
#[test]
fn dvd_spreads_the_action_distributions_where_independent_does_not() {
    let d = tempfile::tempdir().unwrap();
    let cfg = |method: &str, extra: &str| {
        ppo_config(d.path(), method, extra).replace("total_steps: 768", "total_steps: 1536")
    };
    let dvd_src = cfg("dvd", "dvd: { factor: 0.5 }\n");
    let dvd = run(d.path(), "dvd", &dvd_src, &Options::default()).unwrap();
    let ind = run(
        d.path(),
        "ind",
        &cfg("independent", ""),
        &Options::default(),
    )
    .unwrap();
    let n = 300;
    let probes = tunnel_states(n);
    let (sd, si) = (spread(&dvd, &probes, n), spread(&ind, &probes, n));
    eprintln!("mean pairwise distance on {n} probe states: dvd {sd:.4}, independent {si:.4}");
    assert!(sd > 1.5 * si, "dvd {sd} vs independent {si}");
}

#[test]
fn dvd_config_errors_are_located() {
    let d = tempfile::tempdir().unwrap();
    let check = |src: String, key: &str, says: &str| {
        let path = d.path().join("bad.yaml");
        std::fs::write(&path, &src).unwrap();
        let e = train::load(&path).unwrap_err().to_string();
        assert!(e.contains("bad.yaml:"), "{e}");
        assert!(e.contains(says), "{key}: {e}");
        let line = src.lines().position(|l| l.contains(key)).unwrap() + 1;
        assert!(
            e.contains(&format!("bad.yaml:{line}:")),
            "{key} on line {line}: {e}"
        );
    };
    check(
        ppo_config(d.path(), "dvd", "").replace("population: 3", "population: 1"),
        "population",
        "at least 2",
    );
    check(
        ppo_config(d.path(), "dvd", "dvd:\n  probe_states: 0\n"),
        "probe_states",
        "Table 9: 256",
    );
    check(
        ppo_config(d.path(), "dvd", "dvd:\n  probe_states: 100000000\n"),
        "probe_states",
        "more than the 65536",
    );
    check(
        ppo_config(d.path(), "dvd", "dvd:\n  factor: -0.5\n"),
        "factor",
        ">= 0",
    );
    check(
        ppo_config(d.path(), "dvd", "dvd:\n  length_scale: 0\n"),
        "length_scale",
        "median heuristic",
    );
    check(
        td3_config(d.path(), "pbt", "dvd:\n  factor: 0.5\n"),
        "dvd:",
        "set `method: dvd`",
    );
}
