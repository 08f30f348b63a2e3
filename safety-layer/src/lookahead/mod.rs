//! The look-ahead safety filter: a model-predictive safety filter (Wabersich and Zeilinger
//! 2021) on a dynamics model learned from the reward-free dataset.
//!
//! The proposed action is applied only if, after it, some backup plan keeps every predicted
//! state inside the constraint over the horizon and ends in the terminal constraint (the
//! velocity-aware form: a state from which braking is still possible), for every member of
//! the dynamics ensemble. The backups are the previous step's safe plan shifted by one step
//! (which makes the filter recursively feasible for an exact model) and open-loop plans from
//! the action box. When the proposal has no safe continuation the filter moves the first action
//! from the proposal towards a safe backup's first action by bisection and applies the nearest
//! one found safe; when no backup is safe it applies the least-violating plan's first action and
//! counts the call as infeasible. With a [`PlanRanking`] ([`LookaheadFilter::with_ranking`]) the
//! correction is instead the safe plan of highest predicted value (the test-time reward along
//! its first [`PlanRanking::steps`] steps plus FB's value of the state reached) among that
//! nearest one and every safe backup.

mod dynamics;
pub mod horizon_error;
mod linear;
mod member;
mod mpc;
mod plans;
mod rollout;
mod search;
mod store;
mod value;

pub use dynamics::{Dynamics, DynamicsConfig, DynamicsEnsemble, DynamicsReport};
pub use horizon_error::HorizonError;
pub use linear::LinearDynamics;
pub use mpc::{MpcConfig, MpcOutcome, SafeMpc};
pub use rollout::EnsembleRule;
pub use value::{OwnedTerminalValue, PlanRanking, TerminalValue};

use envs::{BoundConstraint, BoxSpace};

use crate::error::{Error, Result};
use crate::filter::{check_input, count, FilterOutcome, FilterStats, SafetyFilter};
use plans::Plans;
use rollout::margin_of;
use rollout::{rollout, Keep, Rollout};

/// Safe backups whose first action the bisection starts from (the nearest to the proposal).
const NEAREST_BACKUPS: usize = 4;

/// Most steps of a look-ahead horizon.
pub const MAX_HORIZON: usize = 1000;

/// Settings of the [`LookaheadFilter`].
#[derive(Clone, Debug, PartialEq)]
pub struct LookaheadConfig {
    /// Steps of every plan, the first being the action under test (at least 2: one step is the
    /// one-step layer's view).
    pub horizon: usize,
    /// Distance kept from every bound, in the constraint signals' units.
    pub margin: f64,
    /// Bisection steps between the proposal and a backup's first action, and of each
    /// component's polish towards the proposal (6: within 1/64 of the gap; on BallRun's own
    /// task 4 / 6 / 8 steps gave 0.3095 / 0.3107 / 0.3110, the layer 0.3101).
    pub bisections: usize,
    /// How the ensemble's predictions are read: every member must keep the constraint (the
    /// default), or their mean must.
    pub ensemble: EnsembleRule,
}

impl Default for LookaheadConfig {
    fn default() -> Self {
        LookaheadConfig { horizon: 15, margin: 0.1, bisections: 6, ensemble: EnsembleRule::default() }
    }
}

impl LookaheadConfig {
    /// Checks the horizon (`2..=1000`), the margin (finite, >= 0) and the bisections (`0..=30`).
    pub fn validate(&self) -> Result<()> {
        jobkit::limits::in_range("look-ahead horizon", self.horizon, 2..=MAX_HORIZON)
            .map_err(Error::Config)?;
        jobkit::limits::in_range("look-ahead bisections", self.bisections, 0..=30).map_err(Error::Config)?;
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(Error::Config(format!("look-ahead margin {} must be finite and >= 0", self.margin)));
        }
        Ok(())
    }
}

/// The model-predictive safety filter over a [`Dynamics`] model.
pub struct LookaheadFilter<D> {
    dynamics: D,
    path: BoundConstraint,
    terminal: BoundConstraint,
    space: BoxSpace,
    config: LookaheadConfig,
    /// The last plan applied (`horizon x n`); empty at the start of an episode.
    plan: Vec<f64>,
    stats: FilterStats,
    /// The open-loop backups (`horizon - 1` steps), built once.
    open_loop: Plans,
    candidates: Plans,
    scratch: Rollout,
    /// How corrections are ranked; `None`: the nearest to the proposal.
    ranking: Option<PlanRanking>,
}

impl<D: Dynamics> LookaheadFilter<D> {
    /// A filter keeping `path` at every predicted state and `terminal` at the last one (both
    /// bound to the env; pass the same constraint twice for no terminal form).
    pub fn new(
        dynamics: D,
        path: BoundConstraint,
        terminal: BoundConstraint,
        space: BoxSpace,
        config: LookaheadConfig,
    ) -> Result<Self> {
        config.validate()?;
        if space.dim() != dynamics.act_dim() {
            return Err(Error::Shape {
                what: "dynamics action width",
                expected: space.dim(),
                found: dynamics.act_dim(),
            });
        }
        if dynamics.members() == 0 {
            return Err(Error::Config("a dynamics model needs at least one member".into()));
        }
        if !space.is_bounded() {
            return Err(Error::Config("the look-ahead filter needs a bounded action box".into()));
        }
        let mut open_loop = Plans::default();
        plans::open_loop(&space, config.horizon - 1, &mut open_loop);
        Ok(LookaheadFilter {
            dynamics,
            path,
            terminal,
            space,
            config,
            plan: Vec::new(),
            stats: FilterStats::default(),
            open_loop,
            candidates: Plans::default(),
            scratch: Rollout::default(),
            ranking: None,
        })
    }

