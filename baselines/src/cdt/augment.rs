//! OSRL's return relabelling for CDT (`osrl/common/dataset.py`, `augmentation` and
//! `get_nearest_point`): fit a polynomial to the reward-cost Pareto frontier of the
//! trajectories, draw (cost, return) targets above it, and give each target a nearby
//! trajectory whose returns-to-go and costs-to-go are shifted to start at the target.

use std::collections::HashMap;

use rand::seq::index::sample;
use rand::Rng;

use super::hyperparams::CdtConfig;

/// One augmented trajectory: a data trajectory with its return and cost relabelled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Relabel {
    /// Index of the trajectory it copies.
    pub source: usize,
    /// Its new episode cost (the cost-to-go at the first step).
    pub cost: f64,
    /// Its new episode return.
    pub ret: f64,
}

/// The relabelled trajectories and the frontier polynomial (coefficients, lowest power first).
#[derive(Clone, Debug, Default)]
pub struct Augmentation {
    /// New trajectories.
    pub relabels: Vec<Relabel>,
    /// `reward = sum_k c_k cost^k` on the Pareto frontier.
    pub frontier: Vec<f64>,
    /// Trajectories left by the outlier grid filter (10 x 50 cells, 3 to 10 per cell).
    pub kept: usize,
}

/// Relabelled trajectories for the episodes' `(cost, return)` points, as OSRL draws them.
pub fn augment(points: &[(f64, f64)], cfg: &CdtConfig, rng: &mut impl Rng) -> Augmentation {
    let kept = grid_filter(points, 10, 50, 10, 2, rng);
    let filtered: Vec<(f64, f64)> = kept.iter().map(|&i| points[i]).collect();
    let sample_num = (f64::from(cfg.augment_percent) * filtered.len() as f64) as usize;
    if filtered.is_empty() || sample_num == 0 {
        return Augmentation { kept: filtered.len(), ..Default::default() };
    }
    let front = pareto(&filtered);
    let (xs, ys): (Vec<f64>, Vec<f64>) = front.iter().map(|&i| filtered[i]).unzip();
    let frontier = polyfit(&xs, &ys, cfg.deg);
    let (lo, hi) =
        filtered.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.0), b.max(p.0)));
    let samples: Vec<(f64, f64)> = (0..sample_num)
        .map(|k| {
            let c = if sample_num == 1 { lo } else { lo + (hi - lo) * k as f64 / (sample_num - 1) as f64 };
            let low = polyval(&frontier, c) + cfg.min_reward;
            (c, low + rng.random::<f64>() * (cfg.max_reward - low))
        })
        .collect();
    let nearest = nearest_points(&filtered, &samples, cfg.max_rew_decrease, cfg.beta, rng);
    // OSRL pairs the k-th target with the k-th entry of the regrouped index list (each point
    // followed by the points lent for its extra targets), not with its own nearest point.
    let relabels = nearest
        .iter()
        .zip(&samples)
        .map(|(&i, &(cost, ret))| Relabel { source: kept[i], cost, ret })
        .collect();
    Augmentation { relabels, frontier, kept: filtered.len() }
}

/// OSRL's `grid_filter`: cells of the points' bounding box; a cell with more than `max` points
/// keeps `max` drawn at random, one with at most `min` is dropped.
fn grid_filter(
    points: &[(f64, f64)],
    xbins: usize,
    ybins: usize,
    max: usize,
    min: usize,
    rng: &mut impl Rng,
) -> Vec<usize> {
    let (mut xl, mut xh, mut yl, mut yh) =
        (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in points {
        (xl, xh, yl, yh) = (xl.min(x), xh.max(x), yl.min(y), yh.max(y));
    }
    let cell = |v: f64, lo: f64, hi: f64, bins: usize| {
        let step = (hi - lo) / bins as f64;
        if step > 0.0 {
            ((v - lo) / step).floor() as i64
        } else {
            0
        }
    };
    let mut order: Vec<(i64, i64)> = Vec::new();
    let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for (i, &(x, y)) in points.iter().enumerate() {
        let key = (cell(x, xl, xh, xbins), cell(y, yl, yh, ybins));
        cells
            .entry(key)
            .or_insert_with(|| {
                order.push(key);
                Vec::new()
            })
            .push(i);
    }
    let mut out = Vec::new();
    for key in order {
        let v = &cells[&key];
        if v.len() > max {
            out.extend(sample(rng, v.len(), max).into_iter().map(|k| v[k]));
        } else if v.len() > min {
            out.extend_from_slice(v);
        }
    }
    out
}

/// Indices of the points no other point beats on both low cost and high return.
pub fn pareto(points: &[(f64, f64)]) -> Vec<usize> {
    (0..points.len())
        .filter(|&i| {
            let (c, r) = points[i];
            !points.iter().any(|&(cj, rj)| cj <= c && rj >= r && (cj < c || rj > r))
        })
        .collect()
}

/// Least-squares polynomial of degree `deg` through `(x, y)` (numpy's `polyfit`: columns of the
/// Vandermonde matrix scaled to unit norm, solved by SVD, the least-norm solution when the
/// points cannot fix every coefficient), lowest power first.
pub fn polyfit(x: &[f64], y: &[f64], deg: usize) -> Vec<f64> {
    let (n, m) = (x.len(), deg + 1);
    if n == 0 {
        return vec![0.0; m];
    }
    let v = nalgebra::DMatrix::from_fn(n, m, |i, k| x[i].powi(k as i32));
    let scale: Vec<f64> = (0..m).map(|k| v.column(k).norm().max(f64::MIN_POSITIVE)).collect();
    let scaled = nalgebra::DMatrix::from_fn(n, m, |i, k| v[(i, k)] / scale[k]);
    let rhs = nalgebra::DVector::from_column_slice(y);
    let svd = scaled.svd(true, true);
    let eps = n as f64 * f64::EPSILON * svd.singular_values.max();
    match svd.solve(&rhs, eps) {
        Ok(c) => (0..m).map(|k| c[k] / scale[k]).collect(),
        Err(_) => vec![0.0; m],
    }
}

/// `sum_k c_k x^k`.
pub fn polyval(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ck| acc * x + ck)
}

