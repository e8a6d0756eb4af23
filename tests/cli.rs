//! The `qsd` binary end to end: output, JSON shape and exit codes.

use serde_json::Value;
use std::collections::BTreeSet;
use std::process::{Command, Output};

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("qsd runs")
}

fn code(o: &Output) -> i32 {
    o.status.code().expect("exited normally")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).expect("UTF-8 stdout")
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).expect("UTF-8 stderr")
}

fn json(args: &[&str]) -> (i32, Value) {
    let o = qsd(args);
    let v = serde_json::from_str(&stdout(&o))
        .unwrap_or_else(|e| panic!("{args:?}: not JSON ({e}): {}", stdout(&o)));
    (code(&o), v)
}

const UNKNOWN_NAME: &str = "tests/fixtures/diagnostics/unknown-name.bd";
const UNUSED: &str = "tests/fixtures/diagnostics/unused.bd";

#[test]
fn atari_has_the_papers_seven_accumulators() {
    let (rc, v) = json(&["check", "--format", "json", "bd_specs/atari.bd"]);
    assert_eq!(rc, 0);
    assert_eq!(v["ok"], true);
    let exprs: BTreeSet<&str> = v["accumulators"]
        .as_array()
        .expect("accumulators")
        .iter()
        .map(|a| a["expr"].as_str().expect("expr"))
        .collect();
    let want: BTreeSet<&str> = [
        "len",
        "count(action has FIRE)",
        "count(action has LEFT)",
        "count(action has RIGHT)",
        "count(action has UP)",
        "count(action has DOWN)",
        "changes(action)",
    ]
    .into();
    assert_eq!(v["accumulators"].as_array().map(Vec::len), Some(7));
    assert_eq!(exprs, want);

    // The human summary says the same.
    let o = qsd(&["check", "bd_specs/atari.bd"]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("5 BDs, 7 accumulators"), "{out}");
    for e in &want {
        assert!(out.contains(e), "{e} missing from\n{out}");
    }
}

#[test]
fn hopper_has_four_bds_in_the_unit_interval() {
    let (rc, v) = json(&["check", "--format", "json", "bd_specs/hopper.bd"]);
    assert_eq!(rc, 0);
    let bds = v["bds"].as_array().expect("bds");
    let names: Vec<_> = bds
        .iter()
        .map(|b| b["name"].as_str().expect("name"))
        .collect();
    assert_eq!(
        names,
        ["scoring_speed", "torque[0]", "torque[1]", "torque[2]"]
    );
    for b in bds {
        assert_eq!(b["dim"], 1);
        let lo = b["range"][0].as_f64().expect("finite lo");
        let hi = b["range"][1].as_f64().expect("finite hi");
        assert!(
            (0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi) && lo <= hi,
            "{b}"
        );
    }
    assert_eq!(v["diagnostics"].as_array().map(Vec::len), Some(0));
}

#[test]
fn json_shape_for_one_and_several_specs() {
    let (rc, one) = json(&["check", "--format", "json", UNKNOWN_NAME]);
    assert_eq!(rc, 1);
    assert!(one.is_object());
    for key in ["file", "ok", "bds", "accumulators", "diagnostics"] {
        assert!(one.get(key).is_some(), "missing {key}: {one}");
    }
    assert_eq!(one["file"], UNKNOWN_NAME);
    assert_eq!(one["ok"], false);
    let d = &one["diagnostics"][0];
    assert_eq!(d["code"], "bd::unknown-name");
    assert_eq!(d["severity"], "error");
    assert!(d["message"]
        .as_str()
        .expect("message")
        .contains("x_velocty"));
    // `bd speed = mean(x_velocty)` on line 3: the name starts at column 17 (1-based).
    assert_eq!(
        (d["line"].as_u64(), d["column"].as_u64()),
        (Some(3), Some(17))
    );
    let span = d["span"].as_array().expect("span");
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/diagnostics/unknown-name.bd"
    ))
    .expect("fixture");
    let (a, b) = (
        span[0].as_u64().unwrap() as usize,
        span[1].as_u64().unwrap() as usize,
    );
    assert_eq!(&src[a..b], "x_velocty");

    let (rc, many) = json(&[
        "check",
        "--format",
        "json",
        "bd_specs/atari.bd",
        UNKNOWN_NAME,
    ]);
    assert_eq!(rc, 1, "the worst spec decides");
    let arr = many.as_array().expect("an array for several specs");
    assert_eq!(arr.len(), 2);
    assert_eq!(arr[0]["file"], "bd_specs/atari.bd");
    assert_eq!(arr[0]["ok"], true);
    assert_eq!(arr[1]["ok"], false);
    // Warnings carry severity "warning".
    let sev: BTreeSet<_> = arr[0]["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .map(|d| d["severity"].as_str().expect("severity").to_string())
        .collect();
    assert_eq!(sev, BTreeSet::from(["warning".to_string()]));
}

