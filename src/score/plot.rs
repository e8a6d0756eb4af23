//! The SVG plot in the style of the paper's Figure 1: diversity per quality
//! interval, one line per archive, or one line per method with a band of
//! ± one std over its seeds (Figures 1–2's error bands).
//!
//! plotters is built with the SVG backend only (no `ttf`): text is emitted as
//! SVG `<text>` elements that the viewer renders, and plotters only estimates
//! text extents for layout, so no system font is needed at build or run time.

use super::qsd::QsdScore;
use plotters::prelude::*;

/// One line of the plot: (interval midpoint, mean Div, std of Div) per
/// interval; a std of 0 draws no band.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub name: String,
    pub points: Vec<(f64, f64, f64)>,
}

/// Renders the plot to an SVG string. `series` is (legend name, score); all
/// scores should share their intervals (the CLI guarantees it).
pub fn render_svg(series: &[(String, QsdScore)]) -> Result<String, String> {
    let curves: Vec<Curve> = series
        .iter()
        .map(|(name, s)| Curve {
            name: name.clone(),
            points: s
                .intervals
                .iter()
                .map(|i| ((i.lo + i.hi) / 2.0, i.div, 0.0))
                .collect(),
        })
        .collect();
    render_curves(&curves)
}

/// Renders curves with their ± std bands to an SVG string.
pub fn render_curves(curves: &[Curve]) -> Result<String, String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 500)).into_drawing_area();
        draw(&root, curves).map_err(|e| format!("cannot draw the plot: {e}"))?;
        root.present()
            .map_err(|e| format!("cannot draw the plot: {e}"))?;
    }
    Ok(svg)
}

type DrawResult =
    Result<(), DrawingAreaErrorKind<<SVGBackend<'static> as DrawingBackend>::ErrorType>>;

fn draw(
    root: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    curves: &[Curve],
) -> DrawResult {
    root.fill(&WHITE)?;
    let all = curves.iter().flat_map(|c| c.points.iter());
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    // The x range spans the interval midpoints plus half an interval each
    // side, so the plot covers [rmin, rmax] as before.
    let half = curves
        .first()
        .and_then(|c| match c.points.as_slice() {
            [a, b, ..] => Some((b.0 - a.0) / 2.0),
            _ => None,
        })
        .unwrap_or(0.5);
    for &(x, m, s) in all {
        x0 = x0.min(x - half);
        x1 = x1.max(x + half);
        y1 = y1.max(m + s);
    }
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        (x0, x1) = (0.0, 1.0);
    }
    // Headroom so the legend (upper right) does not sit on the top point.
    let y1 = if y1 > 0.0 { y1 * 1.3 } else { 1.0 };
    let mut chart = ChartBuilder::on(root)
        .caption("Diversity per quality interval", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, 0.0..y1)?;
    chart
        .configure_mesh()
        .x_desc("quality (interval midpoint)")
        .y_desc("diversity")
        .draw()?;
    for (k, c) in curves.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let name = &c.name;
        if c.points.iter().any(|p| p.2 > 0.0) {
            // The band: upper edge left to right, lower edge back, clipped at 0.
            let upper = c.points.iter().map(|&(x, m, s)| (x, m + s));
            let lower = c
                .points
                .iter()
                .rev()
                .map(|&(x, m, s)| (x, (m - s).max(0.0)));
            let outline: Vec<(f64, f64)> = upper.chain(lower).collect();
            chart.draw_series(std::iter::once(Polygon::new(
                outline,
                color.mix(0.2).filled(),
            )))?;
        }
        let points: Vec<(f64, f64)> = c.points.iter().map(|&(x, m, _)| (x, m)).collect();
        chart
            .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart.draw_series(
            points
                .into_iter()
                .map(|p| Circle::new(p, 3, color.filled())),
        )?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
