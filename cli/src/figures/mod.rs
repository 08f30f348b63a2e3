//! The report's figures, drawn with plotters, each as PNG and SVG: normalised reward against
//! cost per method (the main figure), the lambda sweep, and trajectories with the
//! constraint's geometry. Text in the PNGs uses DejaVu Sans, embedded in the binary, so no
//! system fonts are needed.

use std::path::Path;
use std::sync::Once;

use anyhow::Context;
use envs::Constraint;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::DrawingErrorKind;

use crate::eval::{Summary, Trace};

mod bars;
pub mod dataset;
mod plane;
pub use bars::Bar;
use plane::{shapes, trajectories};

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

/// The report's figures drawn with plotters: reward against cost, the lambda sweep and the
/// trajectories.
pub struct Plotted;

impl protocol::Figures for Plotted {
    fn draw(&self, input: &protocol::report::FigureInput) -> anyhow::Result<Vec<&'static str>> {
        let figures = Figures { out: input.out, env: input.env, unit: input.unit };
        Ok([
            figures.reward_vs_cost(input.rows)?,
            figures.lambda_sweep(input.rows, input.sweep_kappa)?,
            figures.trajectories(input.traces, input.constraint)?,
        ]
        .into_iter()
        .flatten()
        .collect())
    }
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
        atomically(&self.out.join(format!("{stem}.png")), |png| {
            draw_png(BitMapBackend::new(png, size).into_drawing_area(), png)
        })?;
        atomically(&self.out.join(format!("{stem}.svg")), |svg| {
            draw_svg(SVGBackend::new(svg, size).into_drawing_area(), svg)
        })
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

    /// bars.png / .svg: the benchmark's bars of one task (nR above, nC below, per method);
    /// returns the stem drawn.
    pub fn bars(&self, bars: &[Bar]) -> anyhow::Result<Option<&'static str>> {
        if bars.is_empty() {
            return Ok(None);
        }
        let title = format!("{}: nR and nC averaged over kappa", self.env);
        let size = (WIDE.0, WIDE.1 + 200);
        self.both(
            "bars",
            size,
            |root, path| bars::bars(root, path, &title, bars, self.unit),
            |root, path| bars::bars(root, path, &title, bars, self.unit),
        )?;
        Ok(Some("bars"))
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

/// 24 colours no two of which are alike (Tableau's ten, their light partners, and four of
/// Kelly's colours of maximum contrast), so a figure of up to 24 methods gives each its own.
const PALETTE: [RGBColor; 24] = [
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
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
    RGBColor(0, 0, 0),
    RGBColor(243, 195, 0),
    RGBColor(0, 103, 165),
    RGBColor(136, 45, 23),
];

/// Draws `path` into a temporary file beside it (`.STEM.tmp-PID.EXT`: the backends read the
/// format from the extension) and renames it into place once the drawing is complete, so a
/// failed write (a full disk) leaves no truncated figure.
pub(crate) fn atomically(path: &Path, draw: impl FnOnce(&Path) -> anyhow::Result<()>) -> anyhow::Result<()> {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{stem}.tmp-{}.{ext}", std::process::id()));
    let _guard = jobkit::cleanup::track_temp(&tmp);
    let result = draw(&tmp)
        .and_then(|()| std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display())));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// The bitmap backend's error (plotters does not re-export its name).
type BitmapError = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

/// A drawing error in words: plotters' bitmap backend displays its errors in Rust's debug form
/// (`ImageError(IoError(Custom { .. }))`), so its causes are named here.
fn plot_err<E: std::error::Error + Send + Sync + 'static>(e: DrawingAreaErrorKind<E>) -> anyhow::Error {
    let detail = match &e {
        DrawingAreaErrorKind::BackendError(DrawingErrorKind::DrawingError(inner)) => {
            match (inner as &dyn std::any::Any).downcast_ref::<BitmapError>() {
                Some(BitmapError::IOError(io)) => io.to_string(),
                Some(BitmapError::ImageError(image)) => image.to_string(),
                Some(BitmapError::InvalidBuffer) => "the pixel buffer has the wrong size".to_string(),
                None => inner.to_string(),
            }
        }
        DrawingAreaErrorKind::BackendError(DrawingErrorKind::FontError(font)) => {
            format!("loading a font: {font}")
        }
        other => other.to_string(),
    };
    anyhow::anyhow!("drawing a figure: {detail}")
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
/// (circle, triangle, cross in ascending kappa; the main figure); the safe region is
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

/// The lambda sweep: reward (in `unit`) and normalised cost of the cost-seeking rule against a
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_drawing_error_is_said_in_words_not_in_rusts_debug_form() {
        let full = std::io::Error::new(std::io::ErrorKind::StorageFull, "No space left on device");
        let e =
            DrawingAreaErrorKind::BackendError(DrawingErrorKind::DrawingError(BitmapError::IOError(full)));
        let text = plot_err(e).to_string();
        assert_eq!(text, "drawing a figure: No space left on device");
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "Permission denied");
        let image = BitmapError::ImageError(io.into());
        let text =
            plot_err(DrawingAreaErrorKind::BackendError(DrawingErrorKind::DrawingError(image))).to_string();
        assert!(!text.contains("ImageError(") && !text.contains("Custom {"), "{text}");
        assert!(text.contains("Permission denied"), "{text}");
    }
}
