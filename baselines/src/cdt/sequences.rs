//! CDT's training windows (OSRL's `SequenceDataset`): the data's trajectories with their
//! returns-to-go and costs-to-go, the relabelled ones of [`super::augment`], each drawn with
//! weight `max(0, 70 - episode cost)` (`cost_sample` with OSRL's linear transform), a start
//! step drawn uniformly, `seq_len` steps from there padded with zeros at the episode's end.

use rand::Rng;

use super::augment::{augment, Augmentation};
use super::hyperparams::CdtConfig;
use crate::data::OfflineData;
use crate::error::{Error, Result};

/// One trajectory of the data.
#[derive(Clone, Debug)]
struct Episode {
    start: usize,
    returns: Vec<f32>,
    cost_returns: Vec<f32>,
}

/// A trajectory to draw: a data episode, with its returns shifted (0 for the data's own).
#[derive(Clone, Copy, Debug)]
struct Item {
    episode: usize,
    ret_shift: f32,
    cost_shift: f32,
}

/// A batch of windows, `size x seq` steps.
#[derive(Clone, Debug, Default)]
pub struct SeqBatch {
    /// Windows.
    pub size: usize,
    /// Steps per window.
    pub seq: usize,
    /// `size x seq x obs`.
    pub states: Vec<f32>,
    /// `size x seq x act`.
    pub actions: Vec<f32>,
    /// Returns-to-go, scaled, `size x seq`.
    pub returns: Vec<f32>,
    /// Costs-to-go, scaled, `size x seq`.
    pub cost_returns: Vec<f32>,
    /// Time steps.
    pub time_steps: Vec<usize>,
    /// 1 on real steps, 0 on padding.
    pub mask: Vec<f32>,
    /// The step's cost class (1 when its cost is at least 1, as `costs.long()` on 0/1 costs).
    pub costs: Vec<f32>,
}

/// The windows CDT trains on.
#[derive(Clone, Debug)]
pub struct Sequences {
    episodes: Vec<Episode>,
    items: Vec<Item>,
    cumulative: Vec<f64>,
    /// The relabelling that was added.
    pub augmentation: Augmentation,
    seq_len: usize,
    reward_scale: f32,
    cost_scale: f32,
}

impl Sequences {
    /// The data's trajectories plus OSRL's relabelled ones. Refused: a context longer than the
    /// longest episode, an episode longer than `episode_len` (the time-step table).
    pub fn new(data: &OfflineData, cfg: &CdtConfig, rng: &mut impl Rng) -> Result<Self> {
        let mut episodes = Vec::new();
        for r in data.data.episodes() {
            let suffix = |v: &[f32]| {
                let mut out = vec![0.0f32; v.len()];
                let mut acc = 0.0f32;
                for (o, x) in out.iter_mut().zip(v).rev() {
                    acc += x;
                    *o = acc;
                }
                out
            };
            episodes.push(Episode {
                start: r.start,
                returns: suffix(&data.rewards[r.clone()]),
                cost_returns: suffix(&data.costs[r.clone()]),
            });
        }
        let longest = episodes.iter().map(|e| e.returns.len()).max().unwrap_or(0);
        if cfg.seq_len > longest {
            return Err(Error::Config(format!(
                "CDT's context of {} steps is longer than every episode of the data (the longest has {longest}); use seq_len <= {longest}",
                cfg.seq_len
            )));
        }
        if longest > cfg.episode_len {
            return Err(Error::Config(format!(
                "an episode of {longest} steps is longer than CDT's episode_len {} (its time-step table)",
                cfg.episode_len
            )));
        }
        let points: Vec<(f64, f64)> =
            episodes.iter().map(|e| (f64::from(e.cost_returns[0]), f64::from(e.returns[0]))).collect();
        let augmentation = augment(&points, cfg, rng);
        let mut items: Vec<Item> =
            (0..episodes.len()).map(|episode| Item { episode, ret_shift: 0.0, cost_shift: 0.0 }).collect();
        items.extend(augmentation.relabels.iter().map(|r| Item {
            episode: r.source,
            ret_shift: (r.ret - points[r.source].1) as f32,
            cost_shift: (r.cost - points[r.source].0) as f32,
        }));
        let weight = |it: &Item| {
            let cost = f64::from(episodes[it.episode].cost_returns[0] + it.cost_shift);
            (cfg.cost_sample_offset - cost).max(0.0)
        };
        let mut cumulative: Vec<f64> = items
            .iter()
            .scan(0.0, |acc, it| {
                *acc += weight(it);
                Some(*acc)
            })
            .collect();
        if cumulative.last().is_none_or(|&t| t <= 0.0) {
            tracing::warn!(
                "every trajectory costs at least {}: CDT's cost-weighted sampling has no weight, drawing uniformly",
                cfg.cost_sample_offset
            );
            cumulative = (1..=items.len()).map(|k| k as f64).collect();
        }
        Ok(Sequences {
            episodes,
            items,
            cumulative,
            augmentation,
            seq_len: cfg.seq_len,
            reward_scale: cfg.reward_scale,
            cost_scale: cfg.cost_scale,
        })
    }

