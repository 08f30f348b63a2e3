//! The Gaussian policy of FSRL's on-policy agents (tianshou's `ActorProb`, bounded): a ReLU MLP
//! whose last layer is squashed by tanh gives the mean, a state-independent parameter the
//! log-std (initialised to -0.5); actions are sampled from `N(mean, exp(log_std)^2)` per
//! dimension, clipped to [-1, 1] and mapped to the action box for the environment.

use nn::{Mlp, Module, Param};
use rand::Rng;
use rand_distr::StandardNormal;

use crate::error::Result;

const HALF_LN_2PI: f64 = 0.918_938_533_204_672_8;

/// Mean network and log-std of a diagonal Gaussian policy.
#[derive(Clone, Debug)]
pub struct GaussianPolicy {
    /// `obs -> hidden (ReLU) ... -> act (tanh)`.
    pub mean_net: Mlp,
    /// Log standard deviation per action dimension (`sigma_param`).
    pub log_std: Param,
    obs: usize,
    act: usize,
    /// Means of the last [`GaussianPolicy::forward`] (`rows x act`).
    pub mean: Vec<f32>,
    rows: usize,
}

impl GaussianPolicy {
    /// FSRL's initialisation: orthogonal weights (gain 1), zero biases, log-std -0.5.
    pub fn new(obs: usize, act: usize, hidden: &[usize], seed: u64) -> Self {
        let mut b = Mlp::builder(obs, seed);
        for &h in hidden {
            b = b.linear(h).relu();
        }
        let mut mean_net = b.linear(act).tanh().build();
        mean_net.init_orthogonal(1.0, seed);
        let log_std = Param::new("sigma_param", vec![act, 1], vec![-0.5; act]);
        Self { mean_net, log_std, obs, act, mean: Vec::new(), rows: 0 }
    }

    /// Observation width.
    pub fn obs_dim(&self) -> usize {
        self.obs
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act
    }

    /// Means of `rows` observations, kept in [`GaussianPolicy::mean`].
    pub fn forward(&mut self, obs: &[f32], rows: usize) -> Result<&[f32]> {
        let m = self.mean_net.forward(obs, rows)?;
        self.mean.clear();
        self.mean.extend_from_slice(m);
        self.rows = rows;
        Ok(&self.mean)
    }

    /// Rows of the last forward.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Samples an action for each row of the last forward into `out` (raw, unclipped: what the
    /// learner's log-probabilities are of).
    pub fn sample_into(&self, rng: &mut impl Rng, out: &mut [f32]) {
        for (i, o) in out.iter_mut().enumerate() {
            let std = self.log_std.value[i % self.act].exp();
            let eps: f64 = rng.sample(StandardNormal);
            *o = self.mean[i] + std * eps as f32;
        }
    }

    /// Log-density of `actions` under the last forward, per row (f64).
    pub fn log_prob(&self, actions: &[f32], out: &mut [f64]) {
        for (r, lp) in out.iter_mut().enumerate() {
            let mut s = 0.0;
            for d in 0..self.act {
                let ls = f64::from(self.log_std.value[d]);
                let z = (f64::from(actions[r * self.act + d]) - f64::from(self.mean[r * self.act + d]))
                    / ls.exp();
                s += -0.5 * z * z - ls - HALF_LN_2PI;
            }
            *lp = s;
        }
    }

    /// Entropy per row (the same for every row: the std does not depend on the state).
    pub fn entropy(&self) -> f64 {
        self.log_std.value.iter().map(|&l| 0.5 + HALF_LN_2PI + f64::from(l)).sum()
    }

    /// Mean over rows of `KL(old || this)` where `old_mean`, `old_log_std` describe the other
    /// Gaussian and this one is the last forward.
    pub fn kl_from(&self, old_mean: &[f32], old_log_std: &[f32]) -> f64 {
        let mut total = 0.0;
        for r in 0..self.rows {
            for d in 0..self.act {
                let (lo, ln) = (f64::from(old_log_std[d]), f64::from(self.log_std.value[d]));
                let dm = f64::from(old_mean[r * self.act + d]) - f64::from(self.mean[r * self.act + d]);
                total += ln - lo + ((2.0 * lo).exp() + dm * dm) / (2.0 * (2.0 * ln).exp()) - 0.5;
            }
        }
        total / self.rows.max(1) as f64
    }

