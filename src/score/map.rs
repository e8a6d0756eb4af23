//! BD maps of archives (`qsd score --map`, `qsd report`): the archived
//! checkpoints in BD space, coloured by quality (viridis over the score's
//! `[rmin, rmax]`), one panel per quality interval with the population the
//! QSD score picked there ([`IntervalScore::picked`]) ringed in black.
//!
//! Two BDs: a scatter per interval, and above them a pyribs-style grid of
//! the best quality per cell over all intervals. One BD: the BD against
//! quality. More: parallel coordinates (each BD scaled to its own range
//! over the archive). Points are small and translucent so that thousands
//! stay readable; the picked ones are drawn last, on top.

use super::archive::Record;
use super::qsd::{IntervalScore, QsdScore};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;

/// One archive to map: its name, BD names, records and their score.
pub struct MapPanel<'a> {
    pub name: String,
    pub bd_names: &'a [String],
    pub records: &'a [Record],
    pub score: &'a QsdScore,
}

const WIDTH: u32 = 1000;
const OVERVIEW_H: u32 = 360;
const FACET_COLS: usize = 5;
const FACET_H: u32 = 210;
const TITLE_H: u32 = 40;
/// Cells per side of the best-quality grid.
const GRID: usize = 20;

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;
type DrawResult = Result<(), DrawingAreaErrorKind<std::io::Error>>;

/// The maps of `panels`, one block under the other, as an SVG string.
pub fn render_map(panels: &[MapPanel]) -> Result<String, String> {
    let heights: Vec<u32> = panels.iter().map(block_height).collect();
    let total = heights.iter().sum::<u32>().max(1);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, total)).into_drawing_area();
        root.fill(&WHITE).map_err(fail)?;
        let mut rest = root.clone();
        for (p, h) in panels.iter().zip(&heights) {
            let (block, below) = rest.split_vertically(*h);
            draw_block(&block, p).map_err(fail)?;
            rest = below;
        }
        root.present().map_err(fail)?;
    }
    Ok(svg)
}

fn fail(e: impl std::fmt::Display) -> String {
    format!("cannot draw the BD map: {e}")
}

fn facet_rows(p: &MapPanel) -> u32 {
    p.score.intervals.len().div_ceil(FACET_COLS) as u32
}

fn block_height(p: &MapPanel) -> u32 {
    TITLE_H + OVERVIEW_H + facet_rows(p) * FACET_H
}

/// The quality range the colours span: the score's intervals.
fn quality_range(s: &QsdScore) -> (f64, f64) {
    let lo = s.intervals.first().map_or(0.0, |i| i.lo);
    let hi = s.intervals.last().map_or(1.0, |i| i.hi);
    (lo, if hi > lo { hi } else { lo + 1.0 })
}

fn colour(q: f64, (lo, hi): (f64, f64)) -> RGBColor {
    if !(lo..=hi).contains(&q) {
        return RGBColor(170, 170, 170);
    }
    ViridisRGB::get_color_normalized(q, lo, hi)
}

/// Each BD's range over the records, widened when flat.
fn bd_ranges(p: &MapPanel) -> Vec<(f64, f64)> {
    (0..p.bd_names.len())
        .map(|j| {
            let vals = p.records.iter().map(|r| r.bd[j]);
            let lo = vals.clone().fold(f64::INFINITY, f64::min);
            let hi = vals.fold(f64::NEG_INFINITY, f64::max);
            match (lo.is_finite(), hi > lo) {
                (false, _) => (0.0, 1.0),
                (true, false) => (lo - 0.5, lo + 0.5),
                (true, true) => {
                    let pad = 0.04 * (hi - lo);
                    (lo - pad, hi + pad)
                }
            }
        })
        .collect()
}

fn draw_block(area: &Area, p: &MapPanel) -> DrawResult {
    let (title, body) = area.split_vertically(TITLE_H);
    let what = match p.bd_names.len() {
        1 => "BD against quality",
        2 => "BD scatter",
        _ => "parallel coordinates",
    };
    title.titled(
        &format!(
            "{}: {} records, {what} per quality interval (QSD score {:.4}; ringed: the most diverse sample the score drew)",
            p.name,
            p.records.len(),
            p.score.qsd_score
        ),
        ("sans-serif", 16),
    )?;
    let (overview, facets) = body.split_vertically(OVERVIEW_H);
    let ranges = bd_ranges(p);
    let (left, legend) = overview.split_horizontally(WIDTH - 120);
    match p.bd_names.len() {
        2 => heatmap(&left, p, &ranges)?,
        _ => {
            let all: Vec<usize> = (0..p.records.len()).collect();
            let everything = IntervalScore {
                lo: f64::NEG_INFINITY,
                hi: f64::INFINITY,
                n: all.len(),
                agents: 0,
                div: p.score.qsd_score,
                picked: Vec::new(),
            };
            facet(&left, p, &ranges, &everything, "all records")?
        }
    }
    colour_bar(&legend, quality_range(p.score))?;
    let cells = facets.split_evenly((facet_rows(p) as usize, FACET_COLS));
    for (cell, iv) in cells.iter().zip(&p.score.intervals) {
        let top = std::ptr::eq(iv, p.score.intervals.last().unwrap_or(iv));
        let close = if top { ']' } else { ')' };
        let label = format!(
            "[{:.3}, {:.3}{close}: n={} Div={:.3}",
            iv.lo, iv.hi, iv.n, iv.div
        );
        facet(cell, p, &ranges, iv, &label)?;
    }
    Ok(())
}

