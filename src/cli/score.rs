//! `qsd score`: the QSD score of one or more archives, or the paper's tables
//! from run directories (`score_runs`).

use crate::diversity::{self, ConfigError};
use crate::score::{self, Archive, ArchiveError, QsdScore, Reduce, RunError, ScoreParams};
use clap::{Args, ValueEnum};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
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

/// Scores the archives and renders the report in `args.format`: what the
/// command prints (the Python binding's `qsd.score` parses the JSON one).
pub fn execute(args: &ScoreArgs) -> Result<String, Error> {
    if args.intervals == 0 || args.samples == 0 || args.population == Some(0) {
        return Err(Error::Usage(
            "--intervals, --samples and --population must be at least 1".into(),
        ));
    }
    let dirs = args.archives.iter().filter(|p| p.is_dir()).count();
    if dirs == args.archives.len() {
        return super::score_runs::execute(args);
    }
    if dirs > 0 {
        return Err(Error::Usage(
            "give either archives (files) or run directories, not both".into(),
        ));
    }
    let Some(diversity) = &args.diversity else {
        return Err(Error::Usage(
            "--diversity is needed with archive files (run directories default to their config.yaml)".into(),
        ));
    };
    if args.tasks || !args.task_rmax.is_empty() {
        return Err(Error::Usage(
            "--tasks and --task-rmax group run directories; give run directories".into(),
        ));
    }
    let config = diversity::load_file(diversity)?;
    let archives: Vec<Archive> = args
        .archives
        .iter()
        .map(|p| score::read(p))
        .collect::<Result<_, _>>()?;
    let selections: Vec<Option<Vec<String>>> = match (&args.bd, args.per_bd) {
        (_, true) => archives.first().map_or(Vec::new(), |a| {
            a.bd_names.iter().map(|n| Some(vec![n.clone()])).collect()
        }),
        (Some(b), false) => vec![Some(b.split(',').map(|n| n.trim().to_string()).collect())],
        (None, false) => vec![None],
    };
    let mut parts = Vec::new();
    for sel in &selections {
        let chosen: Vec<Archive> = match sel {
            Some(names) => args
                .archives
                .iter()
                .zip(&archives)
                .map(|(p, a)| {
                    score::select_bds(a, names)
                        .map_err(|m| Error::Invalid(format!("{}: {m}", p.display())))
                })
                .collect::<Result<_, _>>()?,
            None => archives.clone(),
        };
        // One plot per BD table: `out-BD.svg`.
        let plot = match (&args.plot, sel, selections.len() > 1) {
            (Some(p), Some(names), true) => Some(super::score_runs::with_suffix(
                p,
                &format!("-{}", super::score_runs::sanitize(&names.join("+"))),
            )),
            (p, ..) => p.clone(),
        };
        parts.push((
            sel,
            score_archives(args, &config, &chosen, plot.as_deref())?,
        ));
    }
    Ok(match (args.format, parts.as_slice()) {
        (_, [(None, out)]) => out.clone(),
        (Format::Json, _) => {
            let items: Vec<String> = parts
                .iter()
                .map(|(sel, out)| {
                    let names = serde_json::to_string(sel).unwrap_or_default();
                    format!("{{\"bds\": {names}, \"score\": {}}}", out.trim_end())
                })
                .collect();
            format!("[\n{}\n]\n", items.join(",\n"))
        }
        (Format::Table, _) => parts
            .iter()
            .map(|(sel, out)| {
                let names = sel.as_ref().map_or(String::new(), |n| n.join(", "));
                format!("BD: {names}\n{out}")
            })
            .collect::<Vec<_>>()
            .join("\n"),
    })
}

/// The number of distinct agents in an archive: the default N.
pub(super) fn agents(archive: &Archive) -> usize {
    let mut agents: Vec<u64> = archive.records.iter().map(|r| r.agent).collect();
    agents.sort_unstable();
    agents.dedup();
    agents.len().max(1)
}

/// Today's `qsd score ARCHIVE...`: every archive over the same intervals.
fn score_archives(
    args: &ScoreArgs,
    config: &diversity::LoadedConfig,
    archives: &[Archive],
    plot: Option<&Path>,
) -> Result<String, Error> {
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
    for (path, archive) in args.archives.iter().zip(archives) {
        let measure = config.build(&archive.bd_names)?;
        let population = args.population.unwrap_or_else(|| agents(archive));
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
    if let Some(plot) = plot {
        let series: Vec<(String, QsdScore)> = results
            .iter()
            .map(|(p, _, s)| (legend_name(p), s.clone()))
            .collect();
        let svg = score::render_svg(&series).map_err(Error::Invalid)?;
        score::write_atomic(plot, svg.as_bytes())?;
    }
    Ok(match args.format {
        Format::Json => json(&results),
        Format::Table => table(args, &results),
    })
}

/// The legend name of an archive: its run directory's name for a run's
/// `archive.jsonl` (every run's archive has that name), else the file stem.
fn legend_name(p: &Path) -> String {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned());
    let dir = p
        .parent()
        .and_then(Path::file_name)
        .map(|s| s.to_string_lossy().into_owned());
    match (stem, dir) {
        (Some(s), Some(d)) if s == "archive" => d,
        (Some(s), _) => s,
        (None, _) => p.display().to_string(),
    }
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
