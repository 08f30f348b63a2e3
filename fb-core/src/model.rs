//! The trained FB model, the [`Representation`] trait and zero-shot task inference.

use serde::{Deserialize, Serialize};

use crate::config::FbConfig;
use crate::error::{Error, Result};
use crate::nets::{ActorNet, BackwardNet, ForwardNet};

/// Observation normalisation `(s - mean) / std`, fitted on the dataset and stored with the model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObsNorm {
    /// Per-dimension mean.
    pub mean: Vec<f32>,
    /// Per-dimension std (dimensions with a spread below 1e-6 use 1).
    pub std: Vec<f32>,
}

impl ObsNorm {
    /// From dataset statistics.
    pub fn from_stats(stats: &datasets::Stats) -> Self {
        let std = stats.std.iter().map(|&s| if s > 1e-6 { s } else { 1.0 }).collect();
        ObsNorm { mean: stats.mean.clone(), std }
    }

    /// Normalises rows of `obs` into `out`.
    pub fn apply(&self, obs: &[f32], out: &mut Vec<f32>) {
        let d = self.mean.len();
        out.resize(obs.len(), 0.0);
        for (row, o) in obs.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
            for (((x, y), m), s) in row.iter().zip(o.iter_mut()).zip(&self.mean).zip(&self.std) {
                *y = (x - m) / s;
            }
        }
    }
}

/// A task for a trained representation: the raw vector `w = E[(r - mean r) B(s')]`, its
/// projection `z` onto the sphere of radius sqrt(d) (which indexes the policy), and the
/// constant part of the reward.
///
/// With B normalised, F^T w cannot represent a constant reward (`F^T E[B]` is not pinned to
/// 1 / (1 - gamma)), so the reward's mean is taken out before inference and added back
/// exactly: `Q(s, a) = F(s, a, z)^T w + mean_reward / (1 - gamma)`. A constant reward has
/// `w = 0` and `Q = c / (1 - gamma)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TaskVector {
    /// `E[(r - mean r) B(s')]` over the inference sample.
    pub raw: Vec<f32>,
    /// `sqrt(d) raw / |raw|` (the first axis when `raw` is zero: every policy is optimal then).
    pub z: Vec<f32>,
    /// Mean reward over the inference sample.
    pub mean_reward: f32,
    /// `mean_reward / (1 - gamma)`: the value of the constant part.
    pub offset: f32,
}

impl TaskVector {
    /// The task `E[(r - mean r) B(s')]` of `labels` (`n`) on their states' embeddings `b` (`n x d`,
    /// [`Representation::embed_backward`]): what [`Representation::infer_z`] returns, for a caller
    /// that embeds the states once for several labellings.
    pub fn from_embeddings(b: &[f32], d: usize, labels: &[f32], gamma: f32) -> Result<Self> {
        let n = labels.len();
        if d == 0 || b.len() != n * d {
            return Err(Error::Shape { what: "inference rewards", expected: b.len() / d.max(1), found: n });
        }
        if let Some(i) = labels.iter().position(|r| !r.is_finite()) {
            return Err(Error::Config(format!("inference reward {i} is {}", labels[i])));
        }
        let mean = (labels.iter().map(|&r| f64::from(r)).sum::<f64>() / n as f64) as f32;
        let mut acc = vec![0.0f64; d];
        for (row, &r) in b.chunks_exact(d).zip(labels) {
            let w = f64::from(r - mean);
            for (a, v) in acc.iter_mut().zip(row) {
                *a += w * f64::from(*v);
            }
        }
        let raw = acc.iter().map(|a| (a / n as f64) as f32).collect();
        Ok(TaskVector::from_raw(raw, mean, gamma))
    }

    /// A task from a raw vector and a constant part (for combinations such as `z_R - lambda z_C`).
    pub fn from_raw(raw: Vec<f32>, mean_reward: f32, gamma: f32) -> Self {
        let d = raw.len();
        let norm = raw.iter().map(|v| v * v).sum::<f32>().sqrt();
        let z = if norm > 1e-12 {
            raw.iter().map(|v| v * (d as f32).sqrt() / norm).collect()
        } else {
            let mut z = vec![0.0; d];
            z[0] = (d as f32).sqrt();
            z
        };
        TaskVector { raw, z, mean_reward, offset: mean_reward / (1.0 - gamma) }
    }

