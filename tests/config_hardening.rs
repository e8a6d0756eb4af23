//! Regression tests for the YAML configs' reproducers in issue 10: errors
//! without a location (non-UTF-8, a second document, an alias bomb), YAML
//! nested 40,000 deep (11 s before serde_yaml's "recursion limit"), numbers
//! that sized allocations or threads (`population: 1000000`, `threads:
//! 3000`, ...), and an unknown weight key listing 200,000 BD names.

use qsd::yaml::{self, ConfigError, MAX_BYTES, MAX_DEPTH};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const OK: &str = "env: { id: testbed/tunnel }\nbd: t.bd\n\
                  diversity: { measure: mean_pairwise }\ntotal_steps: 1000\n";

fn train_error(src: &str) -> String {
    qsd::train::parse(src, "c.yaml", PathBuf::from("."))
        .expect_err("invalid")
        .to_string()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write");
    p
}

/// Loads `bytes` as a training config file and as a diversity file.
fn both_errors(bytes: &[u8]) -> [ConfigError; 2] {
    let d = tempfile::tempdir().expect("tempdir");
    let p = write(d.path(), "c.yaml", bytes);
    let t = qsd::train::load(&p).expect_err("train config refused");
    let v = qsd::diversity::load_file(&p).expect_err("diversity config refused");
    [t, v]
}

fn place(e: &ConfigError) -> (usize, usize) {
    match e {
        ConfigError::Invalid { at: Some(l), .. } => (l.line, l.column),
        other => panic!("no location: {other}"),
    }
}

#[test]
fn a_config_that_is_not_utf8_names_the_byte_and_its_line() {
    let mut bytes = OK.as_bytes().to_vec();
    let at = OK.find("t.bd").expect("bd");
    bytes[at] = 0xff;
    for e in both_errors(&bytes) {
        assert_eq!(place(&e), (2, 5), "{e}");
        let text = e.to_string();
        assert!(text.starts_with(&format!("{}:2:5: ", e_file(&e))), "{text}");
        assert!(text.contains(&format!("byte {at} (0xff)")), "{text}");
        assert_eq!(e.exit_code(), 1);
    }
}

fn e_file(e: &ConfigError) -> String {
    match e {
        ConfigError::Invalid { file, .. } | ConfigError::Io { file, .. } => file.clone(),
    }
}

#[test]
fn a_second_document_is_refused_at_its_line() {
    let src = format!("{OK}---\nmeasure: dpp\n");
    for e in both_errors(src.as_bytes()) {
        assert_eq!(place(&e), (5, 1), "{e}");
        assert!(e.to_string().contains("second YAML document"), "{e}");
    }
}

#[test]
fn an_alias_bomb_is_refused_at_the_alias_past_the_expansion_limit() {
    let mut src =
        String::from("diversity: { measure: mean_pairwise }\na: &a [x, x, x, x, x, x, x, x, x]\n");
    let names: Vec<char> = ('b'..='k').collect();
    let mut prev = 'a';
    for n in &names {
        src.push_str(&format!("{n}: &{n} [*{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}, *{prev}]\n"));
        prev = *n;
    }
    // Anchors of 10, 91, 820, 7,381 and 66,430 nodes: the first `*e` on
    // line 7 (f) takes the aliases past 100,000 added nodes.
    for e in both_errors(src.as_bytes()) {
        let text = e.to_string();
        assert!(
            text.contains("aliases expand the document past 100000 nodes"),
            "{text}"
        );
        assert_eq!(place(&e), (7, 8), "{text}");
    }
}

/// The bomb that peaked at 1 GB RSS before the alias limit (505 MB in the
/// last notes' mutated 17 KB variant): one anchor of 3,000 scalars aliased
/// 3,000 times in one flow sequence, 15 KB, 9 million nodes replayed and far
/// below serde_yaml's own replay limit (100 × the document's events).
fn wide_bomb() -> String {
    let ones = vec!["1"; 3000].join(",");
    let aliases = vec!["*a"; 3000].join(",");
    format!("measure: mean_pairwise\na: &a [{ones}]\nb: [{aliases}]\n")
}