    /// Backward from `d_logp[r]` (gradient of a loss with respect to each row's log-prob of
    /// `actions`): accumulates the mean net's and the log-std's gradients.
    pub fn backward_log_prob(
        &mut self,
        actions: &[f32],
        d_logp: &[f64],
        scratch: &mut Vec<f32>,
    ) -> Result<()> {
        scratch.resize(self.rows * self.act, 0.0);
        for r in 0..self.rows {
            for d in 0..self.act {
                let ls = f64::from(self.log_std.value[d]);
                let inv_var = (-2.0 * ls).exp();
                let diff = f64::from(actions[r * self.act + d]) - f64::from(self.mean[r * self.act + d]);
                scratch[r * self.act + d] = (d_logp[r] * diff * inv_var) as f32;
                self.log_std.grad[d] += (d_logp[r] * (diff * diff * inv_var - 1.0)) as f32;
            }
        }
        self.mean_net.backward_params(scratch)?;
        Ok(())
    }

    /// Number of scalar parameters (the log-std first, then the mean net, as flattened).
    pub fn num_params(&self) -> usize {
        self.act + self.mean_net.num_params()
    }

    /// Flat copy of the parameters (log-std first).
    pub fn flat_params(&self, out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(&self.log_std.value);
        for p in self.mean_net.params() {
            out.extend_from_slice(&p.value);
        }
    }

    /// Flat copy of the gradients, same order.
    pub fn flat_grads(&self, out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(&self.log_std.grad);
        for p in self.mean_net.params() {
            out.extend_from_slice(&p.grad);
        }
    }

    /// Sets the parameters from a flat vector (same order).
    pub fn set_flat_params(&mut self, flat: &[f32]) {
        let (ls, rest) = flat.split_at(self.act);
        self.log_std.value.copy_from_slice(ls);
        let mut k = 0;
        self.mean_net.visit_mut(&mut |p| {
            let n = p.len();
            p.value.copy_from_slice(&rest[k..k + n]);
            k += n;
        });
    }

    /// Zeroes every gradient.
    pub fn zero_grad(&mut self) {
        self.log_std.zero_grad();
        self.mean_net.zero_grad();
    }

    /// Fisher-vector product of the mean KL at the last forward, plus `damping * v`:
    /// `F v = [2 v_logstd ; J^T diag(1/sigma^2) J v_net / rows]`, exact (forward-mode `J v`,
    /// then a backward pass), the same as TRPO's Hessian of `KL(old || new)` at `new = old`.
    pub fn fisher_vector(
        &mut self,
        v: &[f32],
        damping: f32,
        out: &mut Vec<f32>,
        scratch: &mut Vec<f32>,
    ) -> Result<()> {
        let (v_ls, v_net) = v.split_at(self.act);
        scratch.resize(self.rows * self.act, 0.0);
        self.mean_net.jvp_params(v_net, scratch)?;
        let rows = self.rows.max(1) as f32;
        for (i, t) in scratch.iter_mut().enumerate() {
            let ls = self.log_std.value[i % self.act];
            *t *= (-2.0 * ls).exp() / rows;
        }
        self.mean_net.zero_grad();
        self.mean_net.backward_params(scratch)?;
        out.clear();
        out.extend(v_ls.iter().map(|&x| 2.0 * x + damping * x));
        let mut k = 0;
        for p in self.mean_net.params() {
            out.extend(p.grad.iter().zip(&v_net[k..k + p.len()]).map(|(g, x)| g + damping * x));
            k += p.len();
        }
        self.mean_net.zero_grad();
        Ok(())
    }

    /// The action the environment gets for a raw sample: clipped to [-1, 1] and mapped to the box
    /// `[low, high]` (tianshou's `map_action` with `action_bound_method = "clip"`).
    pub fn env_action(raw: &[f32], low: &[f64], high: &[f64], out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            let a = f64::from(raw[i]).clamp(-1.0, 1.0);
            *o = low[i] + (high[i] - low[i]) * (a + 1.0) / 2.0;
        }
    }
}
