//! The fuzz harness: one proptest target per input kind (the spec front
//! end, the training YAML, the diversity YAML, archives, JSONL and NPZ
//! trajectories), each mutating the seed corpus in `tests/fuzz_corpus/<kind>/`
//! (the repository's fixtures and issue 10's reproducers; see
//! `tests/common/mutate.rs`), and the language server, fed generated editor
//! sessions (`tests/common/lsp_session.rs`).
//!
//! Each target asserts what the README promises for any input: no panic,
//! an answer within a bound, and an error that says where (a line, an
//! offset or an episode) or why no place exists.
//!
//! The normal test run is short (`QSD_FUZZ_CASES`, default 48 cases per
//! target, a few seconds each). A longer local run:
//!
//! ```sh
//! QSD_FUZZ_CASES=20000 cargo test --release --test fuzz
//! ```
//!
//! A failing case prints its `(seed file, rng seed)`; proptest also stores it
//! in `tests/fuzz.proptest-regressions` so the next run replays it first.
//! `scripts/fuzz-campaign` runs the same generator against the `qsd` binary.

#[path = "common/lsp_session.rs"]
mod lsp_session;
#[path = "common/mutate.rs"]
mod mutate;

use mutate::{corpus, corpus_dir, mutate, Kind, Rng};
use proptest::prelude::*;
use qsd::yaml::ConfigError;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A hang detector for a debug build on a loaded machine, not a speed claim.
const BOUND: Duration = Duration::from_secs(10);

fn cases() -> u32 {
    std::env::var("QSD_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48)
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: cases(),
        failure_persistence: Some(Box::new(
            proptest::test_runner::FileFailurePersistence::WithSource("proptest-regressions"),
        )),
        ..ProptestConfig::default()
    }
}

/// The mutated input for `(kind, which seed, rng seed)` and its seed's name.
fn input(kind: Kind, which: usize, seed: u64) -> (String, Vec<u8>) {
    let seeds = corpus(kind);
    let (name, bytes) = &seeds[which % seeds.len()];
    (name.clone(), mutate(kind, bytes, &mut Rng::new(seed)))
}

/// Writes `bytes` as `name` into a fresh directory (kept alive by the guard).
fn file(name: &str, bytes: &[u8]) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join(name);
    std::fs::write(&path, bytes).expect("write input");
    (dir, path)
}

fn timed<T>(what: &str, f: impl FnOnce() -> T) -> T {
    let start = Instant::now();
    let out = f();
    assert!(
        start.elapsed() < BOUND,
        "{what}: took {:?}",
        start.elapsed()
    );
    out
}

/// A config error has a line (or byte offset), unless it is about the whole
/// file: larger than the limit, or a key missing from the top-level mapping.
fn assert_located(e: &ConfigError, what: &str) {
    if let ConfigError::Invalid {
        at: None, problem, ..
    } = e
    {
        let m = problem.to_string();
        let whole_file = m.contains("larger than the limit")
            || m.starts_with("missing field")
            || m.contains("EOF while parsing")
            || m.starts_with("invalid type")
            || m.contains("expected a mapping")
            || m.contains("gives no line for it");
        assert!(whole_file, "{what}: an error without a location: {m}");
    }
}

/// The spec a trajectory seed goes with: `<spec>__<name>.<ext>` → `<spec>.bd`.
fn spec_for(kind: Kind, name: &str) -> qsd::ir::Program {
    let stem = name.split("__").next().expect("prefix");
    let path = corpus_dir(kind).join(format!("{stem}.bd"));
    let bytes = std::fs::read(&path).expect("the seed's spec");
    qsd::lang::check_bytes(&bytes)
        .program
        .unwrap_or_else(|| panic!("{}: invalid", path.display()))
}