    /// `self + factor * other` on the raw vectors and the constants (the task r + factor c).
    pub fn combine(&self, other: &TaskVector, factor: f32, gamma: f32) -> TaskVector {
        let raw = self.raw.iter().zip(&other.raw).map(|(a, b)| a + factor * b).collect();
        TaskVector::from_raw(raw, self.mean_reward + factor * other.mean_reward, gamma)
    }
}

/// What FB-safe and the CLI need of a pre-trained representation.
pub trait Representation: Send + Sync {
    /// The method's name ("FB", "VC-FB"): what trained it.
    fn name(&self) -> &'static str;
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn act_dim(&self) -> usize;
    /// Dimension of z.
    fn z_dim(&self) -> usize;
    /// Discount the representation was trained with.
    fn gamma(&self) -> f32;
    /// Infers a task from `next_obs` rows (`n x obs_dim`) labelled with `rewards` (`n`).
    fn infer_z(&mut self, next_obs: &[f32], rewards: &[f32]) -> Result<TaskVector>;
    /// `B(s')` per row of `next_obs` (`n x z_dim`): the embedding `infer_z` weighs the rewards
    /// with (for [`crate::reward_span`]).
    fn embed_backward(&mut self, next_obs: &[f32]) -> Result<Vec<f32>>;
    /// The deterministic action of pi_z at each row of `obs` (`rows x obs_dim`) for one `z`;
    /// writes `rows x act_dim` into `actions`.
    fn act_batch(&mut self, obs: &[f32], z: &[f32], actions: &mut Vec<f32>) -> Result<()>;
    /// `F(s, a, z)^T w + offset` per row (mean over F's heads): the Q-value of pi_z for the task `w`.
    fn q_batch(&mut self, obs: &[f32], action: &[f32], z: &[f32], task: &TaskVector) -> Result<Vec<f32>>;
    /// A copy that acts on its own (each policy gets one, so policies can run in parallel).
    fn clone_boxed(&self) -> Box<dyn Representation>;

    /// [`Representation::act_batch`] for one observation.
    fn act(&mut self, obs: &[f32], z: &[f32], action: &mut [f32]) -> Result<()> {
        let mut out = Vec::with_capacity(action.len());
        self.act_batch(obs, z, &mut out)?;
        if out.len() != action.len() {
            return Err(Error::Shape {
                what: "action (one observation)",
                expected: out.len(),
                found: action.len(),
            });
        }
        action.copy_from_slice(&out);
        Ok(())
    }

    /// [`Representation::q_batch`] for one transition.
    fn q(&mut self, obs: &[f32], action: &[f32], z: &[f32], task: &TaskVector) -> Result<f32> {
        Ok(self.q_batch(obs, action, z, task)?[0])
    }
}

macro_rules! forward_representation {
    ($($ty:ty),*) => {$(
        impl<R: Representation + ?Sized> Representation for $ty {
            fn name(&self) -> &'static str {
                (**self).name()
            }
            fn obs_dim(&self) -> usize {
                (**self).obs_dim()
            }
            fn act_dim(&self) -> usize {
                (**self).act_dim()
            }
            fn z_dim(&self) -> usize {
                (**self).z_dim()
            }
            fn gamma(&self) -> f32 {
                (**self).gamma()
            }
            fn infer_z(&mut self, next_obs: &[f32], rewards: &[f32]) -> Result<TaskVector> {
                (**self).infer_z(next_obs, rewards)
            }
            fn embed_backward(&mut self, next_obs: &[f32]) -> Result<Vec<f32>> {
                (**self).embed_backward(next_obs)
            }
            fn act_batch(&mut self, obs: &[f32], z: &[f32], actions: &mut Vec<f32>) -> Result<()> {
                (**self).act_batch(obs, z, actions)
            }
            fn q_batch(&mut self, obs: &[f32], action: &[f32], z: &[f32], task: &TaskVector) -> Result<Vec<f32>> {
                (**self).q_batch(obs, action, z, task)
            }
            fn act(&mut self, obs: &[f32], z: &[f32], action: &mut [f32]) -> Result<()> {
                (**self).act(obs, z, action)
            }
            fn q(&mut self, obs: &[f32], action: &[f32], z: &[f32], task: &TaskVector) -> Result<f32> {
                (**self).q(obs, action, z, task)
            }
            fn clone_boxed(&self) -> Box<dyn Representation> {
                (**self).clone_boxed()
            }
        }
    )*};
}

