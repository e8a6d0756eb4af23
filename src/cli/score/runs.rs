//! `qsd score RUN_DIR...`: the paper's tables (Tables 1–2) from run
//! directories — runs grouped by method (their `config.yaml`), aggregated over
//! seeds with one R_max per task, "#step" from `metrics.jsonl`, the per-BD
//! decomposition (B.3), and the Div-per-interval plot with ± std bands.

use super::select::{self, Selection};
use super::{agents, fmt_num, Error, Format, GroupBy, ScoreArgs};
use crate::diversity::{self, LoadedConfig};
use crate::score::{self, MethodRow, Run, RunScore, ScoreParams, Stat};
use std::fmt::Write as _;
use std::path::Path;

/// One task: runs of one env and one spec, scored with one R_max.
pub(super) struct Task {
    pub(super) label: String,
    env_id: String,
    pub(super) runs: Vec<usize>,
    rmin: f64,
    rmax: f64,
}

/// A table: every task scored on one selection of BDs.
pub(super) struct Table {
    pub(super) bds: Selection,
    /// (task index, each run's score in the task's run order, method rows).
    pub(super) tasks: Vec<(usize, Vec<RunScore>, Vec<MethodRow>)>,
}

/// Run directories scored as `qsd score RUN_DIR...` scores them: what its
/// tables, plots and maps (and `qsd report`) are made from.
pub(crate) struct Comparison {
    pub(super) runs: Vec<Run>,
    pub(super) tasks: Vec<Task>,
    pub(super) tables: Vec<Table>,
}

pub(super) fn execute(args: &ScoreArgs) -> Result<String, Error> {
    let c = compare(args)?;
    if let Some(plot) = &args.plot {
        for (suffix, svg) in super::figures::plots(&c)? {
            score::write_atomic(&select::with_suffix(plot, &suffix), svg.as_bytes())?;
        }
    }
    if let Some(map) = &args.map {
        for (suffix, svg) in super::figures::maps(&c)? {
            score::write_atomic(&select::with_suffix(map, &suffix), svg.as_bytes())?;
        }
    }
    Ok(match args.format {
        Format::Json => json(&c.runs, &c.tasks, &c.tables),
        Format::Table => text(args, &c.tasks, &c.tables),
    })
}

impl Comparison {
    /// The tables as `qsd score` prints them (Markdown).
    pub(crate) fn text(&self, args: &ScoreArgs) -> String {
        text(args, &self.tasks, &self.tables)
    }
}

/// Reads and scores the run directories of `args`.
pub(super) fn compare(args: &ScoreArgs) -> Result<Comparison, Error> {
    let mut runs: Vec<Run> = args
        .archives
        .iter()
        .map(|p| score::read_run(p))
        .collect::<Result<_, _>>()?;
    if args.group_by == GroupBy::Name {
        for r in &mut runs {
            r.method = group_name(&r.dir);
        }
    }
    let mut tasks = group_tasks(&runs, args.tasks)?;
    for t in &mut tasks {
        let qualities: Vec<f64> = t
            .runs
            .iter()
            .flat_map(|&i| runs[i].archive.records.iter().map(|r| r.quality))
            .collect();
        let what = format!("the runs of `{}`", t.label);
        let flags = "--rmin and --rmax (or --task-rmax ENV=VALUE)";
        (t.rmin, t.rmax) =
            super::quality_range(args.rmin, task_rmax(args, t)?, &qualities, &what, flags)?;
    }
    let config = match &args.diversity {
        Some(p) => diversity::load_file(p)?,
        None => diversity::load_file(&runs[0].dir.join("config.yaml"))?,
    };
    for run in &runs {
        if let Err(m) = &run.quality {
            eprintln!(
                "note: {m}: no #step for {}; its scores are still given",
                run.dir.display()
            );
        }
    }
    let mut tables = Vec::new();
    for bds in select::selections(args, &runs[0].archive.bd_names)? {
        let mut scored = Vec::new();
        for (k, t) in tasks.iter().enumerate() {
            let rs = score_task(args, &config, t, &runs, &bds)?;
            let rows = score::by_method(&rs);
            scored.push((k, rs, rows));
        }
        tables.push(Table { bds, tasks: scored });
    }
    Ok(Comparison {
        runs,
        tasks,
        tables,
    })
}

/// A run directory's name without its trailing `-sN` (seed) suffix.
fn group_name(dir: &Path) -> String {
    let name = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    match name.rsplit_once("-s") {
        Some((head, seed)) if !seed.is_empty() && seed.bytes().all(|b| b.is_ascii_digit()) => {
            head.to_string()
        }
        _ => name,
    }
}

/// The key that tells tasks apart: the env, and the spec's text (or the BD
/// names for a run directory without `spec.bd`).
fn task_key(r: &Run) -> (String, String) {
    let spec = r
        .spec
        .as_ref()
        .map_or_else(|| r.archive.bd_names.join(","), |s| s.trim().to_string());
    (r.env_id.clone(), spec)
}

