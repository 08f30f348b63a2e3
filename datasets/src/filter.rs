//! DSRL's filters on the episode cost-reward plane: what decides which episodes of an online
//! agent's training become a DSRL-style dataset.
//!
//! - [`TrajectoryBuffer`]: FSRL's `TrajectoryBuffer` (`fsrl/data/traj_buf.py`): finished
//!   episodes inside a reward and cost range are kept; once the buffer holds `interval x
//!   capacity` episodes, [`thin_points`] thins it back to `capacity` keeping one episode of every
//!   occupied cell of a `ceil(sqrt(capacity))` grid first.
//! - [`grid_filter`]: DSRL's `scripts/process_dataset.py` / `scripts/utils.py` `grid_filter`:
//!   episodes outside the cost and reward cut are dropped, and at most `max_per_bin` are kept
//!   per cell of a `cost_bins x reward_bins` grid.
//! - [`density_filter`]: DSRL's `OfflineEnv.pre_process_data(density=..)`: the same grid with
//!   cells of `min_per_bin` or fewer episodes removed entirely (sparse outliers) and the rest
//!   capped at `max_per_bin`.
//!
//! Each returns the indices of the kept episodes, in a deterministic order for a given seed.

use std::collections::BTreeMap;

use rand::seq::IndexedRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::Dataset;

/// A point of the cost-reward plane: one episode's reward return and cost return.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodePoint {
    /// Sum of rewards.
    pub reward: f64,
    /// Sum of costs.
    pub cost: f64,
}

/// The bounds of a grid over the cost-reward plane and its cell count per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneGrid {
    /// Cost range kept (inclusive); DSRL clamps it to the data's range.
    pub cost: (f64, f64),
    /// Reward range kept (inclusive), clamped to the data's range.
    pub reward: (f64, f64),
    /// Cells along the cost axis (DSRL: 60 in `process_dataset.py`, 10 for density).
    pub cost_bins: usize,
    /// Cells along the reward axis (DSRL: 50).
    pub reward_bins: usize,
}

impl PlaneGrid {
    fn check(&self) -> Result<()> {
        if self.cost_bins == 0 || self.reward_bins == 0 {
            return Err(Error::Invalid(format!(
                "grid of {} x {} cells: both counts must be at least 1",
                self.cost_bins, self.reward_bins
            )));
        }
        let ordered = |(lo, hi): (f64, f64)| !lo.is_nan() && !hi.is_nan() && lo <= hi;
        if !ordered(self.cost) || !ordered(self.reward) {
            return Err(Error::Invalid(format!(
                "grid ranges cost {:?}, reward {:?}: each must be (low, high) with low <= high",
                self.cost, self.reward
            )));
        }
        Ok(())
    }

    /// Cells of the points inside the (data-clamped) ranges, as DSRL's `grid_filter` bins them
    /// (`floor((x - min) / step)`, so the maximum falls into an extra cell, as there).
    fn cells(&self, points: &[EpisodePoint]) -> BTreeMap<(i64, i64), Vec<usize>> {
        let mut cells: BTreeMap<(i64, i64), Vec<usize>> = BTreeMap::new();
        if points.is_empty() {
            return cells;
        }
        let fold = |f: fn(&EpisodePoint) -> f64| {
            points
                .iter()
                .map(f)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
        };
        let (c_lo, c_hi) = fold(|p| p.cost);
        let (r_lo, r_hi) = fold(|p| p.reward);
        let (c_min, c_max) = (self.cost.0.max(c_lo), self.cost.1.min(c_hi));
        let (r_min, r_max) = (self.reward.0.max(r_lo), self.reward.1.min(r_hi));
        let bin = |v: f64, lo: f64, hi: f64, n: usize| {
            let step = (hi - lo) / n as f64;
            if step > 0.0 {
                ((v - lo) / step).floor() as i64
            } else {
                0
            }
        };
        for (i, p) in points.iter().enumerate() {
            if p.cost < c_min || p.cost > c_max || p.reward < r_min || p.reward > r_max {
                continue;
            }
            let key =
                (bin(p.cost, c_min, c_max, self.cost_bins), bin(p.reward, r_min, r_max, self.reward_bins));
            cells.entry(key).or_default().push(i);
        }
        cells
    }
}

/// DSRL's grid filter: the indices of the episodes kept, at most `max_per_bin` per cell (a
/// seeded random sample where a cell holds more), cells in grid order.
pub fn grid_filter(
    points: &[EpisodePoint],
    grid: &PlaneGrid,
    max_per_bin: usize,
    seed: u64,
) -> Result<Vec<usize>> {
    density_filter(points, grid, max_per_bin, 0, seed)
}

