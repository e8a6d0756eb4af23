//! `qsd eval SPEC TRAJ`: the exact BD values of every episode of a trajectory file.

use crate::compile::{Batch, Evaluator};
use crate::diag::{self, Style};
use clap::{Args, ValueEnum};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The `.bd` spec.
    pub spec: PathBuf,
    /// The trajectory file (`.npz` or `.jsonl`, see docs/trajectories.md).
    pub traj: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Table,
    Csv,
    Json,
}

pub fn run(args: EvalArgs) -> ExitCode {
    let style = Style {
        color: std::io::stderr().is_terminal(),
        width: 100,
    };
    let file = args.spec.display().to_string();
    let bytes = match crate::lang::read_spec(&args.spec) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: cannot read `{file}`: {e}");
            return ExitCode::from(2);
        }
    };
    let checked = crate::lang::check_bytes(&bytes);
    let Some(program) = checked.program else {
        let errors = checked.diagnostics.iter().filter(|d| d.is_error());
        eprint!(
            "{}",
            diag::render_all(errors, &file, &checked.source, style)
        );
        eprintln!("{file}: invalid spec; run `qsd check {file}` for details");
        return ExitCode::from(1);
    };
    let evaluator = Evaluator::new(program);
    let schema = &evaluator.program().schema;
    let names: Vec<&str> = evaluator
        .streams()
        .iter()
        .map(|&s| schema.streams[s].name.as_str())
        .collect();
    let set = match crate::traj::read(&args.traj, schema, &names) {
        Ok(set) => set,
        Err(e) => {
            eprintln!("error: {e}");
            let io = matches!(e, crate::traj::TrajError::Io { .. });
            return ExitCode::from(if io { 2 } else { 1 });
        }
    };
    let rows = match evaluator.evaluate(&Batch::from_traj(&set, schema)) {
        Ok(rows) => rows,
        Err(e) => {
            let traj = args.traj.display();
            eprint!("{}", e.render(&file, &checked.source, style));
            eprintln!("while evaluating `{traj}`");
            return ExitCode::from(1);
        }
    };
    let columns = evaluator.program().entry_names();
    let mean: Vec<f64> = (0..columns.len())
        .map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / rows.len().max(1) as f64)
        .collect();
    print!("{}", render(args.format, &columns, &rows, &mean));
    ExitCode::SUCCESS
}

fn render(format: Format, columns: &[String], rows: &[Vec<f64>], mean: &[f64]) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    match format {
        Format::Json => {
            let v = serde_json::json!({"bds": columns, "episodes": rows, "mean": mean});
            s = serde_json::to_string_pretty(&v).expect("finite values serialize") + "\n";
        }
        Format::Csv => {
            let _ = writeln!(s, "episode,{}", columns.join(","));
            for (e, r) in rows.iter().enumerate() {
                let vals: Vec<String> = r.iter().map(|x| format!("{x}")).collect();
                let _ = writeln!(s, "{e},{}", vals.join(","));
            }
            let vals: Vec<String> = mean.iter().map(|x| format!("{x}")).collect();
            let _ = writeln!(s, "mean,{}", vals.join(","));
        }
        Format::Table => {
            let widths: Vec<usize> = columns.iter().map(|c| c.len().max(10)).collect();
            let _ = write!(s, "{:>7}", "episode");
            for (c, w) in columns.iter().zip(&widths) {
                let _ = write!(s, "  {c:>w$}");
            }
            s.push('\n');
            let mut line = |label: String, r: &[f64]| {
                let _ = write!(s, "{label:>7}");
                for (x, w) in r.iter().zip(&widths) {
                    let _ = write!(s, "  {:>w$}", format!("{x:.6}"));
                }
                s.push('\n');
            };
            for (e, r) in rows.iter().enumerate() {
                line(e.to_string(), r);
            }
            line("mean".into(), mean);
        }
    }
    s
}
