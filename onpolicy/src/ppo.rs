//! PPO-Lagrangian's update, as FSRL's `PPOLagrangian.learn` takes it: `repeat` passes over the
//! shuffled batch in minibatches (the last short one merged into the one before), each with
//! advantages standardised over the minibatch, the clipped reward surrogate
//! `-mean(min(r A_r, clip(r, 1 - eps, 1 + eps) A_r))`, the unclipped cost term
//! `lambda mean(r A_c)`, both scaled by `1 / (1 + lambda)`, plus `vf_coef` times the critics'
//! squared errors, one global gradient-norm clip over policy and critics and one Adam step;
//! a pass whose mean approximate KL exceeds `1.5 target_kl` ends the update early.

use nn::optim::{clip_grad_norm, Adam};
use nn::Module;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::agent::{Agent, Prepared};
use crate::error::Result;
use crate::gae::normalise;

/// PPO's constants (FSRL's `ppol_cfg.py` defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PpoParams {
    /// Ratio clip `eps` (0.2).
    pub eps_clip: f64,
    /// Weight of the critics' loss (0.25).
    pub vf_coef: f32,
    /// Global gradient-norm clip (0.5; `None` for none).
    pub max_grad_norm: Option<f32>,
    /// Early-stop KL (0.02).
    pub target_kl: f64,
    /// Minibatch rows (256).
    pub batch_size: usize,
    /// Standardise advantages per minibatch (true).
    pub normalise_adv: bool,
}

impl Default for PpoParams {
    fn default() -> Self {
        Self {
            eps_clip: 0.2,
            vf_coef: 0.25,
            max_grad_norm: Some(0.5),
            target_kl: 0.02,
            batch_size: 256,
            normalise_adv: true,
        }
    }
}

/// One minibatch's losses.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PpoLosses {
    /// The scaled actor loss.
    pub actor: f64,
    /// Sum of the critics' mean squared errors.
    pub critics: f64,
    /// `mean(logp_old - logp)`.
    pub approx_kl: f64,
}

/// The rows of `b` at `idx`, as a batch of their own.
pub fn gather(b: &Prepared, idx: &[usize], obs_dim: usize, act_dim: usize) -> Prepared {
    let pick = |v: &[f64]| idx.iter().map(|&i| v[i]).collect::<Vec<f64>>();
    let mut obs = Vec::with_capacity(idx.len() * obs_dim);
    let mut actions = Vec::with_capacity(idx.len() * act_dim);
    for &i in idx {
        obs.extend_from_slice(&b.obs[i * obs_dim..(i + 1) * obs_dim]);
        actions.extend_from_slice(&b.actions[i * act_dim..(i + 1) * act_dim]);
    }
    Prepared {
        obs,
        actions,
        rows: idx.len(),
        adv_reward: pick(&b.adv_reward),
        adv_cost: pick(&b.adv_cost),
        ret_reward: pick(&b.ret_reward),
        ret_cost: pick(&b.ret_cost),
        logp_old: pick(&b.logp_old),
    }
}

/// Forward and backward of one minibatch's loss into the gradients (zeroed first).
pub fn minibatch_loss(agent: &mut Agent, mb: &mut Prepared, p: &PpoParams) -> Result<PpoLosses> {
    if p.normalise_adv {
        normalise(&mut mb.adv_reward);
        normalise(&mut mb.adv_cost);
    }
    agent.policy.zero_grad();
    agent.reward_critic.net.zero_grad();
    agent.cost_critic.net.zero_grad();
    agent.policy.forward(&mb.obs, mb.rows)?;
    let mut logp = vec![0.0; mb.rows];
    agent.policy.log_prob(&mb.actions, &mut logp);
    let (lambda, scale) = (agent.lagrangian.lambda(), agent.lagrangian.rescaling());
    let n = mb.rows as f64;
    let mut d_logp = vec![0.0; mb.rows];
    let (mut actor, mut kl) = (0.0, 0.0);
    for i in 0..mb.rows {
        let ratio = (logp[i] - mb.logp_old[i]).exp();
        let a = mb.adv_reward[i];
        let clipped = ratio.clamp(1.0 - p.eps_clip, 1.0 + p.eps_clip);
        let (s1, s2) = (ratio * a, clipped * a);
        let inside = (1.0 - p.eps_clip..=1.0 + p.eps_clip).contains(&ratio);
        let d_surr = if s1 <= s2 || inside { a } else { 0.0 };
        actor += scale * (-s1.min(s2) + lambda * ratio * mb.adv_cost[i]) / n;
        d_logp[i] = scale * (-d_surr + lambda * mb.adv_cost[i]) * ratio / n;
        kl += (mb.logp_old[i] - logp[i]) / n;
    }
    let mut scratch = Vec::new();
    agent.policy.backward_log_prob(&mb.actions, &d_logp, &mut scratch)?;
    agent.reward_critic.net.forward(&mb.obs, mb.rows)?;
    let lr = agent.reward_critic.backward_mse(&mb.ret_reward, p.vf_coef)?;
    agent.cost_critic.net.forward(&mb.obs, mb.rows)?;
    let lc = agent.cost_critic.backward_mse(&mb.ret_cost, p.vf_coef)?;
    Ok(PpoLosses { actor, critics: lr + lc, approx_kl: kl })
}

