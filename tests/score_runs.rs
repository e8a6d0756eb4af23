//! `qsd score RUN_DIR...`: the paper's tables from run directories, checked
//! on hand-built runs whose numbers the test computes itself: the grouping by
//! method, mean ± std over seeds, "#step", the per-BD decomposition, the
//! error bands, and the bad-input messages.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .arg("score")
        .args(args)
        .output()
        .expect("run qsd")
}

fn json_of(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON output")
}

const SPEC: &str = "env testbed/tunnel\nbd x = mean(obs[0])\nbd y = mean(obs[1])\n";

/// One hand-built run: two agents, each with one candidate at quality 1
/// (interval [0, 2) of [0, 10] split in 5) and one at quality 7 (interval
/// [6, 8), counted above 60 %); `low` and `high` are the two agents' BDs
/// there. `metrics`: the population's R per update (None: no metrics.jsonl).
struct HandRun {
    name: &'static str,
    method: &'static str,
    seed: u64,
    low: [[f64; 2]; 2],
    high: [[f64; 2]; 2],
    metrics: Option<Vec<(u64, [f64; 2])>>,
}

fn write_run(root: &Path, r: &HandRun, env: &str, spec: &str) -> PathBuf {
    let dir = root.join(r.name);
    std::fs::create_dir_all(&dir).expect("mkdir");
    let config = format!(
        "env:\n  id: {env}\nbd: spec.bd\ndiversity:\n  measure: mean_pairwise\nmethod: {}\nseed: {}\ntotal_steps: 1000\n",
        r.method, r.seed
    );
    std::fs::write(dir.join("config.yaml"), config).expect("config");
    std::fs::write(dir.join("spec.bd"), spec).expect("spec");
    let mut a = String::from("{\"bd_names\": [\"x\", \"y\"]}\n");
    for (j, (lo, hi)) in r.low.iter().zip(&r.high).enumerate() {
        a += &format!(
            "{{\"agent\": {j}, \"step\": 100, \"quality\": 1.0, \"bd\": [{}, {}]}}\n",
            lo[0], lo[1]
        );
        a += &format!(
            "{{\"agent\": {j}, \"step\": 200, \"quality\": 7.0, \"bd\": [{}, {}]}}\n",
            hi[0], hi[1]
        );
    }
    std::fs::write(dir.join("archive.jsonl"), a).expect("archive");
    if let Some(m) = &r.metrics {
        let lines: String = m
            .iter()
            .map(|(s, rr)| {
                format!(
                    "{{\"step\": {s}, \"R\": [{}, {}], \"div\": null}}\n",
                    rr[0], rr[1]
                )
            })
            .collect();
        std::fs::write(dir.join("metrics.jsonl"), lines).expect("metrics");
    }
    dir
}

fn runs() -> Vec<HandRun> {
    let m = |v: &[(u64, [f64; 2])]| Some(v.to_vec());
    vec![
        HandRun {
            name: "q0",
            method: "qsd-pbt",
            seed: 0,
            low: [[0.1, 0.2], [0.4, 0.6]],
            high: [[0.0, 0.0], [0.3, 0.4]],
            // Mean 9.0 at step 300 (the first at 0.9 R_max = 9), not 400.
            metrics: m(&[(100, [1.0, 2.0]), (300, [8.0, 10.0]), (400, [9.5, 9.5])]),
        },
        HandRun {
            name: "q1",
            method: "qsd-pbt",
            seed: 1,
            low: [[0.2, 0.2], [0.2, 0.9]],
            high: [[0.5, 0.1], [0.1, 0.4]],
            metrics: m(&[(100, [3.0, 2.0]), (500, [9.0, 9.2])]),
        },
        HandRun {
            name: "q2",
            method: "qsd-pbt",
            seed: 2,
            low: [[0.0, 1.0], [1.0, 0.0]],
            high: [[0.25, 0.25], [0.75, 0.5]],
            // Never reaches 9.
            metrics: m(&[(100, [3.0, 2.0]), (500, [8.0, 8.9])]),
        },
        HandRun {
            name: "p0",
            method: "pbt",
            seed: 0,
            low: [[0.3, 0.3], [0.3, 0.5]],
            high: [[0.6, 0.6], [0.6, 0.7]],
            metrics: m(&[(200, [9.0, 9.0])]),
        },
        HandRun {
            name: "p1",
            method: "pbt",
            seed: 1,
            low: [[0.0, 0.0], [0.0, 0.1]],
            high: [[0.9, 0.1], [0.8, 0.3]],
            metrics: None,
        },
    ]
}

