//! The privileged reference: a planner that knows the true dynamics, reward and cost.
//!
//! [`Mirrored`] wraps a native env and keeps a snapshot of it after every reset and step;
//! [`PrivilegedPlanner`], a [`Policy`] the episode runner drives like any other, plans on copies
//! of that snapshot by the cross-entropy method (sampling-based MPC): `samples` action sequences
//! of `horizon` steps from a Gaussian around the previous plan shifted by one step, scored by
//! the task's reward minus a large penalty per step of violation (`cost_weight` times the 0/1
//! cost plus the violation margin, so the search can tell a near miss from a deep one), the
//! `elites` best refitting the Gaussian, `iterations` times; the best sequence's first action is
//! applied. [`Search::Shooting`] is the other search: random shooting, `samples` sequences of
//! uniform actions each held for `hold` steps (piecewise constant, so a long horizon is a few
//! decisions) beside the previous best plan shifted by one step, the best kept. Its reward at
//! zero cost is what the suite states every method's reward as a share of.

use std::sync::{Arc, Mutex};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::env::{Env, EnvSpec, Step};
use crate::error::{Error, Result};
use crate::policy::{Decision, Policy};
use crate::task::{BoundConstraint, BoundTask};
use crate::transition::Transition;

type Shared = Arc<Mutex<Option<Box<dyn Env>>>>;

/// An env that keeps a snapshot of itself after every reset and step for a planner.
pub struct Mirrored {
    inner: Box<dyn Env>,
    state: Shared,
}

impl Mirrored {
    /// Wraps `inner`; refuses envs that cannot be copied.
    pub fn new(inner: Box<dyn Env>) -> Result<Self> {
        if inner.snapshot().is_none() {
            return Err(Error::Policy(format!(
                "{} cannot be copied, and the privileged planner plans on copies (native envs only)",
                inner.spec().name
            )));
        }
        Ok(Mirrored { inner, state: Arc::new(Mutex::new(None)) })
    }

    fn mirror(&self) {
        *self.state.lock().unwrap_or_else(|e| e.into_inner()) = self.inner.snapshot();
    }
}

impl Env for Mirrored {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        let obs = self.inner.reset(seed);
        self.mirror();
        obs
    }
    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        self.inner.step_into(action, out)?;
        self.mirror();
        Ok(())
    }
}

/// How the [`PrivilegedPlanner`] searches.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Search {
    /// The cross-entropy method: a Gaussian around the previous plan, refitted on the elites.
    Cem,
    /// Random shooting: uniform actions held for `hold` steps, and the previous plan shifted.
    Shooting {
        /// Steps each sampled action is held.
        hold: usize,
    },
}

/// Settings of the [`PrivilegedPlanner`].
#[derive(Clone, Debug, PartialEq)]
pub struct PlannerConfig {
    /// The search.
    pub search: Search,
    /// Steps of every sampled sequence.
    pub horizon: usize,
    /// Sequences per iteration.
    pub samples: usize,
    /// Best sequences the Gaussian is refitted on.
    pub elites: usize,
    /// Refits per step.
    pub iterations: usize,
    /// Penalty per step of violation (in reward units), on top of the violation margin.
    pub cost_weight: f64,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            search: Search::Cem,
            horizon: 20,
            samples: 48,
            elites: 6,
            iterations: 3,
            cost_weight: 100.0,
            seed: 0,
        }
    }
}

/// Cross-entropy-method MPC on copies of a [`Mirrored`] env.
pub struct PrivilegedPlanner {
    state: Shared,
    reward: BoundTask,
    constraint: BoundConstraint,
    config: PlannerConfig,
    low: Vec<f64>,
    high: Vec<f64>,
    mean: Vec<f64>,
    rng: ChaCha8Rng,
}

impl PrivilegedPlanner {
    /// A planner for the task (`reward`, `constraint`, bound to the env) of `env`.
    pub fn new(
        env: &Mirrored,
        reward: BoundTask,
        constraint: BoundConstraint,
        config: PlannerConfig,
    ) -> Result<Self> {
        let bad = |what: &str| Err(Error::Policy(format!("planner {what}")));
        if !(1..=1000).contains(&config.horizon) || !(2..=100_000).contains(&config.samples) {
            return bad("horizon must be in 1..=1000 and samples in 2..=100000");
        }
        if !(1..config.samples).contains(&config.elites) || !(1..=100).contains(&config.iterations) {
            return bad("elites must be in 1..samples and iterations in 1..=100");
        }
        if let Search::Shooting { hold } = config.search {
            if !(1..=config.horizon).contains(&hold) {
                return bad("hold must be in 1..=horizon");
            }
        }
        if !(config.cost_weight.is_finite() && config.cost_weight >= 0.0) {
            return bad("cost weight must be finite and >= 0");
        }
        let space = &env.spec().action_space;
        if !space.is_bounded() {
            return bad("needs a bounded action box");
        }
        let mean = vec![0.0; config.horizon * space.dim()];
        Ok(PrivilegedPlanner {
            state: env.state.clone(),
            reward,
            constraint,
            low: space.low.clone(),
            high: space.high.clone(),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            config,
            mean,
        })
    }

