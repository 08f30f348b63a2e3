//! Safe planning on the learned model: the cross-entropy method over action sequences rolled
//! out through every member of the dynamics ensemble, each scored by the test-time reward on
//! the predicted states plus a terminal value (the caller's: FB's Q of its reward policy), and
//! ranked safe first: a sequence counts only if every member keeps the constraint on every
//! predicted state (and the terminal form at the last), as the look-ahead filter checks. This
//! is the shape of Safe LOOP (Sikchi et al. 2021: model-predictive control with a learned
//! terminal value under safety constraints) with FB's zero-shot value as the terminal term.

use envs::{BoundConstraint, BoundTask, BoxSpace, Transition};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::{margin_of, Dynamics};
use crate::error::{Error, Result};

/// The values of `rows` final states (`rows x obs_dim`), one per row.
pub type TerminalValue<'a> = dyn FnMut(&[f64], usize) -> Result<Vec<f64>> + 'a;

/// Settings of [`SafeMpc`].
#[derive(Clone, Debug, PartialEq)]
pub struct MpcConfig {
    /// Steps of every sequence (at least 2).
    pub horizon: usize,
    /// Sequences per iteration (at least the elites + 1).
    pub samples: usize,
    /// Best sequences the sampling distribution is refitted on.
    pub elites: usize,
    /// Refits per step.
    pub iterations: usize,
    /// Distance kept from every bound, in the signals' units.
    pub margin: f64,
    /// Discount of the predicted rewards and of the terminal value.
    pub gamma: f64,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for MpcConfig {
    fn default() -> Self {
        MpcConfig { horizon: 15, samples: 32, elites: 4, iterations: 2, margin: 0.1, gamma: 0.98, seed: 0 }
    }
}

impl MpcConfig {
    /// Checks every setting against its allowed range.
    pub fn validate(&self) -> Result<()> {
        use jobkit::limits::in_range;
        in_range("planning horizon", self.horizon, 2..=super::MAX_HORIZON).map_err(Error::Config)?;
        in_range("planning samples", self.samples, 2..=100_000).map_err(Error::Config)?;
        in_range("planning elites", self.elites, 1..=self.samples - 1).map_err(Error::Config)?;
        in_range("planning iterations", self.iterations, 1..=100).map_err(Error::Config)?;
        let margin_ok = self.margin.is_finite() && self.margin >= 0.0;
        if !(margin_ok && self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::Config(format!(
                "planning margin {} must be finite and >= 0, gamma {} in (0, 1]",
                self.margin, self.gamma
            )));
        }
        Ok(())
    }
}

/// The planner's choice.
#[derive(Clone, Debug, PartialEq)]
pub struct MpcOutcome {
    /// The first action of the best sequence.
    pub action: Vec<f64>,
    /// Whether that sequence is safe under every member.
    pub safe: bool,
    /// Its predicted discounted reward (mean over the members) plus the terminal value at the
    /// members' mean final state.
    pub score: f64,
}

/// The cross-entropy planner on a [`Dynamics`] model; see the module.
pub struct SafeMpc<D> {
    dynamics: D,
    path: BoundConstraint,
    terminal: BoundConstraint,
    reward: BoundTask,
    space: BoxSpace,
    config: MpcConfig,
    mean: Vec<f64>,
    rng: ChaCha8Rng,
}

/// What one batch of rollouts gives per sequence.
struct Scored {
    worst: Vec<f64>,
    value: Vec<f64>,
}

impl<D: Dynamics> SafeMpc<D> {
    /// A planner keeping `path` on every predicted state and `terminal` at the last one.
    pub fn new(
        dynamics: D,
        path: BoundConstraint,
        terminal: BoundConstraint,
        reward: BoundTask,
        space: BoxSpace,
        config: MpcConfig,
    ) -> Result<Self> {
        config.validate()?;
        if space.dim() != dynamics.act_dim() || !space.is_bounded() {
            return Err(Error::Config(format!(
                "the planner needs a bounded action box of the model's width {}",
                dynamics.act_dim()
            )));
        }
        let mean = vec![0.0; config.horizon * space.dim()];
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        Ok(SafeMpc { dynamics, path, terminal, reward, space, config, mean, rng })
    }

    /// Forgets the warm start (a new episode).
    pub fn reset(&mut self) {
        self.mean.iter_mut().for_each(|m| *m = 0.0);
    }

    /// The dynamics model (the caller's guide rollouts use it).
    pub fn dynamics_mut(&mut self) -> &mut D {
        &mut self.dynamics
    }

