//! Comparing a training run with its reference (`tests/data/ref_NAME/`,
//! made by `scripts/make-reference-runs.sh`): shared by
//! `tests/train_reference.rs` and `tests/mpi.rs`; and comparing two runs
//! (`tests/train_resume.rs`).
// Each test crate uses a part of these.
#![allow(dead_code)]

use std::path::Path;

/// Metrics fields that are measurements of the machine, not results: the
/// wall-clock fields, and across MPI ranks the exchanges' bytes and
/// seconds (`comm`).
const TIMING_FIELDS: [&str; 3] = ["seconds", "env_steps_per_s", "comm"];

/// Per-agent loss entries that are diagnostics of the push (V_B's R² per
/// BD entry, the diversity share; docs/training.md, "Diagnostics"), added to
/// the losses after some references were made. A reference that has them
/// pins them; one made before them does not ask for them. Each is read
/// from numbers the update computes anyway and changes nothing it does.
fn is_diagnostic(loss: &str) -> bool {
    loss == "div_share" || loss.starts_with("bd_r2[")
}

/// `got`'s per-agent losses without the diagnostics `want`'s lack.
fn without_new_diagnostics(got: &mut serde_json::Value, want: &serde_json::Value) {
    let (Some(g), Some(w)) = (got.get_mut("losses"), want.get("losses")) else {
        return;
    };
    let (Some(g), Some(w)) = (g.as_array_mut(), w.as_array()) else {
        return;
    };
    for (ga, wa) in g.iter_mut().zip(w) {
        if let (Some(go), Some(wo)) = (ga.as_object_mut(), wa.as_object()) {
            go.retain(|k, _| !is_diagnostic(k) || wo.contains_key(k));
        }
    }
}

/// The metrics lines without their timing fields, one JSON value per line.
fn results_of(metrics: &str) -> Vec<serde_json::Value> {
    metrics
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).expect("a JSON metrics line");
            if let Some(o) = v.as_object_mut() {
                for f in TIMING_FIELDS {
                    o.remove(f);
                }
            }
            v
        })
        .collect()
}

/// Compares the run in `run_dir` (of `config`) with `tests/data/ref_{name}/`:
/// the archive byte for byte, the metrics line by line without their
/// timing fields.
pub fn compare_run(run_dir: &Path, config: &str, name: &str) {
    let reference = Path::new("tests/data").join(format!("ref_{name}"));
    let read =
        |p: &Path| std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let archive = read(&run_dir.join("archive.jsonl"));
    let expected = read(&reference.join("archive.jsonl"));
    assert!(
        archive == expected,
        "{config}: archive.jsonl differs from {}\n--- got\n{archive}\n--- expected\n{expected}",
        reference.display()
    );
    let mut got = results_of(&read(&run_dir.join("metrics.jsonl")));
    let want = results_of(&read(&reference.join("metrics.jsonl")));
    assert_eq!(got.len(), want.len(), "{config}: metrics lines");
    for (k, (g, w)) in got.iter_mut().zip(&want).enumerate() {
        without_new_diagnostics(g, w);
        assert_eq!(g, w, "{config}: metrics line {}", k + 1);
    }
}

/// Compares two runs of one config (an uninterrupted one and one that was
/// stopped and resumed): `archive.jsonl` byte for byte, `metrics.jsonl`
/// line by line without its timing fields, and every checkpoint (the same
/// files, byte for byte).
pub fn compare_runs(a: &Path, b: &Path, what: &str) {
    let read = |p: &Path| std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let text = |p: &Path| String::from_utf8(read(p)).unwrap();
    let (aa, ab) = (
        text(&a.join("archive.jsonl")),
        text(&b.join("archive.jsonl")),
    );
    assert!(
        aa == ab,
        "{what}: archive.jsonl differs\n--- uninterrupted\n{aa}\n--- resumed\n{ab}"
    );
    let (ma, mb) = (
        results_of(&text(&a.join("metrics.jsonl"))),
        results_of(&text(&b.join("metrics.jsonl"))),
    );
    assert_eq!(ma.len(), mb.len(), "{what}: metrics lines");
    for (k, (x, y)) in ma.iter().zip(&mb).enumerate() {
        assert_eq!(x, y, "{what}: metrics line {}", k + 1);
    }
    let list = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d.join("ckpt"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let (ca, cb) = (list(a), list(b));
    assert_eq!(ca, cb, "{what}: checkpoints");
    assert!(!ca.is_empty(), "{what}: no checkpoint");
    for c in &ca {
        let (x, y) = (read(&a.join("ckpt").join(c)), read(&b.join("ckpt").join(c)));
        assert!(x == y, "{what}: checkpoint {c} differs");
    }
}
