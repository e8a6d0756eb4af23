//! `qsd fmt [--check] SPEC...`: rewrite specs in the canonical layout
//! (`lang::fmt`), in place, through the atomic writer.

use crate::diag::{self, Style};
use crate::lang;
use clap::Args;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct FmtArgs {
    /// The `.bd` spec files to format in place.
    #[arg(required = true)]
    pub specs: Vec<PathBuf>,
    /// Change nothing: print a diff of each file that is not formatted and
    /// exit 1 if there is one.
    #[arg(long)]
    pub check: bool,
}

/// What happened to one file; the run exits with the worst.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    Formatted = 0,
    /// Not formatted (`--check`) or not parseable.
    Differs = 1,
    Unreadable = 2,
}

pub fn run(args: FmtArgs) -> ExitCode {
    let worst = args
        .specs
        .iter()
        .map(|p| one(p, args.check))
        .max()
        .unwrap_or(Outcome::Formatted);
    ExitCode::from(worst as u8)
}

fn one(path: &Path, check: bool) -> Outcome {
    let file = path.display().to_string();
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("error: cannot read `{file}`: {e}");
            return Outcome::Unreadable;
        }
    };
    let source = match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => {
            let at = e.utf8_error().valid_up_to();
            eprintln!("error: `{file}` is not UTF-8 (at byte {at}); left unchanged");
            return Outcome::Differs;
        }
    };
    let formatted = match lang::fmt::format(&source) {
        Ok(f) => f,
        Err(d) => {
            let style = Style {
                color: std::io::stderr().is_terminal(),
                width: 100,
            };
            eprint!("{}", diag::render(&d, &file, &source, style));
            eprintln!("{file}: not formatted (it does not parse)");
            return Outcome::Differs;
        }
    };
    if formatted == source {
        return Outcome::Formatted;
    }
    if check {
        print!("{}", diff(&file, &source, &formatted));
        return Outcome::Differs;
    }
    match crate::fsio::write_atomic(path, formatted.as_bytes()) {
        Ok(()) => Outcome::Formatted,
        Err(e) => {
            eprintln!("error: cannot write `{file}`: {e}");
            Outcome::Unreadable
        }
    }
}

/// A unified diff from the file as it is to the file formatted.
pub fn diff(file: &str, old: &str, new: &str) -> String {
    similar::TextDiff::from_lines(old, new)
        .unified_diff()
        .context_radius(2)
        .header(file, &format!("{file} (formatted)"))
        .to_string()
}