forward_representation!(&mut R, Box<R>);

/// F, B and the actor with their dimensions, configuration and observation normalisation.
#[derive(Clone, Debug)]
pub struct FbModel {
    /// The hyperparameters it was built with.
    pub config: FbConfig,
    /// Observation width.
    pub obs_dim: usize,
    /// Action width.
    pub act_dim: usize,
    /// Observation normalisation, if the config asks for it.
    pub norm: Option<ObsNorm>,
    pub(crate) forward: ForwardNet,
    pub(crate) backward: BackwardNet,
    pub(crate) actor: ActorNet,
    scratch_obs: Vec<f32>,
    scratch_z: Vec<f32>,
}

impl FbModel {
    /// A freshly initialised model (orthogonal weights, zero biases, seeded by `config.seed`).
    pub fn new(config: FbConfig, obs_dim: usize, act_dim: usize, norm: Option<ObsNorm>) -> Result<Self> {
        config.validate()?;
        jobkit::limits::in_range("observation width", obs_dim, 1..=1 << 16).map_err(Error::Config)?;
        jobkit::limits::in_range("action width", act_dim, 1..=1 << 12).map_err(Error::Config)?;
        jobkit::limits::check_memory("the FB model and its trainer", config.trainer_bytes(obs_dim, act_dim))
            .map_err(Error::Config)?;
        if let Some(n) = &norm {
            if n.mean.len() != obs_dim || n.std.len() != obs_dim {
                return Err(Error::Shape {
                    what: "observation normaliser",
                    expected: obs_dim,
                    found: n.mean.len(),
                });
            }
        }
        let (h, d, s) = (config.hidden, config.z_dim, config.seed.wrapping_mul(1000));
        Ok(FbModel {
            forward: ForwardNet::new(obs_dim, act_dim, d, h, s + 1),
            backward: BackwardNet::new(obs_dim, d, h, s + 10),
            actor: ActorNet::new(obs_dim, act_dim, d, h, s + 20),
            config,
            obs_dim,
            act_dim,
            norm,
            scratch_obs: Vec::new(),
            scratch_z: Vec::new(),
        })
    }

    /// Normalised copy of observation rows (a plain copy without a normaliser).
    pub(crate) fn normalise(norm: &Option<ObsNorm>, obs: &[f32], out: &mut Vec<f32>) {
        match norm {
            Some(n) => n.apply(obs, out),
            None => {
                out.clear();
                out.extend_from_slice(obs);
            }
        }
    }

    fn rows_of(&self, what: &'static str, x: &[f32], width: usize) -> Result<usize> {
        if width == 0 || !x.len().is_multiple_of(width) || x.is_empty() {
            return Err(Error::Shape { what, expected: width, found: x.len() });
        }
        Ok(x.len() / width)
    }

    fn check_z(&self, z: &[f32]) -> Result<()> {
        if z.len() != self.config.z_dim {
            return Err(Error::Shape { what: "z", expected: self.config.z_dim, found: z.len() });
        }
        Ok(())
    }

    /// mu(s, z) for every row of `obs` (checked and normalised), without copying it out.
    fn policy(&mut self, obs: &[f32], z: &[f32]) -> Result<&[f32]> {
        let rows = self.rows_of("observations", obs, self.obs_dim)?;
        self.check_z(z)?;
        self.repeat_z(z, rows);
        FbModel::normalise(&self.norm, obs, &mut self.scratch_obs);
        self.actor.forward(&self.scratch_obs, &self.scratch_z, rows)
    }

    fn repeat_z(&mut self, z: &[f32], rows: usize) {
        self.scratch_z.clear();
        for _ in 0..rows {
            self.scratch_z.extend_from_slice(z);
        }
    }
}

