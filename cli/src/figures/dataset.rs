//! The figures of a DSRL-style dataset: its episodes in the cost-reward plane (DSRL's figure of
//! each dataset, `docs/CRplot-BulletSafetyGym.png`), and the behaviour agent's training curve.

use std::path::Path;

use onpolicy::EpochRecord;
use plotters::prelude::*;

use super::{atomically, finish, plot_err, register_font, titled, PALETTE, SIZE};

/// Episodes in the cost-reward plane: those the filters dropped in grey, the kept ones in blue.
pub fn episode_plane(
    png: &Path,
    title: &str,
    dropped: &[(f64, f64)],
    kept: &[(f64, f64)],
) -> anyhow::Result<()> {
    atomically(png, |tmp| draw_episode_plane(tmp, title, dropped, kept))
}

fn draw_episode_plane(
    png: &Path,
    title: &str,
    dropped: &[(f64, f64)],
    kept: &[(f64, f64)],
) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(png, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let all = dropped.iter().chain(kept);
    let (c_hi, r_lo, r_hi) = all.fold((1.0f64, f64::INFINITY, f64::NEG_INFINITY), |(c, lo, hi), &(x, y)| {
        (c.max(x), lo.min(y), hi.max(y))
    });
    let (r_lo, r_hi) = if r_lo.is_finite() { (r_lo, r_hi.max(r_lo + 1.0)) } else { (0.0, 1.0) };
    let pad = (r_hi - r_lo) * 0.05;
    let mut chart = titled(&root, title, 20)
        .build_cartesian_2d(0.0..c_hi * 1.05, (r_lo - pad)..(r_hi + pad))
        .map_err(plot_err)?;
    chart.configure_mesh().x_desc("episode cost").y_desc("episode reward").draw().map_err(plot_err)?;
    let grey = BLACK.mix(0.25);
    chart
        .draw_series(dropped.iter().map(|&(c, r)| Circle::new((c, r), 2, grey.filled())))
        .map_err(plot_err)?
        .label(format!("dropped by the filters ({})", dropped.len()))
        .legend(move |(x, y)| Circle::new((x + 8, y), 3, grey.filled()));
    let blue = PALETTE[0];
    chart
        .draw_series(kept.iter().map(|&(c, r)| Circle::new((c, r), 2, blue.filled())))
        .map_err(plot_err)?
        .label(format!("in the dataset ({})", kept.len()))
        .legend(move |(x, y)| Circle::new((x + 8, y), 3, blue.filled()));
    finish(&mut chart, &root, png)
}

/// One line of a panel: label, points, colour.
type Line<'a> = (&'a str, Vec<(f64, f64)>, RGBColor);

/// Training episodes' mean reward and cost against env steps, with the cost limit.
pub fn training_curve(png: &Path, title: &str, curve: &[EpochRecord]) -> anyhow::Result<()> {
    atomically(png, |tmp| draw_training_curve(tmp, title, curve))
}

fn draw_training_curve(png: &Path, title: &str, curve: &[EpochRecord]) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(png, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(plot_err)?;
    let (upper, lower) = root.split_vertically(SIZE.1 / 2);
    let steps = |r: &EpochRecord| r.env_steps as f64 / 1e6;
    let x_hi = curve.last().map_or(1.0, steps).max(1e-3);
    let panel = |area: &DrawingArea<BitMapBackend, plotters::coord::Shift>,
                 name: &str,
                 series: &[Line<'_>]|
     -> anyhow::Result<()> {
        let (lo, hi) = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .fold((0.0f64, 1.0f64), |(a, b), v| (a.min(v), b.max(v)));
        let mut chart =
            titled(area, name, 16).build_cartesian_2d(0.0..x_hi, lo..hi * 1.05).map_err(plot_err)?;
        chart.configure_mesh().x_desc("env steps (millions)").draw().map_err(plot_err)?;
        for (label, points, color) in series {
            let color = *color;
            chart
                .draw_series(LineSeries::new(points.iter().copied(), color.stroke_width(2)))
                .map_err(plot_err)?
                .label(*label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
        }
        finish(&mut chart, area, png)
    };
    let pts = |f: fn(&EpochRecord) -> f64| curve.iter().map(|r| (steps(r), f(r))).collect::<Vec<_>>();
    panel(&upper, title, &[("training episodes' reward", pts(|r| r.train_reward), PALETTE[0])])?;
    panel(
        &lower,
        "cost",
        &[
            ("training episodes' cost", pts(|r| r.train_cost), PALETTE[3]),
            ("cost limit", pts(|r| r.cost_limit), PALETTE[7]),
        ],
    )
}
