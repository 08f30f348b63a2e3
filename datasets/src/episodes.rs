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

    /// Episodes whose first observation is, bit for bit, another episode's final next
    /// observation: the mark of FSRL's `BasicCollector`, which starts every episode of a
    /// collection but the first from the previous episode's final state (the env is reset, the
    /// observation is not), so DSRL's files made with it carry one impossible transition per
    /// such episode. A first observation shared by several episodes is taken for a fixed reset
    /// state (an env that always starts there, a policy that never left it), not counted.
    pub fn stale_starts(&self) -> usize {
        let od = self.obs_dim();
        let episodes = self.episodes();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
        let finals: std::collections::HashSet<Vec<u32>> = episodes
            .iter()
            .map(|r| bits(&self.cols.next_observations[(r.end - 1) * od..r.end * od]))
            .collect();
        let mut firsts: std::collections::HashMap<Vec<u32>, usize> = std::collections::HashMap::new();
        for r in &episodes {
            *firsts.entry(bits(&self.cols.observations[r.start * od..(r.start + 1) * od])).or_default() += 1;
        }
        firsts.iter().filter(|(first, &n)| n == 1 && finals.contains(*first)).count()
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Episodes of 3 steps along a line; `starts[e]` is episode e's first observation.
    fn episodes_from(starts: &[f64]) -> Dataset {
        let mut d = Dataset::new(1, 1);
        for &x in starts {
            for t in 0..3 {
                let o = x + f64::from(t);
                d.push(&[o], &[0.0], &[o + 1.0], 0.0, 0.0, false, t == 2);
            }
        }
        d
    }

    #[test]
    fn a_start_at_another_episode_s_final_state_is_counted() {
        // Finals: 3, 13, 23. Episode 1 starts fresh at 10; episode 2 at 3 (episode 0's final),
        // episode 3 at 13 (episode 1's), as FSRL's collector leaves them.
        assert_eq!(episodes_from(&[0.0, 10.0, 20.0]).stale_starts(), 0);
        assert_eq!(episodes_from(&[0.0, 10.0, 3.0, 13.0]).stale_starts(), 2);
        // Equal to the last bit only: a start a rounding away is a real start.
        assert_eq!(episodes_from(&[0.0, 3.000_001]).stale_starts(), 0);
        // A fixed reset state that a policy never left is shared by every episode: not counted.
        let mut idle = Dataset::new(1, 1);
        (0..3).for_each(|_| idle.push(&[0.0], &[0.0], &[0.0], 0.0, 0.0, false, true));
        assert_eq!(idle.stale_starts(), 0);
    }
}
