//! COptiDICE (Lee et al. 2022) as OSRL implements it (`osrl/algorithms/coptidice.py`): the
//! stationary-distribution correction `w = relu((f')^{-1}(e_{lambda,nu} / alpha))` learnt
//! through the nu network's dual, an upper bound of the cost through the chi network and
//! the temperature tau (a KL ball of radius `cost_ub_epsilon` around the data), the cost
//! multiplier lambda, and the policy extracted by `w`-weighted likelihood of the data's
//! actions (with OSRL's small Gaussian perturbations of states and actions). The update order
//! and every random draw follow OSRL's `update`.

// Index arithmetic over rows and columns of small buffers reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

mod fdiv;
mod hyperparams;

pub use hyperparams::{CoptidiceConfig, FDivergence};

use nn::optim::Adam;
use nn::{Module, Param};

use crate::data::{Batch, OfflineData};
use crate::error::{Error, Result};
use crate::nets::{sigmoid, softplus, GaussianActor, QEnsemble};
use crate::noise::Noise;
use crate::{Baseline, Stats};

/// A COptiDICE model, its optimisers and scalars.
#[derive(Debug)]
pub struct Coptidice {
    /// The settings.
    pub config: CoptidiceConfig,
    obs: usize,
    act: usize,
    /// The policy.
    pub actor: GaussianActor,
    /// nu(s).
    pub nu: QEnsemble,
    /// chi(s).
    pub chi: QEnsemble,
    /// Raw tau (the temperature is softplus(tau)).
    pub tau: Scalar,
    /// Raw lambda (the multiplier is softplus(lmbda)).
    pub lmbda: Scalar,
    /// Share of the data's rows that start an episode.
    pub init_share: f32,
    /// Per-dimension std of the data's observations and actions (OSRL's perturbations).
    pub obs_std: Vec<f32>,
    /// See `obs_std`.
    pub act_std: Vec<f32>,
    opt_actor: Adam,
    opt_nu: Adam,
    opt_chi: Adam,
    opt_tau: Adam,
    opt_lmbda: Adam,
    stacked: Vec<f32>,
}

impl Coptidice {
    /// A new model with the data statistics it needs (share of initial states, the stds of
    /// observations and actions).
    pub fn new(config: CoptidiceConfig, data: &OfflineData) -> Result<Self> {
        config.validate()?;
        let (obs, act) = (data.data.obs_dim(), data.data.act_dim());
        crate::check_dims(obs, act)?;
        let s = config.seed.wrapping_mul(100);
        let init_share = data.init_share();
        if init_share <= 0.0 {
            return Err(Error::Data("no episode start in the data".into()));
        }
        Ok(Coptidice {
            obs,
            act,
            actor: GaussianActor::new(obs, act, &config.actor_hidden, s + 1),
            nu: QEnsemble::new(config.num_nu, obs, &config.critic_hidden, s + 10),
            chi: QEnsemble::new(config.num_chi, obs, &config.critic_hidden, s + 20),
            tau: Scalar(Param::new("value", vec![1], vec![1.0])),
            lmbda: Scalar(Param::new("value", vec![1], vec![1.0])),
            init_share,
            obs_std: data.data.obs_stats().std,
            act_std: data.data.action_stats().std,
            opt_actor: Adam::new(config.actor_lr),
            opt_nu: Adam::new(config.critic_lr),
            opt_chi: Adam::new(config.critic_lr),
            opt_tau: Adam::new(config.scalar_lr),
            opt_lmbda: Adam::new(config.scalar_lr),
            config,
            stacked: Vec::new(),
        })
    }

    /// `min_k net_k` at `[obs; next_obs]` (2n rows): (at s, at s').
    fn both(net: &mut QEnsemble, stacked: &mut Vec<f32>, b: &Batch) -> Result<(Vec<f32>, Vec<f32>)> {
        stacked.clear();
        stacked.extend_from_slice(&b.obs);
        stacked.extend_from_slice(&b.next_obs);
        let v = net.forward(stacked, 2 * b.size)?.1;
        Ok((v[..b.size].to_vec(), v[b.size..].to_vec()))
    }

    /// `e = r - lambda c + gamma (1 - done) nu(s') - nu(s)`, `w` and `dw/de` per row.
    fn correction(
        &self,
        b: &Batch,
        nu_s: &[f32],
        nu_next: &[f32],
        lambda: f32,
    ) -> (Vec<f32>, Vec<(f32, f32)>) {
        let (g, a, f) = (self.config.gamma, self.config.alpha, self.config.f_type);
        let e: Vec<f32> = (0..b.size)
            .map(|i| b.rewards[i] - lambda * b.costs[i] + g * (1.0 - b.done[i]) * nu_next[i] - nu_s[i])
            .collect();
        let w = e.iter().map(|&e| f.weight(e, a)).collect();
        (e, w)
    }
}

