//! `qsd cross-eval` (appendix B.2, "CE") on a real short run: every archived
//! checkpoint re-evaluated under another spec gives the BDs that
//! `qsd rollout --policy` + `qsd eval` give for the same checkpoint, and the
//! new run directory scores as "METHOD CE".

use qsd::train::{self, Options};
use std::path::Path;
use std::process::{Command, Output};

const SPEC: &str =
    "env testbed/tunnel\nbd direction = count(action has RIGHT) / len\nbd row = mean(y) / 4\n";
/// Another spec on the same env: what the checkpoints are cross-evaluated on.
const OTHER: &str = "env testbed/tunnel\nbd up = count(action has UP) / len\nbd span = (max(x) - min(x)) / 10\nbd time = len / 100\n";

fn train_run(dir: &Path) -> std::path::PathBuf {
    std::fs::write(dir.join("t.bd"), SPEC).unwrap();
    let src = format!(
        "env: {{ id: testbed/tunnel, num_envs: 2 }}
bd: t.bd
diversity: {{ measure: mean_pairwise }}
method: qsd-pbt
population: 2
total_steps: 512
seed: 3
threads: 2
out_dir: {out}
ppo: {{ rollout_steps: 64, minibatch_size: 64, update_epochs: 2, learning_rate: 0.001 }}
network: {{ hidden: [8] }}
lambda: {{ lambda0: 0.5, t0: 1000 }}
archive: {{ every: 256, eval_episodes: 1 }}
",
        out = dir.join("runs").display()
    );
    let path = dir.join("ce.yaml");
    std::fs::write(&path, src).unwrap();
    let loaded = train::load(&path).unwrap();
    train::train(&loaded, &Options::default()).unwrap().run_dir
}

fn qsd(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .output()
        .expect("run qsd");
    assert!(
        o.status.success(),
        "qsd {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

#[test]
fn cross_evaluation_matches_rollout_and_eval() {
    let d = tempfile::tempdir().unwrap();
    let run = train_run(d.path());
    let other = d.path().join("other.bd");
    std::fs::write(&other, OTHER).unwrap();
    let out = d.path().join("ce");
    let (run_s, other_s, out_s) = (
        run.display().to_string(),
        other.display().to_string(),
        out.display().to_string(),
    );
    qsd(&[
        "cross-eval",
        &run_s,
        "--spec",
        &other_s,
        "--out",
        &out_s,
        "--episodes",
        "2",
        "--seed",
        "4",
    ]);
    let ce = qsd::score::read(&out.join("archive.jsonl")).unwrap();
    assert_eq!(ce.bd_names, ["up", "span", "time"]);
    let original = qsd::score::read(&run.join("archive.jsonl")).unwrap();
    assert_eq!(ce.records.len(), original.records.len());
    assert!(ce.records.len() >= 4);
    for (c, o) in ce.records.iter().zip(&original.records) {
        assert_eq!((c.agent, c.step), (o.agent, o.step));
        let ck = run
            .join(o.checkpoint.as_ref().unwrap())
            .display()
            .to_string();
        let npz = d.path().join("x.npz").display().to_string();
        let roll = qsd(&[
            "rollout",
            "testbed/tunnel",
            "--policy",
            &ck,
            "--episodes",
            "2",
            "--seed",
            "4",
            "--out",
            &npz,
        ]);
        let eval = qsd(&["eval", &other_s, &npz, "--format", "json"]);
        let v: serde_json::Value = serde_json::from_slice(&eval.stdout).unwrap();
        let mean: Vec<f64> = v["mean"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(c.bd, mean, "checkpoint {ck}");
        // rollout prints "mean return R.RRR": the quality of the same episodes.
        let text = String::from_utf8_lossy(&roll.stdout);
        let r: f64 = text
            .split("mean return ")
            .nth(1)
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap();
        assert!((c.quality - r).abs() <= 5e-4, "{} vs {text}", c.quality);
    }
    // The new run directory scores, labelled as cross-evaluated, with #step
    // from the training run's metrics.
    let s = qsd(&["score", &out_s, "--format", "json"]);
    let v: serde_json::Value = serde_json::from_slice(&s.stdout).unwrap();
    let row = &v["tables"][0]["tasks"][0]["methods"][0];
    assert_eq!(row["method"], "qsd-pbt CE");
    assert_eq!(row["steps"]["runs_with_metrics"], 1);
    // It refuses to overwrite, and a spec of another env is an error.
    let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["cross-eval", &run_s, "--spec", &other_s, "--out", &out_s])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let cart = d.path().join("cart.bd");
    std::fs::write(&cart, "env cartpole\nbd t = len / 500\n").unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["cross-eval", &run_s, "--spec"])
        .arg(&cart)
        .args(["--out"])
        .arg(d.path().join("ce2"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("cartpole") && err.contains("testbed/tunnel"),
        "{err}"
    );
    assert!(!d.path().join("ce2").exists());
}
