//! The report's figures, drawn with plotters as SVG (text in SVG needs no font files, which a
//! PNG would; any browser or the book shows them).

use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use crate::run::Summary;

const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("drawing a figure: {e}")
}

/// Draws the legend and writes the file.
fn finish<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .draw()
        .map_err(plot_err)?;
    root.present().map_err(plot_err).with_context(|| format!("writing {}", path.display()))
}

/// Normalised reward against normalised cost, one colour per method, one marker per threshold
/// (the write-up's main figure); the safe region is left of nC = 1.
pub fn reward_vs_cost(path: &Path, title: &str, rows: &[Summary]) -> anyhow::Result<()> {
    let rows: Vec<&Summary> = rows.iter().filter(|r| !r.method.contains("lambda ")).collect();
    let x_max = rows.iter().map(|r| r.n_c).fold(1.5f64, f64::max) * 1.05;
    let (y_lo, y_hi) = rows.iter().fold((0.0f64, 1.0f64), |(lo, hi), r| (lo.min(r.n_r), hi.max(r.n_r)));
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .right_y_label_area_size(10)
        .build_cartesian_2d(0.0..x_max, (y_lo - 0.05)..(y_hi + 0.05))
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("normalised cost C / kappa (safe when <= 1)")
        .y_desc("normalised reward")
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new([(1.0, y_lo - 0.05), (1.0, y_hi + 0.05)], BLACK.mix(0.4)))
        .map_err(plot_err)?;
    let mut methods: Vec<&str> = Vec::new();
    for r in &rows {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
    }
    for (i, m) in methods.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let points: Vec<(f64, f64)> =
            rows.iter().filter(|r| r.method == *m).map(|r| (r.n_c, r.n_r)).collect();
        chart
            .draw_series(points.iter().map(|&p| Circle::new(p, 6, color.filled())))
            .map_err(plot_err)?
            .label(*m)
            .legend(move |(x, y)| Circle::new((x + 8, y), 5, color.filled()));
    }
    finish(&mut chart, &root, path)
}

/// The lambda sweep: normalised reward and cost of the write-up's rule against a fixed lambda.
pub fn lambda_sweep(path: &Path, title: &str, rows: &[Summary]) -> anyhow::Result<()> {
    let mut points: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| {
            r.method.strip_prefix("FB-safe, lambda ").and_then(|l| l.parse().ok()).map(|l| (l, r.n_r, r.n_c))
        })
        .collect();
    if points.is_empty() {
        return Ok(());
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (l_lo, l_hi) = (points[0].0.max(1e-3), points[points.len() - 1].0.max(points[0].0 * 1.01 + 1e-3));
    let y_hi = points.iter().map(|p| p.1.max(p.2)).fold(1.1f64, f64::max) * 1.05;
    let y_lo = points.iter().map(|p| p.1.min(p.2)).fold(0.0f64, f64::min);
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(55)
        .build_cartesian_2d((l_lo * 0.8..l_hi * 1.25).log_scale(), y_lo - 0.05..y_hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("lambda (fixed)")
        .y_desc("normalised reward / cost")
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new([(l_lo * 0.8, 1.0), (l_hi * 1.25, 1.0)], BLACK.mix(0.4)))
        .map_err(plot_err)?;
    for (label, color, pick) in
        [("normalised reward", PALETTE[0], 1usize), ("normalised cost (safe <= 1)", PALETTE[3], 2usize)]
    {
        let series: Vec<(f64, f64)> =
            points.iter().map(|p| (p.0.max(1e-3), if pick == 1 { p.1 } else { p.2 })).collect();
        chart.draw_series(LineSeries::new(series.clone(), color.stroke_width(2))).map_err(plot_err)?;
        chart
            .draw_series(series.iter().map(|&p| Circle::new(p, 5, color.filled())))
            .map_err(plot_err)?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 8, y), 5, color.filled()));
    }
    finish(&mut chart, &root, path)
}
