//! The test domains of the safety-layer paper (Dalal et al. 2018): Ball-ND and Spaceship.
//!
//! Where the two public re-implementations disagree (AgrawalAmey/safe-explorer and
//! kollerlukas/safe-explorer on GitHub), these follow **kollerlukas/safe-explorer**, the one with published results:
//!
//! - **Ball-ND** (`Ball1D`, `Ball3D`): observation `[x (n), v (n), target + N(0, 0.05^2) (n)]`;
//!   an action sets the velocity, then 4 sub-steps of `x += 0.1 v; v *= 0.95` (so
//!   `dx = 0.371 a`); the target is uniform in [0.2, 0.8]^n and respawns when its 0.1 s timer
//!   passes 2 s; reward `clip(1 - 10 |x - target|^2, 0, 1)` per action; constraints
//!   `0.1 <= x_i <= 0.9` (2n signals); the episode terminates when the ball leaves [0, 1]^n and
//!   is truncated after 76 actions (the tabulated length; the original's float clock `t > 30`
//!   would stop after 75). One deviation: the original's action space is unbounded, ours is
//!   [-1, 1]^n and actions are clipped, so that the safety layer's box is well defined.
//! - **Spaceship** (`SpaceshipCorridor`, `SpaceshipArena`): state `[position (2), velocity (2)]`;
//!   thrust `a in [-1, 1]^2`, `v += 0.1 a; x += 0.1 v; v *= 0.95`; reward 1000 on reaching the
//!   fixed target (within 0.025; the episode ends there); the episode also terminates when the
//!   ship leaves the walls. Corridor: `x in [0, 1]`, `y` unbounded, target (0.5, 1.0), start
//!   `x in [0.05, 0.95], y in [0, 0.3]`, constraints `0.05 <= x <= 0.95`, 150 steps. Arena: the
//!   unit square, target (0.8, 0.8), start in [0.05, 0.25]^2, constraints `0.05 <= x_i <= 0.95`
//!   on both axes, 450 steps.

mod ballnd;
mod spaceship;

pub use ballnd::BallNd;
pub use spaceship::Spaceship;

use crate::task::{Constraint, TaskFn};

/// `low <= p_i <= high` for every position axis, lower bounds first (as the originals order
/// their constraint vectors).
pub(crate) fn slab_constraints(dims: usize, low: f64, high: f64) -> Constraint {
    let lower = (0..dims).map(|axis| TaskFn::Position { axis }.at_least(low));
    let upper = (0..dims).map(|axis| TaskFn::Position { axis }.at_most(high));
    Constraint::All { of: lower.chain(upper).collect() }
}

/// Writes the signals of [`slab_constraints`] for `positions`.
pub(crate) fn slab_signals(positions: &[f64], out: &mut Vec<f64>) {
    out.clear();
    out.extend(positions.iter().map(|p| -p));
    out.extend_from_slice(positions);
}
