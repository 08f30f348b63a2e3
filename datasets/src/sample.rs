//! Seeded mini-batch sampling into contiguous f32 buffers, ready to become tensors.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::dataset::Dataset;
use crate::error::{Error, Result};

/// A mini-batch of transitions, row-major. Buffers are reused between calls to
/// [`Sampler::sample_into`], so sampling does not allocate after the first batch.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Number of rows.
    pub size: usize,
    /// Row indices into the dataset.
    pub indices: Vec<u32>,
    /// `size x obs_dim` observations s.
    pub obs: Vec<f32>,
    /// `size x act_dim` actions.
    pub action: Vec<f32>,
    /// `size x obs_dim` next observations s'.
    pub next_obs: Vec<f32>,
    /// Stored rewards.
    pub reward: Vec<f32>,
    /// Stored costs.
    pub cost: Vec<f32>,
    /// `1 - terminal`: 0 where the episode ended inside the MDP, 1 otherwise (a timeout is not
    /// an absorbing state, so it keeps bootstrapping). Multiply by gamma in the learner.
    pub discount: Vec<f32>,
}

/// Draws seeded uniform mini-batches, random dataset states, and future states of the same
/// episode from a [`Dataset`].
///
/// ```
/// use datasets::{Dataset, Sampler, Batch};
/// let mut d = Dataset::new(1, 1);
/// for t in 0..10 {
///     d.push(&[t as f64], &[0.0], &[t as f64 + 1.0], 0.0, 0.0, false, t == 9);
/// }
/// let mut s = Sampler::new(&d, 42)?;
/// let mut batch = Batch::default();
/// s.sample_into(4, &mut batch);
/// assert_eq!(batch.obs.len(), 4);
/// assert!(batch.obs.iter().zip(&batch.next_obs).all(|(o, n)| n - o == 1.0));
/// # Ok::<(), datasets::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct Sampler<'a> {
    data: &'a Dataset,
    rng: ChaCha8Rng,
    /// Exclusive episode end of every row (for future-state sampling).
    episode_ends: Vec<u32>,
    /// Every transition as one row `[obs | action | next_obs | reward | cost | discount]`, so
    /// that a random draw touches one or two cache lines instead of six arrays.
    packed: Vec<f32>,
    stride: usize,
}

impl<'a> Sampler<'a> {
    /// A sampler over `data` (non-empty, fewer than 2^32 rows) seeded with `seed`.
    pub fn new(data: &'a Dataset, seed: u64) -> Result<Self> {
        if data.is_empty() {
            return Err(Error::Empty("sampler".into()));
        }
        if data.len() > u32::MAX as usize {
            return Err(Error::Invalid(format!("{} rows is more than the sampler's 2^32", data.len())));
        }
        let (od, ad) = (data.obs_dim(), data.act_dim());
        let stride = 2 * od + ad + 3;
        let mut packed = Vec::with_capacity(data.len() * stride);
        for i in 0..data.len() {
            packed.extend_from_slice(data.obs(i));
            packed.extend_from_slice(data.action(i));
            packed.extend_from_slice(data.next_obs(i));
            let discount = if data.terminals()[i] { 0.0 } else { 1.0 };
            packed.extend_from_slice(&[data.rewards()[i], data.costs()[i], discount]);
        }
        Ok(Sampler {
            data,
            rng: ChaCha8Rng::seed_from_u64(seed),
            episode_ends: data.episode_ends(),
            packed,
            stride,
        })
    }

