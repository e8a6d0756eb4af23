//! The figures of a [`Comparison`]: the Div-per-interval plots with their
//! bands (`--plot`), the BD maps (`--map`), and the populations the score
//! picked (`qsd report`'s gallery), each from the scores already computed.

use super::runs::{Comparison, Table, Task};
use super::{select, Error};
use crate::score::{self, Archive, Record};
use std::path::PathBuf;

/// One SVG per task and BD selection, with its file-name suffix: none for
/// one, `-TASK` / `-BD` for several.
pub(crate) type Figures = Vec<(String, String)>;

fn file_suffix(tasks: &[Task], k: usize, table: &Table, tables: usize) -> String {
    let mut suffix = String::new();
    if tasks.len() > 1 {
        suffix.push('-');
        suffix.push_str(&select::sanitize(&tasks[k].label));
    }
    suffix + &select::plot_suffix(&table.bds, tables)
}

/// Div per quality interval, one line per method with ± std over its seeds.
pub(crate) fn plots(c: &Comparison) -> Result<Figures, Error> {
    let mut out = Vec::new();
    for table in &c.tables {
        for (k, _, rows) in &table.tasks {
            let curves: Vec<score::Curve> = rows
                .iter()
                .map(|r| score::Curve {
                    name: format!("{} ({} runs)", r.method, r.runs),
                    points: r
                        .intervals
                        .iter()
                        .map(|i| ((i.lo + i.hi) / 2.0, i.div.mean, i.div.std))
                        .collect(),
                })
                .collect();
            let svg = score::render_curves(&curves).map_err(Error::Invalid)?;
            out.push((file_suffix(&c.tasks, *k, table, c.tables.len()), svg));
        }
    }
    Ok(out)
}

/// Each task's runs on the BDs a table scores (the same selection, so the
/// score's picked indices point into these records).
fn selected(c: &Comparison, table: &Table, k: usize) -> Result<Vec<Archive>, Error> {
    c.tasks[k]
        .runs
        .iter()
        .map(|&i| select::apply(&c.runs[i].archive, &table.bds, &c.runs[i].dir))
        .collect()
}

/// One map per task and table: a block per run.
pub(crate) fn maps(c: &Comparison) -> Result<Figures, Error> {
    let mut out = Vec::new();
    for table in &c.tables {
        for (k, scores, _) in &table.tasks {
            let chosen = selected(c, table, *k)?;
            let panels: Vec<score::MapPanel> = scores
                .iter()
                .zip(&chosen)
                .map(|(rs, a)| score::MapPanel {
                    name: rs.dir.display().to_string(),
                    bd_names: &a.bd_names,
                    records: &a.records,
                    score: &rs.score,
                })
                .collect();
            let svg = score::render_map(&panels).map_err(Error::Invalid)?;
            out.push((file_suffix(&c.tasks, *k, table, c.tables.len()), svg));
        }
    }
    Ok(out)
}

/// One checkpoint of the most diverse population the score drew in an
/// interval, with the BDs it was scored on.
pub(crate) struct Pick {
    pub task: String,
    pub method: String,
    pub run: PathBuf,
    /// The interval's bounds.
    pub interval: (f64, f64),
    pub bd_names: Vec<String>,
    pub record: Record,
}

/// The picked checkpoints of the first table (all BDs, or the first
/// selection), of each method's first run, in each interval.
pub(crate) fn picks(c: &Comparison) -> Result<Vec<Pick>, Error> {
    let mut out = Vec::new();
    let Some(table) = c.tables.first() else {
        return Ok(out);
    };
    for (k, scores, _) in &table.tasks {
        let chosen = selected(c, table, *k)?;
        let mut seen: Vec<&str> = Vec::new();
        for (rs, a) in scores.iter().zip(&chosen) {
            if seen.contains(&rs.method.as_str()) {
                continue;
            }
            seen.push(&rs.method);
            for iv in &rs.score.intervals {
                out.extend(iv.picked.iter().map(|&i| Pick {
                    task: c.tasks[*k].label.clone(),
                    method: rs.method.clone(),
                    run: rs.dir.clone(),
                    interval: (iv.lo, iv.hi),
                    bd_names: a.bd_names.clone(),
                    record: a.records[i].clone(),
                }));
            }
        }
    }
    Ok(out)
}
