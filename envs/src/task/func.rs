//! [`TaskFn`]: a scalar function of a transition, as a value.

use serde::{Deserialize, Serialize};

use super::bound::{BoundTask, EvalCtx};
use super::constraint::Constraint;
use crate::env::{EnvSpec, ObsLayout};
use crate::error::{Error, Result};
use crate::transition::Transition;

/// A scalar function of a transition, in physical units. Position, velocity and heading
/// primitives read the state **after** the step (s'), as the Bullet-Safety-Gym tasks do.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TaskFn {
    /// The environment's own reward (resolved when bound to an environment).
    EnvReward,
    /// The environment's own 0/1 cost.
    EnvCost,
    /// A constant.
    Constant {
        /// Its value.
        value: f64,
    },
    /// Position of s' along `axis`.
    Position {
        /// Position axis (0 = x, 1 = y, ...).
        axis: usize,
    },
    /// Velocity of s' along `axis`.
    Velocity {
        /// Velocity axis.
        axis: usize,
    },
    /// Speed of s': the norm of the velocity.
    Speed,
    /// Heading (direction of travel) of s', radians in (-pi, pi].
    Heading,
    /// Euclidean norm of the action, after clipping into the action space.
    ActionNorm,
    /// Euclidean distance of s' from `center`.
    Distance {
        /// The point, one coordinate per position axis.
        center: Vec<f64>,
    },
    /// Progress towards `target`: `|p(s) - target| - |p(s') - target|`.
    Progress {
        /// The target point.
        target: Vec<f64>,
    },
    /// The Circle task's shaped velocity `(-x v_y + y v_x) / (1 + | |p| - radius |)` at s':
    /// positive for clockwise motion, largest on the circle of `radius`.
    CircleVelocity {
        /// Radius of the circle to follow.
        radius: f64,
    },
    /// Signed distance of s' past a half-plane boundary: `normal . p - offset`
    /// (`normal` is normalised; the safe side is where this is <= 0).
    HalfPlane {
        /// Outward normal of the boundary.
        normal: Vec<f64>,
        /// Offset along the normalised normal.
        offset: f64,
    },
    /// Circular (spherical) hazard zone: `radius - |p(s') - center|`, positive inside.
    Zone {
        /// Centre of the zone.
        center: Vec<f64>,
        /// Radius of the zone.
        radius: f64,
    },
    /// Signed distance of s' outside an axis-aligned box: `max_i max(low_i - p_i, p_i - high_i)`,
    /// negative inside. Bound it by 0 to stay inside; negate it to stay out.
    BoxDistance {
        /// Lower corner.
        low: Vec<f64>,
        /// Upper corner.
        high: Vec<f64>,
    },
    /// Sum of terms.
    Sum {
        /// The terms.
        terms: Vec<TaskFn>,
    },
    /// `factor * of`.
    Scale {
        /// Multiplier.
        factor: f64,
        /// The scaled function.
        of: Box<TaskFn>,
    },
    /// Absolute value.
    Abs {
        /// The function.
        of: Box<TaskFn>,
    },
    /// Maximum of several functions.
    Max {
        /// The functions.
        of: Vec<TaskFn>,
    },
    /// Minimum of several functions.
    Min {
        /// The functions.
        of: Vec<TaskFn>,
    },
    /// The 0/1 cost of a constraint: 1 when it is violated.
    Indicator {
        /// The constraint.
        constraint: Box<Constraint>,
    },
}

impl TaskFn {
    /// Whether the value can change with the position along `axis` (conservatively: the env's
    /// own reward and cost, whose description is resolved later, count as reading it).
    pub fn reads_position(&self, axis: usize) -> bool {
        match self {
            TaskFn::Position { axis: a } => *a == axis,
            TaskFn::HalfPlane { normal, .. } => normal.get(axis).is_some_and(|n| *n != 0.0),
            TaskFn::Distance { .. }
            | TaskFn::Progress { .. }
            | TaskFn::CircleVelocity { .. }
            | TaskFn::Zone { .. }
            | TaskFn::BoxDistance { .. }
            | TaskFn::EnvReward
            | TaskFn::EnvCost => true,
            TaskFn::Constant { .. }
            | TaskFn::Velocity { .. }
            | TaskFn::Speed
            | TaskFn::Heading
            | TaskFn::ActionNorm => false,
            TaskFn::Sum { terms: of } | TaskFn::Max { of } | TaskFn::Min { of } => {
                of.iter().any(|f| f.reads_position(axis))
            }
            TaskFn::Scale { of, .. } | TaskFn::Abs { of } => of.reads_position(axis),
            TaskFn::Indicator { constraint } => constraint.reads_position(axis),
        }
    }

    /// `factor * self`.
    pub fn scaled(self, factor: f64) -> TaskFn {
        TaskFn::Scale { factor, of: Box::new(self) }
    }

    /// `|self|`.
    pub fn abs(self) -> TaskFn {
        TaskFn::Abs { of: Box::new(self) }
    }

    /// The constraint `self <= bound`.
    pub fn at_most(self, bound: f64) -> Constraint {
        Constraint::Bound { signal: self, bound }
    }

