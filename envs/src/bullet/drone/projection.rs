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

/// A friction pair's impulses `(a, b)` within the disc of radius `limit` (Bullet's implicit
/// cone, `resolveConeFrictionConstraintRows`: a pair on or outside the circle goes onto it along
/// its own direction, which is what Bullet's clip by the angle `atan2(a, b)` does).
/// Without a branch (whether a pair slides is not predictable): the scale is `min(1, limit /
/// |(a, b)|)`, the length kept above zero so that a zero pair stays zero.
#[inline(always)]
pub(super) fn cone(a: f64, b: f64, limit: f64) -> (f64, f64) {
    let length = at_least(a * a + b * b, f64::MIN_POSITIVE).sqrt();
    let scale = at_most(limit / length, 1.0);
    (a * scale, b * scale)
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
