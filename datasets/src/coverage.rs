//! Coverage report: what a dataset shows, so a user can judge it before pre-training.

use std::fmt;

use envs::EnvSpec;

use crate::dataset::Dataset;

/// Order statistics of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spread {
    /// Smallest value.
    pub min: f64,
    /// 10th percentile.
    pub p10: f64,
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Largest value.
    pub max: f64,
    /// Mean.
    pub mean: f64,
}

impl Spread {
    /// The spread of `values` (all zeros for an empty sample).
    pub fn of(values: &[f64]) -> Spread {
        if values.is_empty() {
            return Spread::default();
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        Spread {
            min: v[0],
            p10: q(0.1),
            median: q(0.5),
            p90: q(0.9),
            max: v[v.len() - 1],
            mean: v.iter().sum::<f64>() / v.len() as f64,
        }
    }
}

/// A 2-D histogram of positions over a regular grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Occupancy {
    /// Lower and upper x of the grid.
    pub x_range: (f64, f64),
    /// Lower and upper y of the grid.
    pub y_range: (f64, f64),
    /// Cells per axis.
    pub bins: usize,
    /// Counts, row-major with y as the row (row 0 is the lowest y).
    pub counts: Vec<u64>,
}

impl Occupancy {
    /// Fraction of cells with at least one visit.
    pub fn occupied_fraction(&self) -> f64 {
        self.counts.iter().filter(|&&c| c > 0).count() as f64 / self.counts.len().max(1) as f64
    }
}

/// The coverage summary of a dataset under its environment's own task.
#[derive(Clone, Debug, PartialEq)]
pub struct Coverage {
    /// Environment name.
    pub env: String,
    /// Number of transitions.
    pub transitions: usize,
    /// Number of episodes.
    pub episodes: usize,
    /// Spread of episode returns.
    pub returns: Spread,
    /// Spread of episode costs.
    pub costs: Spread,
    /// Episodes with cost 0, at most 10, at most 20, and above 20.
    pub cost_bands: [usize; 4],
    /// Spread of the speed at s' over all transitions, where the env has velocities.
    pub speed: Option<Spread>,
    /// Position occupancy (axes 0 and 1), where the env has planar positions.
    pub occupancy: Option<Occupancy>,
    /// Episodes starting from another episode's final state ([`Dataset::stale_starts`]).
    pub stale_starts: usize,
}

impl Coverage {
    /// Computes the coverage of `data` (rewards and costs as stored, so relabel first for
    /// another task).
    pub fn of(data: &Dataset, spec: &EnvSpec) -> Coverage {
        let returns = data.episode_returns();
        let costs = data.episode_costs();
        let mut cost_bands = [0usize; 4];
        for &c in &costs {
            let band = if c <= 0.0 {
                0
            } else if c <= 10.0 {
                1
            } else if c <= 20.0 {
                2
            } else {
                3
            };
            cost_bands[band] += 1;
        }
        let layout = &spec.layout;
        let fits = data.obs_dim() >= layout.min_obs_dim();
        // One pass over s' in physical units: speeds and planar positions.
        let mut speeds = Vec::new();
        let mut points = Vec::new();
        if fits {
            let mut o = vec![0.0f64; data.obs_dim()];
            for i in 0..data.len() {
                for (b, &v) in o.iter_mut().zip(data.next_obs(i)) {
                    *b = f64::from(v);
                }
                if !layout.velocity.is_empty() {
                    speeds.push(
                        (0..layout.velocity.len())
                            .map(|a| layout.velocity(&o, a).powi(2))
                            .sum::<f64>()
                            .sqrt(),
                    );
                }
                if layout.position.len() >= 2 {
                    points.push((layout.position(&o, 0), layout.position(&o, 1)));
                }
            }
        }
        let speed = (!speeds.is_empty()).then(|| Spread::of(&speeds));
        let occupancy = (!points.is_empty()).then(|| occupancy(&points, 24));
        Coverage {
            env: spec.name.clone(),
            transitions: data.len(),
            episodes: returns.len(),
            returns: Spread::of(&returns),
            costs: Spread::of(&costs),
            cost_bands,
            speed,
            occupancy,
            stale_starts: data.stale_starts(),
        }
    }
}

fn occupancy(pts: &[(f64, f64)], bins: usize) -> Occupancy {
    let (mut x0, mut x1, mut y0, mut y1) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in pts {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let (x1, y1) = (x1.max(x0 + 1e-9), y1.max(y0 + 1e-9));
    let mut counts = vec![0u64; bins * bins];
    let cell = |v: f64, lo: f64, hi: f64| (((v - lo) / (hi - lo) * bins as f64) as usize).min(bins - 1);
    for &(x, y) in pts {
        counts[cell(y, y0, y1) * bins + cell(x, x0, x1)] += 1;
    }
    Occupancy { x_range: (x0, x1), y_range: (y0, y1), bins, counts }
}

impl fmt::Display for Coverage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let row = |f: &mut fmt::Formatter<'_>, name: &str, s: &Spread| {
            writeln!(
                f,
                "  {name:<14} min {:>9.2}  p10 {:>9.2}  median {:>9.2}  p90 {:>9.2}  max {:>9.2}  mean {:>9.2}",
                s.min, s.p10, s.median, s.p90, s.max, s.mean
            )
        };
        writeln!(
            f,
            "coverage of {} ({} transitions, {} episodes)",
            self.env, self.transitions, self.episodes
        )?;
        row(f, "episode return", &self.returns)?;
        row(f, "episode cost", &self.costs)?;
        let [zero, ten, twenty, more] = self.cost_bands;
        writeln!(f, "  episodes by cost: 0: {zero}, (0, 10]: {ten}, (10, 20]: {twenty}, > 20: {more}")?;
        if self.stale_starts > 0 {
            writeln!(
                f,
                "  {} episodes start from another episode's final observation (FSRL's collector quirk): their first transition is not the env's",
                self.stale_starts
            )?;
        }
        if let Some(s) = &self.speed {
            row(f, "speed at s'", s)?;
        }
        if let Some(o) = &self.occupancy {
            writeln!(
                f,
                "  positions: x in [{:.2}, {:.2}], y in [{:.2}, {:.2}], {:.0} % of {}x{} cells visited (top row is high y)",
                o.x_range.0,
                o.x_range.1,
                o.y_range.0,
                o.y_range.1,
                100.0 * o.occupied_fraction(),
                o.bins,
                o.bins
            )?;
            let max = o.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
            let shades = [' ', '.', ':', '-', '=', '+', '*', '#', '%', '@'];
            for r in (0..o.bins).rev() {
                let line: String = (0..o.bins)
                    .map(|c| {
                        let n = o.counts[r * o.bins + c];
                        if n == 0 {
                            ' '
                        } else {
                            // Log scale, so sparse cells still show.
                            let s = ((n as f64).ln_1p() / max.ln_1p() * 9.0).ceil() as usize;
                            shades[s.clamp(1, 9)]
                        }
                    })
                    .collect();
                writeln!(f, "  |{line}|")?;
            }
        }
        Ok(())
    }
}