fn group_tasks(runs: &[Run], several: bool) -> Result<Vec<Task>, Error> {
    let mut tasks: Vec<(Task, (String, String))> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let key = task_key(r);
        match tasks.iter_mut().find(|(_, k)| *k == key) {
            Some((t, _)) => t.runs.push(i),
            None => {
                if let (false, Some((t, _))) = (several, tasks.first()) {
                    return Err(Error::Invalid(different_tasks(&runs[t.runs[0]], r)));
                }
                tasks.push((
                    Task {
                        label: r.env_id.clone(),
                        env_id: r.env_id.clone(),
                        runs: vec![i],
                        rmin: f64::NAN,
                        rmax: f64::NAN,
                    },
                    key,
                ));
            }
        }
    }
    // Two specs on one env: number them so the column groups differ (the
    // header line names each task's spec).
    let mut out: Vec<Task> = tasks.into_iter().map(|(t, _)| t).collect();
    for k in 0..out.len() {
        let before = out[..k]
            .iter()
            .filter(|t| t.env_id == out[k].env_id)
            .count();
        let same = out.iter().filter(|t| t.env_id == out[k].env_id).count();
        if same > 1 {
            out[k].label = format!("{} #{}", out[k].env_id, before + 1);
        }
    }
    Ok(out)
}

fn different_tasks(a: &Run, b: &Run) -> String {
    let what = |r: &Run| {
        let spec = if r.spec.is_some() {
            r.dir.join("spec.bd").display().to_string()
        } else {
            format!("BDs {}", r.archive.bd_names.join(", "))
        };
        format!("{} (env `{}`, spec {spec})", r.dir.display(), r.env_id)
    };
    let differ = if a.env_id != b.env_id {
        "envs"
    } else {
        "specs"
    };
    format!(
        "{} and {} are runs of different {differ}; one table compares runs of one env and one spec \
         (hint: pass --tasks to score each task in its own column group)",
        what(a),
        what(b)
    )
}

/// R_max of a task when given: `--task-rmax ENV=VALUE`, else `--rmax`
/// (without either, the best quality in the task's archives, shared by all
/// its methods as in the paper: [`super::quality_range`]).
fn task_rmax(args: &ScoreArgs, t: &Task) -> Result<Option<f64>, Error> {
    for kv in &args.task_rmax {
        let (env, v) = kv.split_once('=').ok_or_else(|| {
            Error::Usage(format!(
                "--task-rmax `{kv}`: expected ENV=VALUE, e.g. testbed/tunnel=150"
            ))
        })?;
        if env == t.env_id {
            return v
                .trim()
                .parse::<f64>()
                .map(Some)
                .map_err(|_| Error::Usage(format!("--task-rmax `{kv}`: `{v}` is not a number")));
        }
    }
    Ok(args.rmax)
}

fn score_task(
    args: &ScoreArgs,
    config: &LoadedConfig,
    t: &Task,
    runs: &[Run],
    bds: &Selection,
) -> Result<Vec<RunScore>, Error> {
    let mut out = Vec::new();
    for &i in &t.runs {
        let run = &runs[i];
        let archive = select::apply(&run.archive, bds, &run.dir)?;
        let measure = config.build(&archive.bd_names)?;
        let params = ScoreParams {
            intervals: args.intervals,
            rmin: t.rmin,
            rmax: t.rmax,
            population: args.population.unwrap_or_else(|| agents(&archive)),
            samples: args.samples,
            reduce: args.reduce,
            seed: args.seed,
        };
        let s = score::score(&archive.records, &measure, &params)
            .map_err(|e| Error::Invalid(format!("{}: {e}", run.dir.display())))?;
        let threshold = score::up_the_range(t.rmin, t.rmax, 0.9);
        out.push(RunScore {
            dir: run.dir.clone(),
            method: run.method.clone(),
            seed: run.seed,
            score: s,
            steps: run
                .quality
                .as_ref()
                .map(|q| score::steps_to_reach(q, threshold))
                .map_err(Clone::clone),
        });
    }
    Ok(out)
}

/// How "#step"'s threshold is measured ([`score::up_the_range`]).
fn threshold_name(t: &Task) -> String {
    match t.rmax > 0.0 {
        true => "0.9 R_max".into(),
        false => format!("R_min + 0.9 (R_max − R_min), R_min {}", fmt_num(t.rmin)),
    }
}

fn ms(s: &Stat) -> String {
    format!("{:.3} ± {:.3}", s.mean, s.std)
}

/// "#step" in thousands of env steps per agent, as the paper's tables.
fn steps_cell(row: &MethodRow) -> String {
    let st = &row.steps;
    match (&st.reached, st.runs_with_metrics) {
        (_, 0) => "n/a".into(),
        (None, _) => "—".into(),
        (Some(s), with) => {
            let cell = format!("{:.1} ± {:.1}", s.mean / 1e3, s.std / 1e3);
            if s.n < with {
                format!("{cell} ({}/{with} reached)", s.n)
            } else {
                cell
            }
        }
    }
}