/// The records of one interval (`iv.lo ≤ q < iv.hi`, the top closed) and
/// whether the score picked each.
fn members<'a>(p: &'a MapPanel, iv: &IntervalScore) -> Vec<(&'a Record, bool)> {
    let top = p.score.intervals.last().is_some_and(|l| l.hi == iv.hi);
    p.records
        .iter()
        .enumerate()
        .filter(|(_, r)| r.quality >= iv.lo && (r.quality < iv.hi || (top && r.quality == iv.hi)))
        .map(|(i, r)| (r, iv.picked.binary_search(&i).is_ok()))
        .collect()
}

/// Point radius and opacity for `n` points: smaller and fainter when many.
fn point_style(n: usize) -> (u32, f64) {
    match n {
        0..=200 => (3, 0.85),
        201..=2000 => (2, 0.5),
        _ => (1, 0.35),
    }
}

fn facet(
    area: &Area,
    p: &MapPanel,
    ranges: &[(f64, f64)],
    iv: &IntervalScore,
    label: &str,
) -> DrawResult {
    let pts = members(p, iv);
    let q = quality_range(p.score);
    let (r, alpha) = point_style(pts.len());
    // One BD: against quality; two: against each other.
    let axes = match ranges {
        [x] => Some(((*x, q), (p.bd_names[0].as_str(), "quality"))),
        [x, y] => Some(((*x, *y), (p.bd_names[0].as_str(), p.bd_names[1].as_str()))),
        _ => None,
    };
    let Some(((x, y), (xn, yn))) = axes else {
        return parallel(area, p, ranges, &pts, label);
    };
    let xy = |rec: &Record| match ranges.len() {
        1 => (rec.bd[0], rec.quality),
        _ => (rec.bd[0], rec.bd[1]),
    };
    let mut c = chart(area, label, (x.0..x.1, y.0..y.1))?;
    c.configure_mesh()
        .x_desc(xn)
        .y_desc(yn)
        .max_light_lines(0)
        .x_labels(4)
        .y_labels(4)
        .draw()?;
    c.draw_series(
        pts.iter()
            .map(|(rec, _)| Circle::new(xy(rec), r, colour(rec.quality, q).mix(alpha).filled())),
    )?;
    c.draw_series(
        pts.iter()
            .filter(|t| t.1)
            .map(|(rec, _)| Circle::new(xy(rec), r + 3, BLACK.stroke_width(2))),
    )?;
    Ok(())
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn chart<'a, 'b>(
    area: &'a Area<'b>,
    label: &str,
    (x, y): (std::ops::Range<f64>, std::ops::Range<f64>),
) -> Result<Chart<'a, 'b>, DrawingAreaErrorKind<std::io::Error>> {
    ChartBuilder::on(area)
        .caption(label, ("sans-serif", 12))
        .margin(6)
        .x_label_area_size(28)
        .y_label_area_size(40)
        .build_cartesian_2d(x, y)
}

/// Parallel coordinates: one vertical axis per BD, each scaled to its range.
fn parallel(
    area: &Area,
    p: &MapPanel,
    ranges: &[(f64, f64)],
    pts: &[(&Record, bool)],
    label: &str,
) -> DrawResult {
    let d = ranges.len();
    let mut c = chart(area, label, (-0.2..(d as f64 - 0.8), 0.0..1.0))?;
    let names = p.bd_names;
    c.configure_mesh()
        .disable_mesh()
        .x_labels(d)
        .x_label_formatter(&|x| {
            let k = x.round();
            match (k - x).abs() < 1e-6 && k >= 0.0 && (k as usize) < d {
                true => names[k as usize].clone(),
                false => String::new(),
            }
        })
        .y_desc("scaled BD")
        .draw()?;
    for k in 0..d {
        c.draw_series(LineSeries::new(
            [(k as f64, 0.0), (k as f64, 1.0)],
            BLACK.mix(0.4),
        ))?;
    }
    let q = quality_range(p.score);
    let (_, alpha) = point_style(pts.len());
    let line = |rec: &Record| -> Vec<(f64, f64)> {
        (0..d)
            .map(|k| {
                (
                    k as f64,
                    (rec.bd[k] - ranges[k].0) / (ranges[k].1 - ranges[k].0),
                )
            })
            .collect()
    };
    for (rec, _) in pts {
        c.draw_series(LineSeries::new(
            line(rec),
            colour(rec.quality, q).mix(alpha * 0.7),
        ))?;
    }
    for (rec, _) in pts.iter().filter(|t| t.1) {
        c.draw_series(LineSeries::new(line(rec), BLACK.stroke_width(2)))?;
    }
    Ok(())
}

/// The best quality per cell of a GRID × GRID partition of the two BDs'
/// ranges, over all records (empty cells white), as pyribs' archive heatmap.
fn heatmap(area: &Area, p: &MapPanel, ranges: &[(f64, f64)]) -> DrawResult {
    let (x, y) = (ranges[0], ranges[1]);
    let label = format!("best quality per cell ({GRID}×{GRID}), all intervals");
    let mut c = chart(area, &label, (x.0..x.1, y.0..y.1))?;
    c.configure_mesh()
        .x_desc(p.bd_names[0].as_str())
        .y_desc(p.bd_names[1].as_str())
        .max_light_lines(0)
        .draw()?;
    let cell = |v: f64, (lo, hi): (f64, f64)| {
        (((v - lo) / (hi - lo) * GRID as f64) as usize).min(GRID - 1)
    };
    let mut best = vec![f64::NEG_INFINITY; GRID * GRID];
    for r in p.records {
        let k = cell(r.bd[1], y) * GRID + cell(r.bd[0], x);
        best[k] = best[k].max(r.quality);
    }
    let q = quality_range(p.score);
    let (wx, wy) = ((x.1 - x.0) / GRID as f64, (y.1 - y.0) / GRID as f64);
    c.draw_series(
        best.iter()
            .enumerate()
            .filter(|(_, b)| b.is_finite())
            .map(|(k, &b)| {
                let (i, j) = ((k % GRID) as f64, (k / GRID) as f64);
                let corners = [
                    (x.0 + i * wx, y.0 + j * wy),
                    (x.0 + (i + 1.0) * wx, y.0 + (j + 1.0) * wy),
                ];
                Rectangle::new(corners, colour(b, q).filled())
            }),
    )?;
    Ok(())
}

/// A vertical viridis bar from `lo` (bottom) to `hi` (top), labelled.
fn colour_bar(area: &Area, (lo, hi): (f64, f64)) -> DrawResult {
    let mut c = ChartBuilder::on(area)
        .caption("quality", ("sans-serif", 12))
        .margin(10)
        .margin_top(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    c.configure_mesh()
        .disable_x_axis()
        .disable_mesh()
        .y_labels(5)
        .y_label_style(("sans-serif", 12))
        .draw()?;
    let steps = 50;
    let h = (hi - lo) / steps as f64;
    c.draw_series((0..steps).map(|k| {
        let v = lo + k as f64 * h;
        Rectangle::new(
            [(0.0, v), (1.0, v + h)],
            colour(v + h / 2.0, (lo, hi)).filled(),
        )
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diversity::{Measure, MeasureKind, Norm};
    use crate::score::{score, Reduce, ScoreParams};

    fn records(n: usize, d: usize) -> Vec<Record> {
        (0..n)
            .map(|i| Record {
                agent: (i % 4) as u64,
                step: i as u64,
                quality: (i % 10) as f64,
                bd: (0..d).map(|j| ((i * (j + 3)) % 17) as f64 / 17.0).collect(),
                checkpoint: None,
            })
            .collect()
    }

    fn map(n: usize, d: usize) -> String {
        let recs = records(n, d);
        let names: Vec<String> = (0..d).map(|j| format!("bd{j}")).collect();
        let measure = Measure::new(MeasureKind::MeanPairwise { norm: Norm::L2 }, vec![1.0; d]);
        let params = ScoreParams {
            intervals: 5,
            rmin: 0.0,
            rmax: 9.0,
            population: 3,
            samples: 20,
            reduce: Reduce::Mean,
            seed: 0,
        };
        let s = score(&recs, &measure, &params).expect("scores");
        let panel = MapPanel {
            name: "run".into(),
            bd_names: &names,
            records: &recs,
            score: &s,
        };
        render_map(&[panel]).expect("draws")
    }

    #[test]
    fn every_interval_gets_a_panel_and_the_picked_are_ringed() {
        for d in [1, 2, 4] {
            let svg = map(300, d);
            assert!(svg.starts_with("<svg"), "{d}");
            assert_eq!(svg.matches("n=").count(), 5, "{d}");
            // 5 intervals with more than N = 3 candidates: 3 rings each
            // (or thick lines in parallel coordinates).
            let rings = svg.matches("stroke=\"#000000\" stroke-width=\"2\"").count();
            assert!(rings >= 15, "{d}: {rings}");
        }
        let one = map(1, 2);
        assert!(one.contains("1 records"));
    }
}