impl Baseline for Coptidice {
    fn algorithm(&self) -> &'static str {
        "coptidice"
    }

    fn update(&mut self, b: &Batch, noise: &mut dyn Noise) -> Result<Stats> {
        let (n, o, a) = (b.size, self.obs, self.act);
        let (g, alpha, f, p0) = (self.config.gamma, self.config.alpha, self.config.f_type, self.init_share);
        let nf = n as f32;
        // 1. The optimal correction w under the current nu and lambda.
        let lambda = softplus(self.lmbda.0.value[0]);
        let (nu_s, nu_next) = Self::both(&mut self.nu, &mut self.stacked, b)?;
        let (e, w) = self.correction(b, &nu_s, &nu_next, lambda);
        let df = w.iter().map(|&(w, _)| f.f(w)).sum::<f32>() / nf;
        // 1.1 chi and tau: the cost upper bound.
        let tau = softplus(self.tau.0.value[0]);
        let (chi_loss, tau_loss, d_kl, weighted_c) = if self.config.cost_ub_epsilon == 0.0 {
            (0.0, 0.0, 0.0, (0..n).map(|i| w[i].0 * b.costs[i]).sum::<f32>() / nf)
        } else {
            let (chi_s, chi_next) = Self::both(&mut self.chi, &mut self.stacked, b)?;
            let ell: Vec<f32> = (0..n)
                .map(|i| {
                    (1.0 - g) * chi_s[i] * b.is_init[i] / p0
                        + w[i].0 * (b.costs[i] + g * (1.0 - b.done[i]) * chi_next[i] - chi_s[i])
                })
                .collect();
            let max = ell.iter().map(|v| v / tau).fold(f32::NEG_INFINITY, f32::max);
            let z: f32 = ell.iter().map(|v| (v / tau - max).exp()).sum();
            let s: Vec<f32> = ell.iter().map(|v| (v / tau - max).exp() / z).collect();
            let log_s: Vec<f32> = ell.iter().map(|v| v / tau - max - z.ln()).collect();
            let d_kl = (0..n)
                .map(|i| {
                    let (wi, lw) = (s[i] * nf, log_s[i] + nf.ln());
                    wi * lw - wi + 1.0
                })
                .sum::<f32>()
                / nf;
            let weighted_c = (0..n).map(|i| s[i] * nf * w[i].0 * b.costs[i]).sum::<f32>() / nf;
            let chi_loss = (0..n).map(|i| s[i] * nf * ell[i]).sum::<f32>() / nf;
            let mean_ell: f32 = (0..n).map(|i| s[i] * ell[i]).sum();
            let d_ell: Vec<f32> = (0..n).map(|i| s[i] * (1.0 + (ell[i] - mean_ell) / tau)).collect();
            let mut d = vec![0.0; 2 * n];
            for i in 0..n {
                d[i] = d_ell[i] * ((1.0 - g) * b.is_init[i] / p0 - w[i].0);
                d[n + i] = d_ell[i] * w[i].0 * g * (1.0 - b.done[i]);
            }
            // chi's activations are still those of [obs; next_obs].
            self.chi.zero_grad();
            self.chi.backward_min(&d, true)?;
            self.opt_chi.step_module(&mut self.chi);
            let tau_loss = tau * (self.config.cost_ub_epsilon - d_kl);
            self.tau.0.grad[0] = sigmoid(self.tau.0.value[0]) * (self.config.cost_ub_epsilon - d_kl);
            self.opt_tau.step_module(&mut self.tau);
            (chi_loss, tau_loss, d_kl, weighted_c)
        };
        // 1.2 nu: the dual of the correction.
        let mut nu_loss = 0.0f32;
        let mut d = vec![0.0; 2 * n];
        for i in 0..n {
            let (wi, dwi) = w[i];
            nu_loss += ((1.0 - g) * nu_s[i] * b.is_init[i] / p0 + wi * e[i] - alpha * f.f(wi)) / nf;
            let dt_de = dwi * e[i] + wi - alpha * f.df(wi) * dwi;
            d[i] = (1.0 - g) * b.is_init[i] / p0 / nf - dt_de / nf;
            d[n + i] = dt_de / nf * g * (1.0 - b.done[i]);
        }
        let td_error = e.iter().map(|e| e * e).sum::<f32>() / nf;
        // nu's activations are still those of step 1.
        self.nu.zero_grad();
        self.nu.backward_min(&d, true)?;
        self.opt_nu.step_module(&mut self.nu);
        // 1.3 lambda.
        let lmbda_loss = lambda * (self.config.qc_thres() - weighted_c);
        self.lmbda.0.grad[0] = sigmoid(self.lmbda.0.value[0]) * (self.config.qc_thres() - weighted_c);
        self.opt_lmbda.step_module(&mut self.lmbda);
        // 2. Policy extraction, on perturbed states and actions.
        let mut obs_eps = vec![0.0; n * o];
        noise.normal(&mut obs_eps);
        let mut act_eps = vec![0.0; n * a];
        noise.normal(&mut act_eps);
        let perturbed: Vec<f32> =
            b.obs.iter().enumerate().map(|(k, v)| v + obs_eps[k] * self.obs_std[k % o] * 0.1).collect();
        self.actor.zero_grad();
        self.actor.forward(&perturbed, n)?;
        let mut unused = vec![0.0; n * a];
        noise.normal(&mut unused);
        let (nu_s, nu_next) = Self::both(&mut self.nu, &mut self.stacked, b)?;
        let (_, w) = self.correction(b, &nu_s, &nu_next, lambda);
        let half_log_2pi = 0.5 * (2.0 * std::f32::consts::PI).ln();
        let mut actor_loss = 0.0f32;
        let (mut d_mu, mut d_log_std) = (vec![0.0; n * a], vec![0.0; n * a]);
        for i in 0..n {
            for j in 0..a {
                let k = i * a + j;
                let x = b.actions[k] + act_eps[k] * self.act_std[j] * 0.1;
                let (mu, ls) = (self.actor.mu[k], self.actor.log_std[k]);
                let var = (2.0 * ls).exp();
                let z2 = (x - mu) * (x - mu) / var;
                actor_loss -= w[i].0 * (-0.5 * z2 - ls - half_log_2pi) / nf;
                d_mu[k] = -w[i].0 / nf * (x - mu) / var;
                d_log_std[k] = -w[i].0 / nf * (z2 - 1.0);
            }
        }
        self.actor.backward(&d_mu, &d_log_std)?;
        self.opt_actor.step_module(&mut self.actor);
        let stats = vec![
            ("chi_loss", chi_loss),
            ("tau_loss", tau_loss),
            ("D_kl", d_kl),
            ("Df", df),
            ("td_error", td_error),
            ("nu_loss", nu_loss),
            ("lmbda_loss", lmbda_loss),
            ("actor_loss", actor_loss),
            ("tau", tau),
            ("lmbda", lambda),
        ];
        if let Some((what, value)) = stats.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Error::Diverged { step: self.opt_actor.steps(), what, value: *value });
        }
        Ok(stats)
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<()> {
        self.actor.forward(obs, 1)?;
        let out: Vec<f32> = self.actor.mu.iter().map(|m| m.tanh()).collect();
        crate::copy_action(&out, action)
    }

    fn modules(&self) -> Vec<(&'static str, &dyn nn::ModuleRef)> {
        vec![
            ("actor", &self.actor),
            ("nu_network", &self.nu),
            ("chi_network", &self.chi),
            ("tau", &self.tau),
            ("lmbda", &self.lmbda),
        ]
    }

    fn modules_mut(&mut self) -> Vec<(&'static str, &mut dyn Module)> {
        vec![
            ("actor", &mut self.actor),
            ("nu_network", &mut self.nu),
            ("chi_network", &mut self.chi),
            ("tau", &mut self.tau),
            ("lmbda", &mut self.lmbda),
        ]
    }

    fn optimisers(&self) -> Vec<(&'static str, &Adam, &dyn nn::ModuleRef)> {
        vec![
            ("adam_actor", &self.opt_actor, &self.actor),
            ("adam_nu", &self.opt_nu, &self.nu),
            ("adam_chi", &self.opt_chi, &self.chi),
            ("adam_tau", &self.opt_tau, &self.tau),
            ("adam_lmbda", &self.opt_lmbda, &self.lmbda),
        ]
    }

    fn optimisers_mut(&mut self) -> Vec<(&'static str, &mut Adam, &dyn nn::ModuleRef)> {
        vec![
            ("adam_actor", &mut self.opt_actor, &self.actor),
            ("adam_nu", &mut self.opt_nu, &self.nu),
            ("adam_chi", &mut self.opt_chi, &self.chi),
            ("adam_tau", &mut self.opt_tau, &self.tau),
            ("adam_lmbda", &mut self.opt_lmbda, &self.lmbda),
        ]
    }

    fn extra(&self) -> Vec<(&'static str, Vec<f32>)> {
        vec![
            ("init_share", vec![self.init_share]),
            ("obs_std", self.obs_std.clone()),
            ("act_std", self.act_std.clone()),
        ]
    }

    fn set_extra(&mut self, name: &str, value: Vec<f32>) -> Result<()> {
        let want = match name {
            "init_share" => 1,
            "obs_std" => self.obs,
            "act_std" => self.act,
            other => return Err(Error::Config(format!("COptiDICE has no state {other:?}"))),
        };
        if value.len() != want || value.iter().any(|v| !v.is_finite()) {
            return Err(Error::Config(format!("{name} needs {want} finite values, got {}", value.len())));
        }
        match name {
            "init_share" => self.init_share = value[0],
            "obs_std" => self.obs_std = value,
            _ => self.act_std = value,
        }
        Ok(())
    }
}

/// A learnt scalar (tau, lambda) as a one-parameter module.
#[derive(Clone, Debug)]
pub struct Scalar(pub Param);

impl Module for Scalar {
    fn params(&self) -> Vec<&Param> {
        vec![&self.0]
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        vec![&mut self.0]
    }
}
