//! [`Constraint`]: a continuous signal with a bound, or a combination of constraints.

use serde::{Deserialize, Serialize};

use super::bound::{BoundConstraint, EvalCtx};
use super::func::TaskFn;
use crate::env::EnvSpec;
use crate::error::{Error, Result};
use crate::transition::Transition;

/// A constraint: a continuous signal with a bound, or a combination of constraints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Constraint {
    /// Safe when `signal <= bound`.
    Bound {
        /// The continuous signal.
        signal: TaskFn,
        /// Its bound.
        bound: f64,
    },
    /// Safe when every member is safe (and).
    All {
        /// The members.
        of: Vec<Constraint>,
    },
    /// Safe when at least one member is safe (or).
    Any {
        /// The members.
        of: Vec<Constraint>,
    },
}

impl Constraint {
    /// Whether any of its signals can change with the position along `axis`
    /// ([`TaskFn::reads_position`]).
    pub fn reads_position(&self, axis: usize) -> bool {
        self.bounds().iter().any(|(signal, _)| signal.reads_position(axis))
    }

    /// Every `Bound` leaf, depth first: the order of [`crate::Step::constraints`].
    pub fn bounds(&self) -> Vec<(&TaskFn, f64)> {
        let mut out = Vec::new();
        self.collect_bounds(&mut out);
        out
    }

    fn collect_bounds<'a>(&'a self, out: &mut Vec<(&'a TaskFn, f64)>) {
        match self {
            Constraint::Bound { signal, bound } => out.push((signal, *bound)),
            Constraint::All { of } | Constraint::Any { of } => of.iter().for_each(|c| c.collect_bounds(out)),
        }
    }

    /// Whether every leaf signal reads only the state after the step (see
    /// [`TaskFn::reads_only_next_state`]).
    pub fn reads_only_next_state(&self) -> bool {
        match self {
            Constraint::Bound { signal, .. } => signal.reads_only_next_state(),
            Constraint::All { of } | Constraint::Any { of } => {
                of.iter().all(Constraint::reads_only_next_state)
            }
        }
    }

    pub(crate) fn margin_from(&self, signals: &[f64], i: &mut usize) -> f64 {
        match self {
            Constraint::Bound { bound, .. } => {
                *i += 1;
                signals[*i - 1] - bound
            }
            Constraint::All { of } => {
                of.iter().map(|c| c.margin_from(signals, i)).fold(f64::NEG_INFINITY, f64::max)
            }
            Constraint::Any { of } => {
                of.iter().map(|c| c.margin_from(signals, i)).fold(f64::INFINITY, f64::min)
            }
        }
    }

    pub(crate) fn for_each_bound(&self, f: &mut impl FnMut(&TaskFn, f64)) {
        match self {
            Constraint::Bound { signal, bound } => f(signal, *bound),
            Constraint::All { of } | Constraint::Any { of } => of.iter().for_each(|c| c.for_each_bound(f)),
        }
    }

    /// Resolves and checks the constraint against `spec`.
    pub fn bind(&self, spec: &EnvSpec) -> Result<BoundConstraint> {
        Ok(BoundConstraint {
            expr: self.resolve(spec)?,
            layout: spec.layout.clone(),
            action_space: spec.action_space.clone(),
        })
    }

    pub(crate) fn resolve(&self, spec: &EnvSpec) -> Result<Constraint> {
        Ok(match self {
            Constraint::Bound { signal, bound } => {
                if !bound.is_finite() {
                    return Err(Error::InvalidTask(format!(
                        "a constraint bound must be finite, got {bound}"
                    )));
                }
                if *bound < 0.0 && signal.is_non_negative() {
                    return Err(Error::InvalidTask(format!(
                        "the bound {bound} on {signal:?} can never hold: that signal is never negative"
                    )));
                }
                Constraint::Bound { signal: signal.resolve(spec)?, bound: *bound }
            }
            Constraint::All { of } | Constraint::Any { of } => {
                if of.is_empty() {
                    return Err(Error::InvalidTask("all/any needs at least one constraint".into()));
                }
                let of = of.iter().map(|c| c.resolve(spec)).collect::<Result<Vec<_>>>()?;
                if matches!(self, Constraint::All { .. }) {
                    Constraint::All { of }
                } else {
                    Constraint::Any { of }
                }
            }
        })
    }

    /// How far the constraint is violated: `signal - bound` for a leaf, the max over `All`, the
    /// min over `Any`. Positive means violated.
    pub(crate) fn margin(&self, ctx: &EvalCtx, t: &Transition) -> f64 {
        match self {
            Constraint::Bound { signal, bound } => signal.eval(ctx, t) - bound,
            Constraint::All { of } => of.iter().map(|c| c.margin(ctx, t)).fold(f64::NEG_INFINITY, f64::max),
            Constraint::Any { of } => of.iter().map(|c| c.margin(ctx, t)).fold(f64::INFINITY, f64::min),
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::TaskFn;

    #[test]
    fn which_constraints_read_a_position_axis() {
        let run = crate::make("CarRun").unwrap().spec().cost.clone();
        assert!(!run.reads_position(0) && run.reads_position(1), "the Run lane reads y, not x");
        let circle = crate::make("CarCircle").unwrap().spec().cost.clone();
        assert!(circle.reads_position(0));
        let boxed =
            TaskFn::BoxDistance { low: vec![4.0, -0.5], high: vec![5.0, 0.5] }.scaled(-1.0).at_most(0.0);
        assert!(boxed.reads_position(0), "an obstacle at some x reads x");
        let wall = TaskFn::HalfPlane { normal: vec![0.0, 1.0], offset: 2.0 }.at_most(0.0);
        assert!(!wall.reads_position(0) && wall.reads_position(1));
        assert!(!TaskFn::Speed.at_most(1.0).reads_position(0));
    }
}