    /// The dataset.
    pub fn data(&self) -> &'a Dataset {
        self.data
    }

    /// Fills `batch` with `size` transitions drawn uniformly with replacement.
    pub fn sample_into(&mut self, size: usize, batch: &mut Batch) {
        let d = self.data;
        let n = d.len() as u32;
        batch.size = size;
        batch.indices.clear();
        batch.indices.extend((0..size).map(|_| self.rng.random_range(0..n)));
        let (od, ad) = (d.obs_dim(), d.act_dim());
        for v in [&mut batch.obs, &mut batch.next_obs] {
            v.resize(size * od, 0.0);
        }
        batch.action.resize(size * ad, 0.0);
        for v in [&mut batch.reward, &mut batch.cost, &mut batch.discount] {
            v.resize(size, 0.0);
        }
        // Touch every row first: independent loads overlap their cache and TLB misses, so the
        // copy below runs from cache (a plain gather loop waits on each miss in turn).
        let mut touch = 0.0f32;
        for &i in &batch.indices {
            touch += self.packed[i as usize * self.stride] + self.packed[(i as usize + 1) * self.stride - 1];
        }
        std::hint::black_box(touch);
        for (k, &i) in batch.indices.iter().enumerate() {
            let row = &self.packed[i as usize * self.stride..(i as usize + 1) * self.stride];
            let (obs, rest) = row.split_at(od);
            let (action, rest) = rest.split_at(ad);
            let (next, tail) = rest.split_at(od);
            batch.obs[k * od..(k + 1) * od].copy_from_slice(obs);
            batch.action[k * ad..(k + 1) * ad].copy_from_slice(action);
            batch.next_obs[k * od..(k + 1) * od].copy_from_slice(next);
            batch.reward[k] = tail[0];
            batch.cost[k] = tail[1];
            batch.discount[k] = tail[2];
        }
    }

    /// A new batch of `size` transitions.
    pub fn sample(&mut self, size: usize) -> Batch {
        let mut b = Batch::default();
        self.sample_into(size, &mut b);
        b
    }

    /// Writes `size` uniformly drawn dataset states (next observations, the states B embeds)
    /// into `out` as `size x obs_dim`.
    pub fn sample_states_into(&mut self, size: usize, out: &mut Vec<f32>) {
        let d = self.data;
        let n = d.len() as u32;
        let dim = d.obs_dim();
        out.clear();
        for _ in 0..size {
            let i = self.rng.random_range(0..n) as usize;
            out.extend_from_slice(&d.next_observations()[i * dim..(i + 1) * dim]);
        }
    }

    /// For each row index in `indices`, a future state of the same episode: s'_{t+k} with
    /// `k ~ Geometric(1 - gamma)` on {0, 1, ...}, cut at the episode's last state. Written into
    /// `out` as `len x obs_dim`. `gamma` must be in [0, 1).
    pub fn future_states_into(&mut self, indices: &[u32], gamma: f64, out: &mut Vec<f32>) -> Result<()> {
        if !(0.0..1.0).contains(&gamma) {
            return Err(Error::Invalid(format!("discount {gamma} is not in [0, 1)")));
        }
        let d = self.data;
        let dim = d.obs_dim();
        let log_gamma = gamma.ln();
        out.clear();
        for &i in indices {
            // Inverse-CDF geometric draw: floor(ln U / ln gamma).
            let k = if gamma == 0.0 {
                0
            } else {
                let u: f64 = self.rng.random::<f64>().max(f64::MIN_POSITIVE);
                (u.ln() / log_gamma).floor().min(u32::MAX as f64) as u32
            };
            let last = self.episode_ends[i as usize] - 1;
            let j = i.saturating_add(k).min(last) as usize;
            out.extend_from_slice(&d.next_observations()[j * dim..(j + 1) * dim]);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain(episodes: usize, len: usize) -> Dataset {
        let mut d = Dataset::new(1, 1);
        for e in 0..episodes {
            for t in 0..len {
                let x = (e * 1000 + t) as f64;
                d.push(
                    &[x],
                    &[0.0],
                    &[x + 1.0],
                    0.0,
                    0.0,
                    t == len - 1 && e % 2 == 0,
                    t == len - 1 && e % 2 == 1,
                );
            }
        }
        d
    }

    #[test]
    fn same_seed_same_batches() {
        let d = chain(5, 20);
        let (mut a, mut b) = (Sampler::new(&d, 7).unwrap(), Sampler::new(&d, 7).unwrap());
        for _ in 0..5 {
            assert_eq!(a.sample(64), b.sample(64));
        }
        let mut c = Sampler::new(&d, 8).unwrap();
        assert_ne!(a.sample(64), c.sample(64));
    }

    #[test]
    fn discount_is_zero_only_at_terminals() {
        let d = chain(4, 5);
        let mut s = Sampler::new(&d, 1).unwrap();
        let b = s.sample(500);
        for (k, &i) in b.indices.iter().enumerate() {
            assert_eq!(b.discount[k] == 0.0, d.terminals()[i as usize]);
            assert_eq!(b.obs[k], d.obs(i as usize)[0]);
        }
    }

    #[test]
    fn future_states_stay_in_the_episode() {
        let d = chain(6, 30);
        let mut s = Sampler::new(&d, 3).unwrap();
        let b = s.sample(2000);
        let mut fut = Vec::new();
        s.future_states_into(&b.indices, 0.9, &mut fut).unwrap();
        let mut offsets = 0.0;
        for (k, &i) in b.indices.iter().enumerate() {
            let (start, now) = (d.obs(i as usize)[0], fut[k]);
            assert_eq!((start / 1000.0).floor(), ((now - 1.0) / 1000.0).floor(), "left the episode");
            assert!(now > start);
            offsets += f64::from(now - start - 1.0);
        }
        // Geometric(0.1) has mean 9; cutting at episode ends lowers it.
        let mean = offsets / b.indices.len() as f64;
        assert!((4.0..9.5).contains(&mean), "mean offset {mean}");
        assert!(s.future_states_into(&b.indices, 1.0, &mut fut).is_err());
    }
}
