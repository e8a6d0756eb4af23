//! `qsd report RUN_DIR... --out DIR`: one self-contained HTML page of a
//! comparison (`DIR/index.html`): the runs scored as `qsd score RUN_DIR...`
//! scores them (its tables, `--plot` curves and `--map` maps), and the
//! most diverse population the score drew in the top quality intervals of
//! each method, each checkpoint played and rendered as `qsd render` does
//! (docs/render.md).

use super::play::Fail;
use super::score::{self as score_cli, figures, GroupBy, ScoreArgs};
use crate::env::{self, EnvOptions};
use crate::render::{self, Play};
use crate::report::{self, GalleryItem, Report, RunFiles};
use crate::score::Reduce;
use crate::train::policy::Policy;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run directories to compare (grouped by method, as `qsd score`).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// The directory to write (`index.html` in it); must not exist unless --force.
    #[arg(long)]
    pub out: PathBuf,
    /// Replace --out if it is an earlier report (a directory holding only index.html).
    #[arg(long)]
    pub force: bool,
    /// The diversity measure [default: the first run's config.yaml].
    #[arg(long)]
    pub diversity: Option<PathBuf>,
    /// Runs of several envs or specs: one column group per task.
    #[arg(long)]
    pub tasks: bool,
    #[arg(long, value_enum, default_value_t = GroupBy::Method)]
    pub group_by: GroupBy,
    /// M, the number of equal quality intervals.
    #[arg(long, default_value_t = 10)]
    pub intervals: usize,
    #[arg(long, allow_negative_numbers = true)]
    pub rmax: Option<f64>,
    #[arg(long, allow_negative_numbers = true)]
    pub rmin: Option<f64>,
    /// N, the population size per sample [default: the distinct agents of each run].
    #[arg(long)]
    pub population: Option<usize>,
    #[arg(long, default_value_t = 100)]
    pub samples: usize,
    /// Seed of the score's sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The gallery shows this many of each method's top quality intervals (0: none).
    #[arg(long, default_value_t = 3)]
    pub gallery_intervals: usize,
    /// Steps each gallery episode plays at most.
    #[arg(long, default_value_t = 400)]
    pub gallery_steps: usize,
    /// Keep every N-th frame of a gallery episode.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Seed of each gallery episode, as `qsd render --seed`.
    #[arg(long, default_value_t = 0)]
    pub play_seed: u64,
}

pub fn run(args: Args) -> ExitCode {
    super::play::exit(report_cmd(&args))
}

fn report_cmd(args: &Args) -> Result<String, Fail> {
    check_out_dir(&args.out, args.force)?;
    if args.gallery_steps == 0 || args.every == 0 {
        return Err((2, "--gallery-steps and --every must be at least 1".into()));
    }
    let sargs = score_args(args);
    let fail = |e: score_cli::Error| (e.exit_code(), e.to_string());
    let c = score_cli::compare(&sargs).map_err(fail)?;
    let caption = |kind: &str, suffix: &str| match suffix {
        "" => kind.to_string(),
        s => format!("{kind} ({})", s.trim_start_matches('-')),
    };
    let curves = figures::plots(&c).map_err(fail)?;
    let maps = figures::maps(&c).map_err(fail)?;
    let picks = figures::picks(&c).map_err(fail)?;
    let (gallery, gallery_note) = gallery(args, &top_intervals(picks, args.gallery_intervals));
    let page = Report {
        title: format!("qsd report: {} runs", args.runs.len()),
        tables: c.text(&sargs),
        curves: curves
            .iter()
            .map(|(s, svg)| (caption("Div per interval", s), svg.clone()))
            .collect(),
        maps: maps
            .iter()
            .map(|(s, svg)| (caption("BD map", s), svg.clone()))
            .collect(),
        gallery,
        gallery_note,
        runs: args.runs.iter().map(|d| run_files(d)).collect(),
    };
    let html = report::html(&page);
    write_dir(&args.out, &html)?;
    let shown = page.gallery.len();
    Ok(format!(
        "{} runs -> {} ({} bytes, {shown} gallery episodes)",
        args.runs.len(),
        args.out.join("index.html").display(),
        html.len()
    ))
}

/// The score's flags as `qsd score RUN_DIR...` would take them.
fn score_args(a: &Args) -> ScoreArgs {
    ScoreArgs {
        archives: a.runs.clone(),
        diversity: a.diversity.clone(),
        tasks: a.tasks,
        task_rmax: Vec::new(),
        bd: None,
        per_bd: false,
        group_by: a.group_by,
        intervals: a.intervals,
        rmax: a.rmax,
        rmin: a.rmin,
        population: a.population,
        samples: a.samples,
        reduce: Reduce::Mean,
        seed: a.seed,
        plot: None,
        map: None,
        format: score_cli::Format::Table,
    }
}

/// Of each (task, method), the picks of its `k` highest intervals that hold any.
fn top_intervals(picks: Vec<figures::Pick>, k: usize) -> Vec<figures::Pick> {
    let mut keep: Vec<(String, String, f64)> = Vec::new();
    let mut by_group: Vec<(String, String, Vec<f64>)> = Vec::new();
    for p in &picks {
        match by_group
            .iter_mut()
            .find(|g| g.0 == p.task && g.1 == p.method)
        {
            Some(g) if !g.2.contains(&p.interval.0) => g.2.push(p.interval.0),
            Some(_) => {}
            None => by_group.push((p.task.clone(), p.method.clone(), vec![p.interval.0])),
        }
    }
    for (task, method, mut los) in by_group {
        los.sort_by(|a, b| b.total_cmp(a));
        keep.extend(
            los.into_iter()
                .take(k)
                .map(|lo| (task.clone(), method.clone(), lo)),
        );
    }
    let mut out: Vec<figures::Pick> = picks
        .into_iter()
        .filter(|p| {
            keep.iter()
                .any(|(t, m, lo)| *t == p.task && *m == p.method && *lo == p.interval.0)
        })
        .collect();
    // Highest interval first within each method.
    out.sort_by(|a, b| {
        (&a.task, &a.method)
            .cmp(&(&b.task, &b.method))
            .then(b.interval.0.total_cmp(&a.interval.0))
    });
    out
}

