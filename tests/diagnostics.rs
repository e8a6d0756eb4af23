//! Snapshot tests of every diagnostic code: one fixture per code under
//! `tests/fixtures/diagnostics/<code>.bd`, rendered with the fixed
//! `Style::PLAIN` theme and width.

use qsd::diag::codes::{Code, Severity};
use qsd::diag::{render, Style};
use std::path::PathBuf;

fn fixture(code: Code) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/diagnostics")
        .join(format!("{}.bd", &code.id()["bd::".len()..]))
}

#[test]
fn every_code_has_a_fixture_that_triggers_it() {
    let mut missing = Vec::new();
    for &code in Code::ALL {
        let path = fixture(code);
        let Ok(bytes) = std::fs::read(&path) else {
            missing.push(format!("{}: no fixture {}", code.id(), path.display()));
            continue;
        };
        let checked = qsd::lang::check_bytes(&bytes);
        if code.is_runtime() {
            // Run-time codes: the fixture is a valid spec and a trajectory that fails it.
            let file = format!("{}.bd", &code.id()["bd::".len()..]);
            let report = match runtime_error(&checked, &path.with_extension("jsonl")) {
                Ok(e) if e.code == code => e.render(&file, &checked.source, Style::PLAIN),
                other => {
                    missing.push(format!("{}: evaluation gave {other:?}", code.id()));
                    continue;
                }
            };
            insta::assert_snapshot!(&code.id()["bd::".len()..], report);
            continue;
        }
        let codes: Vec<_> = checked.diagnostics.iter().map(|d| d.code.id()).collect();
        if !codes.contains(&code.id()) {
            missing.push(format!("{}: fixture reports {codes:?}", code.id()));
            continue;
        }
        // Each fixture is about its code: it reports exactly that one diagnostic.
        if codes != [code.id()] {
            missing.push(format!("{}: fixture also reports {codes:?}", code.id()));
        }
        // A warning fixture is otherwise a valid spec; an error fixture is not.
        if checked.program.is_some() != (code.severity() == Severity::Warning) {
            missing.push(format!("{}: wrong validity", code.id()));
        }
        let file = format!("{}.bd", &code.id()["bd::".len()..]);
        let report: String = checked
            .diagnostics
            .iter()
            .map(|d| render(d, &file, &checked.source, Style::PLAIN))
            .collect();
        insta::assert_snapshot!(&code.id()["bd::".len()..], report);
    }
    assert!(missing.is_empty(), "{}", missing.join("\n"));
}

/// Evaluates a run-time fixture's spec on its trajectory and returns the error.
fn runtime_error(
    checked: &qsd::lang::Checked,
    traj: &std::path::Path,
) -> Result<qsd::compile::EvalError, String> {
    let program = checked.program.clone().ok_or("the spec must be valid")?;
    let evaluator = qsd::compile::Evaluator::new(program);
    let schema = evaluator.program().schema.clone();
    let names: Vec<&str> = evaluator
        .streams()
        .iter()
        .map(|&s| schema.streams[s].name.as_str())
        .collect();
    let set = qsd::traj::read(traj, &schema, &names).map_err(|e| e.to_string())?;
    match evaluator.evaluate(&qsd::compile::Batch::from_traj(&set, &schema)) {
        Ok(rows) => Err(format!("no error: {rows:?}")),
        Err(e) => Ok(e),
    }
}