fn text(args: &ScoreArgs, tasks: &[Task], tables: &[Table]) -> String {
    let mut out = String::new();
    for (n, table) in tables.iter().enumerate() {
        if n > 0 {
            out.push('\n');
        }
        if let Some(b) = &table.bds {
            let _ = writeln!(out, "BD: {}", b.join(", "));
        }
        for &(k, ref rs, _) in &table.tasks {
            let t = &tasks[k];
            let spec = rs.first().map_or(String::new(), |r| {
                r.dir.join("spec.bd").display().to_string()
            });
            let _ = writeln!(
                out,
                "{}: spec {spec}, R_max {}, M = {}, {} runs; #step: env steps per agent until the mean quality reaches {} = {}",
                t.label,
                fmt_num(t.rmax),
                args.intervals,
                rs.len(),
                threshold_name(t),
                fmt_num(score::up_the_range(t.rmin, t.rmax, 0.9))
            );
        }
        let several = table.tasks.len() > 1;
        let prefix = |k: usize| {
            if several {
                format!("{}: ", tasks[k].label)
            } else {
                String::new()
            }
        };
        let mut head = String::from("| method |");
        let mut rule = String::from("|---|");
        for &(k, ..) in &table.tasks {
            let p = prefix(k);
            let _ = write!(
                head,
                " {p}runs | {p}score > 0 % | {p}score > 60 % | {p}#step (k) |"
            );
            rule.push_str("---|---|---|---|");
        }
        let _ = writeln!(out, "{head}\n{rule}");
        for method in method_order(table) {
            let mut line = format!("| {method} |");
            for (_, _, rows) in &table.tasks {
                match rows.iter().find(|r| r.method == method) {
                    Some(r) => {
                        let _ = write!(
                            line,
                            " {} | {} | {} | {} |",
                            r.runs,
                            ms(&r.qsd_score),
                            ms(&r.qsd_score_above_60),
                            steps_cell(r)
                        );
                    }
                    None => line.push_str(" 0 | — | — | — |"),
                }
            }
            let _ = writeln!(out, "{line}");
        }
    }
    out
}

/// Every method of a table, in order of first appearance over its tasks.
fn method_order(table: &Table) -> Vec<String> {
    let mut order: Vec<String> = Vec::new();
    for (_, _, rows) in &table.tasks {
        for r in rows {
            if !order.contains(&r.method) {
                order.push(r.method.clone());
            }
        }
    }
    order
}

#[derive(serde::Serialize)]
struct JsonRun<'a> {
    dir: String,
    method: &'a str,
    seed: Option<u64>,
    qsd_score: f64,
    qsd_score_above_60: f64,
    /// Env steps per agent until 0.9 R_max; null when never reached.
    steps_to_threshold: Option<u64>,
    /// Why there is no "#step" (no readable metrics.jsonl).
    #[serde(skip_serializing_if = "Option::is_none")]
    steps_error: Option<&'a str>,
    intervals: &'a [score::IntervalScore],
    /// An archive method's QD metrics at the run's last metrics line.
    #[serde(skip_serializing_if = "Option::is_none")]
    qd: Option<&'a serde_json::Value>,
}

fn json(runs: &[Run], tasks: &[Task], tables: &[Table]) -> String {
    let qd_of = |dir: &Path| {
        runs.iter()
            .find(|r| r.dir == dir)
            .and_then(|r| r.qd.as_ref())
    };
    let v: Vec<serde_json::Value> = tables
        .iter()
        .map(|table| {
            let ts: Vec<serde_json::Value> = table
                .tasks
                .iter()
                .map(|(k, rs, rows)| {
                    let t = &tasks[*k];
                    let runs: Vec<JsonRun> = rs
                        .iter()
                        .map(|r| JsonRun {
                            dir: r.dir.display().to_string(),
                            method: &r.method,
                            seed: r.seed,
                            qsd_score: r.score.qsd_score,
                            qsd_score_above_60: r.score.qsd_score_above_60,
                            steps_to_threshold: r.steps.as_ref().ok().copied().flatten(),
                            steps_error: r.steps.as_ref().err().map(String::as_str),
                            intervals: &r.score.intervals,
                            qd: qd_of(&r.dir),
                        })
                        .collect();
                    serde_json::json!({
                        "task": t.label, "env": t.env_id, "rmin": t.rmin, "rmax": t.rmax,
                        "threshold": score::up_the_range(t.rmin, t.rmax, 0.9), "methods": rows, "runs": runs,
                    })
                })
                .collect();
            serde_json::json!({"bds": table.bds, "tasks": ts})
        })
        .collect();
    // Finite numbers and strings only: serialisation cannot fail.
    serde_json::to_string_pretty(&serde_json::json!({ "tables": v })).unwrap_or_default() + "\n"
}