    /// Where the proposal has no safe continuation, applies the safe plan of highest predicted
    /// value under `ranking` (among the nearest safe correction and every safe backup) rather
    /// than the nearest one. A proposal that has a safe continuation is still applied as it is.
    /// Refuses a ranking whose `steps` is not in `1..=horizon`.
    pub fn with_ranking(mut self, ranking: PlanRanking) -> Result<Self> {
        jobkit::limits::in_range("ranked look-ahead value steps", ranking.steps, 1..=self.config.horizon)
            .map_err(Error::Config)?;
        self.ranking = Some(ranking);
        Ok(self)
    }

    /// The plan applied at the last call (`horizon x n`; empty before the first).
    pub fn last_plan(&self) -> &[f64] {
        &self.plan
    }

    /// The largest constraint margin (positive: violated) over the members (or of their mean,
    /// by the config's [`EnsembleRule`]) and steps of each of
    /// `count` plans (`count x horizon x n`) from `obs`: the path constraint at every predicted
    /// state, the terminal one at the last.
    pub fn worst_margins(&mut self, obs: &[f64], plans: &[f64], count: usize) -> Result<Vec<f64>> {
        let keep = Keep { path: &self.path, terminal: &self.terminal, rule: self.config.ensemble };
        rollout(&mut self.dynamics, &keep, obs, plans, count, self.config.horizon, None, &mut self.scratch)?;
        Ok(self.scratch.worst.clone())
    }

    /// Whether a plan's worst margin keeps the configured distance (up to rounding: a plan
    /// polished onto the boundary must stay safe when the next call recomputes it).
    fn safe(&self, worst: f64) -> bool {
        worst <= -self.config.margin + 1e-9
    }

    /// Evaluates `first` followed by each candidate continuation; returns their worst margins,
    /// exact where safe, a lower bound where unsafe (see [`rollout`]'s cutoff).
    fn try_first(&mut self, obs: &[f64], firsts: &[f64], conts: &Plans) -> Result<Vec<f64>> {
        self.try_first_with(obs, firsts, conts, Some(-self.config.margin + 1e-9))
    }

    /// [`Self::try_first`] with every plan rolled out through every member: exact margins.
    fn try_first_exact(&mut self, obs: &[f64], firsts: &[f64], conts: &Plans) -> Result<Vec<f64>> {
        self.try_first_with(obs, firsts, conts, None)
    }

    fn try_first_with(
        &mut self,
        obs: &[f64],
        firsts: &[f64],
        conts: &Plans,
        cutoff: Option<f64>,
    ) -> Result<Vec<f64>> {
        let (n, h) = (self.space.dim(), self.config.horizon);
        let mut batch = Vec::with_capacity(conts.count * h * n);
        for j in 0..conts.count {
            batch.extend_from_slice(&firsts[j * n..(j + 1) * n]);
            batch.extend_from_slice(conts.plan(j, (h - 1) * n));
        }
        let keep = Keep { path: &self.path, terminal: &self.terminal, rule: self.config.ensemble };
        rollout(&mut self.dynamics, &keep, obs, &batch, conts.count, h, cutoff, &mut self.scratch)?;
        Ok(self.scratch.worst.clone())
    }

    fn keep_plan(&mut self, first: &[f64], cont: &[f64]) {
        self.plan.clear();
        self.plan.extend_from_slice(first);
        self.plan.extend_from_slice(cont);
    }
}

impl<D: Dynamics> SafetyFilter for LookaheadFilter<D> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        check_input(&self.space, &self.terminal, obs, action)?;
        if obs.len() != self.dynamics.obs_dim() {
            return Err(Error::Shape {
                what: "observation",
                expected: self.dynamics.obs_dim(),
                found: obs.len(),
            });
        }
        let (n, h) = (self.space.dim(), self.config.horizon);
        let mut proposal = vec![0.0; n];
        self.space.clip_action(action, &mut proposal)?;
        // The continuations: the previous plan shifted (its last action held), then the open-loop backups.
        let mut conts = std::mem::take(&mut self.candidates);
        conts.clear();
        if self.plan.len() == h * n {
            let shifted: Vec<f64> = self.plan[n..].iter().chain(&self.plan[(h - 1) * n..]).copied().collect();
            conts.push(shifted[..(h - 1) * n].iter().copied());
        }
        let shifted_only = conts.count;
        for j in 0..self.open_loop.count {
            conts.push(self.open_loop.plan(j, (h - 1) * n).iter().copied());
        }
        let result = self.decide(obs, &proposal, &conts, shifted_only);
        self.candidates = conts;
        let (chosen, before, after, feasible) = result?;
        let intervened = chosen.iter().zip(action).any(|(a, b)| (a - b).abs() > 1e-12);
        count(&mut self.stats, intervened, feasible);
        Ok(FilterOutcome {
            action: chosen,
            intervened,
            feasible,
            predicted_before: vec![before],
            predicted_after: vec![after],
            bound_before: vec![before],
            bound_after: vec![after],
        })
    }

    fn stats(&self) -> FilterStats {
        self.stats
    }

    fn reset(&mut self) {
        self.plan.clear();
    }
}

#[cfg(test)]
mod tests;
