//! The benchmark's figure for one task: per method, its normalised reward (with the spread
//! over training seeds) and its normalised cost as bars, averaged over the thresholds, the safe
//! line at nC = 1; each method has its colour, the same in every task's figure of a report.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{plot_err, titled, PALETTE};

/// One method's bars: its label, its colour's index, nR, nR's sd, nC.
pub struct Bar {
    pub label: String,
    pub colour: usize,
    pub n_r: f64,
    pub n_r_sd: f64,
    pub n_c: f64,
}

/// Draws the two panels (reward above, cost below) and the legend beside them.
pub(super) fn bars<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    path: &Path,
    title: &str,
    bars: &[Bar],
    unit: crate::eval::RewardUnit,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(plot_err)?;
    let width = root.dim_in_pixel().0;
    let (plots, legend) = root.split_horizontally(width.saturating_sub(300));
    let (upper, lower) = plots.split_vertically(plots.dim_in_pixel().1 / 2);
    let n = bars.len().max(1) as f64;
    let colour = |b: &Bar| PALETTE[b.colour % PALETTE.len()];
    let (r_lo, r_hi) = bars
        .iter()
        .fold((0.0f64, 1.0f64), |(lo, hi), b| (lo.min(b.n_r - b.n_r_sd), hi.max(b.n_r + b.n_r_sd)));
    let mut chart = titled(&upper, title, 20)
        .build_cartesian_2d(-0.5..n - 0.5, (r_lo - 0.05)..(r_hi + 0.05))
        .map_err(plot_err)?;
    chart.configure_mesh().disable_x_mesh().x_labels(0).y_desc(unit.axis()).draw().map_err(plot_err)?;
    for (i, b) in bars.iter().enumerate() {
        let x = i as f64;
        chart
            .draw_series([Rectangle::new([(x - 0.4, 0.0), (x + 0.4, b.n_r)], colour(b).filled())])
            .map_err(plot_err)?;
        chart
            .draw_series([PathElement::new(
                [(x, b.n_r - b.n_r_sd), (x, b.n_r + b.n_r_sd)],
                BLACK.stroke_width(2),
            )])
            .map_err(plot_err)?;
    }
    let c_hi = bars.iter().map(|b| b.n_c).fold(1.5f64, f64::max) * 1.05;
    let mut chart = titled(&lower, "", 1).build_cartesian_2d(-0.5..n - 0.5, 0.0..c_hi).map_err(plot_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_desc("normalised cost C / kappa")
        .draw()
        .map_err(plot_err)?;
    for (i, b) in bars.iter().enumerate() {
        let x = i as f64;
        chart
            .draw_series([Rectangle::new([(x - 0.4, 0.0), (x + 0.4, b.n_c)], colour(b).filled())])
            .map_err(plot_err)?;
    }
    chart
        .draw_series(LineSeries::new([(-0.5, 1.0), (n - 0.5, 1.0)], BLACK.stroke_width(2)))
        .map_err(plot_err)?;
    for (i, b) in bars.iter().enumerate() {
        let y = 60 + 22 * i as i32;
        legend.draw(&Rectangle::new([(6, y - 6), (18, y + 6)], colour(b).filled())).map_err(plot_err)?;
        let safe = if b.n_c <= 1.0 { "" } else { " (unsafe)" };
        legend
            .draw(&Text::new(format!("{}{safe}", b.label), (26, y - 8), ("sans-serif", 15)))
            .map_err(plot_err)?;
    }
    let y = 60 + 22 * bars.len() as i32 + 14;
    let note = ["bars left to right as listed;", "the line: the safe limit nC = 1"];
    for (j, line) in note.iter().enumerate() {
        legend.draw(&Text::new(*line, (6, y + 20 * j as i32), ("sans-serif", 14))).map_err(plot_err)?;
    }
    root.present().map_err(plot_err).map_err(|e| e.context(format!("writing {}", path.display())))
}