/// Plays and renders every pick; a pick that cannot be rendered (an env
/// not in this build, a checkpoint gone) is left out and said in the note.
fn gallery(args: &Args, picks: &[figures::Pick]) -> (Vec<GalleryItem>, Option<String>) {
    let mut items = Vec::new();
    let mut failed: Vec<String> = Vec::new();
    for p in picks {
        match render_pick(args, p) {
            Ok(item) => items.push(item),
            Err((_, m)) => failed.push(m),
        }
    }
    let note = match (picks.is_empty(), failed.first()) {
        (true, _) => {
            Some("No interval holds a checkpoint to show (or --gallery-intervals is 0).".into())
        }
        (false, Some(first)) => {
            eprintln!(
                "warning: {} gallery episodes not rendered; the first: {first}",
                failed.len()
            );
            Some(format!(
                "{} of {} episodes could not be rendered; the first: {first}",
                failed.len(),
                picks.len()
            ))
        }
        (false, None) => None,
    };
    (items, note)
}

fn render_pick(args: &Args, p: &figures::Pick) -> Result<GalleryItem, Fail> {
    let r = &p.record;
    let ck = r.checkpoint.as_ref().ok_or_else(|| {
        (
            1,
            format!(
                "{}: agent {} at step {} has no checkpoint",
                p.run.display(),
                r.agent,
                r.step
            ),
        )
    })?;
    let policy = Policy::load(&p.run.join(ck)).map_err(|m| (2, m))?;
    let opts = policy.env_options(&EnvOptions::default());
    let mut env = env::make(policy.env_id(), &opts).map_err(|e| (1, e.to_string()))?;
    let how = Play {
        seed: args.play_seed,
        episodes: 1,
        max_steps: args.gallery_steps,
        greedy: false,
        every: args.every,
    };
    let played = render::episode(policy, env.as_mut(), &how)?;
    let mut gif = Vec::new();
    render::encode::gif(&mut gif, &played.frames, 4).map_err(|m| (1, m))?;
    let ret = played.returns.first().copied().unwrap_or(0.0);
    let bd = played
        .bds
        .first()
        .map_or(String::new(), |b| render::caption(&played.bd_names, b));
    Ok(GalleryItem {
        task: p.task.clone(),
        method: p.method.clone(),
        interval: format!("[{:.3}, {:.3}]", p.interval.0, p.interval.1),
        archived: format!(
            "agent {} step {}: quality {:.3}; archived BD {}",
            r.agent,
            r.step,
            r.quality,
            render::caption(&p.bd_names, &r.bd)
        ),
        played: format!(
            "this episode ({} steps): return {ret:.3}; BD {bd}",
            played.steps
        ),
        gif,
    })
}

fn run_files(dir: &Path) -> RunFiles {
    let read = |name: &str| {
        std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| format!("({name}: {e})"))
    };
    RunFiles {
        dir: dir.display().to_string(),
        config: read("config.yaml"),
        spec: read("spec.bd"),
    }
}

/// The output directory's parent must exist; the directory itself must
/// not, unless --force and it is an earlier report.
fn check_out_dir(out: &Path, force: bool) -> Result<(), Fail> {
    let o = out.display();
    let parent = out.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(d) = parent.filter(|d| !d.is_dir()) {
        return Err((
            2,
            format!("--out {o}: the directory {} does not exist", d.display()),
        ));
    }
    if !out.exists() {
        return Ok(());
    }
    if !force {
        return Err((2, format!("--out {o} exists; give --force to replace it")));
    }
    if !is_report(out) {
        return Err((
            2,
            format!("--out {o} is not an earlier report (a directory holding only index.html); not replacing it"),
        ));
    }
    Ok(())
}

fn is_report(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    let names: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.file_name()))
        .collect();
    names.len() == 1 && names[0] == "index.html"
}

/// Writes `DIR/index.html` into a temporary sibling directory, then moves
/// it into place (an earlier report out of the way first), so an
/// interrupted run leaves the old report or the new one.
fn write_dir(out: &Path, html: &str) -> Result<(), Fail> {
    let io = |p: &Path, e: std::io::Error| (2u8, format!("{}: {e}", p.display()));
    let parent = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let tmp = tempfile::Builder::new()
        .prefix(crate::fsio::TMP_PREFIX)
        .tempdir_in(parent)
        .map_err(|e| io(parent, e))?;
    let index = tmp.path().join("index.html");
    crate::fsio::write_atomic(&index, html.as_bytes()).map_err(|e| io(&index, e))?;
    let old = tempfile::Builder::new()
        .prefix(crate::fsio::TMP_PREFIX)
        .tempdir_in(parent)
        .map_err(|e| io(parent, e))?;
    if out.exists() {
        std::fs::rename(out, old.path().join("report")).map_err(|e| io(out, e))?;
    }
    std::fs::rename(tmp.keep(), out).map_err(|e| io(out, e))?;
    Ok(())
}
