//! `qsd check SPEC...`: validate specs, list their BDs and accumulators.

use crate::diag::{self, Style};
use crate::ir::{Interval, Program, Term};
use crate::lang::{self, Checked};
use clap::{Args, ValueEnum};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct CheckArgs {
    /// The `.bd` spec files to check.
    #[arg(required = true)]
    pub specs: Vec<PathBuf>,
    /// Treat warnings as errors (exit 1 when any spec has a warning).
    #[arg(long)]
    pub deny_warnings: bool,
    /// Output format: human-readable reports, or JSON for editors and scripts.
    #[arg(long, value_enum, default_value_t = Format::Human)]
    pub format: Format,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Human,
    Json,
}

/// Exit status of a whole `qsd check` run: the worst of its specs.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Status {
    Ok = 0,
    Invalid = 1,
    Unreadable = 2,
}

pub fn run(args: CheckArgs) -> ExitCode {
    let mut status = Status::Ok;
    let mut json = Vec::new();
    let style = Style {
        color: std::io::stderr().is_terminal(),
        width: 100,
    };
    for path in &args.specs {
        let file = path.display().to_string();
        let bytes = match lang::read_spec(path) {
            Ok(b) => b,
            Err(e) => {
                eprintln!("error: cannot read `{file}`: {e}");
                if args.format == Format::Json {
                    json.push(
                        serde_json::json!({"file": file, "ok": false, "error": e.to_string(),
                        "bds": [], "accumulators": [], "diagnostics": []}),
                    );
                }
                status = status.max(Status::Unreadable);
                continue;
            }
        };
        let checked = lang::check_bytes(&bytes);
        let failed = checked.has_errors() || (args.deny_warnings && checked.has_warnings());
        if failed {
            status = status.max(Status::Invalid);
        }
        match args.format {
            Format::Json => json.push(to_json(&file, &checked, !failed)),
            Format::Human => {
                let all = &checked.diagnostics;
                eprint!("{}", diag::render_all(all, &file, &checked.source, style));
                match (&checked.program, failed) {
                    (Some(p), false) => print!("{}", summary(&file, p)),
                    _ => eprintln!("{file}: invalid ({})", counts(&checked)),
                }
            }
        }
    }
    if args.format == Format::Json {
        let out = if json.len() == 1 {
            json.pop().expect("one")
        } else {
            serde_json::Value::Array(json)
        };
        println!(
            "{}",
            serde_json::to_string_pretty(&out).expect("JSON values serialize")
        );
    }
    ExitCode::from(status as u8)
}

fn counts(c: &Checked) -> String {
    let e = c.diagnostics.iter().filter(|d| d.is_error()).count();
    let w = c.diagnostics.len() - e;
    let plural = |n: usize, s: &str| format!("{n} {s}{}", if n == 1 { "" } else { "s" });
    format!("{}, {}", plural(e, "error"), plural(w, "warning"))
}

/// The range of a BD's value: the hull of its entries' inferred intervals
/// (what `qsd check` lists, and the Python binding's `Spec.bds`).
pub fn hull(p: &Program, id: crate::ir::Id) -> Interval {
    let r = &p.node(id).range;
    r.iter().fold(r[0], |a, x| a.hull(*x))
}

fn json_number(v: f64) -> serde_json::Value {
    // JSON has no infinity: unbounded ends are null.
    if v.is_finite() {
        serde_json::json!(v)
    } else {
        serde_json::Value::Null
    }
}

/// The accumulators as `(id, kind, expr)`.
pub fn accumulator_rows(p: &Program) -> Vec<(String, &'static str, String)> {
    p.accumulators()
        .into_iter()
        .enumerate()
        .map(|(i, id)| {
            let kind = match &p.node(id).term {
                Term::Acc { kind, .. } => kind.name(),
                _ => unreachable!("accumulators() returns accumulator nodes"),
            };
            (format!("a{i}"), kind, p.display(id))
        })
        .collect()
}

fn summary(file: &str, p: &Program) -> String {
    use std::fmt::Write;
    let accs = accumulator_rows(p);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{file}: ok — {} BDs, {} accumulators",
        p.bds.len(),
        accs.len()
    );
    let w = p.bds.iter().map(|b| b.name.len()).max().unwrap_or(0);
    let _ = writeln!(s, "  BDs (name, dimension, inferred range):");
    for bd in &p.bds {
        let dim = p.node(bd.value).ty.width();
        let note = if bd.normalized { "  (normalized)" } else { "" };
        let _ = writeln!(
            s,
            "    {:w$}  dim {dim:<3} {}{note}",
            bd.name,
            hull(p, bd.value)
        );
    }
    let _ = writeln!(s, "  accumulators:");
    for (id, kind, expr) in accs {
        let _ = writeln!(s, "    {id:<4} {kind:<10} {expr}");
    }
    s
}

fn to_json(file: &str, c: &Checked, ok: bool) -> serde_json::Value {
    let (bds, accs) = match &c.program {
        Some(p) => (
            p.bds
                .iter()
                .map(|bd| {
                    let r = hull(p, bd.value);
                    serde_json::json!({"name": bd.name, "dim": p.node(bd.value).ty.width(),
                        "range": [json_number(r.lo), json_number(r.hi)]})
                })
                .collect(),
            accumulator_rows(p)
                .into_iter()
                .map(|(id, kind, expr)| serde_json::json!({"id": id, "kind": kind, "expr": expr}))
                .collect(),
        ),
        None => (vec![], vec![]),
    };
    // The same cap as the human output: `omitted` counts the rest.
    let diagnostics: Vec<_> = (c.diagnostics.iter().take(diag::MAX_REPORTED))
        .map(|d| d.to_json(&c.source))
        .collect();
    let omitted = c.diagnostics.len() - diagnostics.len();
    serde_json::json!({"file": file, "ok": ok, "bds": bds, "accumulators": accs,
        "diagnostics": diagnostics, "omitted": omitted})
}
