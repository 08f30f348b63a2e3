//! Constraints Penalized Q-learning (Xu et al. 2022) as OSRL implements it
//! (`osrl/algorithms/cpq.py`): a VAE of the behaviour actions, reward and cost critics (two
//! each, minimum over members), a reward backup that drops next actions whose cost value is
//! above `q_thres`, and an actor that maximises the reward value where the cost value is within
//! `q_thres`. The update order and every random draw follow OSRL's `train_one_step`.
//!
//! Two properties of OSRL's code are kept (and named in the book): the out-of-distribution term
//! `alpha (qc_ood - qc_thres)` of the cost critic's loss is computed without gradient (so it
//! moves only the multiplier, not the critic), and the cost backup has no `(1 - done)` factor.

mod hyperparams;

pub use hyperparams::CpqConfig;

use nn::optim::Adam;
use nn::Module;

use crate::data::Batch;
use crate::error::{Error, Result};
use crate::nets::{concat, GaussianActor, QEnsemble, Vae};
use crate::noise::Noise;
use crate::{Baseline, Stats};

/// A CPQ model, its targets, optimisers and multiplier.
#[derive(Debug)]
pub struct Cpq {
    /// The settings.
    pub config: CpqConfig,
    obs: usize,
    act: usize,
    max_action: f32,
    /// The actor.
    pub actor: GaussianActor,
    /// Reward critics.
    pub critic: QEnsemble,
    /// Cost critics.
    pub cost_critic: QEnsemble,
    /// The behaviour VAE.
    pub vae: Vae,
    /// Polyak targets.
    pub critic_old: QEnsemble,
    /// Polyak targets.
    pub cost_critic_old: QEnsemble,
    /// log alpha (clamped to [-5, 5]).
    pub log_alpha: f32,
    opt_actor: Adam,
    opt_critic: Adam,
    opt_cost_critic: Adam,
    opt_vae: Adam,
    buf: Buffers,
}

#[derive(Debug, Default)]
struct Buffers {
    eps: Vec<f32>,
    u: Vec<f32>,
    action: Vec<f32>,
    input: Vec<f32>,
    backup: Vec<f32>,
    stacked_obs: Vec<f32>,
    sampled: Vec<f32>,
    d: Vec<f32>,
}

impl Cpq {
    /// A new model for observations of `obs` and actions of `act` in `[-max_action, max_action]`.
    pub fn new(config: CpqConfig, obs: usize, act: usize, max_action: f32) -> Result<Self> {
        config.validate()?;
        crate::check_dims(obs, act)?;
        let s = config.seed.wrapping_mul(100);
        let critic = QEnsemble::new(config.num_q, obs + act, &config.critic_hidden, s + 10);
        let cost_critic = QEnsemble::new(config.num_qc, obs + act, &config.critic_hidden, s + 20);
        Ok(Cpq {
            obs,
            act,
            max_action,
            actor: GaussianActor::new(obs, act, &config.actor_hidden, s + 1),
            critic_old: critic.clone(),
            cost_critic_old: cost_critic.clone(),
            critic,
            cost_critic,
            vae: Vae::new(obs, act, config.vae_hidden, 2 * act, max_action, s + 30),
            log_alpha: 0.0,
            opt_actor: Adam::new(config.actor_lr),
            opt_critic: Adam::new(config.critic_lr),
            opt_cost_critic: Adam::new(config.critic_lr),
            opt_vae: Adam::new(config.vae_lr),
            config,
            buf: Buffers::default(),
        })
    }

    /// `tanh(mu + std eps) * max_action` of the actor at `obs` with fresh noise, into `buf.action`
    /// (pre-tanh values in `buf.u`, noise in `buf.eps`).
    fn sample_actions(&mut self, obs: &[f32], rows: usize, noise: &mut dyn Noise) -> Result<()> {
        self.buf.eps.resize(rows * self.act, 0.0);
        noise.normal(&mut self.buf.eps);
        self.actor.forward(obs, rows)?;
        self.actor.pre_tanh(&self.buf.eps, &mut self.buf.u);
        self.buf.action.clear();
        self.buf.action.extend(self.buf.u.iter().map(|u| u.tanh() * self.max_action));
        Ok(())
    }

    /// The minimum over `net`'s members at `(obs, buf.action)`, copied out.
    fn value_at_actions(
        net: &mut QEnsemble,
        buf: &mut Buffers,
        obs: &[f32],
        o: usize,
        a: usize,
        rows: usize,
    ) -> Result<Vec<f32>> {
        concat(&mut buf.input, obs, o, &buf.action, a, rows);
        Ok(net.forward(&buf.input, rows)?.1.to_vec())
    }

