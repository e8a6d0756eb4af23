//! `qsd score ARCHIVE...`: every archive file scored over the same
//! intervals, one report per BD selection.

use super::select::{self, Selection};
use super::{agents, fmt_num, Error, Format, ScoreArgs};
use crate::diversity;
use crate::score::{self, Archive, QsdScore, Reduce, ScoreParams};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub(super) fn execute(args: &ScoreArgs) -> Result<String, Error> {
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
    let first = archives.first().map_or(&[][..], |a| &a.bd_names[..]);
    let selections = select::selections(args, first)?;
    let mut parts = Vec::new();
    for sel in &selections {
        let chosen: Vec<Archive> = args
            .archives
            .iter()
            .zip(&archives)
            .map(|(p, a)| select::apply(a, sel, p))
            .collect::<Result<_, _>>()?;
        // One plot per BD table: `out-BD.svg`.
        let suffix = select::plot_suffix(sel, selections.len());
        let with = |p: &Option<PathBuf>| p.as_deref().map(|p| select::with_suffix(p, &suffix));
        let out = score_archives(args, &config, &chosen, (with(&args.plot), with(&args.map)))?;
        parts.push((sel, out));
    }
    Ok(combine(args.format, &parts))
}

/// One report per selection, joined: as is for all BDs, else each labelled
/// with its BDs (a JSON list of `{"bds", "score"}`, or a `BD:` line).
fn combine(format: Format, parts: &[(&Selection, String)]) -> String {
    match (format, parts) {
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
    }
}

/// Today's `qsd score ARCHIVE...`: every archive over the same intervals.
fn score_archives(
    args: &ScoreArgs,
    config: &diversity::LoadedConfig,
    archives: &[Archive],
    (plot, map): (Option<PathBuf>, Option<PathBuf>),
) -> Result<String, Error> {
    // One range for all, so the archives share their intervals and can be compared.
    let qualities: Vec<f64> = archives
        .iter()
        .flat_map(|a| a.records.iter().map(|r| r.quality))
        .collect();
    let (rmin, rmax) = super::quality_range(
        args.rmin,
        args.rmax,
        &qualities,
        "the archives",
        "--rmin and --rmax",
    )?;
    let mut results = Vec::new();
    for (path, archive) in args.archives.iter().zip(archives) {
        let measure = config.build(&archive.bd_names)?;
        let population = args.population.unwrap_or_else(|| agents(archive));
        let params = ScoreParams {
            intervals: args.intervals,
            rmin,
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
        score::write_atomic(&plot, svg.as_bytes())?;
    }
    if let Some(map) = map {
        let panels: Vec<score::MapPanel> = results
            .iter()
            .zip(archives)
            .map(|((p, _, s), a)| score::MapPanel {
                name: legend_name(p),
                bd_names: &a.bd_names,
                records: &a.records,
                score: s,
            })
            .collect();
        let svg = score::render_map(&panels).map_err(Error::Invalid)?;
        score::write_atomic(&map, svg.as_bytes())?;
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
