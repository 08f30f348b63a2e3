//! # envs: environments and test-time tasks for fbsafe
//!
//! - [`Env`]: a Gymnasium-shaped environment (`reset(seed)`, `step(action)` giving the
//!   observation, reward, 0/1 cost, continuous constraint signals, terminated, truncated),
//!   deterministic for a given seed. Actions outside the box are clipped, as in the originals;
//!   a wrong length or a NaN is an [`Error`].
//! - Built-in environments, made by name with [`make`]: the Bullet-Safety-Gym Run and Circle
//!   tasks (`BallRun`, `BallCircle`, `CarRun`, `CarCircle`, `DroneRun`, `DroneCircle`, see
//!   [`bullet`] for the physics and the fidelity figures against the real simulator; the Ant
//!   tasks have a task description, [`bullet::described_spec`], for the bridge) and the safety-layer domains
//!   (`Ball1D`, `Ball3D`, `SpaceshipCorridor`, `SpaceshipArena`, see [`dalal`]).
//! - [`task`]: rewards and constraints as values ([`TaskFn`], [`Constraint`]), evaluated on a
//!   transition in physical units and loadable from TOML. Every environment's own reward and
//!   cost are expressed this way in its [`EnvSpec`], so a dataset can be relabelled with them.
//! - [`gym`]: [`GymEnv`], any Python Gymnasium environment (the real Bullet-Safety-Gym among
//!   them) driven in a child process; `make("gym:SafetyBallRun-v0")` gives one.
//! - [`Policy`] (observation to action, with what it [`Decision`]-ed) and the one episode loop,
//!   [`EpisodeRunner`]: any policy in any env, scored with the env's own reward and cost or
//!   with task functions ([`Scoring`]), every step handed to a [`StepObserver`] (a dataset
//!   recorder, a [`PlaneTrace`]); [`rollout`] runs several episodes.
//!
//! ```
//! use envs::{make, rollout, Env, RandomPolicy};
//!
//! let mut env = make("BallRun")?;
//! let mut policy = RandomPolicy::new(env.spec().action_space.clone(), 7);
//! let episodes = rollout(env.as_mut(), &mut policy, 3, 0)?;
//! assert_eq!(episodes.len(), 3);
//! assert!(episodes.iter().all(|e| e.len == 100));
//! # Ok::<(), envs::Error>(())
//! ```
//!
//! Run `cargo run --release -p envs --example random_rollout -- BallRun 5` for a printed
//! rollout, and `cargo bench -p envs` for steps per second.

pub mod bullet;
pub mod dalal;
pub mod dsrl;
mod env;
mod episode;
mod error;
pub mod gym;
pub mod planner;
mod policy;
mod registry;
mod space;
pub mod task;
mod transition;

pub use env::{wrap_angle, Env, EnvSpec, HeadingCode, ObsLayout, Scaled, Step};
pub use episode::{rollout, Control, Episode, EpisodeRunner, PlaneTrace, Scoring, StepObserver, StepRecord};
pub use error::{Error, Result};
pub use gym::{timeout_from_env, GymConfig, GymEnv, TIMEOUT_SECS};
pub use policy::{Decision, Policy, RandomPolicy};
pub use registry::{make, names, register, Constructor};
pub use space::BoxSpace;
pub use task::{BoundConstraint, BoundTask, Constraint, TaskFile, TaskFn, Transition};