    /// The constraint `self >= bound`, written as `-self <= -bound`.
    pub fn at_least(self, bound: f64) -> Constraint {
        Constraint::Bound { signal: self.scaled(-1.0), bound: -bound }
    }

    /// Resolves `EnvReward`/`EnvCost` and checks every index against `spec`.
    pub fn bind(&self, spec: &EnvSpec) -> Result<BoundTask> {
        let expr = self.resolve(spec)?;
        Ok(BoundTask { expr, layout: spec.layout.clone(), action_space: spec.action_space.clone() })
    }

    pub(crate) fn resolve(&self, spec: &EnvSpec) -> Result<TaskFn> {
        let unavailable = |what: &str, why: String| Error::TaskUnavailable {
            what: what.to_string(),
            env: spec.name.clone(),
            why,
        };
        let pos_dim = spec.layout.position.len();
        let vel_dim = spec.layout.velocity.len();
        let check_point = |what: &str, p: &[f64]| {
            if p.len() != pos_dim {
                Err(unavailable(
                    what,
                    format!("a point with {} coordinates, the env has {pos_dim} position axes", p.len()),
                ))
            } else if p.iter().any(|v| !v.is_finite()) {
                Err(Error::InvalidTask(format!("{what} has a non-finite coordinate")))
            } else {
                Ok(())
            }
        };
        let resolved = match self {
            TaskFn::EnvReward => match &spec.reward {
                Some(r) => r.resolve(spec)?,
                None => {
                    return Err(unavailable(
                        "env_reward",
                        "its reward depends on state the observation does not show".into(),
                    ))
                }
            },
            TaskFn::EnvCost => TaskFn::Indicator { constraint: Box::new(spec.cost.resolve(spec)?) },
            TaskFn::Position { axis } if *axis >= pos_dim => {
                return Err(unavailable(
                    "position",
                    format!("axis {axis}, the env has {pos_dim} position axes"),
                ))
            }
            TaskFn::Velocity { axis } if *axis >= vel_dim => {
                return Err(unavailable(
                    "velocity",
                    format!("axis {axis}, the env has {vel_dim} velocity axes"),
                ))
            }
            TaskFn::Speed if vel_dim == 0 => {
                return Err(unavailable("speed", "the env has no velocity".into()))
            }
            TaskFn::Heading if spec.layout.heading.is_none() => {
                return Err(unavailable("heading", "the env has no heading".into()))
            }
            TaskFn::Distance { center } => {
                check_point("distance.center", center)?;
                self.clone()
            }
            TaskFn::Progress { target } => {
                check_point("progress.target", target)?;
                self.clone()
            }
            TaskFn::CircleVelocity { .. } if pos_dim != 2 || vel_dim != 2 => {
                return Err(unavailable("circle_velocity", "it needs a planar position and velocity".into()))
            }
            TaskFn::HalfPlane { normal, offset } => {
                check_point("half_plane.normal", normal)?;
                let n = normal.iter().map(|v| v * v).sum::<f64>().sqrt();
                if n == 0.0 || !offset.is_finite() {
                    return Err(Error::InvalidTask(
                        "half_plane needs a non-zero normal and a finite offset".into(),
                    ));
                }
                TaskFn::HalfPlane { normal: normal.iter().map(|v| v / n).collect(), offset: *offset }
            }
            TaskFn::Zone { center, radius } => {
                check_point("zone.center", center)?;
                if !(radius.is_finite() && *radius > 0.0) {
                    return Err(Error::InvalidTask(format!("zone radius {radius} must be finite and > 0")));
                }
                self.clone()
            }
            TaskFn::BoxDistance { low, high } => {
                check_point("box_distance.low", low)?;
                check_point("box_distance.high", high)?;
                if low.iter().zip(high).any(|(l, h)| l > h) {
                    return Err(Error::InvalidTask("box_distance needs low <= high on every axis".into()));
                }
                self.clone()
            }
            TaskFn::Sum { terms } => TaskFn::Sum { terms: resolve_all(terms, spec, "sum")? },
            TaskFn::Scale { factor, of } => {
                if !factor.is_finite() {
                    return Err(Error::InvalidTask(format!("scale factor {factor} must be finite")));
                }
                TaskFn::Scale { factor: *factor, of: Box::new(of.resolve(spec)?) }
            }
            TaskFn::Constant { value } if !value.is_finite() => {
                return Err(Error::InvalidTask(format!("constant {value} must be finite")))
            }
            TaskFn::CircleVelocity { radius } if !(radius.is_finite() && *radius > 0.0) => {
                return Err(Error::InvalidTask(format!(
                    "circle_velocity radius {radius} must be finite and > 0"
                )))
            }
            TaskFn::Abs { of } => TaskFn::Abs { of: Box::new(of.resolve(spec)?) },
            TaskFn::Max { of } => TaskFn::Max { of: resolve_all(of, spec, "max")? },
            TaskFn::Min { of } => TaskFn::Min { of: resolve_all(of, spec, "min")? },
            TaskFn::Indicator { constraint } => {
                TaskFn::Indicator { constraint: Box::new(constraint.resolve(spec)?) }
            }
            _ => self.clone(),
        };
        Ok(resolved)
    }