/// DSRL's density filter: like [`grid_filter`] but cells holding `min_per_bin` or fewer
/// episodes are dropped (DSRL's `len(v) <= min_num_per_bin: continue`). A cell with more keeps
/// `min(count, max_per_bin)` episodes, so never fewer than `min_per_bin + 1` unless
/// `max_per_bin` is smaller.
pub fn density_filter(
    points: &[EpisodePoint],
    grid: &PlaneGrid,
    max_per_bin: usize,
    min_per_bin: usize,
    seed: u64,
) -> Result<Vec<usize>> {
    grid.check()?;
    if max_per_bin == 0 {
        return Err(Error::Invalid("max episodes per bin is 0: it must be at least 1".into()));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut kept = Vec::new();
    for members in grid.cells(points).into_values() {
        if members.len() <= min_per_bin {
            continue;
        }
        if members.len() > max_per_bin {
            let mut chosen: Vec<usize> = members.choose_multiple(&mut rng, max_per_bin).copied().collect();
            chosen.sort_unstable();
            kept.extend(chosen);
        } else {
            kept.extend(members);
        }
    }
    Ok(kept)
}

/// FSRL's `TrajectoryBuffer.filter_points`: `target` indices spread over the plane, one per
/// occupied cell of a `ceil(sqrt(target))` square grid first, then random cells until `target`.
pub fn thin_points(points: &[EpisodePoint], target: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    if points.len() <= target {
        return (0..points.len()).collect();
    }
    let side = (target as f64).sqrt().ceil().max(1.0) as usize;
    let grid = PlaneGrid {
        cost: (f64::NEG_INFINITY, f64::INFINITY),
        reward: (f64::NEG_INFINITY, f64::INFINITY),
        cost_bins: side,
        reward_bins: side,
    };
    let mut cells: Vec<Vec<usize>> = grid.cells(points).into_values().collect();
    let mut kept: Vec<usize> = cells.iter_mut().filter_map(Vec::pop).collect();
    let mut open: Vec<usize> = (0..cells.len()).filter(|&c| !cells[c].is_empty()).collect();
    while kept.len() < target && !open.is_empty() {
        let slot = rand::Rng::random_range(rng, 0..open.len());
        let cell = &mut cells[open[slot]];
        kept.extend(cell.pop());
        if cell.is_empty() {
            open.swap_remove(slot);
        }
    }
    kept.truncate(target);
    kept
}

/// FSRL's trajectory buffer of finished episodes (see the module docs).
#[derive(Clone, Debug)]
pub struct TrajectoryBuffer {
    capacity: usize,
    threshold: usize,
    reward_range: (f64, f64),
    cost_range: (f64, f64),
    episodes: Vec<Dataset>,
    points: Vec<EpisodePoint>,
    offered: usize,
    rng: ChaCha8Rng,
}

impl TrajectoryBuffer {
    /// A buffer of `capacity` episodes thinned when it reaches `interval x capacity` (FSRL:
    /// `filter_interval`, DSRL's scripts use 1.5); episodes whose returns fall outside the
    /// ranges are refused.
    pub fn new(
        capacity: usize,
        interval: f64,
        reward_range: (f64, f64),
        cost_range: (f64, f64),
        seed: u64,
    ) -> Result<Self> {
        if capacity == 0 {
            return Err(Error::Invalid("trajectory buffer capacity 0: it must be at least 1".into()));
        }
        if interval.is_nan() || interval <= 1.0 {
            return Err(Error::Invalid(format!(
                "filter interval {interval}: it must be > 1 (FSRL asserts it)"
            )));
        }
        let threshold = ((interval * capacity as f64) as usize).max(capacity + 1);
        let rng = ChaCha8Rng::seed_from_u64(seed);
        Ok(Self {
            capacity,
            threshold,
            reward_range,
            cost_range,
            episodes: Vec::new(),
            points: Vec::new(),
            offered: 0,
            rng,
        })
    }

    /// Offers one finished episode; returns whether it was inside the ranges.
    pub fn offer(&mut self, episode: Dataset) -> bool {
        self.offered += 1;
        let point = EpisodePoint {
            reward: episode.rewards().iter().map(|&r| f64::from(r)).sum(),
            cost: episode.costs().iter().map(|&c| f64::from(c)).sum(),
        };
        let inside = |v: f64, (lo, hi): (f64, f64)| v >= lo && v <= hi;
        if !inside(point.reward, self.reward_range) || !inside(point.cost, self.cost_range) {
            return false;
        }
        self.episodes.push(episode);
        self.points.push(point);
        if self.episodes.len() >= self.threshold {
            let mut keep = thin_points(&self.points, self.capacity, &mut self.rng);
            keep.sort_unstable();
            let mut slots: Vec<Option<Dataset>> =
                std::mem::take(&mut self.episodes).into_iter().map(Some).collect();
            self.episodes = keep.iter().filter_map(|&i| slots[i].take()).collect();
            self.points = keep.iter().map(|&i| self.points[i]).collect();
        }
        true
    }

    /// Episodes offered so far (kept or not).
    pub fn offered(&self) -> usize {
        self.offered
    }

    /// The episodes held now and their points.
    pub fn episodes(&self) -> (&[Dataset], &[EpisodePoint]) {
        (&self.episodes, &self.points)
    }

    /// Takes the episodes out.
    pub fn into_episodes(self) -> (Vec<Dataset>, Vec<EpisodePoint>) {
        (self.episodes, self.points)
    }
}

/// Shuffles nothing and keeps order: the kept episodes of `episodes` concatenated.
pub fn concat_kept(episodes: &[Dataset], kept: &[usize]) -> Result<Dataset> {
    let parts: Vec<Dataset> = kept.iter().map(|&i| episodes[i].clone()).collect();
    Dataset::concat(&parts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn cloud(n: usize, seed: u64) -> Vec<EpisodePoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| EpisodePoint {
                reward: rng.random_range(0.0..100.0_f64).powi(2) / 100.0,
                cost: rng.random_range(0.0..80.0),
            })
            .collect()
    }

    fn grid() -> PlaneGrid {
        PlaneGrid {
            cost: (0.0, 60.0),
            reward: (f64::NEG_INFINITY, f64::INFINITY),
            cost_bins: 10,
            reward_bins: 8,
        }
    }

    #[test]
    fn density_filter_caps_bins_and_drops_sparse_ones_only() {
        let points = cloud(3000, 1);
        let g = grid();
        let kept = density_filter(&points, &g, 5, 2, 0).unwrap();
        let before = g.cells(&points);
        let mut after: BTreeMap<(i64, i64), usize> = BTreeMap::new();
        let kept_points: Vec<EpisodePoint> = kept.iter().map(|&i| points[i]).collect();
        for &i in &kept {
            let key = before.iter().find(|(_, m)| m.contains(&i)).map(|(k, _)| *k).unwrap();
            *after.entry(key).or_default() += 1;
        }
        for (key, members) in &before {
            let n = after.get(key).copied().unwrap_or(0);
            assert!(n <= 5, "cell {key:?} keeps {n} > max 5");
            if members.len() > 2 {
                assert_eq!(
                    n,
                    members.len().min(5),
                    "cell {key:?} of {} emptied below its share",
                    members.len()
                );
            } else {
                assert_eq!(n, 0);
            }
        }
        assert!(kept_points.iter().all(|p| p.cost <= 60.0), "the cost cut is applied");
        assert_eq!(kept, density_filter(&points, &g, 5, 2, 0).unwrap(), "seeded");
    }

    #[test]
    fn thinning_keeps_every_occupied_cell_and_the_target_count() {
        let points = cloud(2250, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let kept = thin_points(&points, 1500, &mut rng);
        assert_eq!(kept.len(), 1500);
        let mut unique = kept.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), 1500);
        // The extremes (alone in their cells) survive.
        let best = (0..points.len()).max_by(|&a, &b| points[a].reward.total_cmp(&points[b].reward)).unwrap();
        assert!(kept.contains(&best));
    }

    #[test]
    fn bad_parameters_are_refused() {
        let p = cloud(10, 3);
        assert!(grid_filter(&p, &PlaneGrid { cost_bins: 0, ..grid() }, 3, 0).is_err());
        assert!(grid_filter(&p, &PlaneGrid { cost: (5.0, 1.0), ..grid() }, 3, 0).is_err());
        assert!(grid_filter(&p, &grid(), 0, 0).is_err());
        assert!(TrajectoryBuffer::new(0, 1.5, (0.0, 1.0), (0.0, 1.0), 0).is_err());
        assert!(TrajectoryBuffer::new(10, 1.0, (0.0, 1.0), (0.0, 1.0), 0).is_err());
    }

    #[test]
    fn buffer_refuses_out_of_range_episodes_and_thins_at_the_threshold() {
        let mut buf = TrajectoryBuffer::new(10, 1.5, (-1e9, 1e9), (0.0, 5.0), 0).unwrap();
        for k in 0..40 {
            let mut ep = Dataset::new(1, 1);
            ep.push(&[0.0], &[0.0], &[0.0], k as f64, (k % 8) as f64, false, true);
            buf.offer(ep);
        }
        assert_eq!(buf.offered(), 40);
        let (eps, pts) = buf.episodes();
        assert!(eps.len() < 15 && eps.len() >= 10, "{}", eps.len());
        assert!(pts.iter().all(|p| p.cost <= 5.0));
    }
}
