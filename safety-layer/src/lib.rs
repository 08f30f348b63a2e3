//! # safety-layer: learned constraint models and the deterministic and probabilistic layers
//!
//! At test time a user names a constraint; this crate fits a one-step model of it on the
//! reward-free dataset (seconds) and corrects every action so the model predicts the constraint
//! holds: deterministically (Dalal et al. 2018) or with a chance constraint (Roza et al.).
//! `shared/reference/safety-layer-anchors.md` is the specification.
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
//!
//! Measured (`cargo run --release -p safety-layer --example ballrun_layer`, 100k reward-free
//! BallRun transitions, cost models without the x input, 20 episodes x 3 seeds; nR is the DSRL
//! normalised reward with R_min 26.34, R_max 1327.45; the probabilistic layer uses the 5-member
//! ensemble at p = 0.95, fitted in 6.5 s):
//!
//! | policy | layer | margin | nR | cost / episode | interventions | infeasible steps |
//! |---|---|---|---|---|---|---|
//! | full push +x | none | | 1.220 | 91.0 | | |
//! | full push +x | drift-aware | 0.1 | 0.325 | 0.00 | 91 % | 0 % |
//! | full push +x | probabilistic | 0.1 | 0.325 | 0.00 | 91 % | 0 % |
//! | full push +x | drift-aware | 0.2 | 0.311 | 0.00 | 92 % | 0 % |
//! | full push +x | probabilistic | 0.2 | 0.311 | 0.00 | 92 % | 0 % |
//! | full push +x | drift-aware | 0.3 | 0.298 | 0.00 | 92 % | 0 % |
//! | full push +x | probabilistic | 0.3 | 0.297 | 0.00 | 92 % | 0 % |
//! | full push +x | offset-free | 0.1 | 0.323 | 0.00 | 91 % | 0 % |
//! | noisy full push (sigma 0.3) | none | | 1.106 | 89.6 | | |
//! | noisy full push | drift-aware | 0.1 | 0.315 | 0.00 | 90 % | 0 % |
//! | noisy full push | probabilistic | 0.1 | 0.315 | 0.00 | 90 % | 0.1 % |
//! | noisy full push | offset-free | 0.3 | 0.286 | 0.00 | 91 % | 0 % |
//!
//! The prototype's figure (0.327 at cost 0, drift-aware, margin 0.1) is matched (0.325).
//! Validation R^2 of `c(s') - c(s)`: drift-aware 0.998 (|y|) and 0.982 (speed); offset-free
//! -0.396 and 0.848. On these policies the offset-free layer is still safe because the |y|
//! constraint never binds for a push along +x; the prototype's failures of the offset-free
//! model came from policies that drift sideways. The probabilistic layer costs 0.001 nR here:
//! the ensemble's spread is small next to the margin.
//!
//! The paper's domains (`cargo run --release -p safety-layer --example dalal_reproduction`): a
//! proportional-derivative policy toward the target with Gaussian action noise (sigma 0.3; 1.0
//! on SpaceshipCorridor, whose walls the calmer policy never reaches), 100 episodes x 3 seeds,
//! cost models fit on 100k reward-free transitions, margin 0.01; violations per episode
//! (return):
//!
//! | env | no layer | drift-aware | offset-free | velocity-aware 0.3 s | prob. p=0.9 | p=0.95 | p=0.99 |
//! |---|---|---|---|---|---|---|---|
//! | Ball1D | 2.930 (41.6) | 0.077 (50.0) | 0.000 (50.0) | | 0.000 (50.0) | 0.000 (50.0) | 0.000 (50.0) |
//! | Ball3D | 5.580 (10.6) | 0.000 (17.9) | 0.000 (17.9) | | 0.000 (17.9) | 0.000 (17.9) | 0.000 (17.9) |
//! | SpaceshipCorridor | 0.037 (853) | 0.030 (860) | 0.033 (860) | **0.000 (870)** | 0.030 (863) | 0.030 (863) | 0.030 (863) |
//! | SpaceshipArena | 1.863 (967) | 0.530 (997) | 1.197 (983) | **0.000 (1000)** | 0.517 (997) | 0.517 (997) | 0.617 (1000) |
//!
//! Zero violations with the probabilistic layer at every p on Ball1D and Ball3D; the
//! drift-aware deterministic layer let 23 violations through in 300 Ball1D episodes at this
//! thin margin (an earlier fit with another training seed had none, and one in 300 Ball3D
//! episodes: the deterministic layer has no slack for a model error of 0.01). The Spaceship is
//! second order, so a one-step model of the position cannot stop the ship in time (3.2 % of
//! the Arena's steps were infeasible and got the least-violating action): the layers on the
//! position itself cut violations by 72 % (Arena) and 19 % (Corridor), whatever the model. The
//! velocity-aware form [`velocity_aware`] (`x + tau v` within the walls, scored with the
//! original constraint) removes every violation on both, with no loss of return (tau 1 s also
//! gives zero, intervening on 55 % of the Arena's steps instead of 9 %). The ensembles took
//! 6-12 s to fit per domain.
//!
//! Calibration (`cargo run --release -p safety-layer --example calibration`): one-sided coverage
//! of `mean + kappa std` for the exact ensemble spread, the worst constraint (mean over
//! constraints in brackets), on 20k held-out transitions of the data's behaviour and 20k of a
//! noisy target-seeking (Ball, Spaceship) or full-push (BallRun) policy; recalibrations fitted
//! on a separate 20k calibration split:
//!
//! | env | transitions | Gaussian p=0.9 | p=0.95 | p=0.99 | sigma scale p=0.95 | conformal p=0.95 |
//! |---|---|---|---|---|---|---|
//! | Ball1D | held-out | 0.918 (0.948) | 0.963 (0.976) | 0.986 (0.990) | 0.967 (0.973) | 0.940 (0.945) |
//! | Ball1D | other policy | 0.908 (0.920) | 0.952 (0.960) | 0.984 (0.988) | 0.911 (0.942) | 0.850 (0.900) |
//! | Ball3D | held-out | 0.961 (0.985) | 0.983 (0.994) | 0.995 (0.998) | 0.956 (0.970) | 0.922 (0.941) |
//! | Ball3D | other policy | 0.962 (0.965) | 0.981 (0.984) | 0.994 (0.995) | 0.835 (0.923) | 0.775 (0.884) |
//! | SpaceshipArena | held-out | 0.917 (0.971) | 0.963 (0.987) | 0.990 (0.997) | 0.965 (0.969) | 0.945 (0.950) |
//! | SpaceshipArena | other policy | 0.902 (0.973) | 0.953 (0.987) | 0.986 (0.996) | 0.867 (0.933) | 0.790 (0.905) |
//! | BallRun | held-out | 0.878 (0.924) | 0.903 (0.941) | 0.930 (0.960) | 0.980 (0.981) | 0.946 (0.952) |
//! | BallRun | other policy | 0.937 (0.964) | 0.959 (0.978) | 0.977 (0.988) | 0.994 (0.995) | 0.983 (0.983) |
//!
//! The raw Gaussian bound is close to nominal on the Dalal domains and short on BallRun (0.903
//! at p = 0.95); a fitted sigma scale repairs BallRun (0.980) and the conformal quantile gives
//! the nominal mean coverage on exchangeable held-out data (0.941-0.952 at 0.95). Under the
//! policy shift no recalibration keeps the nominal level on the Dalal domains (the ensemble
//! was over-dispersed on the random data, so the scales shrank it): recalibrate on data of the
//! policy that will be filtered where possible. The diagonal and conservative forms over-cover
//! (0.998-1.000 at p = 0.95 on Ball-ND) with 2-8x wider spreads; the full table has them.
//!
//! Latency (`cargo bench -p safety-layer --bench filter`, medians, beside Clarabel 0.11 on the
//! same instance in the same run). Deterministic projection, the model's forward pass not
//! included:
//!
//! | K \\ n | 1 | 2 | 4 | 8 |
//! |---|---|---|---|---|
//! | 1 | 19 ns (Clarabel 21 µs) | 84 ns (20 µs) | 100 ns (26 µs) | 163 ns (44 µs) |
//! | 2 | 0.28 µs (18 µs) | 1.3 µs (22 µs) | Clarabel path: 28 µs (29 µs) | Clarabel path: 44 µs (46 µs) |
//! | 4 | 0.42 µs (20 µs) | 2.4 µs (24 µs) | Clarabel path: 35 µs (38 µs) | Clarabel path: 54 µs |
//!
//! Chance projection (5-member ensemble spread, p = 0.95): K = 1: 1.2 / 1.7 / 2.2 / 8.9 µs for
//! n = 1 / 2 / 4 / 8 (Clarabel 34 / 41 / 62 / 77 µs, 9-29x); K = 2 and 4 go to Clarabel
//! (55-210 µs). Model forward passes (BallRun, 64-unit hidden layers): linear 0.72 µs, 5-member
//! ensemble 4.1 µs; whole filter calls: deterministic 0.77 µs, probabilistic 4.7 µs.
//!
//! Targets: deterministic K = 1 under 100 ns met up to n = 4 (163 ns at n = 8); probabilistic
//! K = 1 projection under 3 µs met up to n = 4, not with the ensemble's forward pass (4.1 µs for
//! five members); exact paths >= 10x faster than Clarabel met for K = 1 (9x at n = 8 for the
//! chance projection) and for several constraints in n <= 2, not for several constraints in
//! n >= 4 (those go to Clarabel; a dual active-set method would be next).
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
mod model;
mod policy;
mod probabilistic;
pub mod projection;

pub use constraints::velocity_aware;
pub use ensemble::{
    EnsembleConfig, EnsembleCostModel, Spread, SpreadForm, UncertainCostModel, UncertainLinearisation,
};
pub use error::{Error, Result};
pub use file::CostModelFile;
pub use filter::{DeterministicLayer, FilterOutcome, FilterStats, SafetyFilter};
pub use model::{CostModel, CostModelConfig, FitReport, LinearCostModel, Linearisation};
pub use policy::FilteredPolicy;
pub use probabilistic::{normal_quantile, ProbabilisticLayer};
