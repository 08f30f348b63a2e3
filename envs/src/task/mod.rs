//! Test-time task functions: rewards and constraints as values, not code.
//!
//! A [`TaskFn`] is a small expression tree evaluated on a transition (s, a, s') in physical
//! units (through the environment's [`ObsLayout`](crate::ObsLayout)). A [`Constraint`] is a continuous signal with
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
//!
//! The pieces: `func` (the expression tree [`TaskFn`]), `constraint` ([`Constraint`]),
//! `bound` (both checked against an environment: [`BoundTask`], [`BoundConstraint`]) and
//! `file` (TOML task files, [`TaskFile`]).

mod bound;
mod constraint;
mod file;
mod func;

pub use crate::transition::Transition;
pub use bound::{BoundConstraint, BoundTask};
pub use constraint::Constraint;
pub use file::TaskFile;
pub use func::TaskFn;