/// Eq. 26 for N = 2 on the chosen BD columns: the distance of the two agents.
fn div(p: &[[f64; 2]; 2], cols: &[usize]) -> f64 {
    cols.iter()
        .map(|&k| (p[0][k] - p[1][k]).powi(2))
        .sum::<f64>()
        .sqrt()
}

/// Mean and sample std (n − 1).
fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

fn setup() -> (tempfile::TempDir, Vec<String>) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let dirs = runs()
        .iter()
        .map(|r| {
            write_run(tmp.path(), r, "testbed/tunnel", SPEC)
                .display()
                .to_string()
        })
        .collect();
    (tmp, dirs)
}

fn score_json(dirs: &[String], extra: &[&str]) -> serde_json::Value {
    let mut args: Vec<&str> = dirs.iter().map(String::as_str).collect();
    args.extend(["--rmax", "10", "--intervals", "5", "--format", "json"]);
    args.extend(extra);
    json_of(&qsd(&args))
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

fn check_methods(v: &serde_json::Value, cols: &[usize]) {
    let task = &v["tables"][0]["tasks"][0];
    assert_eq!(task["env"], "testbed/tunnel");
    assert!(close(task["rmax"].as_f64().unwrap(), 10.0));
    let all = runs();
    let methods = task["methods"].as_array().expect("methods");
    assert_eq!(methods.len(), 2, "{methods:?}");
    for (row, name) in methods.iter().zip(["qsd-pbt", "pbt"]) {
        assert_eq!(row["method"], name);
        let mine: Vec<&HandRun> = all.iter().filter(|r| r.method == name).collect();
        assert_eq!(row["runs"], mine.len());
        let total: Vec<f64> = mine
            .iter()
            .map(|r| div(&r.low, cols) + div(&r.high, cols))
            .collect();
        let above: Vec<f64> = mine.iter().map(|r| div(&r.high, cols)).collect();
        let (m, s) = mean_std(&total);
        assert!(
            close(row["qsd_score"]["mean"].as_f64().unwrap(), m),
            "{row}"
        );
        assert!(close(row["qsd_score"]["std"].as_f64().unwrap(), s), "{row}");
        let (m, s) = mean_std(&above);
        assert!(close(
            row["qsd_score_above_60"]["mean"].as_f64().unwrap(),
            m
        ));
        assert!(close(row["qsd_score_above_60"]["std"].as_f64().unwrap(), s));
        // The band of interval 3 ([6, 8)): mean ± std of its Div over seeds.
        let band = &row["intervals"][3]["div"];
        let (m, s) = mean_std(&above);
        assert!(close(band["mean"].as_f64().unwrap(), m));
        assert!(close(band["std"].as_f64().unwrap(), s));
    }
    // #step: qsd-pbt reached at 300 and 500 (seed 2 never); pbt at 200, its
    // second run has no metrics.jsonl.
    let q = &methods[0]["steps"];
    assert_eq!(q["runs_with_metrics"], 3);
    let (m, s) = mean_std(&[300.0, 500.0]);
    assert!(close(q["reached"]["mean"].as_f64().unwrap(), m));
    assert!(close(q["reached"]["std"].as_f64().unwrap(), s));
    assert_eq!(q["reached"]["n"], 2);
    let p = &methods[1]["steps"];
    assert_eq!(p["runs_with_metrics"], 1);
    assert!(close(p["reached"]["mean"].as_f64().unwrap(), 200.0));
    let per_run = task["runs"].as_array().expect("runs");
    assert_eq!(per_run[2]["steps_to_threshold"], serde_json::Value::Null);
    assert!(per_run[4]["steps_error"]
        .as_str()
        .is_some_and(|e| e.contains("metrics.jsonl")));
}

#[test]
fn runs_aggregate_by_method_with_step_and_bands() {
    let (_tmp, dirs) = setup();
    check_methods(&score_json(&dirs, &[]), &[0, 1]);
}

#[test]
fn per_bd_scores_each_bd_alone_and_a_named_subset() {
    let (_tmp, dirs) = setup();
    let v = score_json(&dirs, &["--per-bd"]);
    assert_eq!(v["tables"].as_array().map(Vec::len), Some(2));
    for (k, name) in ["x", "y"].iter().enumerate() {
        let t = &v["tables"][k];
        assert_eq!(t["bds"][0], *name);
        check_methods(&serde_json::json!({ "tables": [t] }), &[k]);
    }
    let v = score_json(&dirs, &["--bd", "y"]);
    check_methods(&v, &[1]);
    let out = qsd(&[&dirs[0], "--bd", "z", "--rmax", "10"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no BD named `z`"));
    // Spaces around names are trimmed; the same table as `--bd y`.
    assert_eq!(score_json(&dirs, &["--bd", " y "]), v);
}

#[test]
fn an_empty_bd_name_is_a_usage_error_as_for_archives() {
    let (_tmp, dirs) = setup();
    for (list, at) in [("y,", 2), (",y", 1), ("x,,y", 2)] {
        let out = qsd(&[&dirs[0], "--bd", list, "--rmax", "10"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{list}: {err}");
        let says = format!("error: empty BD name in --bd at position {at} (`--bd {list}`)");
        assert!(err.contains(&says), "{list}: {err}");
    }
    let out = qsd(&[&dirs[0], "--bd", "y,y", "--rmax", "10"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("BD `y` is named twice in --bd"), "{err}");
}

#[test]
fn the_table_has_a_row_per_method_and_step_in_thousands() {
    let (_tmp, dirs) = setup();
    let mut args: Vec<&str> = dirs.iter().map(String::as_str).collect();
    args.extend(["--rmax", "10", "--intervals", "5"]);
    let out = qsd(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| ")).collect();
    assert_eq!(rows.len(), 3, "{text}");
    assert!(rows[0].contains("score > 0 %") && rows[0].contains("#step (k)"));
    assert!(rows[1].starts_with("| qsd-pbt | 3 |"), "{}", rows[1]);
    assert!(rows[1].contains("0.4 ± 0.1 (2/3 reached)"), "{}", rows[1]);
    assert!(rows[2].starts_with("| pbt | 2 |"), "{}", rows[2]);
    // The run without metrics.jsonl: a message, the rest still scored.
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("p1") && err.contains("metrics.jsonl"), "{err}");
}

#[test]
fn runs_of_different_envs_or_specs_are_an_error_naming_both() {
    let (tmp, dirs) = setup();
    let other = HandRun {
        name: "other",
        method: "pbt",
        seed: 0,
        low: [[0.0, 0.0], [0.0, 0.0]],
        high: [[0.0, 0.0], [0.0, 0.0]],
        metrics: None,
    };
    let spec2 = "env testbed/tunnel\nbd x = mean(obs[0])\nbd y = last(obs[1])\n";
    for (env, spec) in [("testbed/torque", SPEC), ("testbed/tunnel", spec2)] {
        let _ = std::fs::remove_dir_all(tmp.path().join("other"));
        let d = write_run(tmp.path(), &other, env, spec)
            .display()
            .to_string();
        let mut args: Vec<&str> = dirs.iter().map(String::as_str).collect();
        args.extend([d.as_str(), "--rmax", "10"]);
        let out = qsd(&args);
        assert_eq!(out.status.code(), Some(1));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&dirs[0]) && err.contains(&d) && err.contains("--tasks"),
            "{err}"
        );
        // With --tasks: one column group per task.
        args.push("--tasks");
        args.push("--format");
        args.push("json");
        let v = json_of(&qsd(&args));
        assert_eq!(v["tables"][0]["tasks"].as_array().map(Vec::len), Some(2));
    }
}

#[test]
fn the_plot_has_one_band_per_method_named_by_method() {
    let (tmp, dirs) = setup();
    let plot = tmp.path().join("div.svg");
    let mut args: Vec<&str> = dirs.iter().map(String::as_str).collect();
    let p = plot.display().to_string();
    args.extend(["--rmax", "10", "--intervals", "5", "--plot", &p]);
    assert!(qsd(&args).status.success());
    let svg = std::fs::read_to_string(&plot).expect("svg");
    assert!(svg.contains("qsd-pbt (3 runs)") && svg.contains("pbt (2 runs)"));
    assert!(svg.matches("<polygon").count() >= 2, "no bands: {svg}");
}

#[test]
fn archives_are_named_by_their_run_directory_in_the_legend() {
    let (tmp, dirs) = setup();
    let plot = tmp.path().join("a.svg");
    let p = plot.display().to_string();
    let a0 = format!("{}/archive.jsonl", dirs[0]);
    let a3 = format!("{}/archive.jsonl", dirs[3]);
    let cfg = format!("{}/config.yaml", dirs[0]);
    let out = qsd(&[&a0, &a3, "--diversity", &cfg, "--plot", &p]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&plot).expect("svg");
    let label = |n: &str| svg.contains(&format!("\n{n}\n</text>"));
    assert!(label("q0") && label("p0"), "{svg}");
    assert!(!label("archive"));
}

#[test]
fn group_by_name_splits_variants_of_one_method() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let mut dirs = Vec::new();
    for (name, seed) in [("qsd-pbt-s0", 0), ("qsd-pbt-s1", 1), ("qsd-pbt-lam-s0", 0)] {
        let mut r = runs().remove(0);
        r.name = name;
        r.seed = seed;
        dirs.push(
            write_run(tmp.path(), &r, "testbed/tunnel", SPEC)
                .display()
                .to_string(),
        );
    }
    let rows = |extra: &[&str]| {
        let v = score_json(&dirs, extra);
        v["tables"][0]["tasks"][0]["methods"]
            .as_array()
            .expect("methods")
            .iter()
            .map(|m| {
                (
                    m["method"].as_str().unwrap().to_string(),
                    m["runs"].as_u64().unwrap(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(rows(&[]), [("qsd-pbt".to_string(), 3)]);
    assert_eq!(
        rows(&["--group-by", "name"]),
        [("qsd-pbt".to_string(), 2), ("qsd-pbt-lam".to_string(), 1)]
    );
}

#[test]
fn per_bd_plots_of_archives_and_runs_get_one_file_per_bd() {
    let (tmp, dirs) = setup();
    let p = tmp.path().join("d.svg").display().to_string();
    let mut args: Vec<&str> = dirs.iter().map(String::as_str).collect();
    args.extend(["--rmax", "10", "--per-bd", "--plot", &p]);
    assert!(qsd(&args).status.success());
    let a0 = format!("{}/archive.jsonl", dirs[0]);
    let cfg = format!("{}/config.yaml", dirs[0]);
    let q = tmp.path().join("a.svg").display().to_string();
    let out = qsd(&[&a0, "--diversity", &cfg, "--per-bd", "--plot", &q]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for f in ["d-x.svg", "d-y.svg", "a-x.svg", "a-y.svg"] {
        assert!(tmp.path().join(f).exists(), "{f}");
    }
}
