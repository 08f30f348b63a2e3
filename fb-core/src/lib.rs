//! # fb-core: Forward-Backward representations
//!
//! Reward-free pre-training of Forward-Backward (FB) representations (Touati & Ollivier 2021;
//! Touati et al. 2023) and of the value-conservative variant VC-FB (Jeen et al. 2024), and
//! zero-shot policies for any reward named at test time. Every term below follows the
//! public reference code (controllable_agent, metamotivo, zero-shot-rl).
//!
//! - [`FbModel`]: F(s, a, z) with two heads over LayerNorm+tanh embeddings of (s, a) and (s, z);
//!   B(s) normalised to radius sqrt(d); a tanh actor over embeddings of s and (s, z); orthogonal
//!   initialisation; optional observation normalisation from the dataset, stored with the model.
//! - [`Representation`]: infer a task from labelled states ([`TaskVector`]: the raw vector and
//!   its projection), act with pi_z, and evaluate `F(s, a, z)^T w` for any task w, in batches;
//!   [`reward_span`] says how well a reward lies in the span of `B` ([`SpanFit`]).
//! - [`FbTrainer`]: one update is the measure loss
//!   `sum_k 0.5 mean_{i != j} (M_k - gamma_i M_bar)^2 - mean_i M_k,ii` with Polyak targets and
//!   the min (or mean) over target heads, the orthonormality penalty
//!   `mean_{i != j} C_ij^2 - 2 mean_i C_ii` on `C = B B^T`, z on the sphere mixed 50/50 with B of
//!   dataset states, TD3-smoothed target actions, and the actor loss on min(Q1, Q2) with F held
//!   fixed, plus the term of the training [`Objective`] ([`objective`]: plain FB adds none; VC-FB
//!   adds the penalty `mean_i logsumexp_c Q(s_i, a_c) - Q(s_i, a_i)` over 12 candidates, 6
//!   uniform, 2 policy at s, 2 policy at s', 2 copies of the data action, with a fixed or
//!   Lagrangian alpha). The objective is recorded in the checkpoint ([`ObjectiveSpec`]), so a
//!   loaded model names its method ([`Representation::name`]). [`loss`] holds the terms as
//!   functions, golden-tested against PyTorch.
//! - [`TrainOptions`] / [`FbTrainer::train`]: N updates with progress, a JSON-lines metrics file
//!   and atomic checkpoints that resume ([`checkpoint`]).
//! - [`ZeroShotPolicy`] and [`FbSafePolicy`]: a representation as an [`envs::Policy`] (pi_z for
//!   one task; an FB-safe rule), so the episode runner drives it; [`evaluate`] runs pi_z and
//!   scores it with any task.
//! - [`FbSafe`]: the FB-safe switching rule (the cost-seeking one, policy-evaluated, adaptive lambda,
//!   budget tracking) and its value calibration from the dataset ([`calibrate_value`]).
//!
//! ## Decisions the references leave open
//!
//! - **Constant functions.** With B normalised, `F^T E[B]` is not pinned to `1 / (1 - gamma)`, so
//!   `F^T z` cannot represent a constant reward or cost (the prototype's cost values were
//!   wrong-signed). [`Representation::infer_z`] centres the labels and [`TaskVector::offset`]
//!   adds `mean / (1 - gamma)` back: a constant reward gets exactly `Q = c / (1 - gamma)`.
//! - **VC-FB's policy candidates at s'** are scored at s (as CQL does, and as the PyTorch peer
//!   benchmark does), not at s' as zero-shot-rl's code does: the penalty is about which actions
//!   are over-valued in state s. No importance weights, as in the reference.
//! - **z mixing** uses B of next states s' drawn from the dataset (metamotivo's choice).
//! - **Heads**: two heads sharing the embeddings (controllable_agent), min over heads for the
//!   target and the actor by default ([`HeadAggregation`]).
//!
//! ```
//! use datasets::{collect, CollectConfig, Relabeller};
//! use fb_core::{FbConfig, FbTrainer, Representation, TrainOptions};
//!
//! let mut env = envs::make("BallRun")?;
//! let data = collect(env.as_mut(), &CollectConfig { transitions: 2_000, ..Default::default() })?;
//! let config = FbConfig { batch: 32, ..FbConfig::tiny() };
//! let mut trainer = FbTrainer::for_dataset(config, &data)?;
//! trainer.train(&data, &TrainOptions { steps: 10, ..Default::default() })?;
//!
//! // Zero-shot: label dataset states with the task's reward, infer z, act.
//! let spec = env.spec();
//! let labels = Relabeller::new(spec, spec.reward.as_ref().unwrap(), &spec.cost)?.relabel(&data)?;
//! let task = trainer.model.infer_z(data.next_observations(), &labels.rewards)?;
//! let mut action = [0.0f32; 2];
//! trainer.model.act(&[0.0; 7], &task.z, &mut action)?;
//! assert!(action.iter().all(|a| a.abs() <= 1.0));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! Measured results (zero-shot returns and value calibration, the update's speed beside
//! PyTorch) are in the book's "Forward-Backward representations" and "Performance" chapters;
//! `cargo run --release -p fb-core --example zero_shot -- BallRun 8000 2000` reproduces the
//! first, `fbsafe bench fb --python PY` the second.

pub mod calibrate;
pub mod checkpoint;
mod config;
mod diagnostics;
mod error;
pub mod eval;
pub mod loss;
mod metrics;
mod model;
mod nets;
pub mod objective;
mod policy;
mod run;
pub mod safe;
mod train;

pub use calibrate::{calibrate_value, ValueCalibration};
pub use config::{Alpha, FbConfig, HeadAggregation, VcConfig};
pub use diagnostics::{reward_span, SpanFit};
pub use error::{Error, Result};
pub use eval::{evaluate, EvalEpisode};
pub use model::{FbModel, ObsNorm, Representation, TaskVector};
pub use nets::{ActorNet, BackwardNet, ForwardNet};
pub use objective::{Objective, ObjectiveSpec, OBJECTIVES};
pub use policy::{F32Io, FbSafePolicy, ZeroShotPolicy};
pub use run::TrainOptions;
pub use safe::{discounted_threshold, FbSafe, FbSafeConfig, SwitchRule, LAMBDA_GRID};
pub use train::{FbTrainer, Metrics};
