//! OSRL's actors: the squashed Gaussian (`SquashedGaussianMLPActor`: a ReLU trunk, a mean head
//! and a log-std head clamped to [-20, 2], actions `tanh(mu + std eps)`), and the deterministic
//! tanh actor of BC (`MLPActor`).

use nn::{Mlp, Module, Param};

use super::{linear, relu_mlp, rename};
use crate::error::Result;

/// Bounds of the log-std (`LOG_STD_MIN`, `LOG_STD_MAX` of OSRL's `net.py`).
pub const LOG_STD_RANGE: (f32, f32) = (-20.0, 2.0);

/// The squashed Gaussian actor. After [`GaussianActor::forward`] it holds the mean and the
/// clamped log-std of every row; [`GaussianActor::backward`] takes their gradients.
#[derive(Clone, Debug)]
pub struct GaussianActor {
    net: Mlp,
    mu_layer: Mlp,
    log_std_layer: Mlp,
    act: usize,
    /// Means of the last forward (`rows x act`).
    pub mu: Vec<f32>,
    /// Clamped log-stds of the last forward.
    pub log_std: Vec<f32>,
    /// Whether each log-std was inside the clamp range (its gradient passes).
    inside: Vec<bool>,
    trunk: Vec<f32>,
    d_trunk: Vec<f32>,
}

impl GaussianActor {
    /// `obs -> hidden (ReLU) -> ... -> (mu, log_std)`; names `net.0.weight`, `mu_layer.weight`,
    /// `log_std_layer.weight`.
    pub fn new(obs: usize, act: usize, hidden: &[usize], seed: u64) -> Self {
        let mut net = relu_mlp(obs, hidden, None, false, seed);
        rename(&mut net, &[], "net");
        let last = *hidden.last().unwrap_or(&obs);
        GaussianActor {
            net,
            mu_layer: linear(last, act, "mu_layer", seed.wrapping_add(1)),
            log_std_layer: linear(last, act, "log_std_layer", seed.wrapping_add(2)),
            act,
            mu: Vec::new(),
            log_std: Vec::new(),
            inside: Vec::new(),
            trunk: Vec::new(),
            d_trunk: Vec::new(),
        }
    }

    /// Action width.
    pub fn act_dim(&self) -> usize {
        self.act
    }

    /// Means and clamped log-stds of `rows` observations.
    pub fn forward(&mut self, obs: &[f32], rows: usize) -> Result<()> {
        self.trunk.clear();
        self.trunk.extend_from_slice(self.net.forward(obs, rows)?);
        self.mu.clear();
        self.mu.extend_from_slice(self.mu_layer.forward(&self.trunk, rows)?);
        let raw = self.log_std_layer.forward(&self.trunk, rows)?;
        let (lo, hi) = LOG_STD_RANGE;
        self.inside.clear();
        self.inside.extend(raw.iter().map(|&v| (lo..=hi).contains(&v)));
        self.log_std.clear();
        self.log_std.extend(raw.iter().map(|&v| v.clamp(lo, hi)));
        Ok(())
    }

    /// `u = mu + std eps` of the last forward (`eps` of the same shape), written into `u`.
    pub fn pre_tanh(&self, eps: &[f32], u: &mut Vec<f32>) {
        u.clear();
        u.extend(self.mu.iter().zip(&self.log_std).zip(eps).map(|((m, l), e)| m + l.exp() * e));
    }

    /// Parameter gradients from `d_mu` and `d_log_std` (of the clamped value: it passes only
    /// inside the clamp range). The trunk's input gradient is not needed.
    pub fn backward(&mut self, d_mu: &[f32], d_log_std: &[f32]) -> Result<()> {
        let d_raw: Vec<f32> =
            d_log_std.iter().zip(&self.inside).map(|(&g, &inside)| if inside { g } else { 0.0 }).collect();
        self.d_trunk.clear();
        self.d_trunk.extend_from_slice(self.mu_layer.backward(d_mu)?);
        let from_std = self.log_std_layer.backward(&d_raw)?;
        self.d_trunk.iter_mut().zip(from_std).for_each(|(a, b)| *a += b);
        let d = std::mem::take(&mut self.d_trunk);
        self.net.backward_params(&d)?;
        self.d_trunk = d;
        Ok(())
    }

    /// The deterministic action `tanh(mu)` of each row of `obs` (evaluation), into `out`.
    pub fn act_deterministic(&mut self, obs: &[f32], rows: usize, out: &mut Vec<f32>) -> Result<()> {
        self.forward(obs, rows)?;
        out.clear();
        out.extend(self.mu.iter().map(|m| m.tanh()));
        Ok(())
    }
}

impl Module for GaussianActor {
    fn params(&self) -> Vec<&Param> {
        let mut p = self.net.params();
        p.extend(self.mu_layer.params());
        p.extend(self.log_std_layer.params());
        p
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut p = self.net.params_mut();
        p.extend(self.mu_layer.params_mut());
        p.extend(self.log_std_layer.params_mut());
        p
    }
}

/// BC's actor: a ReLU MLP with a tanh output (names `pi.0.weight`, ...).
#[derive(Clone, Debug)]
pub struct DeterministicActor {
    pi: Mlp,
}

impl DeterministicActor {
    /// `obs -> hidden (ReLU) -> act (tanh)`.
    pub fn new(obs: usize, act: usize, hidden: &[usize], seed: u64) -> Self {
        let mut pi = relu_mlp(obs, hidden, Some(act), true, seed);
        rename(&mut pi, &[], "pi");
        DeterministicActor { pi }
    }

    /// Actions of `rows` observations.
    pub fn forward(&mut self, obs: &[f32], rows: usize) -> Result<&[f32]> {
        Ok(self.pi.forward(obs, rows)?)
    }

    /// Parameter gradients from the actions' gradient.
    pub fn backward(&mut self, d_action: &[f32]) -> Result<()> {
        Ok(self.pi.backward_params(d_action)?)
    }
}

impl Module for DeterministicActor {
    fn params(&self) -> Vec<&Param> {
        self.pi.params()
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        self.pi.params_mut()
    }
}
