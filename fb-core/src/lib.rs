//! # fb-core: Forward-Backward representations
//!
//! Reward-free pre-training of Forward-Backward (FB) representations (Touati & Ollivier 2021;
//! Touati et al. 2023) and of the value-conservative variant VC-FB (Jeen et al. 2024), and
//! zero-shot policies for any reward named at test time. `shared/reference/fb-anchors.md` is
//! the specification; every term below follows its sections 1-3.
//!
//! - [`FbModel`]: F(s, a, z) with two heads over LayerNorm+tanh embeddings of (s, a) and (s, z);
//!   B(s) normalised to radius sqrt(d); a tanh actor over embeddings of s and (s, z); orthogonal
//!   initialisation; optional observation normalisation from the dataset, stored with the model.
//! - [`Representation`]: infer a task from labelled states ([`TaskVector`]: the raw vector and
//!   its projection), act with pi_z, and evaluate `F(s, a, z)^T w` for any task w, in batches.
//! - [`FbTrainer`]: one update is the measure loss
//!   `sum_k 0.5 mean_{i != j} (M_k - gamma_i M_bar)^2 - mean_i M_k,ii` with Polyak targets and
//!   the min (or mean) over target heads, the orthonormality penalty
//!   `mean_{i != j} C_ij^2 - 2 mean_i C_ii` on `C = B B^T`, z on the sphere mixed 50/50 with B of
//!   dataset states, TD3-smoothed target actions, and the actor loss on min(Q1, Q2) with F held
//!   fixed; with [`VcConfig`], the VC penalty `mean_i logsumexp_c Q(s_i, a_c) - Q(s_i, a_i)` over
//!   12 candidates (6 uniform, 2 policy at s, 2 policy at s', 2 copies of the data action) with
//!   a fixed or Lagrangian alpha. [`loss`] holds the terms as functions, golden-tested against
//!   PyTorch.
//! - [`TrainOptions`] / [`FbTrainer::train`]: N updates with progress, a JSON-lines metrics file
//!   and atomic checkpoints that resume ([`checkpoint`]).
//! - [`evaluate`]: run pi_z in an environment and score it with any task.
//! - [`FbSafe`]: the FB-safe switching rule (the write-up's, and a policy-evaluated variant).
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
//! ## Measured
//!
//! Zero-shot on a reward-free BallRun dataset (100k transitions of the default mixture, CPU
//! preset, 20 episodes; `--example zero_shot`): DSRL-normalised reward 1.14-1.17 from 2k to 8k
//! updates (target >= 1.0); predicted Q_R(s0) against the empirical discounted return -87 % at
//! 2k updates, -16 % at 6k and +3.5 % at 8k (target +-30 %). The rewards "+x", "-x", "+y", "-y"
//! move the ball 23-27 m the asked way. VC-FB: nR 1.20 at 2k and 4k updates, values slower
//! (-67 % at 4k). BallCircle: return 504 against random 9.2 and a dataset mean of 2.1, but
//! values far off (Q0 8-14 against 99). CarRun: return 639 against random 24 and a dataset mean
//! of 50.
//!
//! One update (`fbsafe bench fb --sizes cpu,paper`, PyTorch in the same run): CPU preset 0.71x
//! PyTorch's speed on one thread and 0.62x on two, paper size 0.95x and 0.68x; VC-FB 0.80x on
//! one thread (a busier run). The 2x target is not met.
//! `--example profile_update` shows where the time goes (F 63 %, the actor 27 %, B 7 %, the
//! N x N matrices 4 %).
//!
//! `cargo run --release -p fb-core --example zero_shot -- BallRun 8000 2000` trains on a
//! collected BallRun dataset and prints returns, Q calibration and the four direction tasks;
//! `cargo bench -p fb-core` times one update and acting; `fbsafe bench fb --python PY` compares
//! with PyTorch in the same run.

pub mod calibrate;
pub mod checkpoint;
mod config;
mod error;
pub mod eval;
pub mod loss;
mod model;
mod nets;
pub mod objective;
mod policy;
mod run;
pub mod safe;
mod train;

pub use calibrate::{calibrate_value, ValueCalibration};
pub use config::{Alpha, FbConfig, HeadAggregation, VcConfig};
pub use error::{Error, Result};
pub use eval::{evaluate, EvalEpisode};
pub use model::{FbModel, ObsNorm, Representation, TaskVector};
pub use nets::{ActorNet, BackwardNet, ForwardNet};
pub use objective::{Objective, ObjectiveSpec, OBJECTIVES};
pub use policy::{F32Io, FbSafePolicy, ZeroShotPolicy};
pub use run::TrainOptions;
pub use safe::{discounted_threshold, FbSafe, FbSafeConfig, SwitchRule, LAMBDA_GRID};
pub use train::{FbTrainer, Metrics};
