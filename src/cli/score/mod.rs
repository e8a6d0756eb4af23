//! `qsd score`: the QSD score of one or more archive files (`archive`), or
//! the paper's tables from run directories (`runs`), on the BD selections of
//! `select` (one rule for both).

mod archive;
pub(crate) mod figures;
mod runs;
mod select;

pub(crate) use runs::Comparison;

use crate::diversity::ConfigError;
use crate::score::{Archive, ArchiveError, Reduce, RunError};
use clap::{Args, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Table,
    Json,
}

/// How run directories are grouped into the rows of a table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum GroupBy {
    Method,
    Name,
}

/// Score archives of evaluated checkpoints by the QSD score (paper eq. 1).
#[derive(Args, Debug)]
pub struct ScoreArgs {
    /// Archives (JSON Lines), scored over the same intervals; or run
    /// directories, grouped by method and aggregated over seeds (Tables 1-2).
    #[arg(required = true)]
    pub archives: Vec<PathBuf>,
    /// The diversity measure: a `diversity:` mapping, bare or inside a training
    /// config [default with run directories: the first run's config.yaml].
    #[arg(long)]
    pub diversity: Option<PathBuf>,
    /// Run directories of several envs or specs: one column group per task
    /// (without it, such a mix is an error).
    #[arg(long)]
    pub tasks: bool,
    /// R_max of one task, as ENV=VALUE (repeatable); other tasks take --rmax
    /// or their best quality.
    #[arg(long, value_name = "ENV=VALUE")]
    pub task_rmax: Vec<String>,
    /// Score on these BDs only (comma-separated names): the per-BD decomposition.
    #[arg(long, value_name = "NAMES", conflicts_with = "per_bd")]
    pub bd: Option<String>,
    /// Score on each BD alone, one table per BD (appendix B.3, Figure 9).
    #[arg(long)]
    pub per_bd: bool,
    /// Group run directories by their config's `method`, or by their name
    /// without a trailing `-sN` seed suffix (for variants of one method).
    #[arg(long, value_enum, default_value_t = GroupBy::Method)]
    pub group_by: GroupBy,
    /// M, the number of equal quality intervals.
    #[arg(long, default_value_t = 10)]
    pub intervals: usize,
    /// Top of the quality range [default: the best quality over all archives].
    #[arg(long, allow_negative_numbers = true)]
    pub rmax: Option<f64>,
    /// Bottom of the quality range [default: 0; the lowest quality when no
    /// quality is above 0 (all returns negative)].
    #[arg(long, allow_negative_numbers = true)]
    pub rmin: Option<f64>,
    /// N, the population size per sample [default: the number of distinct agents in each archive].
    #[arg(long)]
    pub population: Option<usize>,
    /// Populations sampled per interval.
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Reduce the samples' Div by their mean (the paper) or max (its public code).
    #[arg(long, value_enum, default_value_t = Reduce::Mean)]
    pub reduce: Reduce,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write an SVG plot (diversity per quality interval) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Also write BD maps here (SVG): the archived checkpoints in BD space
    /// per quality interval, the score's most diverse sample ringed (docs/render.md).
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
}

/// Everything that stops the command; each knows its exit code.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error(transparent)]
    Run(#[from] RunError),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Usage(String),
}

impl Error {
    /// 2 for unreadable files and bad usage, 1 for invalid content.
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Config(e) => e.exit_code(),
            Error::Archive(e) => e.exit_code(),
            Error::Run(e) => e.exit_code(),
            Error::Invalid(_) => 1,
            Error::Usage(_) => 2,
        }
    }
}

