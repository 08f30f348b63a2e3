//! Safe planning on the learned model: the cross-entropy method over action sequences rolled
//! out through every member of the dynamics ensemble, each scored by the test-time reward on
//! the predicted states plus a terminal value (the caller's: FB's Q of its reward policy), and
//! ranked safe first: a sequence counts only if every member keeps the constraint on every
//! predicted state (and the terminal form at the last), as the look-ahead filter checks. This
//! is the shape of Safe LOOP (Sikchi et al. 2021: model-predictive control with a learned
//! terminal value under safety constraints) with FB's zero-shot value as the terminal term.

use envs::{BoundConstraint, BoundTask, BoxSpace};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::value::{score_plans, Scoring, TerminalValue};
use super::Dynamics;
use crate::error::{Error, Result};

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
            let scoring = Scoring {
                path: &self.path,
                terminal: &self.terminal,
                reward: &self.reward,
                gamma: self.config.gamma,
            };
            let scored = score_plans(&mut self.dynamics, &scoring, obs, &plans, count, h, terminal_value)?;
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
}
