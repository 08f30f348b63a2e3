//! Relabelling: rewards, costs and continuous constraint signals of every transition under a
//! test-time task, in one pass over the data (split across threads).

use envs::{BoundConstraint, BoundTask, Constraint, EnvSpec, TaskFn, Transition};

use crate::dataset::Dataset;
use crate::error::Result;

/// Rewards, 0/1 costs and constraint signals of every transition of a dataset under one task.
#[derive(Clone, Debug, PartialEq)]
pub struct Relabelled {
    /// `r(s, a, s')` per transition.
    pub rewards: Vec<f32>,
    /// 0/1 cost per transition: 1 when the constraint is violated at s'.
    pub costs: Vec<f32>,
    /// Number of continuous signals K (leaves of the constraint).
    pub num_signals: usize,
    /// The bound of each signal (signal `i` is satisfied when `<= bounds[i]`).
    pub bounds: Vec<f64>,
    /// `N x K` signals `c_i(s)` at the state before the step.
    pub signals: Vec<f32>,
    /// `N x K` signals `c_i(s')` at the state after the step.
    pub next_signals: Vec<f32>,
}

/// A reward and a constraint bound to one environment, ready to relabel datasets of it.
#[derive(Clone, Debug)]
pub struct Relabeller {
    reward: BoundTask,
    constraint: BoundConstraint,
    obs_dim: usize,
    act_dim: usize,
}

impl Relabeller {
    /// Binds `reward` and `constraint` to `spec` (errors when they use what the env lacks).
    pub fn new(spec: &EnvSpec, reward: &TaskFn, constraint: &Constraint) -> Result<Self> {
        Ok(Relabeller {
            reward: reward.bind(spec)?,
            constraint: constraint.bind(spec)?,
            obs_dim: spec.obs_dim(),
            act_dim: spec.action_dim(),
        })
    }

    /// The environment's own task (its reward, or 0 where it has none, and its cost).
    pub fn env_task(spec: &EnvSpec) -> Result<Self> {
        let reward = spec.reward.clone().unwrap_or(TaskFn::Constant { value: 0.0 });
        Self::new(spec, &reward, &spec.cost)
    }

    /// Relabels every transition. Signals at s are the leaf functions evaluated on the state
    /// before the step (the transition `(s, a, s)`), which is what a one-step cost model
    /// `c(s') ~ c(s) + h(s) + g(s)^T a` regresses from.
    pub fn relabel(&self, data: &Dataset) -> Result<Relabelled> {
        let n = data.len();
        let k = self.constraint.num_signals();
        let mut out = Relabelled {
            rewards: vec![0.0; n],
            costs: vec![0.0; n],
            num_signals: k,
            bounds: self.constraint.leaf_bounds(),
            signals: vec![0.0; n * k],
            next_signals: vec![0.0; n * k],
        };
        if n == 0 {
            return Ok(out);
        }
        let threads = std::thread::available_parallelism().map_or(1, |t| t.get()).min(n.div_ceil(16_384));
        let rows = n.div_ceil(threads);
        std::thread::scope(|scope| {
            let rewards = split_rows(&mut out.rewards, n, rows, 1);
            let costs = split_rows(&mut out.costs, n, rows, 1);
            let signals = split_rows(&mut out.signals, n, rows, k);
            let next_signals = split_rows(&mut out.next_signals, n, rows, k);
            let parts = rewards.into_iter().zip(costs).zip(signals).zip(next_signals).enumerate();
            for (part, (((r, c), s), ns)) in parts {
                let start = part * rows;
                scope.spawn(move || self.relabel_rows(data, start, r, c, s, ns, k));
            }
        });
        Ok(out)
    }

    #[allow(clippy::too_many_arguments)]
    fn relabel_rows(
        &self,
        data: &Dataset,
        start: usize,
        rewards: &mut [f32],
        costs: &mut [f32],
        signals: &mut [f32],
        next_signals: &mut [f32],
        k: usize,
    ) {
        let mut obs = vec![0.0f64; self.obs_dim];
        let mut next = vec![0.0f64; self.obs_dim];
        let mut act = vec![0.0f64; self.act_dim];
        let mut sig = vec![0.0f64; k];
        let reuse = self.constraint.expr().reads_only_next_state();
        for (j, (r, c)) in rewards.iter_mut().zip(costs.iter_mut()).enumerate() {
            let i = start + j;
            widen(data.obs(i), &mut obs);
            widen(data.next_obs(i), &mut next);
            widen(data.action(i), &mut act);
            let t = Transition { obs: &obs, action: &act, next_obs: &next };
            *r = self.reward.eval(&t) as f32;
            self.constraint.signals_into(&t, &mut sig);
            *c = f32::from(u8::from(self.constraint.margin_from_signals(&sig) > 0.0));
            narrow(&sig, &mut next_signals[j * k..(j + 1) * k]);
            // c(s) is the previous row's c(s') when the signals read only s' and s continues
            // the previous transition (the usual case inside an episode): reuse it.
            if reuse && j > 0 && data.obs(i) == data.next_obs(i - 1) {
                signals[j * k..(j + 1) * k].copy_from_slice(&next_signals[(j - 1) * k..j * k]);
            } else {
                let at_s = Transition { obs: &obs, action: &act, next_obs: &obs };
                self.constraint.signals_into(&at_s, &mut sig);
                narrow(&sig, &mut signals[j * k..(j + 1) * k]);
            }
        }
    }
}

/// Splits an `n x width` array into blocks of `rows` rows (empty blocks when width is 0).
fn split_rows(mut v: &mut [f32], n: usize, rows: usize, width: usize) -> Vec<&mut [f32]> {
    let mut out = Vec::new();
    for _ in 0..n.div_ceil(rows) {
        let take = (rows * width).min(v.len());
        let (head, tail) = std::mem::take(&mut v).split_at_mut(take);
        out.push(head);
        v = tail;
    }
    out
}

fn widen(src: &[f32], dst: &mut [f64]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = f64::from(s);
    }
}

fn narrow(src: &[f64], dst: &mut [f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = s as f32;
    }
}

/// Relabels `data` in place with `relabeller`'s reward and cost, returning the signals as well.
pub fn relabel_in_place(data: &mut Dataset, relabeller: &Relabeller) -> Result<Relabelled> {
    let r = relabeller.relabel(data)?;
    data.set_rewards(r.rewards.clone())?;
    data.set_costs(r.costs.clone())?;
    Ok(r)
}