/// The optimiser state of PPO's policy (the critics carry their own Adam).
#[derive(Clone, Debug)]
pub struct PpoState {
    adam: Adam,
}

impl PpoState {
    /// Adam at `lr` for the policy.
    pub fn new(lr: f32) -> Self {
        Self { adam: Adam::new(lr) }
    }

    /// One PPO update of `repeat` passes; returns the passes run and the last minibatch's losses.
    pub fn update(
        &mut self,
        agent: &mut Agent,
        b: &Prepared,
        repeat: usize,
        p: &PpoParams,
        rng: &mut ChaCha8Rng,
    ) -> Result<(usize, PpoLosses)> {
        let (od, ad) = (agent.policy.obs_dim(), agent.policy.act_dim());
        let mut last = PpoLosses::default();
        for pass in 0..repeat {
            let mut idx: Vec<usize> = (0..b.rows).collect();
            idx.shuffle(rng);
            let chunks = minibatches(b.rows, p.batch_size);
            let mut kl = 0.0;
            for (lo, hi) in &chunks {
                let mut mb = gather(b, &idx[*lo..*hi], od, ad);
                last = minibatch_loss(agent, &mut mb, p)?;
                kl += last.approx_kl;
                if let Some(max) = p.max_grad_norm {
                    let mut params: Vec<&mut nn::Param> = vec![&mut agent.policy.log_std];
                    params.extend(agent.policy.mean_net.params_mut());
                    params.extend(agent.reward_critic.net.params_mut());
                    params.extend(agent.cost_critic.net.params_mut());
                    clip_grad_norm(&mut params, max);
                }
                let mut policy_params: Vec<&mut nn::Param> = vec![&mut agent.policy.log_std];
                policy_params.extend(agent.policy.mean_net.params_mut());
                self.adam.step(&mut policy_params);
                agent.reward_critic.adam_step();
                agent.cost_critic.adam_step();
            }
            if kl / (chunks.len() as f64 + 1e-7) > 1.5 * p.target_kl {
                return Ok((pass + 1, last));
            }
        }
        Ok((repeat, last))
    }
}

/// Tianshou's `split(size, merge_last=True)`: consecutive chunks of `size`, the last short one
/// merged into the one before.
pub fn minibatches(rows: usize, size: usize) -> Vec<(usize, usize)> {
    let size = size.max(1);
    let mut out: Vec<(usize, usize)> =
        (0..rows).step_by(size).map(|lo| (lo, (lo + size).min(rows))).collect();
    if out.len() > 1 && out.last().is_some_and(|(lo, hi)| hi - lo < size) {
        let (_, hi) = out.pop().expect("two chunks");
        out.last_mut().expect("one chunk").1 = hi;
    }
    out
}

#[cfg(test)]
mod tests {
    #[test]
    fn last_short_minibatch_is_merged() {
        assert_eq!(super::minibatches(600, 256), vec![(0, 256), (256, 600)]);
        assert_eq!(super::minibatches(512, 256), vec![(0, 256), (256, 512)]);
        assert_eq!(super::minibatches(100, 256), vec![(0, 100)]);
    }
}
