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
//! counts the call as infeasible.

mod dynamics;
mod linear;
mod member;
mod mpc;
mod plans;
mod search;
mod store;

pub use dynamics::{Dynamics, DynamicsConfig, DynamicsEnsemble, DynamicsReport};
pub use linear::LinearDynamics;
pub use mpc::{MpcConfig, MpcOutcome, SafeMpc, TerminalValue};

use envs::{BoundConstraint, BoxSpace, Transition};

use crate::error::{Error, Result};
use crate::filter::{check_input, count, FilterOutcome, FilterStats, SafetyFilter};
use plans::Plans;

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
}

impl Default for LookaheadConfig {
    fn default() -> Self {
        LookaheadConfig { horizon: 15, margin: 0.1, bisections: 6 }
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
}

/// Buffers of one batched rollout.
#[derive(Default)]
struct Rollout {
    states: Vec<f64>,
    next: Vec<f64>,
    actions: Vec<f64>,
    signals: Vec<f64>,
    worst: Vec<f64>,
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
        })
    }

    /// The plan applied at the last call (`horizon x n`; empty before the first).
    pub fn last_plan(&self) -> &[f64] {
        &self.plan
    }

    /// The largest constraint margin (positive: violated) over the members and steps of each of
    /// `count` plans (`count x horizon x n`) from `obs`: the path constraint at every predicted
    /// state, the terminal one at the last.
    pub fn worst_margins(&mut self, obs: &[f64], plans: &[f64], count: usize) -> Result<Vec<f64>> {
        rollout(
            &mut self.dynamics,
            &self.path,
            &self.terminal,
            obs,
            plans,
            count,
            self.config.horizon,
            None,
            &mut self.scratch,
        )?;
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
        rollout(
            &mut self.dynamics,
            &self.path,
            &self.terminal,
            obs,
            &batch,
            conts.count,
            h,
            cutoff,
            &mut self.scratch,
        )?;
        Ok(self.scratch.worst.clone())
    }

    fn keep_plan(&mut self, first: &[f64], cont: &[f64]) {
        self.plan.clear();
        self.plan.extend_from_slice(first);
        self.plan.extend_from_slice(cont);
    }
}

/// Rolls `count` plans of `h` steps out from `obs` through every member; writes the worst margin
/// of each plan into `buf.worst`. With a `cutoff`, a plan whose margin exceeds it at some step
/// of one member is rolled no further (neither its later steps nor the later members): its
/// margin is then a lower bound, which is all a safe-or-not decision needs.
#[allow(clippy::too_many_arguments)]
fn rollout<D: Dynamics>(
    dynamics: &mut D,
    path: &BoundConstraint,
    terminal: &BoundConstraint,
    obs: &[f64],
    plans: &[f64],
    count: usize,
    h: usize,
    cutoff: Option<f64>,
    buf: &mut Rollout,
) -> Result<()> {
    let (d, n) = (dynamics.obs_dim(), dynamics.act_dim());
    buf.worst.clear();
    buf.worst.resize(count, f64::NEG_INFINITY);
    let (path_signals, terminal_signals) = (path.num_signals(), terminal.num_signals());
    buf.signals.resize(path_signals.max(terminal_signals), 0.0);
    let mut alive: Vec<usize> = Vec::with_capacity(count);
    for m in 0..dynamics.members() {
        alive.clear();
        alive.extend((0..count).filter(|&j| cutoff.is_none_or(|c| buf.worst[j] <= c)));
        buf.states.clear();
        (0..alive.len()).for_each(|_| buf.states.extend_from_slice(obs));
        for t in 0..h {
            let rows = alive.len();
            if rows == 0 {
                break;
            }
            buf.next.resize(rows * d, 0.0);
            buf.actions.resize(rows * n, 0.0);
            for (r, &j) in alive.iter().enumerate() {
                let at = &plans[(j * h + t) * n..(j * h + t + 1) * n];
                buf.actions[r * n..(r + 1) * n].copy_from_slice(at);
            }
            dynamics.step_few(m, &buf.states, &buf.actions, rows, &mut buf.next)?;
            let mut kept = 0;
            for r in 0..rows {
                let j = alive[r];
                let tr = Transition {
                    obs: &buf.states[r * d..(r + 1) * d],
                    action: &buf.actions[r * n..(r + 1) * n],
                    next_obs: &buf.next[r * d..(r + 1) * d],
                };
                let mut worst = margin_of(path, &tr, &mut buf.signals[..path_signals]);
                if t + 1 == h {
                    worst = worst.max(margin_of(terminal, &tr, &mut buf.signals[..terminal_signals]));
                }
                // A model that diverges is no evidence of safety.
                let worst = if worst.is_finite() { worst } else { f64::INFINITY };
                buf.worst[j] = buf.worst[j].max(worst);
                // Past the cutoff, a plan's later steps cannot make it safe again: drop its row.
                if cutoff.is_none_or(|c| buf.worst[j] <= c) {
                    alive[kept] = j;
                    buf.next.copy_within(r * d..(r + 1) * d, kept * d);
                    kept += 1;
                }
            }
            alive.truncate(kept);
            buf.next.truncate(kept * d);
            std::mem::swap(&mut buf.states, &mut buf.next);
        }
    }
    Ok(())
}

/// The margin of `c` on `t`, its leaf signals written into `signals` (`c`'s count of them).
fn margin_of(c: &BoundConstraint, t: &Transition, signals: &mut [f64]) -> f64 {
    c.signals_into(t, signals);
    c.margin_from_signals(signals)
}

impl<D: Dynamics> SafetyFilter for LookaheadFilter<D> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        check_input(&self.space, obs, action)?;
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