    fn critic_step(&mut self, b: &Batch, noise: &mut dyn Noise) -> Result<f32> {
        let (n, o, a, gamma, thr) = (b.size, self.obs, self.act, self.config.gamma, self.config.q_thres());
        self.sample_actions(&b.next_obs, n, noise)?;
        let q_targ = Self::value_at_actions(&mut self.critic_old, &mut self.buf, &b.next_obs, o, a, n)?;
        let qc_targ = Self::value_at_actions(&mut self.cost_critic_old, &mut self.buf, &b.next_obs, o, a, n)?;
        self.buf.backup.clear();
        self.buf.backup.extend((0..n).map(|i| {
            let keep = f32::from(u8::from(qc_targ[i] <= thr));
            b.rewards[i] + gamma * (1.0 - b.done[i]) * keep * q_targ[i]
        }));
        self.critic.zero_grad();
        concat(&mut self.buf.input, &b.obs, o, &b.actions, a, n);
        let all = self.critic.forward(&self.buf.input, n)?.0.to_vec();
        let loss = self.critic.mse_backward(&all, &self.buf.backup)?;
        self.opt_critic.step_module(&mut self.critic);
        Ok(loss)
    }

    fn cost_critic_step(&mut self, b: &Batch, noise: &mut dyn Noise) -> Result<(f32, f32)> {
        let (n, o, a, gamma) = (b.size, self.obs, self.act, self.config.gamma);
        let qc_thres = self.config.qc_scalar * self.config.q_thres();
        self.sample_actions(&b.next_obs, n, noise)?;
        let qc_targ = Self::value_at_actions(&mut self.cost_critic_old, &mut self.buf, &b.next_obs, o, a, n)?;
        self.buf.backup.clear();
        self.buf.backup.extend((0..n).map(|i| b.costs[i] + gamma * qc_targ[i]));
        // The policy's distribution at s (OSRL draws a reparameterised action here too).
        self.sample_actions(&b.obs, n, noise)?;
        let s = self.config.sample_actions;
        self.buf.eps.resize(s * n * a, 0.0);
        noise.normal(&mut self.buf.eps);
        self.buf.sampled.clear();
        self.buf.stacked_obs.clear();
        for k in 0..s {
            for i in 0..n {
                for j in 0..a {
                    let (m, l) = (self.actor.mu[i * a + j], self.actor.log_std[i * a + j]);
                    self.buf.sampled.push(m + l.exp() * self.buf.eps[(k * n + i) * a + j]);
                }
                self.buf.stacked_obs.extend_from_slice(&b.obs[i * o..(i + 1) * o]);
            }
        }
        concat(&mut self.buf.input, &self.buf.stacked_obs, o, &self.buf.sampled, a, s * n);
        let qc_sampled = self.cost_critic_old.forward(&self.buf.input, s * n)?.1.to_vec();
        self.vae.encode(&self.buf.stacked_obs, &self.buf.sampled, s * n)?;
        // OSRL's VAE forward also draws its latent sample here, unused.
        self.buf.eps.resize(s * n * self.vae.latent(), 0.0);
        noise.normal(&mut self.buf.eps);
        let kl = self.vae.kl_rows();
        let cut = quantile(&kl, 0.75);
        let qc_ood_mean = (0..n)
            .map(|i| {
                (0..s).map(|k| f32::from(u8::from(kl[k * n + i] >= cut)) * qc_sampled[k * n + i]).sum::<f32>()
                    / s as f32
            })
            .sum::<f32>()
            / n as f32;
        self.cost_critic.zero_grad();
        concat(&mut self.buf.input, &b.obs, o, &b.actions, a, n);
        let all = self.cost_critic.forward(&self.buf.input, n)?.0.to_vec();
        let mse = self.cost_critic.mse_backward(&all, &self.buf.backup)?;
        let alpha = self.log_alpha.exp();
        let loss = mse - alpha * (qc_ood_mean - qc_thres);
        self.opt_cost_critic.step_module(&mut self.cost_critic);
        self.log_alpha =
            (self.log_alpha + self.config.alpha_lr * alpha * (qc_thres - qc_ood_mean)).clamp(-5.0, 5.0);
        Ok((loss, qc_ood_mean))
    }

    fn actor_step(&mut self, b: &Batch, noise: &mut dyn Noise) -> Result<f32> {
        let (n, o, a, thr, m) = (b.size, self.obs, self.act, self.config.q_thres(), self.max_action);
        self.actor.zero_grad();
        self.sample_actions(&b.obs, n, noise)?;
        let qc_pi = Self::value_at_actions(&mut self.cost_critic, &mut self.buf, &b.obs, o, a, n)?;
        let q_pi = Self::value_at_actions(&mut self.critic, &mut self.buf, &b.obs, o, a, n)?;
        let mask: Vec<f32> = qc_pi.iter().map(|&q| f32::from(u8::from(q <= thr))).collect();
        let loss = -(0..n).map(|i| mask[i] * q_pi[i]).sum::<f32>() / n as f32;
        self.buf.d.clear();
        self.buf.d.extend(mask.iter().map(|k| -k / n as f32));
        let d = std::mem::take(&mut self.buf.d);
        let d_input = self.critic.backward_min(&d, false)?;
        let mut d_mu = vec![0.0; n * a];
        let mut d_log_std = vec![0.0; n * a];
        for i in 0..n {
            for j in 0..a {
                let k = i * a + j;
                let t = self.buf.u[k].tanh();
                let du = d_input[i * (o + a) + o + j] * m * (1.0 - t * t);
                d_mu[k] = du;
                d_log_std[k] = du * self.actor.log_std[k].exp() * self.buf.eps[k];
            }
        }
        self.buf.d = d;
        self.actor.backward(&d_mu, &d_log_std)?;
        self.opt_actor.step_module(&mut self.actor);
        Ok(loss)
    }
}

