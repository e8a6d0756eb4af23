//! `qsd score`: the QSD score of one or more archives.

use crate::diversity::{self, ConfigError};
use crate::score::{self, Archive, ArchiveError, QsdScore, Reduce, ScoreParams};
use clap::{Args, ValueEnum};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    Table,
    Json,
}

/// Score archives of evaluated checkpoints by the QSD score (paper eq. 1).
#[derive(Args, Debug)]
pub struct ScoreArgs {
    /// Archives (JSON Lines); several are scored over the same intervals.
    #[arg(required = true)]
    pub archives: Vec<PathBuf>,
    /// The diversity measure: a `diversity:` mapping, bare or inside a training config.
    #[arg(long)]
    pub diversity: PathBuf,
    /// M, the number of equal quality intervals.
    #[arg(long, default_value_t = 10)]
    pub intervals: usize,
    /// Top of the quality range [default: the best quality over all archives].
    #[arg(long, allow_negative_numbers = true)]
    pub rmax: Option<f64>,
    /// Bottom of the quality range.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub rmin: f64,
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
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
}

/// Everything that stops the command; each knows its exit code.
#[derive(Debug, thiserror::Error)]
enum Error {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Archive(#[from] ArchiveError),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Usage(String),
}

impl Error {
    fn exit_code(&self) -> u8 {
        match self {
            Error::Config(e) => e.exit_code(),
            Error::Archive(e) => e.exit_code(),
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

fn execute(args: &ScoreArgs) -> Result<String, Error> {
    check_counts(args)?;
    let config = diversity::load_file(&args.diversity)?;
    let archives: Vec<Archive> = args
        .archives
        .iter()
        .map(|p| score::read(p))
        .collect::<Result<_, _>>()?;
    // One rmax for all, so the archives share their intervals and can be compared.
    let rmax = match args.rmax {
        Some(r) => r,
        None => archives
            .iter()
            .flat_map(|a| a.records.iter().map(|r| r.quality))
            .fold(None, |m: Option<f64>, q| Some(m.map_or(q, |m| m.max(q))))
            .ok_or_else(|| {
                Error::Invalid(
                    "the archives hold no records; give --rmax to score them anyway".into(),
                )
            })?,
    };
    if !(args.rmin.is_finite() && rmax.is_finite() && args.rmin < rmax) {
        let hint = if args.rmax.is_none() {
            " (rmax defaulted to the best quality in the archives)"
        } else {
            ""
        };
        return Err(Error::Invalid(format!(
            "need rmin < rmax, got rmin {} and rmax {rmax}{hint}",
            args.rmin
        )));
    }
    let mut results = Vec::new();
    for (path, archive) in args.archives.iter().zip(&archives) {
        let measure = config.build(&archive.bd_names)?;
        let population = args.population.unwrap_or_else(|| {
            let mut agents: Vec<u64> = archive.records.iter().map(|r| r.agent).collect();
            agents.sort_unstable();
            agents.dedup();
            agents.len().max(1)
        });
        let params = ScoreParams {
            intervals: args.intervals,
            rmin: args.rmin,
            rmax,
            population,
            samples: args.samples,
            reduce: args.reduce,
            seed: args.seed,
        };
        let s = score::score(&archive.records, &measure, &params)
            .map_err(|e| Error::Invalid(format!("{}: {e}", path.display())))?;
        results.push((path.clone(), population, s));
    }
    if let Some(plot) = &args.plot {
        let series: Vec<(String, QsdScore)> = results
            .iter()
            .map(|(p, _, s)| (stem(p), s.clone()))
            .collect();
        let svg = score::render_svg(&series).map_err(Error::Invalid)?;
        score::write_atomic(plot, svg.as_bytes())?;
    }
    Ok(match args.format {
        Format::Json => json(&results),
        Format::Table => table(args, &results),
    })
}

fn stem(p: &Path) -> String {
    p.file_stem().map_or_else(
        || p.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    )
}

/// The `--format json` shape; fields in this order.
#[derive(serde::Serialize)]
struct JsonScore {
    #[serde(skip_serializing_if = "Option::is_none")]
    archive: Option<String>,
    intervals: Vec<JsonInterval>,
    qsd_score: f64,
    qsd_score_above_60: f64,
}

#[derive(serde::Serialize)]
struct JsonInterval {
    lo: f64,
    hi: f64,
    n: usize,
    div: f64,
}

fn json(results: &[(PathBuf, usize, QsdScore)]) -> String {
    let one = |p: &Path, s: &QsdScore, with_name: bool| JsonScore {
        archive: with_name.then(|| p.display().to_string()),
        intervals: s
            .intervals
            .iter()
            .map(|i| JsonInterval {
                lo: i.lo,
                hi: i.hi,
                n: i.n,
                div: i.div,
            })
            .collect(),
        qsd_score: s.qsd_score,
        qsd_score_above_60: s.qsd_score_above_60,
    };
    // Plain numbers and strings: serialisation cannot fail.
    let text = match results {
        [(p, _, s)] => serde_json::to_string_pretty(&one(p, s, false)),
        _ => serde_json::to_string_pretty(
            &results
                .iter()
                .map(|(p, _, s)| one(p, s, true))
                .collect::<Vec<_>>(),
        ),
    };
    text.unwrap_or_default() + "\n"
}

fn table(args: &ScoreArgs, results: &[(PathBuf, usize, QsdScore)]) -> String {
    let mut out = String::new();
    for (k, (path, population, s)) in results.iter().enumerate() {
        if k > 0 {
            out.push('\n');
        }
        let reduce = match args.reduce {
            Reduce::Mean => "mean",
            Reduce::Max => "max",
        };
        let _ = writeln!(
            out,
            "{}  (N = {population}, samples = {}, reduce = {reduce}, seed = {})",
            path.display(),
            args.samples,
            args.seed
        );
        let _ = writeln!(
            out,
            "{:>25}  {:>6}  {:>6}  {:>12}",
            "quality interval", "n", "agents", "div"
        );
        let last = s.intervals.len().saturating_sub(1);
        for (m, i) in s.intervals.iter().enumerate() {
            let close = if m == last { ']' } else { ')' };
            let range = format!("[{}, {}{close}", fmt_num(i.lo), fmt_num(i.hi));
            let _ = writeln!(
                out,
                "{range:>25}  {:>6}  {:>6}  {:>12.6}",
                i.n, i.agents, i.div
            );
        }
        let _ = writeln!(out, "QSD score: {:.6}", s.qsd_score);
        let _ = writeln!(
            out,
            "QSD score over intervals with lo >= 60% of rmax: {:.6}",
            s.qsd_score_above_60
        );
    }
    out
}

/// Up to 4 decimals, without trailing zeros.
fn fmt_num(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}