#[test]
fn exit_codes() {
    // Valid, warnings allowed.
    let o = qsd(&["check", UNUSED]);
    assert_eq!(code(&o), 0, "{}", stderr(&o));
    assert!(stderr(&o).contains("bd::unused"));
    // ... but not with --deny-warnings.
    let o = qsd(&["check", "--deny-warnings", UNUSED]);
    assert_eq!(code(&o), 1);
    let (rc, v) = json(&["check", "--deny-warnings", "--format", "json", UNUSED]);
    assert_eq!((rc, &v["ok"]), (1, &Value::Bool(false)));
    // A spec without warnings passes --deny-warnings.
    assert_eq!(
        code(&qsd(&["check", "--deny-warnings", "bd_specs/hopper.bd"])),
        0
    );
    // Invalid.
    let o = qsd(&["check", UNKNOWN_NAME]);
    assert_eq!(code(&o), 1);
    assert!(
        stderr(&o).contains("did you mean `x_velocity`?"),
        "{}",
        stderr(&o)
    );
    // Invalid UTF-8 is a diagnostic (1), not an I/O error.
    assert_eq!(
        code(&qsd(&[
            "check",
            "tests/fixtures/diagnostics/invalid-utf8.bd"
        ])),
        1
    );
    // Missing file: 2, and it wins over an invalid spec.
    let o = qsd(&["check", "no/such/spec.bd"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("no/such/spec.bd"));
    assert_eq!(code(&qsd(&["check", UNKNOWN_NAME, "no/such/spec.bd"])), 2);
    // Usage errors: 2.
    assert_eq!(code(&qsd(&["check"])), 2);
    assert_eq!(code(&qsd(&["check", "--format", "xml", UNUSED])), 2);
    assert_eq!(code(&qsd(&["frobnicate"])), 2);
}

#[test]
fn several_errors_in_one_run() {
    let dir = std::env::temp_dir().join(format!("qsd-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("three.bd");
    std::fs::write(
        &path,
        "env atari\n\
         bd a = count(action has JUMP) / len\n\
         bd b = mean(rewrd)\n\
         bd c = sum(action has FIRE)\n",
    )
    .expect("write");
    let (rc, v) = json(&["check", "--format", "json", path.to_str().expect("path")]);
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(rc, 1);
    let got: Vec<(&str, u64)> = v["diagnostics"]
        .as_array()
        .expect("diagnostics")
        .iter()
        .map(|d| (d["code"].as_str().unwrap(), d["line"].as_u64().unwrap()))
        .collect();
    assert_eq!(
        got,
        [
            ("bd::unknown-action", 2),
            ("bd::unknown-name", 3),
            ("bd::type-mismatch", 4)
        ]
    );
}

#[test]
fn explain() {
    let o = qsd(&["explain", "bd::unknown-name"]);
    assert_eq!(code(&o), 0);
    let words = |s: &str| s.split_whitespace().collect::<Vec<_>>().join(" ");
    let out = words(&stdout(&o));
    let long = words(qsd::diag::codes::Code::UnknownName.explanation());
    assert!(out.contains(&long), "{out}");
    // Without the prefix too.
    assert_eq!(code(&qsd(&["explain", "nested-aggregate"])), 0);
    // Every code listed without an argument.
    let all = stdout(&qsd(&["explain"]));
    for c in qsd::diag::codes::Code::ALL {
        assert!(all.contains(c.id()), "{}", c.id());
    }
    let o = qsd(&["explain", "bd::no-such-code"]);
    assert_eq!(code(&o), 2);
    assert!(stderr(&o).contains("bd::no-such-code"));
}

#[test]
fn help_on_every_subcommand() {
    for args in [
        &["--help"][..],
        &["check", "--help"],
        &["explain", "--help"],
        &["help", "check"],
    ] {
        let o = qsd(args);
        assert_eq!(code(&o), 0, "{args:?}");
        assert!(
            stdout(&o).contains("Usage: qsd"),
            "{args:?}: {}",
            stdout(&o)
        );
    }
    // Every subcommand the CLI defines, so new ones are covered too.
    use clap::CommandFactory;
    let cli = qsd::cli::Cli::command();
    let subs: Vec<_> = cli
        .get_subcommands()
        .map(|c| c.get_name().to_string())
        .collect();
    assert!(subs.len() >= 2, "{subs:?}");
    for sub in &subs {
        let o = qsd(&[sub.as_str(), "--help"]);
        assert_eq!(code(&o), 0, "{sub} --help");
        assert!(
            stdout(&o).contains(&format!("Usage: qsd {sub}")),
            "{sub}: {}",
            stdout(&o)
        );
    }
    let check = stdout(&qsd(&["check", "--help"]));
    assert!(check.contains("--deny-warnings") && check.contains("--format"));
}

/// `mpirun -n 2 qsd train` with a binary built without the `mpi` feature: the
/// launcher's variables are seen before anything runs, and the error says how
/// to build with it, before the config is read (this one does not exist).
#[cfg(not(feature = "mpi"))]
#[test]
fn train_under_mpirun_without_the_feature_says_how_to_build_it() {
    let o = Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["train", "no/such/config.yaml", "--quiet"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env("OMPI_COMM_WORLD_SIZE", "2")
        .env("OMPI_COMM_WORLD_RANK", "0")
        .output()
        .expect("qsd runs");
    assert_eq!(code(&o), 2, "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("one of 2 MPI ranks") && e.contains("--features mpi"),
        "{e}"
    );
}