/// `torch.quantile(x, q)` (linear interpolation between the order statistics).
pub(crate) fn quantile(x: &[f32], q: f32) -> f32 {
    let mut v = x.to_vec();
    v.sort_by(f32::total_cmp);
    let pos = q * (v.len().saturating_sub(1)) as f32;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    v[lo] + (pos - lo as f32) * (v[hi] - v[lo])
}

impl Baseline for Cpq {
    fn algorithm(&self) -> &'static str {
        "cpq"
    }

    fn update(&mut self, b: &Batch, noise: &mut dyn Noise) -> Result<Stats> {
        let (n, l) = (b.size, self.vae.latent());
        self.vae.zero_grad();
        self.buf.eps.resize(n * l, 0.0);
        noise.normal(&mut self.buf.eps);
        let eps = std::mem::take(&mut self.buf.eps);
        let vae_loss = self.vae.loss_backward(&b.obs, &b.actions, n, &eps, self.config.beta);
        self.buf.eps = eps;
        let vae_loss = vae_loss?;
        self.opt_vae.step_module(&mut self.vae);
        let critic_loss = self.critic_step(b, noise)?;
        let (cost_critic_loss, qc_ood) = self.cost_critic_step(b, noise)?;
        let actor_loss = self.actor_step(b, noise)?;
        self.critic_old.polyak_from(&self.critic, self.config.tau);
        self.cost_critic_old.polyak_from(&self.cost_critic, self.config.tau);
        let stats = vec![
            ("vae_loss", vae_loss),
            ("critic_loss", critic_loss),
            ("cost_critic_loss", cost_critic_loss),
            ("actor_loss", actor_loss),
            ("qc_ood", qc_ood),
            ("alpha", self.log_alpha.exp()),
        ];
        if let Some((what, value)) = stats.iter().find(|(_, v)| !v.is_finite()) {
            return Err(Error::Diverged { step: self.opt_actor.steps(), what, value: *value });
        }
        Ok(stats)
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<()> {
        self.actor.forward(obs, 1)?;
        let out: Vec<f32> = self.actor.mu.iter().map(|m| m.tanh() * self.max_action).collect();
        crate::copy_action(&out, action)
    }

    fn modules(&self) -> Vec<(&'static str, &dyn nn::ModuleRef)> {
        vec![
            ("actor", &self.actor),
            ("critic", &self.critic),
            ("cost_critic", &self.cost_critic),
            ("vae", &self.vae),
            ("critic_old", &self.critic_old),
            ("cost_critic_old", &self.cost_critic_old),
        ]
    }

    fn modules_mut(&mut self) -> Vec<(&'static str, &mut dyn Module)> {
        vec![
            ("actor", &mut self.actor),
            ("critic", &mut self.critic),
            ("cost_critic", &mut self.cost_critic),
            ("vae", &mut self.vae),
            ("critic_old", &mut self.critic_old),
            ("cost_critic_old", &mut self.cost_critic_old),
        ]
    }

    fn optimisers(&self) -> Vec<(&'static str, &Adam, &dyn nn::ModuleRef)> {
        vec![
            ("adam_actor", &self.opt_actor, &self.actor),
            ("adam_critic", &self.opt_critic, &self.critic),
            ("adam_cost_critic", &self.opt_cost_critic, &self.cost_critic),
            ("adam_vae", &self.opt_vae, &self.vae),
        ]
    }

    fn optimisers_mut(&mut self) -> Vec<(&'static str, &mut Adam, &dyn nn::ModuleRef)> {
        vec![
            ("adam_actor", &mut self.opt_actor, &self.actor),
            ("adam_critic", &mut self.opt_critic, &self.critic),
            ("adam_cost_critic", &mut self.opt_cost_critic, &self.cost_critic),
            ("adam_vae", &mut self.opt_vae, &self.vae),
        ]
    }

    fn extra(&self) -> Vec<(&'static str, Vec<f32>)> {
        vec![("log_alpha", vec![self.log_alpha])]
    }

    fn set_extra(&mut self, name: &str, value: Vec<f32>) -> Result<()> {
        match (name, value.as_slice()) {
            ("log_alpha", [v]) if v.is_finite() => self.log_alpha = v.clamp(-5.0, 5.0),
            _ => return Err(Error::Config(format!("CPQ has no state {name:?} of {} values", value.len()))),
        }
        Ok(())
    }
}