fn evaluate(program: qsd::ir::Program, path: &Path) -> Result<(), String> {
    let evaluator = qsd::compile::Evaluator::new(program);
    let schema = evaluator.program().schema.clone();
    let names: Vec<&str> = evaluator
        .streams()
        .iter()
        .map(|&s| schema.streams[s].name.as_str())
        .collect();
    let set = qsd::traj::read(path, &schema, &names).map_err(|e| e.to_string())?;
    let batch = qsd::compile::Batch::from_traj(&set, &schema);
    match evaluator.evaluate(&batch) {
        Ok(rows) => {
            let finite = rows.iter().flatten().all(|v| v.is_finite());
            assert!(finite, "{}: a non-finite BD with exit 0", path.display());
            Ok(())
        }
        Err(e) => Err(e.message),
    }
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn spec_front_end(which in 0usize..1000, seed in any::<u64>()) {
        let (name, bytes) = input(Kind::Spec, which, seed);
        let checked = timed(&name, || qsd::lang::check_bytes(&bytes));
        prop_assert!(checked.program.is_some() || checked.has_errors(), "{name}");
        let out = timed(&name, || {
            qsd::diag::render_all(&checked.diagnostics, "f.bd", &checked.source, qsd::diag::Style::PLAIN)
        });
        // 50 reports of a few KB each, whatever the input's size.
        prop_assert!(out.len() < 400_000, "{name}: {} bytes of diagnostics", out.len());
        for d in &checked.diagnostics {
            prop_assert!(d.span.start <= checked.source.len(), "{name}: span past the end");
        }
    }

    #[test]
    fn training_yaml(which in 0usize..1000, seed in any::<u64>()) {
        let (name, bytes) = input(Kind::Train, which, seed);
        let (_dir, path) = file("c.yaml", &bytes);
        if let Err(e) = timed(&name, || qsd::train::load(&path)) {
            assert_located(&e, &name);
        }
    }

    #[test]
    fn diversity_yaml(which in 0usize..1000, seed in any::<u64>()) {
        let (name, bytes) = input(Kind::Diversity, which, seed);
        let (_dir, path) = file("d.yaml", &bytes);
        match timed(&name, || qsd::diversity::load_file(&path)) {
            Err(e) => assert_located(&e, &name),
            Ok(cfg) => {
                let names: Vec<String> = ["speed", "torque[0]", "torque[1]", "direction", "row"]
                    .iter().map(|s| s.to_string()).collect();
                if let Err(e) = cfg.build(&names) {
                    prop_assert!(matches!(e, ConfigError::Invalid { at: Some(_), .. }), "{name}: {e}");
                }
            }
        }
    }

    #[test]
    fn archives(which in 0usize..1000, seed in any::<u64>()) {
        let (name, bytes) = input(Kind::Archive, which, seed);
        let (_dir, path) = file("a.jsonl", &bytes);
        if let Err(e) = timed(&name, || qsd::score::read(&path)) {
            prop_assert!(!e.to_string().is_empty(), "{name}");
        }
    }

    #[test]
    fn jsonl_trajectories(which in 0usize..1000, seed in any::<u64>()) {
        let (name, bytes) = input(Kind::Jsonl, which, seed);
        let program = spec_for(Kind::Jsonl, &name);
        let (_dir, path) = file("t.jsonl", &bytes);
        if let Err(m) = timed(&name, || evaluate(program, &path)) {
            prop_assert!(!m.is_empty(), "{name}");
        }
    }

    #[test]
    fn npz_trajectories(which in 0usize..1000, seed in any::<u64>()) {
        let (name, bytes) = input(Kind::Npz, which, seed);
        let program = spec_for(Kind::Npz, &name);
        let (_dir, path) = file("t.npz", &bytes);
        if let Err(m) = timed(&name, || evaluate(program, &path)) {
            prop_assert!(!m.is_empty(), "{name}");
        }
    }
}

proptest! {
    // A session checks a document many times: fewer cases than the others.
    #![proptest_config(ProptestConfig { cases: (cases() / 4).max(4), ..config() })]

    /// A generated editor session, served in-process: the server ends with
    /// the status `exit` asks for (or 1 when garbage ate the end of the
    /// input), and no handler panicked (a caught panic answers `InternalError`).
    #[test]
    fn language_server_sessions(which in 0usize..1000, seed in any::<u64>()) {
        let seeds = corpus(Kind::Spec);
        let (name, spec) = &seeds[which % seeds.len()];
        let session = lsp_session::session(spec, &mut Rng::new(seed));
        let mut out = Vec::new();
        let status = timed(name, || qsd::lsp::serve(std::io::Cursor::new(session), &mut out));
        prop_assert!(matches!(status, Ok(0 | 1)), "{name} {seed}: {status:?}");
        let internal = out.windows(15).any(|w| w == b"\"code\":-32603");
        prop_assert!(!internal, "{name} {seed}: an InternalError");
    }
}

/// The seeds themselves: the reproducers give the errors the issue asks for.
#[test]
fn every_seed_is_handled() {
    for kind in Kind::ALL {
        let seeds = corpus(kind);
        assert!(seeds.len() >= 4, "{}: {} seeds", kind.name(), seeds.len());
    }
    for (name, bytes) in corpus(Kind::Spec) {
        let c = qsd::lang::check_bytes(&bytes);
        if name.starts_with("repro-") {
            assert!(c.has_errors(), "{name}: accepted");
        }
    }
    for (name, bytes) in corpus(Kind::Train) {
        let (_dir, path) = file("c.yaml", &bytes);
        let r = qsd::train::load(&path);
        if name.starts_with("repro-") {
            let e = r.expect_err(&name);
            assert!(
                matches!(e, ConfigError::Invalid { at: Some(_), .. }),
                "{name}: {e}"
            );
        }
    }
}