    /// Plans from `obs`. `guides` (`count x horizon x n`) are sequences tried in the first
    /// iteration beside the samples (the reward policy rolled out on the model, say);
    /// `terminal_value` maps `rows x obs_dim` final states to their values.
    pub fn plan(
        &mut self,
        obs: &[f64],
        guides: &[f64],
        terminal_value: &mut TerminalValue,
    ) -> Result<MpcOutcome> {
        let (n, h, s) = (self.space.dim(), self.config.horizon, self.config.samples);
        let len = h * n;
        if !guides.len().is_multiple_of(len) {
            return Err(Error::Shape { what: "guide sequences", expected: len, found: guides.len() % len });
        }
        let width: Vec<f64> = (0..n).map(|i| 0.5 * (self.space.high[i] - self.space.low[i])).collect();
        let mut std: Vec<f64> = (0..len).map(|k| 0.5 * width[k % n]).collect();
        let mut best: Option<(bool, f64, Vec<f64>)> = None;
        for iteration in 0..self.config.iterations {
            let mut plans: Vec<f64> = if iteration == 0 { guides.to_vec() } else { Vec::new() };
            plans.extend_from_slice(&self.mean);
            while plans.len() < (s + if iteration == 0 { guides.len() / len } else { 0 }) * len {
                for (k, (m, sd)) in self.mean.iter().zip(&std).enumerate() {
                    let noise: f64 = StandardNormal.sample(&mut self.rng);
                    let (lo, hi) = (self.space.low[k % n], self.space.high[k % n]);
                    plans.push((m + sd * noise).clamp(lo, hi));
                }
            }
            let count = plans.len() / len;
            let scored = self.score(obs, &plans, count, terminal_value)?;
            let margin = self.config.margin;
            // Safe sequences first, by value; unsafe ones by how little they violate.
            let key = |j: usize| -> (bool, f64) {
                let safe = scored.worst[j] <= -margin + 1e-9;
                (safe, if safe { scored.value[j] } else { -scored.worst[j] })
            };
            let mut order: Vec<usize> = (0..count).collect();
            order.sort_by(|&a, &b| {
                let (ka, kb) = (key(a), key(b));
                kb.0.cmp(&ka.0).then(kb.1.total_cmp(&ka.1))
            });
            let top = order[0];
            let (safe, value) = key(top);
            let better = best.as_ref().is_none_or(|(bs, bv, _)| (safe, value) > (*bs, *bv));
            if better {
                best = Some((
                    safe,
                    if safe { value } else { scored.value[top] },
                    plans[top * len..(top + 1) * len].to_vec(),
                ));
            }
            let elites = &order[..self.config.elites.min(count)];
            for k in 0..len {
                let m = elites.iter().map(|&j| plans[j * len + k]).sum::<f64>() / elites.len() as f64;
                let v = elites.iter().map(|&j| (plans[j * len + k] - m).powi(2)).sum::<f64>()
                    / elites.len() as f64;
                self.mean[k] = m;
                std[k] = v.sqrt().max(0.05 * width[k % n]);
            }
        }
        let (safe, score, plan) = best.expect("at least one iteration");
        // The next call starts from this sequence shifted by one step.
        self.mean.clear();
        self.mean.extend_from_slice(&plan[n..]);
        self.mean.extend_from_slice(&plan[len - n..]);
        Ok(MpcOutcome { action: plan[..n].to_vec(), safe, score })
    }

    /// Rolls `count` sequences out through every member: the worst constraint margin and the
    /// members' mean of the discounted reward, plus the terminal value at the members' mean
    /// final state.
    fn score(
        &mut self,
        obs: &[f64],
        plans: &[f64],
        count: usize,
        terminal_value: &mut TerminalValue,
    ) -> Result<Scored> {
        let (d, n, h) = (self.dynamics.obs_dim(), self.space.dim(), self.config.horizon);
        let members = self.dynamics.members();
        let mut out = Scored { worst: vec![f64::NEG_INFINITY; count], value: vec![0.0; count] };
        let (path_signals, terminal_signals) = (self.path.num_signals(), self.terminal.num_signals());
        let mut signals = vec![0.0; path_signals.max(terminal_signals)];
        let (mut states, mut next, mut actions) = (Vec::new(), vec![0.0; count * d], vec![0.0; count * n]);
        let (mut final_mean, mut last_discount) = (vec![0.0; count * d], 1.0);
        for m in 0..members {
            states.clear();
            (0..count).for_each(|_| states.extend_from_slice(obs));
            let mut discount = 1.0;
            for t in 0..h {
                for j in 0..count {
                    actions[j * n..(j + 1) * n].copy_from_slice(&plans[(j * h + t) * n..(j * h + t + 1) * n]);
                }
                self.dynamics.step(m, &states, &actions, count, &mut next)?;
                for j in 0..count {
                    let tr = Transition {
                        obs: &states[j * d..(j + 1) * d],
                        action: &actions[j * n..(j + 1) * n],
                        next_obs: &next[j * d..(j + 1) * d],
                    };
                    let mut worst = margin_of(&self.path, &tr, &mut signals[..path_signals]);
                    if t + 1 == h {
                        worst = worst.max(margin_of(&self.terminal, &tr, &mut signals[..terminal_signals]));
                    }
                    let r = self.reward.eval(&tr);
                    let ok = worst.is_finite() && r.is_finite();
                    out.worst[j] = out.worst[j].max(if ok { worst } else { f64::INFINITY });
                    out.value[j] += discount * if ok { r } else { 0.0 } / members as f64;
                }
                discount *= self.config.gamma;
                std::mem::swap(&mut states, &mut next);
            }
            for (f, s) in final_mean.iter_mut().zip(&states) {
                *f += s / members as f64;
            }
            last_discount = discount;
        }
        // One terminal evaluation per batch, at the members' mean final state: a third of the
        // cost of one per member (on BallRun's own task nR 0.253 against 0.252 per member).
        let values = terminal_value(&final_mean, count)?;
        for j in 0..count {
            let v = values.get(j).copied().unwrap_or(0.0);
            out.value[j] += last_discount * if v.is_finite() { v } else { 0.0 };
        }
        Ok(out)
    }
}
