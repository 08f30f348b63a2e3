//! # safety-layer: learned constraint models and the deterministic and probabilistic layers
//!
//! At test time a user names a constraint; this crate fits a one-step model of it on the
//! reward-free dataset (seconds) and corrects every action so the model predicts the constraint
//! holds: deterministically (Dalal et al. 2018) or with a chance constraint (Roza et al.).
//! The references: Dalal et al. 2018 (arXiv 1801.08757), its
//! re-implementations (kollerlukas/safe-explorer), and Roza, Roscher and Günnemann's
//! probabilistic layer (FelippeRoza/sb3-safety-layer).
//!
//! - [`LinearCostModel`]: `c_i(s') ~ c_i(s) + h_i(s) + g_i(s)^T a` for every leaf of a
//!   [`envs::Constraint`], one MLP with `K (n + 1)` outputs (the constraints share features and
//!   one forward pass serves all of them), fitted by MSE on transitions relabelled with
//!   [`datasets::Relabeller`], with an episode-level validation split and early stopping. The drift
//!   term `h` is the default ([`CostModelConfig::drift`]); the paper's offset-free model is the
//!   option `drift: false`.
//! - [`EnsembleCostModel`]: M such models (default 5), each on its own bootstrap resample, trained
//!   in parallel threads; it gives the mean linearisation and the member spread in three forms
//!   ([`SpreadForm`]): the exact ensemble spread of `c + h + g^T x` (the centred members as a
//!   second-order-cone term; **the default**, because it is the faithful one, keeps the
//!   correlations the members show and is the sharpest of the three at the same cost), the
//!   paper's diagonal variance, and the conservative `sigma_h + sum sigma_j |x_j|`.
//! - [`DeterministicLayer`]: the exact Euclidean projection of the proposed action onto
//!   `{x : c_i + h_i + g_i^T x <= C_i - margin} ∩ box` ([`projection`]): closed form up to a
//!   breakpoint search for one constraint, active-set enumeration for several (never the
//!   "largest multiplier wins" rule, which can leave a constraint violated), Clarabel beyond
//!   small sizes; an empty set gives the least-violating action, flagged and counted.
//! - [`ProbabilisticLayer`]: `c_i + h_i + mu_i^T x + kappa_i std_i(x) <= C_i - margin` with
//!   `kappa = PhiInv(p)` (statrs; `p` in `[0.5, 1)`, an error otherwise) or a recalibrated
//!   multiplier ([`calibration`]), projected exactly ([`chance`]): the nested one-dimensional
//!   method for one constraint (generalised to the offset's spread), Clarabel for several
//!   constraints or a binding box.
//! - Every filter call reports the action, whether it intervened, whether the problem was
//!   feasible, and the predicted values and enforced bounds before and after ([`FilterOutcome`]).
//! - [`FilteredPolicy`]: any [`envs::Policy`] with any [`SafetyFilter`] correcting it, itself a
//!   policy that the episode runner drives.
//! - [`CostModelFile`]: the fitted models in one safetensors file; [`calibration`]: coverage
//!   of the probabilistic bound and its recalibration.
//!
//! Measured results (the layers on BallRun and on the paper's domains, calibration, latency
//! beside Clarabel) are in the book's "Safety layers" and "Performance" chapters.
//!
//! The main path: fit a cost model of the env's constraints on reward-free data, build a
//! layer, and filter a proposed action.
//!
//! ```
//! use datasets::{collect, CollectConfig, Relabeller};
//! use safety_layer::{CostModelConfig, DeterministicLayer, LinearCostModel, SafetyFilter};
//!
//! let mut env = envs::make("BallRun")?;
//! let spec = env.spec().clone();
//! let data = collect(env.as_mut(), &CollectConfig { transitions: 3_000, ..Default::default() })?;
//! let labels = Relabeller::env_task(&spec)?.relabel(&data)?;
//! let config = CostModelConfig { ignore_obs: vec![0], max_epochs: 3, ..Default::default() };
//! let (model, fit) = LinearCostModel::fit(&data, &labels, &config)?;
//! assert_eq!(fit.r2.len(), 2); // |y| <= 2 and speed <= 2.5
//! let mut layer = DeterministicLayer::new(model, spec.cost.bind(&spec)?, spec.action_space.clone(), 0.1)?;
//! let obs = env.reset(Some(0));
//! let out = layer.filter(&obs, &[1.0, 0.0])?;
//! assert!(spec.action_space.contains(&out.action));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! The projection alone:
//!
//! ```
//! use safety_layer::projection::{project, Polytope};
//! // Project (1, 1) onto x + y <= 1 inside [-1, 1]^2.
//! let p = Polytope { g: &[1.0, 1.0], b: &[1.0], lo: &[-1.0, -1.0], hi: &[1.0, 1.0] };
//! let r = project(&[1.0, 1.0], &p);
//! assert!(r.feasible && (r.x[0] - 0.5).abs() < 1e-12 && (r.x[1] - 0.5).abs() < 1e-12);
//! ```

pub mod calibration;
pub mod chance;
pub mod constraints;
mod ensemble;
mod error;
mod file;
mod filter;
pub mod lookahead;
mod model;
mod policy;
mod probabilistic;
pub mod projection;
mod rows;

pub use constraints::velocity_aware;
pub use ensemble::{
    EnsembleConfig, EnsembleCostModel, Spread, SpreadForm, UncertainCostModel, UncertainLinearisation,
    MAX_MEMBERS,
};
pub use error::{Error, Result};
pub use file::CostModelFile;
pub use filter::{ChainedFilter, DeterministicLayer, FilterOutcome, FilterStats, SafetyFilter};
pub use lookahead::{
    Dynamics, DynamicsConfig, DynamicsEnsemble, DynamicsReport, LinearDynamics, LookaheadConfig,
    LookaheadFilter, MpcConfig, MpcOutcome, SafeMpc,
};
pub use model::{CostModel, CostModelConfig, FitReport, LinearCostModel, Linearisation, MAX_HIDDEN};
pub use policy::FilteredPolicy;
pub use probabilistic::{normal_quantile, ProbabilisticLayer};
