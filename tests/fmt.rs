//! `qsd fmt`: idempotent on every spec the project ships (bd_specs/, the
//! diagnostic fixtures, the docs' examples), and the formatted spec checks to
//! the same IR (`qsd check --format json`, positions aside); `--check`
//! changes nothing and exits 1 with a diff.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("qsd runs")
}

fn bd_files(dir: &str) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<_> = std::fs::read_dir(root().join(dir))
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "bd"))
        .map(|p| {
            (
                p.display().to_string(),
                std::fs::read(&p).expect("readable"),
            )
        })
        .collect();
    out.sort();
    out
}

/// The ```` ```bd ```` blocks of a markdown file.
fn doc_examples(file: &str) -> Vec<(String, Vec<u8>)> {
    let text = std::fs::read_to_string(root().join(file)).expect("doc");
    let mut out = Vec::new();
    let mut open: Option<(usize, String)> = None;
    for (n, line) in text.lines().enumerate() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut open, fence) {
            (None, Some(info)) if info.split_whitespace().next() == Some("bd") => {
                open = Some((n + 1, String::new()))
            }
            (Some((start, src)), Some(_)) => {
                out.push((format!("{file}:{start}"), std::mem::take(src).into_bytes()));
                open = None;
            }
            (Some((_, src)), None) => {
                src.push_str(line);
                src.push('\n');
            }
            _ => {}
        }
    }
    out
}

fn corpus() -> Vec<(String, Vec<u8>)> {
    let mut all = bd_files("bd_specs");
    all.extend(bd_files("tests/fixtures/diagnostics"));
    for doc in ["README.md", "docs/language.md"] {
        all.extend(doc_examples(doc));
    }
    assert!(all.len() > 40, "the corpus is there: {}", all.len());
    all
}

/// `qsd check --format json` of the specs, without what formatting may move:
/// the file name and the diagnostics' positions.
fn checked_ir(files: &[PathBuf]) -> Vec<Value> {
    let mut args = vec!["check", "--format", "json"];
    let names: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    args.extend(names.iter().map(String::as_str));
    let out = qsd(&args);
    let v: Value = serde_json::from_slice(&out.stdout).expect("check JSON");
    let mut list = match v {
        Value::Array(a) => a,
        one => vec![one],
    };
    for entry in &mut list {
        let e = entry.as_object_mut().expect("object");
        e.remove("file");
        for d in e["diagnostics"].as_array_mut().expect("diagnostics") {
            let d = d.as_object_mut().expect("diagnostic");
            for key in ["line", "column", "span"] {
                d.remove(key);
            }
        }
    }
    list
}

#[test]
fn idempotent_on_every_shipped_spec_and_the_ir_is_unchanged() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (mut before, mut after) = (Vec::new(), Vec::new());
    let mut formatted = 0;
    for (i, (name, bytes)) in corpus().into_iter().enumerate() {
        let Ok(source) = String::from_utf8(bytes) else {
            continue; // the invalid-UTF-8 fixture: `qsd fmt` refuses it (tested below)
        };
        let Ok(once) = qsd::lang::fmt::format(&source) else {
            // Only specs with a syntax error may fail to format.
            let d = qsd::lang::parse::parse(&source).expect_err(&name);
            assert!(!d.message.contains("internal"), "{name}: {}", d.message);
            continue;
        };
        let twice = qsd::lang::fmt::format(&once).expect("formatted text formats");
        assert_eq!(once, twice, "{name}: not idempotent");
        let (a, b) = (
            dir.path().join(format!("{i}a.bd")),
            dir.path().join(format!("{i}b.bd")),
        );
        std::fs::write(&a, &source).expect("write");
        std::fs::write(&b, &once).expect("write");
        before.push(a);
        after.push(b);
        formatted += 1;
    }
    assert!(formatted > 40, "formatted {formatted}");
    let (ir_before, ir_after) = (checked_ir(&before), checked_ir(&after));
    for (i, (x, y)) in ir_before.iter().zip(&ir_after).enumerate() {
        assert_eq!(x, y, "{}: the IR changed", before[i].display());
    }
    assert_eq!(ir_before.len(), ir_after.len());
}

#[test]
fn check_reports_a_diff_and_changes_nothing_then_fmt_rewrites() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("messy.bd");
    let messy = "env cartpole\nbd   speed=mean(abs(x_velocity))   # how fast\n";
    std::fs::write(&path, messy).expect("write");
    let p = path.to_str().expect("utf-8 path");

    let o = qsd(&["fmt", "--check", p]);
    assert_eq!(o.status.code(), Some(1));
    let diff = String::from_utf8(o.stdout).expect("utf-8");
    assert!(
        diff.contains("-bd   speed=mean(abs(x_velocity))   # how fast"),
        "{diff}"
    );
    assert!(
        diff.contains("+bd speed = mean(abs(x_velocity)) # how fast"),
        "{diff}"
    );
    assert_eq!(std::fs::read_to_string(&path).expect("read"), messy);

    assert_eq!(qsd(&["fmt", p]).status.code(), Some(0));
    let tidy = std::fs::read_to_string(&path).expect("read");
    assert_eq!(
        tidy,
        "env cartpole\nbd speed = mean(abs(x_velocity)) # how fast\n"
    );
    let o = qsd(&["fmt", "--check", p]);
    assert_eq!(o.status.code(), Some(0));
    assert!(o.stdout.is_empty());
    let leftovers = std::fs::read_dir(dir.path()).expect("dir").count();
    assert_eq!(leftovers, 1, "no temporary file left behind");
}

#[test]
fn bad_files_are_reported_and_left_alone() {
    let dir = tempfile::tempdir().expect("tempdir");
    let broken = dir.path().join("broken.bd");
    std::fs::write(&broken, "bd x = mean(\n").expect("write");
    let binary = dir.path().join("binary.bd");
    std::fs::write(&binary, b"bd x = \xff\n").expect("write");
    for (path, want) in [(&broken, "does not parse"), (&binary, "not UTF-8")] {
        let before = std::fs::read(path).expect("read");
        let o = qsd(&["fmt", path.to_str().expect("utf-8")]);
        assert_eq!(o.status.code(), Some(1));
        let err = String::from_utf8(o.stderr).expect("utf-8");
        assert!(err.contains(want), "{err}");
        assert_eq!(std::fs::read(path).expect("read"), before);
    }
    let o = qsd(&["fmt", "no/such/file.bd"]);
    assert_eq!(o.status.code(), Some(2));
}
