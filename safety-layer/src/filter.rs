//! The deterministic safety layer (Dalal et al. 2018) with an exact multi-constraint projection.

use envs::{BoundConstraint, BoxSpace, Transition};

use crate::error::{Error, Result};
use crate::model::CostModel;
use crate::projection::{project, Polytope};

/// What one filter call did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FilterOutcome {
    /// The action to execute.
    pub action: Vec<f64>,
    /// Whether it differs from the proposed action.
    pub intervened: bool,
    /// Whether some action satisfied every modelled constraint (false: least-violating action).
    pub feasible: bool,
    /// Predicted `c_i(s')` for the proposed action.
    pub predicted_before: Vec<f64>,
    /// Predicted `c_i(s')` for the returned action.
    pub predicted_after: Vec<f64>,
    /// The modelled upper bound on `c_i(s')` the filter enforces, for the proposed action (the
    /// prediction itself for the deterministic layer; the p-quantile for the probabilistic one).
    pub bound_before: Vec<f64>,
    /// The same bound for the returned action.
    pub bound_after: Vec<f64>,
}

/// Counters over the calls of a filter.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FilterStats {
    /// Calls.
    pub calls: u64,
    /// Calls that changed the action.
    pub interventions: u64,
    /// Calls where the linearised constraint set was empty.
    pub infeasible: u64,
}

/// Anything that corrects a proposed action at a state.
pub trait SafetyFilter {
    /// The safe action for `obs` given the proposed `action`.
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome>;
    /// Counters so far.
    fn stats(&self) -> FilterStats;
    /// Forgets what the filter carried from step to step (a new episode starts).
    fn reset(&mut self) {}
}

impl<F: SafetyFilter + ?Sized> SafetyFilter for Box<F> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        (**self).filter(obs, action)
    }
    fn stats(&self) -> FilterStats {
        (**self).stats()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
}

impl<F: SafetyFilter + ?Sized> SafetyFilter for &mut F {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        (**self).filter(obs, action)
    }
    fn stats(&self) -> FilterStats {
        (**self).stats()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
}

/// Rejects an action of the wrong width and non-finite values.
pub(crate) fn check_input(
    space: &BoxSpace,
    constraint: &BoundConstraint,
    obs: &[f64],
    action: &[f64],
) -> Result<()> {
    if obs.len() < constraint.min_obs_len() {
        return Err(Error::Config(format!(
            "the observation has {} values; the constraint reads at least {}",
            obs.len(),
            constraint.min_obs_len()
        )));
    }
    if action.len() != space.dim() {
        return Err(Error::Shape { what: "action", expected: space.dim(), found: action.len() });
    }
    if let Some(v) = obs.iter().chain(action).find(|v| !v.is_finite()) {
        return Err(Error::Config(format!(
            "the observation or action holds {v}: a filter needs finite values"
        )));
    }
    Ok(())
}

/// Checks that a model fits a constraint and an action space, and the margin; returns the
/// leaf bounds.
pub(crate) fn check_setup<M: CostModel>(
    model: &M,
    constraint: &BoundConstraint,
    space: &BoxSpace,
    margin: f64,
) -> Result<Vec<f64>> {
    let bounds = constraint.leaf_bounds();
    if bounds.len() != model.num_constraints() {
        return Err(Error::Shape {
            what: "cost model constraints",
            expected: bounds.len(),
            found: model.num_constraints(),
        });
    }
    if space.dim() != model.act_dim() {
        return Err(Error::Shape {
            what: "cost model action width",
            expected: space.dim(),
            found: model.act_dim(),
        });
    }
    if !(margin.is_finite() && margin >= 0.0) {
        return Err(Error::Config(format!("margin {margin} must be finite and >= 0")));
    }
    Ok(bounds)
}

/// Updates the counters with one call's result.
pub(crate) fn count(stats: &mut FilterStats, intervened: bool, feasible: bool) {
    stats.calls += 1;
    stats.interventions += u64::from(intervened);
    stats.infeasible += u64::from(!feasible);
}

/// `argmin_x |x - a|^2` s.t. `c_i(s) + h_i(s) + g_i(s)^T x <= C_i - margin` for every
/// constraint, and x in the action box: the exact projection of [`crate::projection`].
#[derive(Clone, Debug)]
pub struct DeterministicLayer<M> {
    model: M,
    constraint: BoundConstraint,
    bounds: Vec<f64>,
    margin: f64,
    space: BoxSpace,
    stats: FilterStats,
    signals: Vec<f64>,
}

impl<M: CostModel> DeterministicLayer<M> {
    /// A layer for `constraint` (bound to the env) with a model of its leaves, keeping a
    /// `margin` (in the signals' units) from every bound.
    pub fn new(model: M, constraint: BoundConstraint, space: BoxSpace, margin: f64) -> Result<Self> {
        let bounds = check_setup(&model, &constraint, &space, margin)?;
        let k = bounds.len();
        Ok(DeterministicLayer {
            model,
            constraint,
            bounds,
            margin,
            space,
            stats: FilterStats::default(),
            signals: vec![0.0; k],
        })
    }

    /// The cost model.
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }
}

impl<M: CostModel> SafetyFilter for DeterministicLayer<M> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        check_input(&self.space, &self.constraint, obs, action)?;
        self.constraint.signals_into(&Transition { obs, action, next_obs: obs }, &mut self.signals);
        let lin = self.model.linearise(obs, &self.signals)?;
        let b: Vec<f64> =
            (0..self.bounds.len()).map(|i| self.bounds[i] - self.margin - lin.c[i] - lin.h[i]).collect();
        let p = Polytope { g: &lin.g, b: &b, lo: &self.space.low, hi: &self.space.high };
        let proj = project(action, &p);
        let intervened = proj.x.iter().zip(action).any(|(a, b)| (a - b).abs() > 1e-12);
        count(&mut self.stats, intervened, proj.feasible);
        let (before, after) = (lin.predict(action), lin.predict(&proj.x));
        Ok(FilterOutcome {
            bound_before: before.clone(),
            bound_after: after.clone(),
            predicted_before: before,
            predicted_after: after,
            action: proj.x,
            intervened,
            feasible: proj.feasible,
        })
    }

    fn stats(&self) -> FilterStats {
        self.stats
    }
}

/// Two filters in turn: `first` corrects the proposal, `second` corrects `first`'s action (the
/// one-step layer shaping the proposal, the look-ahead filter keeping a safe plan behind it).
/// The outcome's predictions are `second`'s; it intervened when either did, and it is feasible
/// when both were.
#[derive(Debug)]
pub struct ChainedFilter<A, B> {
    first: A,
    second: B,
    stats: FilterStats,
}

impl<A: SafetyFilter, B: SafetyFilter> ChainedFilter<A, B> {
    /// `first`, then `second`.
    pub fn new(first: A, second: B) -> Self {
        ChainedFilter { first, second, stats: FilterStats::default() }
    }
}

impl<A: SafetyFilter, B: SafetyFilter> SafetyFilter for ChainedFilter<A, B> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        let shaped = self.first.filter(obs, action)?;
        let mut out = self.second.filter(obs, &shaped.action)?;
        out.intervened = out.action.iter().zip(action).any(|(a, b)| (a - b).abs() > 1e-12);
        out.feasible &= shaped.feasible;
        count(&mut self.stats, out.intervened, out.feasible);
        Ok(out)
    }

    fn stats(&self) -> FilterStats {
        self.stats
    }

    fn reset(&mut self) {
        self.first.reset();
        self.second.reset();
    }
}
