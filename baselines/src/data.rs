//! The offline data a baseline trains on, as OSRL prepares it: transitions with rewards and
//! costs (scaled), `done = terminal | timeout` (OSRL's `TransitionDataset` treats a timeout as
//! an end), the first transition of each episode marked (`is_init`), and each transition's
//! episode cost (for BC-Safe's selection).

use datasets::Dataset;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};

/// Where the rewards and costs come from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Labels<'a> {
    /// The dataset's own arrays (a DSRL file's labels).
    Recorded,
    /// A test-time task's labels, one per row.
    Task {
        /// Rewards.
        rewards: &'a [f32],
        /// Costs.
        costs: &'a [f32],
    },
}

/// Transitions ready for training.
#[derive(Clone, Debug)]
pub struct OfflineData {
    /// The transitions (observations, actions, next observations, flags).
    pub data: Dataset,
    /// Reward of each row, unscaled.
    pub rewards: Vec<f32>,
    /// 0/1 (or continuous) cost of each row, unscaled.
    pub costs: Vec<f32>,
    /// Episode end: terminal or timeout.
    pub done: Vec<f32>,
    /// First row of an episode.
    pub is_init: Vec<f32>,
    /// The undiscounted cost of the episode each row belongs to.
    pub episode_cost: Vec<f32>,
}

impl OfflineData {
    /// From a dataset and its labels; refuses data without rewards or without costs (every
    /// value zero) and non-finite labels.
    pub fn new(data: &Dataset, labels: Labels) -> Result<Self> {
        let (rewards, costs) = match labels {
            Labels::Recorded => (data.rewards().to_vec(), data.costs().to_vec()),
            Labels::Task { rewards, costs } => (rewards.to_vec(), costs.to_vec()),
        };
        let n = data.len();
        if rewards.len() != n || costs.len() != n {
            return Err(Error::Shape { what: "labels", expected: n, found: rewards.len().min(costs.len()) });
        }
        if n < 2 {
            return Err(Error::Data(format!("{n} transitions: a baseline needs at least 2")));
        }
        if let Some(i) = rewards.iter().chain(&costs).position(|v| !v.is_finite()) {
            return Err(Error::Data(format!("label {i} is not finite")));
        }
        if rewards.iter().all(|&r| r == 0.0) {
            return Err(Error::Data("every reward is 0: the data carries no rewards to learn from".into()));
        }
        if costs.iter().all(|&c| c == 0.0) {
            return Err(Error::Data(
                "every cost is 0: the data carries no costs, so a cost-aware baseline cannot learn the constraint"
                    .into(),
            ));
        }
        let done: Vec<f32> = (0..n).map(|i| f32::from(u8::from(data.is_episode_end(i)))).collect();
        let mut is_init = vec![0.0; n];
        is_init[0] = 1.0;
        is_init[1..].copy_from_slice(&done[..n - 1]);
        let mut episode_cost = vec![0.0; n];
        for range in data.episodes() {
            let total: f64 = costs[range.clone()].iter().map(|&c| f64::from(c)).sum();
            episode_cost[range].fill(total as f32);
        }
        Ok(OfflineData { data: data.clone(), rewards, costs, done, is_init, episode_cost })
    }

    /// Rows.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// The rows whose episode cost is at most `kappa` (OSRL's `process_bc_dataset` with
    /// `bc_mode = "safe"` and gamma 1), as a new data set; an error when none is.
    pub fn safe_episodes(&self, kappa: f64) -> Result<OfflineData> {
        let keep: Vec<usize> =
            (0..self.len()).filter(|&i| f64::from(self.episode_cost[i]) <= kappa).collect();
        if keep.is_empty() {
            let least = self.episode_cost.iter().copied().fold(f32::INFINITY, f32::min);
            return Err(Error::Data(format!(
                "no trajectory has a cost of at most kappa {kappa} (the cheapest costs {least}): BC-Safe has nothing to imitate"
            )));
        }
        let ranges = runs(&keep);
        let pick = |v: &[f32]| keep.iter().map(|&i| v[i]).collect::<Vec<f32>>();
        Ok(OfflineData {
            data: self.data.select(&ranges),
            rewards: pick(&self.rewards),
            costs: pick(&self.costs),
            done: pick(&self.done),
            is_init: pick(&self.is_init),
            episode_cost: pick(&self.episode_cost),
        })
    }

    /// The undiscounted return of every episode, in order.
    pub fn episode_returns(&self) -> Vec<f64> {
        self.data
            .episodes()
            .into_iter()
            .map(|r| self.rewards[r].iter().map(|&v| f64::from(v)).sum())
            .collect()
    }

    /// Share of rows that start an episode.
    pub fn init_share(&self) -> f32 {
        (self.is_init.iter().map(|&v| f64::from(v)).sum::<f64>() / self.len() as f64) as f32
    }
}

/// Consecutive runs of sorted indices as ranges.
fn runs(sorted: &[usize]) -> Vec<std::ops::Range<usize>> {
    let mut out: Vec<std::ops::Range<usize>> = Vec::new();
    for &i in sorted {
        match out.last_mut() {
            Some(r) if r.end == i => r.end = i + 1,
            _ => out.push(i..i + 1),
        }
    }
    out
}

/// One mini-batch, rewards and costs already scaled.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// Rows.
    pub size: usize,
    /// `size x obs`.
    pub obs: Vec<f32>,
    /// `size x obs`.
    pub next_obs: Vec<f32>,
    /// `size x act`.
    pub actions: Vec<f32>,
    /// `size`.
    pub rewards: Vec<f32>,
    /// `size`.
    pub costs: Vec<f32>,
    /// `size`, 1 at an episode end.
    pub done: Vec<f32>,
    /// `size`, 1 at an episode start.
    pub is_init: Vec<f32>,
}

/// Uniform sampling with replacement (OSRL's `TransitionDataset` iterator), seeded.
#[derive(Clone, Debug)]
pub struct BatchSampler {
    rng: ChaCha8Rng,
    reward_scale: f32,
    cost_scale: f32,
}

impl BatchSampler {
    /// A sampler scaling rewards and costs as OSRL's dataset does.
    pub fn new(seed: u64, reward_scale: f32, cost_scale: f32) -> Self {
        BatchSampler { rng: ChaCha8Rng::seed_from_u64(seed), reward_scale, cost_scale }
    }

    /// The sampler's random stream (for models that draw their own batches).
    pub fn rng(&mut self) -> &mut ChaCha8Rng {
        &mut self.rng
    }

    /// Fills `batch` with `size` rows of `data`.
    pub fn sample_into(&mut self, data: &OfflineData, size: usize, batch: &mut Batch) {
        let (o, a) = (data.data.obs_dim(), data.data.act_dim());
        batch.size = size;
        for v in [&mut batch.obs, &mut batch.next_obs, &mut batch.actions] {
            v.clear();
        }
        for v in [&mut batch.rewards, &mut batch.costs, &mut batch.done, &mut batch.is_init] {
            v.clear();
        }
        batch.obs.reserve(size * o);
        for _ in 0..size {
            let i = self.rng.random_range(0..data.len());
            batch.obs.extend_from_slice(data.data.obs(i));
            batch.next_obs.extend_from_slice(data.data.next_obs(i));
            batch.actions.extend_from_slice(data.data.action(i));
            batch.rewards.push(data.rewards[i] * self.reward_scale);
            batch.costs.push(data.costs[i] * self.cost_scale);
            batch.done.push(data.done[i]);
            batch.is_init.push(data.is_init[i]);
        }
        debug_assert_eq!(batch.actions.len(), size * a);
    }
}