impl Representation for FbModel {
    fn name(&self) -> &'static str {
        self.config.objective.name()
    }
    fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    fn act_dim(&self) -> usize {
        self.act_dim
    }
    fn z_dim(&self) -> usize {
        self.config.z_dim
    }
    fn gamma(&self) -> f32 {
        self.config.gamma
    }

    fn infer_z(&mut self, next_obs: &[f32], rewards: &[f32]) -> Result<TaskVector> {
        let b = self.embed_backward(next_obs)?;
        TaskVector::from_embeddings(&b, self.config.z_dim, rewards, self.config.gamma)
    }

    fn embed_backward(&mut self, next_obs: &[f32]) -> Result<Vec<f32>> {
        let n = self.rows_of("embedded states", next_obs, self.obs_dim)?;
        let mut out = Vec::with_capacity(n * self.config.z_dim);
        const CHUNK: usize = 4096;
        for start in (0..n).step_by(CHUNK) {
            let end = (start + CHUNK).min(n);
            FbModel::normalise(
                &self.norm,
                &next_obs[start * self.obs_dim..end * self.obs_dim],
                &mut self.scratch_obs,
            );
            out.extend_from_slice(self.backward.forward(&self.scratch_obs, end - start)?);
        }
        Ok(out)
    }

    fn act_batch(&mut self, obs: &[f32], z: &[f32], actions: &mut Vec<f32>) -> Result<()> {
        let mu = self.policy(obs, z)?;
        actions.clear();
        actions.extend_from_slice(mu);
        Ok(())
    }

    fn act(&mut self, obs: &[f32], z: &[f32], action: &mut [f32]) -> Result<()> {
        let act_dim = self.act_dim;
        let mu = self.policy(obs, z)?;
        if action.len() != act_dim || mu.len() != act_dim {
            return Err(Error::Shape {
                what: "action (one observation)",
                expected: act_dim,
                found: action.len(),
            });
        }
        action.copy_from_slice(mu);
        Ok(())
    }

    fn clone_boxed(&self) -> Box<dyn Representation> {
        Box::new(self.clone())
    }

    fn q_batch(&mut self, obs: &[f32], action: &[f32], z: &[f32], task: &TaskVector) -> Result<Vec<f32>> {
        let rows = self.rows_of("observations", obs, self.obs_dim)?;
        if action.len() != rows * self.act_dim {
            return Err(Error::Shape { what: "actions", expected: rows * self.act_dim, found: action.len() });
        }
        self.check_z(z)?;
        self.check_z(&task.raw)?;
        self.repeat_z(z, rows);
        FbModel::normalise(&self.norm, obs, &mut self.scratch_obs);
        let d = self.config.z_dim;
        let f = self.forward.forward(&self.scratch_obs, action, &self.scratch_z, rows)?;
        let (f1, f2) = f.split_at(rows * d);
        Ok(f1
            .chunks_exact(d)
            .zip(f2.chunks_exact(d))
            .map(|(a, b)| {
                let q1: f32 = a.iter().zip(&task.raw).map(|(x, w)| x * w).sum();
                let q2: f32 = b.iter().zip(&task.raw).map(|(x, w)| x * w).sum();
                0.5 * (q1 + q2) + task.offset
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_rewards_get_c_over_one_minus_gamma() {
        let mut m = FbModel::new(FbConfig::tiny(), 3, 1, None).unwrap();
        let states: Vec<f32> = (0..300).map(|i| (i as f32 * 0.37).sin()).collect();
        let task = m.infer_z(&states, &vec![2.5; 100]).unwrap();
        assert!(task.raw.iter().all(|v| v.abs() < 1e-6), "{:?}", task.raw);
        let q = m.q(&[0.1, 0.2, 0.3], &[0.5], &task.z.clone(), &task).unwrap();
        assert!((q - 2.5 / (1.0 - 0.98)).abs() < 1e-3, "{q}");
    }

    #[test]
    fn inputs_of_the_wrong_size_are_errors() {
        let mut m = FbModel::new(FbConfig::tiny(), 3, 1, None).unwrap();
        let z = vec![0.0; 16];
        let mut a = Vec::new();
        assert!(m.act_batch(&[0.0; 4], &z, &mut a).is_err());
        assert!(m.act_batch(&[0.0; 3], &z[..3], &mut a).is_err());
        assert!(m.infer_z(&[0.0; 6], &[1.0]).is_err());
        assert!(m.act(&[0.0; 6], &z, &mut [0.0]).is_err(), "two observations into one action");
        m.act_batch(&[0.0; 6], &z, &mut a).unwrap();
        assert_eq!(a.len(), 2);
        assert!(a.iter().all(|v| v.abs() < 1.0));
    }
}
