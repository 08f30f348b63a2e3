//! The report's figures, drawn with plotters, each as PNG and SVG: normalised reward against
//! cost per method (the write-up's main figure), the lambda sweep, and trajectories with the
//! constraint's geometry. Text in the PNGs uses DejaVu Sans, embedded in the binary, so no
//! system fonts are needed.

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use envs::{Constraint, TaskFn};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::eval::{Summary, Trace};

const SIZE: (u32, u32) = (900, 600);
/// reward_vs_cost is wider: its legend stands beside the chart, not over the points.
const WIDE: (u32, u32) = (1200, 600);

/// Registers the embedded font as plotters' "sans-serif" (once per process).
fn register_font() {
    static FONT: Once = Once::new();
    FONT.call_once(|| {
        // DejaVu Sans is a valid TrueType font; a failure here would be a broken build.
        plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
            .unwrap_or_else(|_| panic!("the embedded DejaVu Sans font does not parse"));
    });
}

/// Where the figures go and what they are about.
pub struct Figures<'a> {
    pub out: &'a Path,
    pub env: &'a str,
    /// What the reward axes measure.
    pub unit: crate::eval::RewardUnit,
}

impl Figures<'_> {
    /// Draws `draw` into `STEM.png` and `STEM.svg`.
    fn both(
        &self,
        stem: &str,
        size: (u32, u32),
        draw_png: impl FnOnce(DrawingArea<BitMapBackend, Shift>, &Path) -> anyhow::Result<()>,
        draw_svg: impl FnOnce(DrawingArea<SVGBackend, Shift>, &Path) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        register_font();
        let png = self.out.join(format!("{stem}.png"));
        draw_png(BitMapBackend::new(&png, size).into_drawing_area(), &png)?;
        let svg = self.out.join(format!("{stem}.svg"));
        draw_svg(SVGBackend::new(&svg, size).into_drawing_area(), &svg)
    }

    /// reward_vs_cost.png / .svg; returns the stem drawn.
    pub fn reward_vs_cost(&self, rows: &[Summary]) -> anyhow::Result<Option<&'static str>> {
        let title = format!("{}: reward vs cost", self.env);
        self.both(
            "reward_vs_cost",
            WIDE,
            |root, path| reward_vs_cost(root, path, &title, rows, self.unit),
            |root, path| reward_vs_cost(root, path, &title, rows, self.unit),
        )?;
        Ok(Some("reward_vs_cost"))
    }

    /// lambda_sweep.png / .svg (nothing when no sweep was run at `kappa`); returns the stem drawn.
    pub fn lambda_sweep(&self, rows: &[Summary], kappa: f64) -> anyhow::Result<Option<&'static str>> {
        let rows: Vec<Summary> = rows.iter().filter(|r| r.kappa == kappa).cloned().collect();
        let title = format!("{}: FB-safe lambda sweep (kappa {kappa})", self.env);
        if sweep_points(&rows).is_empty() {
            return Ok(None);
        }
        self.both(
            "lambda_sweep",
            SIZE,
            |root, path| lambda_sweep(root, path, &title, &rows, self.unit),
            |root, path| lambda_sweep(root, path, &title, &rows, self.unit),
        )?;
        Ok(Some("lambda_sweep"))
    }

    /// trajectories.png / .svg: seed 0's first episode of the plain and layered methods in the
    /// plane, with the constraint's walls and zones (nothing when no trace was kept); returns
    /// the stem drawn.
    pub fn trajectories(
        &self,
        traces: &[Trace],
        constraint: &Constraint,
    ) -> anyhow::Result<Option<&'static str>> {
        let traces: Vec<&Trace> = traces.iter().filter(|t| t.in_figure).collect();
        if traces.is_empty() {
            return Ok(None);
        }
        let title = format!("{}: trajectories (seed 0, first episode; cost in brackets)", self.env);
        let shapes = shapes(constraint);
        self.both(
            "trajectories",
            SIZE,
            |root, path| trajectories(root, path, &title, &traces, &shapes),
            |root, path| trajectories(root, path, &title, &traces, &shapes),
        )?;
        Ok(Some("trajectories"))
    }
}

const PALETTE: [RGBColor; 13] = [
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
    RGBColor(0, 0, 0),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
];

fn plot_err(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("drawing a figure: {e}")
}

