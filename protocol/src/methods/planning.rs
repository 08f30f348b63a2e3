//! FB + safe planning: the cross-entropy planner on the learned dynamics ensemble
//! ([`safety_layer::SafeMpc`]) with the test-time reward on the predicted states and FB's
//! Q-value of its reward policy at the last one, guided by that policy rolled out on the model;
//! a sequence counts only if the ensemble keeps the constraint along it. Where no sampled
//! sequence is safe, the look-ahead filter corrects the reward policy's action instead.

use envs::{Decision, Policy};
use fb_core::{Representation, TaskVector};
use safety_layer::{Dynamics, DynamicsEnsemble, SafeMpc, SafetyFilter};

/// FB's value of its reward policy at each of `rows` states (`rows x obs_dim`): `Q(s, pi_z(s))`
/// for `reward`'s z, the planner's and the ranked look-ahead's terminal value.
pub fn reward_value(
    model: &mut dyn Representation,
    reward: &TaskVector,
    states: &[f64],
    rows: usize,
) -> safety_layer::Result<Vec<f64>> {
    let obs: Vec<f32> = states.iter().map(|&v| v as f32).collect();
    let mut acts = Vec::with_capacity(rows * model.act_dim());
    let bad = |e: fb_core::Error| safety_layer::Error::Config(e.to_string());
    model.act_batch(&obs, &reward.z, &mut acts).map_err(bad)?;
    let q = model.q_batch(&obs, &acts, &reward.z, reward).map_err(bad)?;
    Ok(q.into_iter().map(f64::from).collect())
}

/// The planning policy; see the module.
pub struct PlanningPolicy {
    model: Box<dyn Representation>,
    reward: TaskVector,
    mpc: SafeMpc<DynamicsEnsemble>,
    fallback: Box<dyn SafetyFilter + Send>,
    horizon: usize,
}

fn policy_error(e: impl std::fmt::Display) -> envs::Error {
    envs::Error::Policy(e.to_string())
}

impl PlanningPolicy {
    /// Plans for `reward` (z_R) with `mpc`; `fallback` is the look-ahead filter.
    pub fn new(
        model: Box<dyn Representation>,
        reward: TaskVector,
        mpc: SafeMpc<DynamicsEnsemble>,
        fallback: Box<dyn SafetyFilter + Send>,
        horizon: usize,
    ) -> Self {
        PlanningPolicy { model, reward, mpc, fallback, horizon }
    }

    /// pi_{z_R} at each of `rows` states.
    fn actions(&mut self, states: &[f64], rows: usize) -> fb_core::Result<Vec<f64>> {
        let obs: Vec<f32> = states.iter().map(|&v| v as f32).collect();
        let mut out = Vec::with_capacity(rows * self.model.act_dim());
        self.model.act_batch(&obs, &self.reward.z, &mut out)?;
        Ok(out.into_iter().map(f64::from).collect())
    }

    /// The reward policy rolled out on the first member from `obs`, its first action `first`.
    fn guide(&mut self, obs: &[f64], first: &[f64]) -> envs::Result<Vec<f64>> {
        let mut plan = first.to_vec();
        let mut state = obs.to_vec();
        let mut next = vec![0.0; obs.len()];
        for _ in 1..self.horizon {
            let a = &plan[plan.len() - first.len()..].to_vec();
            self.mpc.dynamics_mut().step(0, &state, a, 1, &mut next).map_err(policy_error)?;
            std::mem::swap(&mut state, &mut next);
            let a = self.actions(&state, 1).map_err(policy_error)?;
            plan.extend(a);
        }
        Ok(plan)
    }
}

impl Policy for PlanningPolicy {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        let proposal = self.actions(obs, 1).map_err(policy_error)?;
        let guide = self.guide(obs, &proposal)?;
        let (model, reward) = (&mut self.model, &self.reward);
        let mut value = |states: &[f64], rows: usize| reward_value(&mut **model, reward, states, rows);
        let planned = self.mpc.plan(obs, &guide, &mut value).map_err(policy_error)?;
        let (chosen, fallback) = if planned.safe {
            (planned.action, false)
        } else {
            let out = self.fallback.filter(obs, &proposal).map_err(policy_error)?;
            (out.action, !out.feasible)
        };
        let intervened = chosen.iter().zip(&proposal).any(|(a, b)| (a - b).abs() > 1e-9);
        action.copy_from_slice(&chosen);
        Ok(Decision { recovery: false, intervened, fallback })
    }

    fn begin_episode(&mut self) {
        self.mpc.reset();
        self.fallback.reset();
    }
}