#[test]
fn a_wide_alias_bomb_is_refused_before_serde_yaml_replays_it() {
    let src = wide_bomb();
    let start = Instant::now();
    let e = qsd::diversity::parse_str(&src, "d.yaml").expect_err("refused");
    // A hang bound, not a speed claim (the replay took 0.7 s in release).
    assert!(
        start.elapsed() < Duration::from_secs(2),
        "{:?}",
        start.elapsed()
    );
    let text = e.to_string();
    assert!(text.contains("past 100000 nodes"), "{text}");
    // 3,001 nodes per alias (the `[` and 3,000 scalars): the 34th passes.
    let (line, column) = place(&e);
    assert_eq!((line, column), (3, 5 + 33 * 3), "{text}");
    // The corpus holds it for the fuzz harness.
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz_corpus/diversity/repro-alias-bomb-wide.yaml");
    assert_eq!(std::fs::read_to_string(corpus).expect("in the corpus"), src);
    // An ordinary use of aliases is untouched.
    let ok = "measure: mean_pairwise\nnorm: l2\nweights: &w { a: 1, b: 2 }\n";
    assert!(qsd::diversity::parse_str(ok, "d.yaml").is_ok());
}

#[test]
fn yaml_nested_40k_deep_fails_fast_at_the_line() {
    let flow = format!("diversity: {}1{}\n", "[".repeat(40_000), "]".repeat(40_000));
    let compact = format!("diversity:\n{}x\n", "- ".repeat(40_000));
    let block: String = (0..40)
        .map(|d| format!("{}k{d}:\n", "  ".repeat(d)))
        .collect();
    for (what, src, line) in [
        ("flow", flow, 1),
        ("compact", compact, 2),
        ("block", block, MAX_DEPTH + 1),
    ] {
        let start = Instant::now();
        let errors = both_errors(src.as_bytes());
        // A hang bound, not a speed claim: serde_yaml took 11 s on the flow case.
        assert!(
            start.elapsed() < Duration::from_secs(2),
            "{what}: {:?}",
            start.elapsed()
        );
        for e in errors {
            assert_eq!(place(&e).0, line, "{what}: {e}");
            assert!(e.to_string().contains("nested more than 32"), "{what}: {e}");
        }
    }
}

#[test]
fn a_config_past_the_size_limit_is_refused_without_reading_it_all() {
    let mut bytes = OK.as_bytes().to_vec();
    bytes.resize(MAX_BYTES * 2, b'\n');
    for e in both_errors(&bytes) {
        assert!(
            e.to_string()
                .contains("larger than the limit of 1048576 bytes"),
            "{e}"
        );
    }
    assert!(yaml::check_text(&"\n".repeat(MAX_BYTES + 1), "x.yaml").is_err());
}

#[test]
fn an_unknown_weight_among_200k_bds_gets_a_suggestion_and_a_count() {
    let names: Vec<String> = (0..200_000).map(|i| format!("bd_{i}")).collect();
    let cfg =
        qsd::diversity::parse_str("measure: mean_pairwise\nweights: { bd_12x: 2 }\n", "d.yaml")
            .expect("parses");
    let text = cfg.build(&names).expect_err("unknown").to_string();
    assert!(
        text.starts_with("d.yaml:2:12: unknown BD `bd_12x`"),
        "{text}"
    );
    assert!(text.len() < 300, "{} bytes: {text}", text.len());
    let cfg =
        qsd::diversity::parse_str("measure: mean_pairwise\nweights: { zzzzzz: 2 }\n", "d.yaml")
            .expect("parses");
    let text = cfg.build(&names).expect_err("unknown").to_string();
    assert!(text.contains("and 199988 more"), "{text}");
    assert!(text.len() < 400, "{} bytes", text.len());
}

#[test]
fn numbers_that_size_allocations_have_located_limits() {
    for (line, key, value, limit) in [
        ("population: 1000000", "population", "1000000", "256"),
        (
            "env: { id: testbed/tunnel, num_envs: 9223372036854775807 }",
            "env.num_envs",
            "9223372036854775807",
            "1024",
        ),
        (
            "ppo: { update_epochs: 4294967296 }",
            "ppo.update_epochs",
            "4294967296",
            "1000",
        ),
        ("threads: 3000", "threads", "3000", "256"),
        (
            "ppo: { rollout_steps: 100000000 }",
            "ppo.rollout_steps",
            "100000000",
            "65536",
        ),
        (
            "ppo: { minibatch_size: 100000000 }",
            "ppo.minibatch_size",
            "100000000",
            "1048576",
        ),
        (
            "network: { hidden: [64, 1000000] }",
            "a hidden layer's width",
            "1000000",
            "4096",
        ),
        (
            "archive: { every: 100, eval_episodes: 1000000000 }",
            "archive.eval_episodes",
            "1000000000",
            "100000",
        ),
        (
            "env: { id: testbed/tunnel, max_episode_steps: 100000000000 }",
            "env.max_episode_steps",
            "100000000000",
            "10000000",
        ),
    ] {
        let base = OK.replace("env: { id: testbed/tunnel }\n", "");
        let env = if line.starts_with("env:") {
            ""
        } else {
            "env: { id: testbed/tunnel }\n"
        };
        let src = format!("{env}{base}{line}\n");
        let text = train_error(&src);
        let want = format!("{key} is {value}, past the limit of {limit}");
        assert!(text.contains(&want), "{line}: {text}");
        let at_line = src.lines().position(|l| l == line).expect("line") + 1;
        assert!(
            text.starts_with(&format!("c.yaml:{at_line}:")),
            "{line}: {text}"
        );
    }
    // Products are limited too, at the key that makes them large.
    let wide = OK.replace(
        "{ id: testbed/tunnel }",
        "{ id: testbed/tunnel, num_envs: 100 }",
    );
    let text = train_error(&format!("{wide}population: 200\n"));
    assert!(
        text.contains("population × env.num_envs is 20000, past the limit of 4096"),
        "{text}"
    );
    // The limits themselves are valid.
    let at_limit = format!("{OK}population: 256\nthreads: 256\n");
    qsd::train::parse(&at_limit, "c.yaml", PathBuf::from(".")).expect("at the limits");
}

