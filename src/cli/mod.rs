//! The `qsd` command line. Each subcommand lives in its own file with its
//! clap `Args` and a `run` returning the process exit code
//! (0 ok, 1 invalid input, 2 unreadable file or usage).

pub mod check;
pub mod cross_eval;
pub mod envs;
pub mod eval;
pub mod explain;
pub mod fmt;
pub mod lsp;
pub(crate) mod play;
pub mod render;
pub mod report;
pub mod rollout;
pub mod score;
pub mod train;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// qsd: quality-similar diversity for reinforcement learning.
#[derive(Parser, Debug)]
#[command(name = "qsd", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Check `.bd` specs: report errors and warnings, list BDs and accumulators.
    Check(check::CheckArgs),
    /// Explain a diagnostic code (or list them all).
    Explain(explain::ExplainArgs),
    /// Rewrite `.bd` specs in the canonical layout (`--check`: only report, with a diff).
    Fmt(fmt::FmtArgs),
    /// Serve the Language Server Protocol over stdio for `.bd` files (docs/editors.md).
    Lsp(lsp::LspArgs),
    /// Evaluate a spec's BDs exactly on every episode of a trajectory file.
    Eval(eval::EvalArgs),
    /// QSD score of archives of evaluated checkpoints (paper eq. 1, appendix C.3).
    Score(score::ScoreArgs),
    /// Re-evaluate a run's archived checkpoints under another spec by playing them again (B.2 "CE").
    CrossEval(cross_eval::Args),
    /// List environment ids, their stream schemas, and whether this build includes them.
    Envs(envs::Args),
    /// Play an archived checkpoint and write the episode as an animated GIF, with its BDs.
    Render(render::Args),
    /// One self-contained HTML page of a comparison: tables, curves, BD maps, a gallery of episodes.
    Report(report::Args),
    /// Play fixed or random actions in an environment and write the trajectory (.npz).
    Rollout(rollout::Args),
    /// Train a population with QSD-PBT or a baseline (docs/training.md).
    Train(train::Args),
}

impl Cli {
    pub fn run(self) -> ExitCode {
        match self.command {
            Command::Check(a) => check::run(a),
            Command::Explain(a) => explain::run(a),
            Command::Fmt(a) => fmt::run(a),
            Command::Lsp(a) => lsp::run(a),
            Command::Eval(a) => eval::run(a),
            Command::Score(args) => score::run(args),
            Command::CrossEval(a) => cross_eval::run(a),
            Command::Envs(a) => envs::run(a),
            Command::Render(a) => render::run(a),
            Command::Report(a) => report::run(a),
            Command::Rollout(a) => rollout::run(a),
            Command::Train(a) => train::run(a),
        }
    }
}