pub fn run(args: ScoreArgs) -> ExitCode {
    match execute(&args) {
        Ok(out) => {
            print!("{out}");
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

/// Upper limits of the counts that size the computation: the paper scores
/// M = 10 intervals with 100 samples of N ≤ 10 policies; each limit is that
/// times 100 or more, so a typo is a usage error, not hours of work.
pub mod limits {
    /// `--intervals` (M).
    pub const INTERVALS: usize = 10_000;
    /// `--samples` per interval.
    pub const SAMPLES: usize = 1_000_000;
    /// `--intervals` × `--samples`: populations scored in all.
    pub const SCORED: usize = 10_000_000;
    /// `--population` (N): a DPP takes an N × N determinant per sample.
    pub const POPULATION: usize = 1_024;
}

/// The flags' bounds: at least 1, at most their [`limits`].
fn check_counts(args: &ScoreArgs) -> Result<(), Error> {
    if args.intervals == 0 || args.samples == 0 || args.population == Some(0) {
        return Err(Error::Usage(
            "--intervals, --samples and --population must be at least 1".into(),
        ));
    }
    let scored = args.intervals.saturating_mul(args.samples);
    for (flag, value, limit) in [
        ("--intervals", args.intervals, limits::INTERVALS),
        ("--samples", args.samples, limits::SAMPLES),
        ("--intervals × --samples", scored, limits::SCORED),
        (
            "--population",
            args.population.unwrap_or(0),
            limits::POPULATION,
        ),
    ] {
        if value > limit {
            return Err(Error::Usage(format!(
                "{flag} is {value}, past the limit of {limit} (docs/diversity.md, \"The QSD score\")"
            )));
        }
    }
    Ok(())
}

/// Scores the archives and renders the report in `args.format`: what the
/// command prints (the Python binding's `qsd.score` parses the JSON one).
pub fn execute(args: &ScoreArgs) -> Result<String, Error> {
    check_counts(args)?;
    let dirs = args.archives.iter().filter(|p| p.is_dir()).count();
    if dirs == args.archives.len() {
        return runs::execute(args);
    }
    if dirs > 0 {
        return Err(Error::Usage(
            "give either archives (files) or run directories, not both".into(),
        ));
    }
    archive::execute(args)
}

/// Run directories scored as `qsd score RUN_DIR...` scores them, for
/// `qsd report` (which draws its figures with [`figures`]).
pub(crate) fn compare(args: &ScoreArgs) -> Result<Comparison, Error> {
    check_counts(args)?;
    if let Some(p) = args.archives.iter().find(|p| !p.is_dir()) {
        return Err(Error::Usage(format!(
            "{} is not a run directory",
            p.display()
        )));
    }
    runs::compare(args)
}

/// The number of distinct agents in an archive: the default N.
pub(super) fn agents(archive: &Archive) -> usize {
    let mut agents: Vec<u64> = archive.records.iter().map(|r| r.agent).collect();
    agents.sort_unstable();
    agents.dedup();
    agents.len().max(1)
}

/// The quality range `[rmin, rmax]` of one score (docs/diversity.md, "The
/// QSD score"): `--rmin` / `--rmax` where given (`rmax` given per task is
/// passed as `rmax`); else `rmax` is the best quality, and `rmin` is 0, the
/// paper's rule (its returns are ≥ 0; candidates below 0 are left out) —
/// unless the top of the range is ≤ 0, where `[0, rmax]` would be empty: then
/// `rmin` is the lowest quality (an env whose returns are all negative, as
/// Pendulum's). `what` names the records ("the archives", "the runs of
/// `X`"); `flags` the flags that set the range, for the error.
pub(super) fn quality_range(
    rmin: Option<f64>,
    rmax: Option<f64>,
    qualities: &[f64],
    what: &str,
    flags: &str,
) -> Result<(f64, f64), Error> {
    let best = qualities.iter().copied().reduce(f64::max);
    let lowest = qualities.iter().copied().reduce(f64::min);
    let none = || {
        Error::Invalid(format!(
            "{what} hold no records; give {flags} to score them anyway"
        ))
    };
    let top = rmax.or(best).ok_or_else(none)?;
    let bottom = match rmin {
        Some(r) => r,
        None if top > 0.0 => 0.0,
        None => lowest.ok_or_else(none)?,
    };
    if bottom.is_finite() && top.is_finite() && bottom < top {
        return Ok((bottom, top));
    }
    let rmin_from = match (rmin, top > 0.0) {
        (Some(_), _) => "given",
        (None, true) => "the default",
        (None, false) => "the lowest quality, as no quality is above 0",
    };
    Err(Error::Invalid(format!(
        "need rmin < rmax, got rmin {bottom} ({rmin_from}) and rmax {top} ({}) in {what}; \
         set the range with {flags} (qsd.score: rmin=, rmax=)",
        if rmax.is_some() {
            "given"
        } else {
            "the best quality"
        },
    )))
}

/// Up to 4 decimals, without trailing zeros.
pub(super) fn fmt_num(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}
