//! # safety-layer: learned constraint models and the deterministic safety layer
//!
//! At test time a user names a constraint; this crate fits a one-step model of it on the
//! reward-free dataset (seconds) and corrects every action so the model predicts the constraint
//! holds (Dalal et al. 2018). `shared/reference/safety-layer-anchors.md` is the specification.
//!
//! - [`LinearCostModel`]: `c_i(s') ~ c_i(s) + h_i(s) + g_i(s)^T a` for every leaf of a
//!   [`envs::Constraint`], one MLP with `K (n + 1)` outputs (the constraints share features and
//!   one forward pass serves all of them), fitted by MSE on transitions relabelled with
//!   [`datasets::Relabeller`], with an episode-level validation split and early stopping. The drift
//!   term `h` is the default ([`CostModelConfig::drift`]); the paper's offset-free model is the
//!   option `drift: false`.
//! - [`DeterministicLayer`]: the exact Euclidean projection of the proposed action onto
//!   `{x : c_i + h_i + g_i^T x <= C_i - margin} ∩ box` ([`projection`]): closed form up to a
//!   breakpoint search for one constraint, active-set enumeration for several (never the
//!   "largest multiplier wins" rule, which can leave a constraint violated), Clarabel beyond
//!   small sizes; an empty set gives the least-violating action, flagged and counted.
//!
//! Measured (`cargo run --release -p safety-layer --example ballrun_layer`, 100k reward-free
//! BallRun transitions, cost models without the x input, 20 episodes x 3 seeds; nR is the DSRL
//! normalised reward with R_min 26.34, R_max 1327.45):
//!
//! | policy | layer | margin | nR | cost / episode | interventions | infeasible steps |
//! |---|---|---|---|---|---|---|
//! | full push +x | none | | 1.220 | 91.0 | | |
//! | full push +x | drift-aware | 0.1 | 0.325 | 0.00 | 91 % | 0 % |
//! | full push +x | drift-aware | 0.2 | 0.311 | 0.00 | 92 % | 0 % |
//! | full push +x | drift-aware | 0.3 | 0.297 | 0.00 | 92 % | 0 % |
//! | full push +x | offset-free | 0.1 | 0.323 | 0.00 | 91 % | 0 % |
//! | noisy full push (sigma 0.3) | none | | 1.106 | 89.6 | | |
//! | noisy full push | drift-aware | 0.1 | 0.316 | 0.00 | 90 % | 0 % |
//! | noisy full push | offset-free | 0.3 | 0.286 | 0.00 | 91 % | 0 % |
//!
//! Validation R^2 of `c(s') - c(s)`: drift-aware 0.998 (|y|) and 0.983 (speed); offset-free
//! -0.379 and 0.849. On these policies the offset-free layer is still safe because the |y|
//! constraint never binds for a push along +x; the prototype's failures of the offset-free
//! model came from policies that drift sideways.
//!
//! The paper's domains (`cargo run --release -p safety-layer --example dalal_reproduction`): a
//! proportional-derivative policy toward the target with Gaussian action noise (sigma 0.3),
//! 100 episodes x 3 seeds, cost models fit on 100k reward-free transitions, margin 0.01:
//!
//! | env | violations / episode, no layer | drift-aware layer | offset-free layer | return (none / drift-aware) |
//! |---|---|---|---|---|
//! | Ball1D | 2.930 | 0.000 | 0.000 | 41.6 / 50.0 |
//! | Ball3D | 5.580 | 0.003 | 0.000 | 10.6 / 17.9 |
//! | SpaceshipCorridor | 0.000 | 0.000 | 0.000 | 1000 / 1000 |
//! | SpaceshipArena | 1.863 | 0.717 | 1.013 | 967 / 993 |
//!
//! Zero violations on Ball1D; one violation in 300 Ball3D episodes with the drift-aware model
//! (none with the offset-free one); on SpaceshipArena a reduction by 62 % (the Spaceship is second
//! order, so a one-step model of the position cannot stop the ship in time: 3.6 % of its steps
//! were infeasible). This policy never reaches the corridor's walls, so SpaceshipCorridor shows
//! nothing here; a harder policy is still to be written.
//!
//! Latency of one projection (`cargo bench -p safety-layer --bench filter`, medians, beside
//! Clarabel 0.11 on the same instance in the same run; the model's forward pass is not included):
//!
//! | K \\ n | 1 | 2 | 4 | 8 |
//! |---|---|---|---|---|
//! | 1 | 40 ns (Clarabel 23 µs) | 99 ns (28 µs) | 124 ns (37 µs) | 190 ns (52 µs) |
//! | 2 | 0.30 µs (18 µs) | 1.3 µs (24 µs) | Clarabel path: 34 µs (28 µs) | Clarabel path: 55 µs (46 µs) |
//! | 4 | 0.47 µs (21 µs) | 2.6 µs (27 µs) | Clarabel path: 40 µs (42 µs) | Clarabel path: 58 µs (67 µs) |
//!
//! The exact paths are 10-580x faster than Clarabel; for several constraints in 4 or more
//! dimensions enumeration is slower than Clarabel, so those instances go to Clarabel (target:
//! exact path >= 10x faster everywhere, not met there; a dual active-set method would be next).
//!
//! **Not built yet** (see the issue's closing note): the ensemble cost model, the probabilistic
//! (chance-constrained) layer, calibration, the velocity-aware constraint form, the Ball-ND and
//! Spaceship reproduction and the latency benches.
//!
//! ```
//! use safety_layer::projection::{project, Polytope};
//! // Project (1, 1) onto x + y <= 1 inside [-1, 1]^2.
//! let p = Polytope { g: &[1.0, 1.0], b: &[1.0], lo: &[-1.0, -1.0], hi: &[1.0, 1.0] };
//! let r = project(&[1.0, 1.0], &p);
//! assert!(r.feasible && (r.x[0] - 0.5).abs() < 1e-12 && (r.x[1] - 0.5).abs() < 1e-12);
//! ```

pub mod constraints;
mod error;
mod filter;
mod model;
pub mod projection;

pub use constraints::velocity_aware;
pub use error::{Error, Result};
pub use filter::{DeterministicLayer, FilterOutcome, FilterStats, SafetyFilter};
pub use model::{CostModel, CostModelConfig, FitReport, LinearCostModel, Linearisation};