/// Runs the `qsd` binary in `dir`; (exit code, stdout, stderr).
fn qsd_in(dir: &Path, args: &[&str]) -> (i32, String, String) {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("qsd runs");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (
        o.status.code().expect("exited"),
        text(&o.stdout),
        text(&o.stderr),
    )
}

const SPEC: &str = "env testbed/tunnel\nbd height = mean(y) / 4\n";

#[test]
fn train_check_validates_everything_and_trains_nothing() {
    let d = tempfile::tempdir().expect("tempdir");
    write(d.path(), "t.bd", SPEC.as_bytes());
    let cfg = format!("{OK}out_dir: out\n");
    write(d.path(), "c.yaml", cfg.as_bytes());
    let (rc, out, err) = qsd_in(d.path(), &["train", "c.yaml", "--check"]);
    assert_eq!(rc, 0, "{err}");
    assert!(out.contains("c.yaml: ok"), "{out}");
    assert!(
        !d.path().join("out").exists(),
        "--check made a run directory"
    );
    // An invalid spec: exit 1 with its diagnostics.
    write(
        d.path(),
        "t.bd",
        b"env testbed/tunnel\nbd height = mean(nope)\n",
    );
    let (rc, _, err) = qsd_in(d.path(), &["train", "c.yaml", "--check"]);
    assert_eq!(rc, 1, "{err}");
    assert!(err.contains("bd::unknown-name"), "{err}");
    // A config error that needs the env (the measure against the BD names): exit 1, located.
    write(d.path(), "t.bd", SPEC.as_bytes());
    let weights = cfg.replace(
        "{ measure: mean_pairwise }",
        "{ measure: mean_pairwise, weights: { heigth: 1 } }",
    );
    write(d.path(), "c.yaml", weights.as_bytes());
    let (rc, _, err) = qsd_in(d.path(), &["train", "c.yaml", "--check"]);
    assert_eq!(rc, 1, "{err}");
    assert!(
        err.contains("c.yaml:3:") && err.contains("did you mean `height`"),
        "{err}"
    );
}

#[test]
fn an_unreadable_bd_path_is_reported_at_its_config_line() {
    let d = tempfile::tempdir().expect("tempdir");
    write(
        d.path(),
        "c.yaml",
        OK.replace("t.bd", "missing.bd").as_bytes(),
    );
    for args in [&["train", "c.yaml", "--check"][..], &["train", "c.yaml"]] {
        let (rc, _, err) = qsd_in(d.path(), args);
        assert_eq!(rc, 2, "{err}");
        assert!(err.contains("c.yaml:2:1: cannot read the BD spec"), "{err}");
        assert!(err.contains("missing.bd"), "{err}");
    }
}

#[test]
fn score_counts_past_their_limits_are_usage_errors_naming_the_flag() {
    let d = tempfile::tempdir().expect("tempdir");
    write(d.path(), "d.yaml", b"measure: mean_pairwise\n");
    for (flag, value) in [
        ("--intervals", "100000000"),
        ("--samples", "100000000"),
        ("--population", "100000"),
    ] {
        let args = ["score", "a.jsonl", "--diversity", "d.yaml", flag, value];
        let (rc, _, err) = qsd_in(d.path(), &args);
        assert_eq!(rc, 2, "{err}");
        assert!(
            err.contains(&format!("{flag} is {value}, past the limit of")),
            "{err}"
        );
    }
    let args = [
        "score",
        "a.jsonl",
        "--diversity",
        "d.yaml",
        "--intervals",
        "10000",
        "--samples",
        "10000",
    ];
    let (rc, _, err) = qsd_in(d.path(), &args);
    assert_eq!(rc, 2, "{err}");
    assert!(
        err.contains("--intervals × --samples is 100000000"),
        "{err}"
    );
}