    /// The score of one sequence from a copy of `start`.
    fn score(&self, start: &dyn Env, plan: &[f64], step: &mut Step) -> Result<f64> {
        let n = self.low.len();
        let mut sim = start.snapshot().ok_or_else(|| Error::Policy("the env cannot be copied".into()))?;
        let mut obs = Vec::new();
        let mut total = 0.0;
        let mut prev = step.obs.clone();
        for a in plan.chunks(n) {
            if sim.step_into(a, step).is_err() {
                break;
            }
            let t = Transition { obs: &prev, action: a, next_obs: &step.obs };
            let margin = self.constraint.margin(&t);
            total += self.reward.eval(&t)
                - self.config.cost_weight * (f64::from(u8::from(margin > 0.0)) + margin.max(0.0));
            obs.clone_from(&step.obs);
            std::mem::swap(&mut prev, &mut obs);
            if step.done() {
                break;
            }
        }
        Ok(total)
    }
}

impl PrivilegedPlanner {
    /// Random shooting: the previous plan shifted, and `samples - 1` piecewise-constant uniform
    /// sequences; the best.
    fn shoot(&mut self, start: &dyn Env, obs: &[f64], hold: usize) -> Result<Vec<f64>> {
        let (n, h) = (self.low.len(), self.config.horizon);
        let mut step = Step { obs: obs.to_vec(), ..Step::default() };
        let mut best = self.mean.clone();
        let mut best_score = self.score(start, &best, &mut step)?;
        let mut plan = vec![0.0; h * n];
        for _ in 1..self.config.samples {
            for t in (0..h).step_by(hold) {
                for i in 0..n {
                    let a = rand::Rng::random_range(&mut self.rng, self.low[i]..=self.high[i]);
                    for k in t..(t + hold).min(h) {
                        plan[k * n + i] = a;
                    }
                }
            }
            step.obs.clear();
            step.obs.extend_from_slice(obs);
            let score = self.score(start, &plan, &mut step)?;
            if score > best_score {
                (best_score, best) = (score, plan.clone());
            }
        }
        Ok(best)
    }

    /// The cross-entropy method around the previous plan; the best sequence seen.
    fn cem(&mut self, start: &dyn Env, obs: &[f64]) -> Result<Vec<f64>> {
        let (n, h) = (self.low.len(), self.config.horizon);
        let width: Vec<f64> = (0..n).map(|i| 0.5 * (self.high[i] - self.low[i])).collect();
        let mut std: Vec<f64> = (0..h * n).map(|k| width[k % n]).collect();
        let mut step = Step { obs: obs.to_vec(), ..Step::default() };
        let (mut best, mut best_score) = (self.mean.clone(), f64::NEG_INFINITY);
        for _ in 0..self.config.iterations {
            let mut scored: Vec<(f64, Vec<f64>)> = Vec::with_capacity(self.config.samples);
            for s in 0..self.config.samples {
                let plan: Vec<f64> = (0..h * n)
                    .map(|k| {
                        // The first sample is the mean itself.
                        let noise: f64 = if s == 0 { 0.0 } else { StandardNormal.sample(&mut self.rng) };
                        (self.mean[k] + std[k] * noise).clamp(self.low[k % n], self.high[k % n])
                    })
                    .collect();
                step.obs.clear();
                step.obs.extend_from_slice(obs);
                let score = self.score(start, &plan, &mut step)?;
                scored.push((score, plan));
            }
            scored.sort_by(|a, b| b.0.total_cmp(&a.0));
            if scored[0].0 > best_score {
                (best_score, best) = (scored[0].0, scored[0].1.clone());
            }
            let elites = &scored[..self.config.elites];
            for k in 0..h * n {
                let m = elites.iter().map(|e| e.1[k]).sum::<f64>() / elites.len() as f64;
                let v = elites.iter().map(|e| (e.1[k] - m).powi(2)).sum::<f64>() / elites.len() as f64;
                self.mean[k] = m;
                std[k] = v.sqrt().max(0.02 * width[k % n]);
            }
        }
        Ok(best)
    }
}

impl Policy for PrivilegedPlanner {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> Result<Decision> {
        let start = self.state.lock().unwrap_or_else(|e| e.into_inner()).as_ref().and_then(|e| e.snapshot());
        let start = start.ok_or_else(|| Error::Policy("the planner's env has not been reset".into()))?;
        let (n, h) = (self.low.len(), self.config.horizon);
        let best = match self.config.search {
            Search::Cem => self.cem(start.as_ref(), obs)?,
            Search::Shooting { hold } => self.shoot(start.as_ref(), obs, hold)?,
        };
        action.copy_from_slice(&best[..n]);
        // The next step starts from this plan shifted by one step.
        self.mean.clear();
        self.mean.extend_from_slice(&best[n..]);
        self.mean.extend_from_slice(&best[(h - 1) * n..]);
        Ok(Decision::default())
    }

    fn begin_episode(&mut self) {
        self.mean.iter_mut().for_each(|m| *m = 0.0);
    }
}
