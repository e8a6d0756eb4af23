//! `qsd lsp`: the language server over stdin/stdout (`crate::lsp`).

use clap::Args;
use std::process::ExitCode;

#[derive(Args, Debug)]
pub struct LspArgs {
    /// Talk over stdin/stdout (the only transport; accepted because editor
    /// clients pass it).
    #[arg(long)]
    pub stdio: bool,
}

pub fn run(_args: LspArgs) -> ExitCode {
    let stdin = std::io::BufReader::new(std::io::stdin());
    let stdout = std::io::stdout();
    match crate::lsp::serve(stdin, &mut stdout.lock()) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("qsd lsp: the connection failed: {e}");
            ExitCode::from(2)
        }
    }
}
