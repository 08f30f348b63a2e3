//! Task functions and constraints checked against one environment, ready to evaluate.

use super::constraint::Constraint;
use super::func::TaskFn;
use crate::env::ObsLayout;
use crate::space::BoxSpace;
use crate::transition::Transition;

/// What evaluating a function needs of the environment.
pub(crate) struct EvalCtx<'a> {
    pub(crate) layout: &'a ObsLayout,
    pub(crate) action_space: &'a BoxSpace,
}

/// A [`TaskFn`] checked against one environment's layout, ready to evaluate.
#[derive(Clone, Debug)]
pub struct BoundTask {
    pub(crate) expr: TaskFn,
    pub(crate) layout: ObsLayout,
    pub(crate) action_space: BoxSpace,
}

impl BoundTask {
    /// Evaluates the function on a transition. Observations must have the environment's
    /// dimension (as every row of a dataset for that environment does).
    pub fn eval(&self, t: &Transition) -> f64 {
        let ctx = EvalCtx { layout: &self.layout, action_space: &self.action_space };
        self.expr.eval(&ctx, t)
    }

    /// The resolved expression.
    pub fn expr(&self) -> &TaskFn {
        &self.expr
    }
}

/// A [`Constraint`] checked against one environment's layout.
#[derive(Clone, Debug)]
pub struct BoundConstraint {
    pub(crate) expr: Constraint,
    pub(crate) layout: ObsLayout,
    pub(crate) action_space: BoxSpace,
}

impl BoundConstraint {
    /// The shortest observation its signals can be evaluated on.
    pub fn min_obs_len(&self) -> usize {
        self.layout.min_obs_len()
    }

    fn ctx(&self) -> EvalCtx<'_> {
        EvalCtx { layout: &self.layout, action_space: &self.action_space }
    }

    /// Violation margin (positive when violated).
    pub fn margin(&self, t: &Transition) -> f64 {
        self.expr.margin(&self.ctx(), t)
    }

    /// The 0/1 cost: 1 when violated.
    pub fn cost(&self, t: &Transition) -> f64 {
        f64::from(u8::from(self.margin(t) > 0.0))
    }

    /// The continuous signals of every leaf, in [`Constraint::bounds`] order.
    pub fn signals(&self, t: &Transition) -> Vec<f64> {
        let ctx = self.ctx();
        self.expr.bounds().iter().map(|(s, _)| s.eval(&ctx, t)).collect()
    }

    /// Writes the continuous signals of every leaf into `out` (of length
    /// [`BoundConstraint::num_signals`]) without allocating.
    pub fn signals_into(&self, t: &Transition, out: &mut [f64]) {
        let ctx = self.ctx();
        let mut i = 0;
        self.expr.for_each_bound(&mut |signal, _| {
            out[i] = signal.eval(&ctx, t);
            i += 1;
        });
    }

    /// Violation margin computed from leaf signals already evaluated by
    /// [`BoundConstraint::signals_into`] (saves evaluating every leaf twice).
    pub fn margin_from_signals(&self, signals: &[f64]) -> f64 {
        let mut i = 0;
        self.expr.margin_from(signals, &mut i)
    }

    /// Number of leaves (continuous signals).
    pub fn num_signals(&self) -> usize {
        let mut n = 0;
        self.expr.for_each_bound(&mut |_, _| n += 1);
        n
    }

    /// The bound of every leaf.
    pub fn leaf_bounds(&self) -> Vec<f64> {
        self.expr.bounds().iter().map(|(_, b)| *b).collect()
    }

    /// The resolved constraint.
    pub fn expr(&self) -> &Constraint {
        &self.expr
    }
}
