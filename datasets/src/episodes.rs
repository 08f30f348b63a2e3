//! Episode structure of a dataset: boundaries, per-episode sums, selection by episodes and the
//! episode-level validation split.

use std::ops::Range;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::dataset::Dataset;
use crate::error::{Error, Result};

impl Dataset {
    /// Whether row `i` ends an episode (`terminals | timeouts`).
    #[inline]
    pub fn is_episode_end(&self, i: usize) -> bool {
        self.cols.terminals[i] || self.cols.timeouts[i]
    }

    /// Row ranges of the episodes, in order. A trailing run without an end flag is included.
    pub fn episodes(&self) -> Vec<Range<usize>> {
        let mut out = Vec::new();
        let mut start = 0;
        for i in 0..self.len() {
            if self.is_episode_end(i) {
                out.push(start..i + 1);
                start = i + 1;
            }
        }
        if start < self.len() {
            out.push(start..self.len());
        }
        out
    }

    /// For every row, the exclusive end of its episode (what future-state sampling needs).
    pub fn episode_ends(&self) -> Vec<u32> {
        let mut ends = vec![0u32; self.len()];
        for ep in self.episodes() {
            ends[ep.clone()].fill(ep.end as u32);
        }
        ends
    }

    /// Undiscounted return of every episode (the DSRL R of its score normalisation).
    pub fn episode_returns(&self) -> Vec<f64> {
        self.episode_sums(&self.cols.rewards)
    }

    /// Undiscounted cost of every episode (the DSRL C).
    pub fn episode_costs(&self) -> Vec<f64> {
        self.episode_sums(&self.cols.costs)
    }

    fn episode_sums(&self, v: &[f32]) -> Vec<f64> {
        self.episodes().into_iter().map(|r| v[r].iter().map(|&x| f64::from(x)).sum()).collect()
    }

    /// A dataset of the given row ranges, in the given order.
    pub fn select(&self, ranges: &[Range<usize>]) -> Dataset {
        let n = ranges.iter().map(|r| r.len()).sum();
        let (od, ad) = (self.obs_dim(), self.act_dim());
        let mut out = Dataset::with_capacity(od, ad, n);
        let (c, o) = (&mut out.cols, &self.cols);
        for r in ranges {
            c.observations.extend_from_slice(&o.observations[r.start * od..r.end * od]);
            c.next_observations.extend_from_slice(&o.next_observations[r.start * od..r.end * od]);
            c.actions.extend_from_slice(&o.actions[r.start * ad..r.end * ad]);
            c.rewards.extend_from_slice(&o.rewards[r.clone()]);
            c.costs.extend_from_slice(&o.costs[r.clone()]);
            c.terminals.extend_from_slice(&o.terminals[r.clone()]);
            c.timeouts.extend_from_slice(&o.timeouts[r.clone()]);
        }
        out
    }

    /// The rows in `range`, as a new dataset.
    pub fn rows(&self, range: Range<usize>) -> Dataset {
        self.select(std::slice::from_ref(&range))
    }

    /// Splits by whole episodes into (train, validation), choosing `val_fraction` of the episodes
    /// at random with `seed` (at least one each when there are two or more episodes). Both parts
    /// keep the original episode order.
    pub fn split_episodes(&self, val_fraction: f64, seed: u64) -> Result<(Dataset, Dataset)> {
        if !(0.0..1.0).contains(&val_fraction) {
            return Err(Error::Invalid(format!("validation fraction {val_fraction} is not in [0, 1)")));
        }
        let episodes = self.episodes();
        let n = episodes.len();
        let mut n_val = (val_fraction * n as f64).round() as usize;
        if val_fraction > 0.0 && n >= 2 {
            n_val = n_val.clamp(1, n - 1);
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        let mut is_val = vec![false; n];
        for &i in &order[..n_val] {
            is_val[i] = true;
        }
        let pick = |want: bool| -> Vec<Range<usize>> {
            episodes.iter().zip(&is_val).filter(|(_, &v)| v == want).map(|(r, _)| r.clone()).collect()
        };
        Ok((self.select(&pick(false)), self.select(&pick(true))))
    }
}
