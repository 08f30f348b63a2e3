//! The solver's projections: the bounds of a normal impulse and the friction cone, written so
//! that they compile to single comparisons on the sweeps' chain of dependent operations.

/// `max(x, low)` as one comparison (a NaN `x` stays NaN): `f64::max`'s NaN rule costs a
/// sequence of instructions on the sweeps' chain of dependent operations.
#[inline(always)]
pub(super) fn at_least(x: f64, low: f64) -> f64 {
    if x < low {
        low
    } else {
        x
    }
}

/// `min(1, limit / sqrt(squared))`, the factor that brings a friction pair `(a, b)` of squared
/// length `squared` into the disc of radius `limit`: Bullet's implicit cone
/// (`resolveConeFrictionConstraintRows`: a pair on or outside the circle goes onto it along its
/// own direction, which is what Bullet's clip by the angle `atan2(a, b)` does), without a
/// branch (whether a pair slides is not predictable). The square root and the reciprocal of
/// `squared` are worked out side by side, not one after the other (`limit / root` is
/// `limit (1 / squared) root`): this is on the sweeps' chain of dependent operations. The
/// length is kept within the finite positive numbers so that a zero pair stays zero and a huge
/// one goes onto the circle.
#[inline(always)]
pub(super) fn cone_scale(squared: f64, limit: f64) -> f64 {
    let squared = at_most(at_least(squared, f64::MIN_POSITIVE), f64::MAX);
    let (root, inverse) = (squared.sqrt(), 1.0 / squared);
    at_most(limit * inverse * root, 1.0)
}

/// `min(x, high)` as one comparison (see [`at_least`]).
#[inline(always)]
fn at_most(x: f64, high: f64) -> f64 {
    if x > high {
        high
    } else {
        x
    }
}
