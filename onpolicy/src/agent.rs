//! The learner's state (policy, reward and cost critics, the PID multiplier) and the batch it
//! learns from: GAE advantages and returns of both signals and the behaviour log-probabilities.

use crate::critic::ValueNet;
use crate::error::{Error, Result};
use crate::gae::{gae, normalise};
use crate::lagrange::PidLagrangian;
use crate::policy::GaussianPolicy;
use crate::rollout::Rollout;

/// Policy, critics and multiplier of a Lagrangian on-policy agent.
#[derive(Clone, Debug)]
pub struct Agent {
    /// The Gaussian policy.
    pub policy: GaussianPolicy,
    /// `V_r(s)`.
    pub reward_critic: ValueNet,
    /// `V_c(s)`.
    pub cost_critic: ValueNet,
    /// The multiplier of the cost constraint.
    pub lagrangian: PidLagrangian,
}

/// One collection, ready for the update.
#[derive(Clone, Debug, Default)]
pub struct Prepared {
    /// Observations (`rows x obs`).
    pub obs: Vec<f32>,
    /// Raw actions.
    pub actions: Vec<f32>,
    /// Rows.
    pub rows: usize,
    /// Reward advantages (normalised when asked).
    pub adv_reward: Vec<f64>,
    /// Cost advantages (normalised when asked).
    pub adv_cost: Vec<f64>,
    /// Reward critic targets.
    pub ret_reward: Vec<f64>,
    /// Cost critic targets.
    pub ret_cost: Vec<f64>,
    /// Log-probabilities of the actions under the policy that collected them.
    pub logp_old: Vec<f64>,
}

impl Agent {
    /// FSRL's networks: the policy and two critics with `hidden` ReLU layers, Adam at `lr` for
    /// the critics, the multiplier with gains `pid`.
    pub fn new(obs: usize, act: usize, hidden: &[usize], lr: f32, pid: (f64, f64, f64), seed: u64) -> Self {
        Self {
            policy: GaussianPolicy::new(obs, act, hidden, seed),
            reward_critic: ValueNet::new(obs, hidden, lr, seed.wrapping_add(1)),
            cost_critic: ValueNet::new(obs, hidden, lr, seed.wrapping_add(2)),
            lagrangian: PidLagrangian::new(pid),
        }
    }

    /// GAE of both signals with the current critics, and the behaviour log-probabilities
    /// (FSRL's `process_fn`); `normalise_adv` standardises both advantages over the batch.
    pub fn prepare(&mut self, r: &Rollout, gamma: f64, lambda: f64, normalise_adv: bool) -> Result<Prepared> {
        let rows = r.len();
        let mut v = vec![0.0; rows];
        let mut v_next = vec![0.0; rows];
        self.reward_critic.values(&r.obs, rows, &mut v)?;
        self.reward_critic.values(&r.next_obs, rows, &mut v_next)?;
        let mut reward = gae(&r.rewards, &v, &v_next, &r.terminated, &r.end, gamma, lambda);
        self.cost_critic.values(&r.obs, rows, &mut v)?;
        self.cost_critic.values(&r.next_obs, rows, &mut v_next)?;
        let mut cost = gae(&r.costs, &v, &v_next, &r.terminated, &r.end, gamma, lambda);
        if normalise_adv {
            normalise(&mut reward.adv);
            normalise(&mut cost.adv);
        }
        self.policy.forward(&r.obs, rows)?;
        let mut logp_old = vec![0.0; rows];
        self.policy.log_prob(&r.actions, &mut logp_old);
        if reward.adv.iter().chain(&cost.adv).any(|a| !a.is_finite()) {
            return Err(Error::NonFinite("an advantage"));
        }
        Ok(Prepared {
            obs: r.obs.clone(),
            actions: r.actions.clone(),
            rows,
            adv_reward: reward.adv,
            adv_cost: cost.adv,
            ret_reward: reward.ret,
            ret_cost: cost.ret,
            logp_old,
        })
    }

    /// `iters` full-batch Adam steps of each critic on its targets, the two critics on the two
    /// cores when `nn` has two threads (each on one inside); returns the last losses.
    pub fn fit_critics(
        &mut self,
        obs: &[f32],
        ret_reward: &[f64],
        ret_cost: &[f64],
        iters: usize,
    ) -> Result<(f64, f64)> {
        let (mut lr, mut lc) = (Ok(0.0), Ok(0.0));
        let (rc, cc) = (&mut self.reward_critic, &mut self.cost_critic);
        let fit = |c: &mut ValueNet, t: &[f64], out: &mut Result<f64>| {
            for _ in 0..iters {
                *out = c.fit_step(obs, t);
                if out.is_err() {
                    return;
                }
            }
        };
        if nn::threads() > 1 {
            nn::pool::join(|| fit(rc, ret_reward, &mut lr), || fit(cc, ret_cost, &mut lc));
        } else {
            fit(rc, ret_reward, &mut lr);
            fit(cc, ret_cost, &mut lc);
        }
        Ok((lr?, lc?))
    }
}