    /// Trajectories to draw from: the data's and the relabelled ones.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    /// Whether there is none.
    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// The data's episodes' (cost, return) points.
    pub fn episode_points(&self) -> Vec<(f64, f64)> {
        self.episodes.iter().map(|e| (f64::from(e.cost_returns[0]), f64::from(e.returns[0]))).collect()
    }

    /// Fills `batch` with `size` windows drawn from `data`.
    pub fn sample_into(&self, data: &OfflineData, size: usize, rng: &mut impl Rng, batch: &mut SeqBatch) {
        let (o, a, k) = (data.data.obs_dim(), data.data.act_dim(), self.seq_len);
        batch.size = size;
        batch.seq = k;
        for (v, w) in [(&mut batch.states, o), (&mut batch.actions, a), (&mut batch.returns, 1)] {
            v.clear();
            v.resize(size * k * w, 0.0);
        }
        for v in [&mut batch.cost_returns, &mut batch.mask, &mut batch.costs] {
            v.clear();
            v.resize(size * k, 0.0);
        }
        batch.time_steps.clear();
        let total = *self.cumulative.last().expect("at least one trajectory");
        for b in 0..size {
            let u = rng.random::<f64>() * total;
            let item = self.items[self.cumulative.partition_point(|&c| c <= u).min(self.items.len() - 1)];
            let ep = &self.episodes[item.episode];
            let len = ep.returns.len();
            let start = rng.random_range(0..len);
            for t in 0..k {
                let (row, step) = (b * k + t, start + t);
                batch.time_steps.push(step);
                if step >= len {
                    continue;
                }
                let i = ep.start + step;
                batch.states[row * o..(row + 1) * o].copy_from_slice(data.data.obs(i));
                batch.actions[row * a..(row + 1) * a].copy_from_slice(data.data.action(i));
                batch.returns[row] = (ep.returns[step] + item.ret_shift) * self.reward_scale;
                batch.cost_returns[row] = (ep.cost_returns[step] + item.cost_shift) * self.cost_scale;
                batch.mask[row] = 1.0;
                batch.costs[row] = f32::from(u8::from(data.costs[i] >= 1.0));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use datasets::Dataset;
    use rand::SeedableRng;

    /// Two episodes of 4 steps: one costs 80 (never drawn: weight 70 - 80 < 0), one costs 2.
    fn data() -> OfflineData {
        let mut d = Dataset::new(1, 1);
        for (e, cost) in [(0, 20.0), (1, 0.5)] {
            for t in 0..4 {
                d.push(&[e as f64 * 10.0 + t as f64], &[0.1], &[0.0], 1.0 + t as f64, cost, false, t == 3);
            }
        }
        OfflineData::new(&d, crate::data::Labels::Recorded).unwrap()
    }

    #[test]
    fn windows_are_padded_at_the_end_and_drawn_by_cost() {
        let cfg = CdtConfig { seq_len: 3, augment_percent: 0.0, ..CdtConfig::generic(4, 10.0) };
        let d = data();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let s = Sequences::new(&d, &cfg, &mut rng).unwrap();
        assert_eq!(s.len(), 2);
        let mut b = SeqBatch::default();
        s.sample_into(&d, 200, &mut rng, &mut b);
        for w in 0..200 {
            let first = b.states[w * 3];
            assert!(first >= 10.0, "the episode of cost 80 is never drawn");
            let start = (first - 10.0) as usize;
            assert_eq!(b.time_steps[w * 3], start);
            for t in 0..3 {
                let real = start + t < 4;
                assert_eq!(b.mask[w * 3 + t], f32::from(u8::from(real)));
                if real {
                    // Returns-to-go of rewards 1, 2, 3, 4 (scaled by 0.1); costs-to-go of 0.5 each.
                    let rtg: f32 = (start + t..4).map(|k| 1.0 + k as f32).sum();
                    assert!((b.returns[w * 3 + t] - 0.1 * rtg).abs() < 1e-5);
                    assert!((b.cost_returns[w * 3 + t] - 0.5 * (4 - start - t) as f32).abs() < 1e-6);
                    assert_eq!(b.costs[w * 3 + t], 0.0, "a cost of 0.5 is class 0");
                } else {
                    assert_eq!((b.states[w * 3 + t], b.returns[w * 3 + t]), (0.0, 0.0));
                }
            }
        }
    }
}
