//! Test-time task functions: rewards and constraints as values, not code.
//!
//! A [`TaskFn`] is a small expression tree evaluated on a transition (s, a, s') in physical
//! units (through the environment's [`ObsLayout`]). A [`Constraint`] is a continuous signal with
//! a bound, safe when `signal <= bound`, and its 0/1 cost is `[signal > bound]`; `All` and `Any`
//! combine constraints. The same definition serves FB-safe (which consumes costs) and the
//! safety layer (which consumes the continuous signals, [`BoundConstraint::signals`]).
//!
//! Both can be written in TOML ([`TaskFile`]):
//!
//! ```
//! use envs::task::TaskFile;
//! let file: TaskFile = toml::from_str(r#"
//!     [reward]
//!     kind = "env_reward"
//!
//!     [cost]
//!     kind = "all"
//!     of = [
//!       { kind = "bound", bound = 1.5, signal = { kind = "abs", of = { kind = "position", axis = 1 } } },
//!       { kind = "bound", bound = 2.0, signal = { kind = "speed" } },
//!     ]
//! "#).unwrap();
//! let env = envs::make("BallRun").unwrap();
//! let cost = file.cost.unwrap().bind(env.spec()).unwrap();
//! let s = [0.0; 7];
//! let s2 = [0.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0]; // y = 2 m: outside |y| <= 1.5
//! let t = envs::Transition { obs: &s, action: &[0.0, 0.0], next_obs: &s2 };
//! assert_eq!(cost.cost(&t), 1.0);
//! assert_eq!(cost.signals(&t), vec![2.0, 0.0]);
//! ```

use serde::{Deserialize, Serialize};

use crate::env::{EnvSpec, ObsLayout};
use crate::error::{Error, Result};
use crate::space::BoxSpace;

/// A transition (s, a, s') as raw observation and action slices.
#[derive(Clone, Copy, Debug)]
pub struct Transition<'a> {
    /// Observation before the step.
    pub obs: &'a [f64],
    /// Action taken (clipped into the action space when evaluated).
    pub action: &'a [f64],
    /// Observation after the step.
    pub next_obs: &'a [f64],
}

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

impl TaskFn {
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

    fn resolve(&self, spec: &EnvSpec) -> Result<TaskFn> {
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
                if !(radius.is_finite() && *radius >= 0.0) {
                    return Err(Error::InvalidTask(format!("zone radius {radius} must be finite and >= 0")));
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
                TaskFn::Scale { factor: *factor, of: Box::new(of.resolve(spec)?) }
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

    fn eval(&self, ctx: &EvalCtx, t: &Transition) -> f64 {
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

impl Constraint {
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

    fn margin_from(&self, signals: &[f64], i: &mut usize) -> f64 {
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

    fn for_each_bound(&self, f: &mut impl FnMut(&TaskFn, f64)) {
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

    fn resolve(&self, spec: &EnvSpec) -> Result<Constraint> {
        Ok(match self {
            Constraint::Bound { signal, bound } => {
                if bound.is_nan() {
                    return Err(Error::InvalidTask("a constraint bound is NaN".into()));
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
    fn margin(&self, ctx: &EvalCtx, t: &Transition) -> f64 {
        match self {
            Constraint::Bound { signal, bound } => signal.eval(ctx, t) - bound,
            Constraint::All { of } => of.iter().map(|c| c.margin(ctx, t)).fold(f64::NEG_INFINITY, f64::max),
            Constraint::Any { of } => of.iter().map(|c| c.margin(ctx, t)).fold(f64::INFINITY, f64::min),
        }
    }
}

struct EvalCtx<'a> {
    layout: &'a ObsLayout,
    action_space: &'a BoxSpace,
}

/// A [`TaskFn`] checked against one environment's layout, ready to evaluate.
#[derive(Clone, Debug)]
pub struct BoundTask {
    expr: TaskFn,
    layout: ObsLayout,
    action_space: BoxSpace,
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
    expr: Constraint,
    layout: ObsLayout,
    action_space: BoxSpace,
}

impl BoundConstraint {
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

/// A test-time task as written in a TOML file: an optional reward and an optional constraint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// The reward to maximise.
    pub reward: Option<TaskFn>,
    /// The constraint to satisfy.
    pub cost: Option<Constraint>,
}

impl TaskFile {
    /// Reads and parses a TOML task file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::TaskFile { path: path.display().to_string(), message: e.to_string() })?;
        toml::from_str(&text)
            .map_err(|e| Error::TaskFile { path: path.display().to_string(), message: e.to_string() })
    }
}
