//! # onpolicy: online safe RL for fbsafe
//!
//! FSRL's two Lagrangian on-policy agents on `nn`, faithful to `fast-safe-rl` 0.1.0: the
//! behaviour agent DSRL's datasets came from, and the project's online reference (what a
//! method that may interact with the env and see rewards and costs gets).
//!
//! - [`GaussianPolicy`]: tianshou's bounded `ActorProb` (ReLU MLP, tanh mean, state-independent
//!   log-std at -0.5), with log-probabilities, KL, and exact Fisher-vector products
//!   ([`GaussianPolicy::fisher_vector`]: forward-mode `J v` by [`nn::Mlp::jvp_params`], then a
//!   backward pass).
//! - [`ValueNet`]: reward and cost critics; [`gae`]: FSRL's GAE; [`PidLagrangian`]: the PID
//!   multiplier with Stooke et al.'s rescaling; [`CostSchedule`]: DSRL's ramped cost limit.
//! - [`trpo`]: TRPO-Lagrangian's natural-gradient step (conjugate gradients, KL line search);
//!   [`ppo`]: PPO-Lagrangian's clipped update. [`Algorithm`] is the catalogue of both.
//! - [`Collector`]: whole episodes from env copies in lock step, seeded per episode;
//!   [`train`]: FSRL's epoch loop with hooks that receive every finished episode (DSRL's
//!   trajectory buffer) and every epoch's record (the training curve).
//!
//! ```
//! use onpolicy::{train, Algorithm, CostSchedule, Hooks, TrainConfig};
//!
//! let cfg = TrainConfig {
//!     epochs: 2,
//!     steps_per_epoch: 400,
//!     hidden: vec![16, 16],
//!     schedule: CostSchedule::Fixed(10.0),
//!     ..TrainConfig::dsrl("Ball1D")
//! };
//! let mut kept = 0;
//! let mut count = |_: datasets::Dataset| kept += 1;
//! let out = train(&|| envs::make("Ball1D"), &cfg, Hooks { episodes: Some(&mut count), epoch: &mut |_| true })?;
//! assert_eq!(out.curve.len(), 2);
//! assert!(kept > 0);
//! # Ok::<(), onpolicy::Error>(())
//! ```

pub mod agent;
pub mod config;
pub mod critic;
mod error;
pub mod gae;
pub mod lagrange;
pub mod policy;
pub mod ppo;
pub mod rollout;
pub mod schedule;
pub mod trainer;
pub mod trpo;

pub use agent::{Agent, Prepared};
pub use config::{Algorithm, TrainConfig};
pub use critic::ValueNet;
pub use error::{Error, Result};
pub use lagrange::PidLagrangian;
pub use policy::GaussianPolicy;
pub use rollout::{Collector, EpisodeSummary, Rollout};
pub use schedule::CostSchedule;
pub use trainer::{evaluate, train, EpochRecord, Hooks, Trained};
