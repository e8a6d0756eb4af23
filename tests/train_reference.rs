//! Reference runs: the default run (`examples/testbed.yaml`), a short
//! `method: pbt` run and a short continuous run with guidance, rerun and
//! compared with archives made by the trainer before the backbone seam
//! (issue 11) was cut into `train/`. The archive must be byte-identical
//! (qualities, BDs and checkpoint names), and so must every metrics line
//! except its wall-clock fields.
//!
//! The pbt and torque runs take about 2 s each in a debug build; the
//! default run's comparison is `#[ignore]`d for its time and run by CI.
//!
//! The references were made by `scripts/make-reference-runs.sh` at the
//! commit that added them. candle's matmuls (the `gemm` crate) pick SIMD
//! kernels by CPU features at run time, so on a CPU with other features
//! (these were made on x86_64 with AVX2 + FMA, no AVX-512) the floats may
//! differ in the last bits: regenerate the references there from that
//! commit, not from the code under test.

use qsd::train::{self, Options};
use std::path::Path;

/// Metrics fields that are wall-clock measurements, not results.
const TIMING_FIELDS: [&str; 2] = ["seconds", "env_steps_per_s"];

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

/// Trains `config` into a temporary directory and compares its archive and
/// metrics with `tests/data/ref_{name}/`.
fn check_against_reference(config: &str, name: &str) {
    let out = tempfile::tempdir().unwrap();
    let mut loaded = train::load(Path::new(config)).unwrap();
    loaded.config.out_dir = out.path().to_path_buf();
    loaded.config.name = Some(name.to_string());
    let summary = train::train(&loaded, &Options::default()).unwrap();
    assert!(summary.finished, "{config}");
    let reference = Path::new("tests/data").join(format!("ref_{name}"));
    let read =
        |p: &Path| std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let archive = read(&summary.run_dir.join("archive.jsonl"));
    let expected = read(&reference.join("archive.jsonl"));
    assert!(
        archive == expected,
        "{config}: archive.jsonl differs from {}\n--- got\n{archive}\n--- expected\n{expected}",
        reference.display()
    );
    let got = results_of(&read(&summary.run_dir.join("metrics.jsonl")));
    let want = results_of(&read(&reference.join("metrics.jsonl")));
    assert_eq!(got.len(), want.len(), "{config}: metrics lines");
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(g, w, "{config}: metrics line {}", k + 1);
    }
}

/// About 80 s in a debug build on a loaded 2-core machine (10 s in
/// release), so `cargo test` skips it; CI runs it (`.ci/run`):
/// `cargo test --test train_reference -- --ignored`.
#[test]
#[ignore = "the default run: ~80 s in a debug build; run with --ignored"]
fn the_default_run_matches_its_reference() {
    check_against_reference("examples/testbed.yaml", "testbed");
}

#[test]
fn a_pbt_run_matches_its_reference() {
    check_against_reference("tests/data/ref_pbt.yaml", "pbt");
}

#[test]
fn a_continuous_guided_run_matches_its_reference() {
    check_against_reference("tests/data/ref_torque.yaml", "torque");
}
