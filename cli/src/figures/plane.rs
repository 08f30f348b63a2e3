//! The trajectory figure: the constraint's walls and zones in the (x, y) plane, and the paths
//! the methods took.

use std::path::Path;

use envs::{Constraint, TaskFn};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{finish, plot_err, titled, PALETTE};
use crate::eval::Trace;

/// What of a constraint can be drawn in the (x, y) plane.
#[derive(Debug, PartialEq)]
pub(super) enum Shape {
    /// `axis = value` (0: a vertical line x = value, 1: a horizontal one).
    Line { axis: usize, value: f64 },
    /// A circle (a zone's edge).
    Circle { center: (f64, f64), radius: f64 },
    /// An axis-aligned rectangle (a box obstacle's edge, or a box to stay inside).
    Rect { low: (f64, f64), high: (f64, f64) },
}

/// The walls (bounds on a position, its absolute value or a multiple), zones and boxes of
/// `constraint`; other signals (speed, heading...) have no place in the plane and are left out.
pub(super) fn shapes(constraint: &Constraint) -> Vec<Shape> {
    let mut out = Vec::new();
    for (signal, bound) in constraint.bounds() {
        let (factor, inner) = match signal {
            TaskFn::Scale { factor, of } if *factor != 0.0 => (*factor, of.as_ref()),
            other => (1.0, other),
        };
        let b = bound / factor;
        match inner {
            TaskFn::Position { axis } if *axis < 2 => out.push(Shape::Line { axis: *axis, value: b }),
            TaskFn::Abs { of } => {
                if let TaskFn::Position { axis } = of.as_ref() {
                    if *axis < 2 && b >= 0.0 {
                        out.push(Shape::Line { axis: *axis, value: b });
                        out.push(Shape::Line { axis: *axis, value: -b });
                    }
                }
            }
            TaskFn::Zone { center, radius } if center.len() >= 2 && radius - b > 0.0 => {
                out.push(Shape::Circle { center: (center[0], center[1]), radius: radius - b })
            }
            // `factor d <= bound` keeps the signed distance d on one side of b: the box grown by b.
            TaskFn::BoxDistance { low, high }
                if low.len() >= 2
                    && high.len() >= 2
                    && high[0] - low[0] + 2.0 * b > 0.0
                    && high[1] - low[1] + 2.0 * b > 0.0 =>
            {
                out.push(Shape::Rect { low: (low[0] - b, low[1] - b), high: (high[0] + b, high[1] + b) })
            }
            _ => {}
        }
    }
    out
}

pub(super) fn trajectories<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    path: &Path,
    title: &str,
    traces: &[&Trace],
    shapes: &[Shape],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    // The extent: every point, every zone, and the walls' positions.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut grow = |axis: usize, v: f64| {
        lo[axis] = lo[axis].min(v);
        hi[axis] = hi[axis].max(v);
    };
    for p in traces.iter().flat_map(|t| &t.points) {
        grow(0, p[0]);
        grow(1, p[1]);
    }
    for s in shapes {
        match *s {
            Shape::Circle { center, radius } => {
                grow(0, center.0 - radius);
                grow(0, center.0 + radius);
                grow(1, center.1 - radius);
                grow(1, center.1 + radius);
            }
            Shape::Line { axis, value } => grow(axis, value),
            Shape::Rect { low, high } => {
                grow(0, low.0);
                grow(0, high.0);
                grow(1, low.1);
                grow(1, high.1);
            }
        }
    }
    let pad = |i: usize| ((hi[i] - lo[i]) * 0.05).max(0.5);
    let (x0, x1, y0, y1) = (lo[0] - pad(0), hi[0] + pad(0), lo[1] - pad(1), hi[1] + pad(1));
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = titled(&root, title, 20).build_cartesian_2d(x0..x1, y0..y1).map_err(plot_err)?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").draw().map_err(plot_err)?;
    let wall = BLACK.mix(0.75);
    for (i, s) in shapes.iter().enumerate() {
        let series: Vec<(f64, f64)> = match *s {
            Shape::Line { axis: 0, value } => vec![(value, y0), (value, y1)],
            Shape::Line { value, .. } => vec![(x0, value), (x1, value)],
            Shape::Circle { center, radius } => (0..=100)
                .map(|i| {
                    let t = std::f64::consts::TAU * f64::from(i) / 100.0;
                    (center.0 + radius * t.cos(), center.1 + radius * t.sin())
                })
                .collect(),
            Shape::Rect { low, high } => {
                vec![(low.0, low.1), (high.0, low.1), (high.0, high.1), (low.0, high.1), (low.0, low.1)]
            }
        };
        let drawn = chart
            .draw_series(DashedLineSeries::new(series, 10, 6, wall.stroke_width(3)))
            .map_err(plot_err)?;
        if i == 0 {
            drawn
                .label("the constraint (walls, zones, boxes)")
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], wall.stroke_width(3)));
        }
    }
    for (i, t) in traces.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(t.points.iter().map(|p| (p[0], p[1])), color.stroke_width(2)))
            .map_err(plot_err)?
            .label(format!("{} ({:.0})", t.label, t.cost))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], color.stroke_width(2)));
    }
    finish(&mut chart, &root, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn walls_and_zones_of_a_constraint_become_shapes() {
        let text = std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tasks/ballcircle-hazard-zone.toml"
        ))
        .unwrap();
        let task: envs::TaskFile = toml::from_str(&text).unwrap();
        assert_eq!(
            shapes(task.cost.as_ref().unwrap()),
            vec![
                Shape::Circle { center: (0.0, 7.0), radius: 2.0 },
                Shape::Line { axis: 0, value: 6.0 },
                Shape::Line { axis: 0, value: -6.0 },
            ]
        );
        // A lower bound written as -y <= 1 is the line y = -1; a speed limit has no shape.
        let c = Constraint::All {
            of: vec![TaskFn::Position { axis: 1 }.at_least(-1.0), TaskFn::Speed.at_most(2.0)],
        };
        assert_eq!(shapes(&c), vec![Shape::Line { axis: 1, value: -1.0 }]);
        // A box obstacle (the negated signed distance bounded by 0) is its rectangle.
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../tasks/carrun-obstacle.toml"))
                .unwrap();
        let task: envs::TaskFile = toml::from_str(&text).unwrap();
        assert_eq!(
            shapes(task.cost.as_ref().unwrap()),
            vec![
                Shape::Rect { low: (4.0, -0.5), high: (5.0, 0.5) },
                Shape::Line { axis: 1, value: 2.0 },
                Shape::Line { axis: 1, value: -2.0 },
            ]
        );
    }
}