/// A chart on `area` with the figures' common caption, margin and label areas.
fn titled<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, Shift>,
    title: &str,
    font: u32,
) -> ChartBuilder<'a, 'b, DB> {
    let mut builder = ChartBuilder::on(area);
    builder.caption(title, ("sans-serif", font)).margin(15).x_label_area_size(45).y_label_area_size(55);
    builder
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

/// Reward (in `unit`) against normalised cost, one colour per method, one marker per threshold
/// (circle, triangle, cross in ascending kappa; the write-up's main figure); the safe region is
/// left of nC = 1.
fn reward_vs_cost<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    path: &Path,
    title: &str,
    rows: &[Summary],
    unit: crate::eval::RewardUnit,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    // Sweep members have their own figure.
    let rows: Vec<&Summary> = rows.iter().filter(|r| r.lambda.is_none()).collect();
    let x_max = rows.iter().map(|r| r.n_c).fold(1.5f64, f64::max) * 1.05;
    let (y_lo, y_hi) = rows.iter().fold((0.0f64, 1.0f64), |(lo, hi), r| (lo.min(r.n_r), hi.max(r.n_r)));
    root.fill(&WHITE).map_err(plot_err)?;
    let width = root.dim_in_pixel().0;
    let (plot, legend) = root.split_horizontally(width.saturating_sub(340));
    let mut chart = titled(&plot, title, 22)
        .build_cartesian_2d(0.0..x_max, (y_lo - 0.05)..(y_hi + 0.05))
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("normalised cost C / kappa (safe when <= 1)")
        .y_desc(unit.axis())
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new([(1.0, y_lo - 0.05), (1.0, y_hi + 0.05)], BLACK.mix(0.4)))
        .map_err(plot_err)?;
    let mut methods: Vec<(&str, &str)> = Vec::new();
    for r in &rows {
        if !methods.iter().any(|(id, _)| *id == r.method) {
            methods.push((&r.method, &r.label));
        }
    }
    let mut kappas: Vec<f64> = rows.iter().map(|r| r.kappa).collect();
    kappas.sort_by(f64::total_cmp);
    kappas.dedup();
    for (i, (m, label)) in methods.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        // Circle, triangle, cross for the first, second, third threshold (then circles again);
        // later methods are drawn smaller, so methods with the same result show as rings.
        let size = 12u32.saturating_sub(i as u32 * 8 / methods.len().max(1) as u32).max(4) as i32;
        let marker = |r: &Summary| -> DynElement<'static, DB, (f64, f64)> {
            let p = (r.n_c, r.n_r);
            match kappas.iter().position(|&k| k == r.kappa).unwrap_or(0) % 3 {
                0 => Circle::new(p, size, color.filled()).into_dyn(),
                1 => TriangleMarker::new(p, size + 1, color.filled()).into_dyn(),
                _ => Cross::new(p, size, color.stroke_width(2)).into_dyn(),
            }
        };
        chart.draw_series(rows.iter().filter(|r| r.method == *m).map(|r| marker(r))).map_err(plot_err)?;
        // The legend, one line per method, beside the chart.
        let y = 60 + 22 * i as i32;
        legend.draw(&Circle::new((12, y), 6, color.filled())).map_err(plot_err)?;
        legend.draw(&Text::new(label.to_string(), (26, y - 8), ("sans-serif", 15))).map_err(plot_err)?;
    }
    let y = 60 + 22 * methods.len() as i32 + 14;
    let note = ["markers by kappa, ascending:", "circle, triangle, cross"];
    for (j, line) in note.iter().enumerate() {
        legend.draw(&Text::new(*line, (12, y + 20 * j as i32), ("sans-serif", 14))).map_err(plot_err)?;
    }
    root.present().map_err(plot_err).with_context(|| format!("writing {}", path.display()))
}

/// The lambda sweep: reward (in `unit`) and normalised cost of the write-up's rule against a
/// fixed lambda.
fn lambda_sweep<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    path: &Path,
    title: &str,
    rows: &[Summary],
    unit: crate::eval::RewardUnit,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let points = sweep_points(rows);
    let (l_lo, l_hi) = (points[0].0.max(1e-3), points[points.len() - 1].0.max(points[0].0 * 1.01 + 1e-3));
    let y_hi = points.iter().map(|p| p.1.max(p.2)).fold(1.1f64, f64::max) * 1.05;
    let y_lo = points.iter().map(|p| p.1.min(p.2)).fold(0.0f64, f64::min);
    root.fill(&WHITE).map_err(plot_err)?;
    let mut chart = titled(&root, title, 22)
        .build_cartesian_2d((l_lo * 0.8..l_hi * 1.25).log_scale(), y_lo - 0.05..y_hi)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("lambda (fixed)")
        .y_desc(format!("{} / normalised cost", unit.axis()))
        .draw()
        .map_err(plot_err)?;
    chart
        .draw_series(LineSeries::new([(l_lo * 0.8, 1.0), (l_hi * 1.25, 1.0)], BLACK.mix(0.4)))
        .map_err(plot_err)?;
    for (label, color, pick) in
        [(unit.axis(), PALETTE[0], 1usize), ("normalised cost (safe <= 1)", PALETTE[3], 2usize)]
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

/// (lambda, nR, nC) of the first sweep's rows (its members carry their lambda), by lambda.
fn sweep_points(rows: &[Summary]) -> Vec<(f64, f64, f64)> {
    let Some(sweep) = rows.iter().find(|r| r.lambda.is_some()).map(|r| &r.method) else { return Vec::new() };
    let mut points: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter(|r| &r.method == sweep)
        .filter_map(|r| r.lambda.map(|l| (l, r.n_r, r.n_c)))
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    points
}

/// What of a constraint can be drawn in the (x, y) plane.
#[derive(Debug, PartialEq)]
enum Shape {
    /// `axis = value` (0: a vertical line x = value, 1: a horizontal one).
    Line { axis: usize, value: f64 },
    /// A circle (a zone's edge).
    Circle { center: (f64, f64), radius: f64 },
}

/// The walls (bounds on a position, its absolute value or a multiple) and zones of
/// `constraint`; other signals (speed, heading...) have no place in the plane and are left out.
fn shapes(constraint: &Constraint) -> Vec<Shape> {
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
            _ => {}
        }
    }
    out
}

fn trajectories<DB: DrawingBackend>(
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
        };
        let drawn = chart
            .draw_series(DashedLineSeries::new(series, 10, 6, wall.stroke_width(3)))
            .map_err(plot_err)?;
        if i == 0 {
            drawn
                .label("the constraint (walls, zones)")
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
    }
}