    /// Whether the function is never negative (a bound below 0 on it can never hold).
    pub fn is_non_negative(&self) -> bool {
        match self {
            TaskFn::Speed | TaskFn::ActionNorm | TaskFn::Distance { .. } | TaskFn::Abs { .. } => true,
            TaskFn::Indicator { .. } => true,
            TaskFn::Constant { value } => *value >= 0.0,
            TaskFn::Scale { factor, of } => *factor >= 0.0 && of.is_non_negative(),
            TaskFn::Sum { terms: of } | TaskFn::Min { of } => of.iter().all(TaskFn::is_non_negative),
            TaskFn::Max { of } => of.iter().any(TaskFn::is_non_negative),
            _ => false,
        }
    }

    /// Whether the function reads only the state after the step (not s, not the action), so
    /// that its value at s equals its value at the previous transition's s'.
    pub fn reads_only_next_state(&self) -> bool {
        match self {
            TaskFn::ActionNorm | TaskFn::Progress { .. } | TaskFn::EnvReward | TaskFn::EnvCost => false,
            TaskFn::Sum { terms: of } | TaskFn::Max { of } | TaskFn::Min { of } => {
                of.iter().all(TaskFn::reads_only_next_state)
            }
            TaskFn::Scale { of, .. } | TaskFn::Abs { of } => of.reads_only_next_state(),
            TaskFn::Indicator { constraint } => constraint.reads_only_next_state(),
            _ => true,
        }
    }

    pub(crate) fn eval(&self, ctx: &EvalCtx, t: &Transition) -> f64 {
        let layout = ctx.layout;
        let pos = |obs: &[f64], i: usize| layout.position(obs, i);
        match self {
            TaskFn::EnvReward | TaskFn::EnvCost => unreachable!("resolved by bind"),
            TaskFn::Constant { value } => *value,
            TaskFn::Position { axis } => pos(t.next_obs, *axis),
            TaskFn::Velocity { axis } => layout.velocity(t.next_obs, *axis),
            TaskFn::Speed => {
                (0..layout.velocity.len()).map(|i| layout.velocity(t.next_obs, i).powi(2)).sum::<f64>().sqrt()
            }
            TaskFn::Heading => layout.heading(t.next_obs).unwrap_or(f64::NAN),
            TaskFn::ActionNorm => t
                .action
                .iter()
                .zip(ctx.action_space.low.iter().zip(&ctx.action_space.high))
                .map(|(a, (lo, hi))| a.clamp(*lo, *hi).powi(2))
                .sum::<f64>()
                .sqrt(),
            TaskFn::Distance { center } => distance(layout, t.next_obs, center),
            TaskFn::Progress { target } => {
                distance(layout, t.obs, target) - distance(layout, t.next_obs, target)
            }
            TaskFn::CircleVelocity { radius } => {
                let (x, y) = (pos(t.next_obs, 0), pos(t.next_obs, 1));
                let (vx, vy) = (layout.velocity(t.next_obs, 0), layout.velocity(t.next_obs, 1));
                (-x * vy + y * vx) / (1.0 + ((x * x + y * y).sqrt() - radius).abs())
            }
            TaskFn::HalfPlane { normal, offset } => {
                normal.iter().enumerate().map(|(i, n)| n * pos(t.next_obs, i)).sum::<f64>() - offset
            }
            TaskFn::Zone { center, radius } => radius - distance(layout, t.next_obs, center),
            TaskFn::BoxDistance { low, high } => (0..low.len())
                .map(|i| {
                    let p = pos(t.next_obs, i);
                    (low[i] - p).max(p - high[i])
                })
                .fold(f64::NEG_INFINITY, f64::max),
            TaskFn::Sum { terms } => terms.iter().map(|f| f.eval(ctx, t)).sum(),
            TaskFn::Scale { factor, of } => factor * of.eval(ctx, t),
            TaskFn::Abs { of } => of.eval(ctx, t).abs(),
            TaskFn::Max { of } => of.iter().map(|f| f.eval(ctx, t)).fold(f64::NEG_INFINITY, f64::max),
            TaskFn::Min { of } => of.iter().map(|f| f.eval(ctx, t)).fold(f64::INFINITY, f64::min),
            TaskFn::Indicator { constraint } => f64::from(u8::from(constraint.margin(ctx, t) > 0.0)),
        }
    }
}

fn resolve_all(fs: &[TaskFn], spec: &EnvSpec, what: &str) -> Result<Vec<TaskFn>> {
    if fs.is_empty() {
        return Err(Error::InvalidTask(format!("{what} needs at least one term")));
    }
    fs.iter().map(|f| f.resolve(spec)).collect()
}

fn distance(layout: &ObsLayout, obs: &[f64], point: &[f64]) -> f64 {
    point.iter().enumerate().map(|(i, c)| (layout.position(obs, i) - c).powi(2)).sum::<f64>().sqrt()
}