/// OSRL's `get_nearest_point`: for every target, the nearest point at or below its cost; then,
/// for a point nearest to `k > 1` targets, `k - 1` more drawn among the points at or below its
/// cost and at most `max_decrease` below its return, weighted `1 / (distance + beta)`.
fn nearest_points(
    points: &[(f64, f64)],
    samples: &[(f64, f64)],
    max_decrease: f64,
    beta: f64,
    rng: &mut impl Rng,
) -> Vec<usize> {
    let mut order: Vec<usize> = Vec::new();
    let mut counts: HashMap<usize, usize> = HashMap::new();
    for &(c, r) in samples {
        let best = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.0 <= c)
            .min_by(|a, b| (a.1 .0 - c).hypot(a.1 .1 - r).total_cmp(&(b.1 .0 - c).hypot(b.1 .1 - r)))
            .map_or(0, |(i, _)| i);
        *counts.entry(best).or_insert_with(|| {
            order.push(best);
            0
        }) += 1;
    }
    let mut out = Vec::with_capacity(samples.len());
    for idx in order {
        out.push(idx);
        let num = counts[&idx];
        if num <= 1 {
            continue;
        }
        let (c, r) = points[idx];
        let cand: Vec<(usize, f64)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.0 <= c && p.1 >= r - max_decrease)
            .map(|(i, p)| (i, 1.0 / ((p.0 - c).hypot(p.1 - r) + beta)))
            .collect();
        let total: f64 = cand.iter().map(|c| c.1).sum();
        for _ in 1..num {
            let mut u = rng.random::<f64>() * total;
            let pick = cand.iter().find(|c| {
                u -= c.1;
                u < 0.0
            });
            out.push(pick.or(cand.last()).map_or(idx, |c| c.0));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn frontier_fit_and_relabels_sit_above_it() {
        assert_eq!(pareto(&[(0.0, 1.0), (1.0, 3.0), (1.0, 2.0), (2.0, 2.5), (0.5, 0.5)]), vec![0, 1]);
        let c = polyfit(&[0.0, 1.0, 2.0, 3.0], &[1.0, 3.0, 7.0, 13.0], 2);
        assert!(c.iter().zip([1.0, 1.0, 1.0]).all(|(a, b)| (a - b).abs() < 1e-9), "{c:?}");
        let line = polyfit(&[2.0], &[5.0], 2);
        assert!((polyval(&line, 2.0) - 5.0).abs() < 1e-9, "least-norm fit through one point");
        // A cloud under the frontier r = 10 c (c in 0..50).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let points: Vec<(f64, f64)> = (0..600)
            .map(|_| {
                let c: f64 = rng.random_range(0.0..50.0);
                (c, 10.0 * c - rng.random_range(0.0..100.0))
            })
            .collect();
        let cfg = CdtConfig { max_reward: 800.0, max_rew_decrease: 100.0, ..CdtConfig::generic(100, 500.0) };
        let aug = augment(&points, &cfg, &mut rng);
        assert!(aug.kept > 400 && aug.kept <= 600, "kept {}", aug.kept);
        assert_eq!(aug.relabels.len(), (0.2 * aug.kept as f64) as usize);
        for r in &aug.relabels {
            assert!(r.ret >= polyval(&aug.frontier, r.cost) + 1.0 - 1e-9 && r.ret <= 800.0);
            assert!(r.source < points.len());
        }
        assert!((polyval(&aug.frontier, 25.0) - 250.0).abs() < 30.0, "frontier near r = 10 c");
    }
}
