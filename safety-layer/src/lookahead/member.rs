//! One learned member of the [`super::DynamicsEnsemble`]: its network, the input normalisation,
//! its training on a bootstrap resample, and its predictions (the network, or its frozen copy
//! for the look-ahead filter's few-row rollouts).

use datasets::Dataset;
use nn::optim::Adam;
use nn::{FrozenMlp, Mlp, Module};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::DynamicsConfig;
use crate::error::Result;

/// One learned member: an MLP from the normalised kept observation and the action to the
/// observation change in units of its standard deviation over the data.
#[derive(Clone, Debug)]
pub(crate) struct Member {
    pub(crate) net: Mlp,
    pub(crate) keep: Vec<usize>,
    pub(crate) mean: Vec<f32>,
    pub(crate) std: Vec<f32>,
    pub(crate) scale: Vec<f32>,
    pub(crate) hidden: usize,
    pub(crate) obs_dim: usize,
    pub(crate) act_dim: usize,
    input: Vec<f32>,
    /// The network frozen for prediction, made at the first prediction after training.
    frozen: Option<FrozenMlp>,
}

pub(crate) fn dynamics_net(input: usize, hidden: usize, output: usize, seed: u64) -> Mlp {
    let mut net =
        Mlp::builder(input, seed).linear(hidden).relu().linear(hidden).relu().linear(output).build();
    net.init_orthogonal(1.0, seed);
    net
}

impl Member {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        keep: Vec<usize>,
        mean: Vec<f32>,
        std: Vec<f32>,
        scale: Vec<f32>,
        hidden: usize,
        act_dim: usize,
        net: Mlp,
    ) -> Self {
        let obs_dim = scale.len();
        Member { net, keep, mean, std, scale, hidden, obs_dim, act_dim, input: Vec::new(), frozen: None }
    }

    fn push_input(&mut self, obs: impl Fn(usize) -> f64, action: impl Iterator<Item = f64>) {
        for (k, &j) in self.keep.iter().enumerate() {
            self.input.push((obs(j) as f32 - self.mean[k]) / self.std[k]);
        }
        self.input.extend(action.map(|a| a as f32));
    }

    pub(crate) fn train(
        &mut self,
        data: &Dataset,
        train: &[usize],
        val: &[usize],
        config: &DynamicsConfig,
    ) -> Result<usize> {
        let d = self.obs_dim;
        let mut rows = train.to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0xd1a);
        let mut adam = Adam::new(config.lr);
        let (mut best, mut best_net, mut bad, mut epochs) = (f64::INFINITY, self.net.clone(), 0, 0);
        let mut grad = Vec::new();
        for _ in 0..config.max_epochs {
            epochs += 1;
            rows.shuffle(&mut rng);
            for chunk in rows.chunks(config.batch) {
                self.inputs(data, chunk);
                let out = self.net.forward(&self.input, chunk.len())?;
                grad.clear();
                grad.resize(out.len(), 0.0);
                let w = 2.0 / (chunk.len() * d) as f32;
                for (r, &i) in chunk.iter().enumerate() {
                    let (o, no) = (data.obs(i), data.next_obs(i));
                    for c in 0..d {
                        grad[r * d + c] = w * (out[r * d + c] - (no[c] - o[c]) / self.scale[c]);
                    }
                }
                self.net.zero_grad();
                self.net.backward_params(&grad)?;
                adam.step_module(&mut self.net);
            }
            let mse = self.validation_mse(data, val)?;
            if mse < best - 1e-9 {
                (best, best_net, bad) = (mse, self.net.clone(), 0);
            } else {
                bad += 1;
                if bad >= config.patience {
                    break;
                }
            }
        }
        self.net = best_net;
        self.frozen = None;
        Ok(epochs)
    }

    fn inputs(&mut self, data: &Dataset, rows: &[usize]) {
        self.input.clear();
        for &i in rows {
            let o = data.obs(i);
            self.push_input(|j| f64::from(o[j]), data.action(i).iter().map(|&a| f64::from(a)));
        }
    }

    /// Mean squared error of the scaled observation change on `rows`.
    fn validation_mse(&mut self, data: &Dataset, rows: &[usize]) -> Result<f64> {
        let d = self.obs_dim;
        let mut total = 0.0;
        for chunk in rows.chunks(4096) {
            self.inputs(data, chunk);
            let out = self.net.forward(&self.input, chunk.len())?;
            for (r, &i) in chunk.iter().enumerate() {
                let (o, no) = (data.obs(i), data.next_obs(i));
                for c in 0..d {
                    total += f64::from(out[r * d + c] - (no[c] - o[c]) / self.scale[c]).powi(2);
                }
            }
        }
        Ok(total / (rows.len().max(1) * d) as f64)
    }

    /// `s'` for each row, from the network or (with `frozen`) its frozen copy.
    pub(crate) fn predict(
        &mut self,
        obs: &[f64],
        actions: &[f64],
        rows: usize,
        next: &mut [f64],
        frozen: bool,
    ) -> Result<()> {
        let (d, n) = (self.obs_dim, self.act_dim);
        self.input.clear();
        for r in 0..rows {
            let s = &obs[r * d..(r + 1) * d];
            self.push_input(|j| s[j], actions[r * n..(r + 1) * n].iter().copied());
        }
        // The frozen copy: a row's prediction is the same whatever the other rows of the
        // batch, and a few rows cost a fraction of the general product's packing.
        let out = if frozen {
            let copy = match &mut self.frozen {
                Some(f) => f,
                slot => slot.insert(FrozenMlp::new(&self.net)?),
            };
            copy.forward(&self.input, rows)?
        } else {
            self.net.forward(&self.input, rows)?
        };
        let states = obs[..rows * d].chunks_exact(d);
        for ((next, obs), out) in next[..rows * d].chunks_exact_mut(d).zip(states).zip(out.chunks_exact(d)) {
            for (((v, &o), &scale), &delta) in next.iter_mut().zip(obs).zip(&self.scale).zip(out) {
                *v = o + f64::from(scale) * f64::from(delta);
            }
        }
        Ok(())
    }
}
