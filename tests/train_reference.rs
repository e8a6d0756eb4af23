//! Reference runs: the default run (`examples/testbed.yaml`), a short
//! `method: pbt` run and a short continuous run with guidance (made before
//! the backbone seam, issue 11, was cut into `train/`), and a short PPO
//! `method: dvd` run and a short TD3 `qsd-pbt` run with guidance (made
//! before the population methods became types, issue 20), rerun and
//! compared with their archives; `tests/mpi.rs` compares a run on 2 MPI
//! ranks with its reference the same way. The archive must be byte-identical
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

#[path = "common/reference.rs"]
mod reference;

use qsd::train::{self, Options};
use reference::compare_run;
use std::path::Path;

/// Trains `config` into a temporary directory and compares its archive and
/// metrics with `tests/data/ref_{name}/`.
fn check_against_reference(config: &str, name: &str) {
    let out = tempfile::tempdir().unwrap();
    let mut loaded = train::load(Path::new(config)).unwrap();
    loaded.config.out_dir = out.path().to_path_buf();
    loaded.config.name = Some(name.to_string());
    let summary = train::train(&loaded, &Options::default()).unwrap();
    assert!(summary.finished, "{config}");
    compare_run(&summary.run_dir, config, name);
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

#[test]
fn a_dvd_run_matches_its_reference() {
    check_against_reference("tests/data/ref_dvd.yaml", "dvd");
}

#[test]
fn a_td3_qsd_pbt_run_matches_its_reference() {
    check_against_reference("tests/data/ref_td3.yaml", "td3");
}
