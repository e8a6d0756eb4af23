//! `qsd explain CODE`: the long description of a diagnostic code.

use crate::diag::codes::Code;
use crate::diag::did_you_mean;
use clap::Args;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct ExplainArgs {
    /// A diagnostic code such as `bd::unknown-name` (the `bd::` prefix is optional).
    /// Without one, every code is listed.
    pub code: Option<String>,
}

pub fn run(args: ExplainArgs) -> ExitCode {
    let Some(id) = args.code else {
        for c in Code::ALL {
            println!(
                "{:<24} {:<8} {}",
                c.id(),
                format!("{:?}", c.severity()).to_lowercase(),
                c.title()
            );
        }
        return ExitCode::SUCCESS;
    };
    match Code::from_id(&id) {
        Some(c) => {
            println!(
                "{} ({}): {}\n",
                c.id(),
                format!("{:?}", c.severity()).to_lowercase(),
                c.title()
            );
            println!("{}", textwrap(c.explanation(), 80));
            ExitCode::SUCCESS
        }
        None => {
            let hint = did_you_mean(&id, Code::ALL.iter().map(|c| c.id()))
                .map(|h| format!(" (did you mean `{h}`?)"))
                .unwrap_or_default();
            eprintln!("error: no diagnostic code `{id}`{hint}; `qsd explain` lists them all");
            ExitCode::from(2)
        }
    }
}

/// Greedy word wrap; explanations are plain prose.
fn textwrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = 0;
    for word in text.split_whitespace() {
        if line > 0 && line + 1 + word.chars().count() > width {
            out.push('\n');
            line = 0;
        } else if line > 0 {
            out.push(' ');
            line += 1;
        }
        out.push_str(word);
        line += word.chars().count();
    }
    out
}
