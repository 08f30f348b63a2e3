//! The sequential impulses that push the Drone out of what it touches, as PyBullet's multibody
//! solver (`btMultiBodyConstraintSolver`) runs them: non-penetration with an ERP bias and
//! PyBullet's linear slop, Coulomb friction in the implicit cone, no restitution; each sweep
//! solves every point's normal row, then every point's two friction rows together; at most
//! `numSolverIterations` sweeps, stopping early once no row's speed changed by more than the
//! residual threshold in a sweep.
//!
//! The drone is one rigid body, so a row's speed is a linear function of the impulses applied
//! so far: `speed_i = speed_i(0) + sum_j K_ij lambda_j` with `K_ij = d_i . d_j / m + a_i . I^-1
//! a_j` (`d` the row's direction, `a` its moment arm). The sweeps run on the impulses alone
//! with `K` worked out once, and the velocities change once at the end: the same updates as
//! applying each impulse change to the velocities in turn, with a much shorter chain of
//! dependent operations per row, which is what a sweep waits on.

use nalgebra::Vector3;

use super::physics::{DroneParams, MASS};
use super::projection::{at_least, cone};

/// `1 / m`, for products rather than divisions.
const INV_MASS: f64 = 1.0 / MASS;
/// The sweeps stop once the largest squared change of a row's speed in a sweep is at most this
/// ((m/s)^2): PyBullet's physics server sets `m_leastSquaresResidualThreshold = 1e-7`, and
/// `btMultiBodyConstraintSolver` takes the residual of a row as its impulse change over its
/// effective mass (`resolveSingleConstraintRowGeneric`), the largest square over the sweep's rows.
const RESIDUAL_THRESHOLD: f64 = 1e-7;
/// PyBullet's linear slop (`m_linearSlop = 0.00001`, set by its physics server), added to a
/// contact's signed distance before its bias is worked out (m).
const LINEAR_SLOP: f64 = 1e-5;

/// One contact: the penetration depth, the link (0 body, 1-4 rotors), whether the surface is the
/// ground, the surface's friction and, per direction (the normal and two tangents, orthonormal),
/// the solver's [`Row`].
#[derive(Clone, Copy, Debug)]
pub(super) struct Point {
    pub depth: f64,
    pub link: usize,
    pub ground: bool,
    pub friction: f64,
    pub rows: [Row; 3],
}

/// One direction of a contact: the direction `d` (world frame), its moment arm `r x d` in the
/// body frame (the point's speed along `d` is `v . d + w_b . (r x d)` for the body-frame angular
/// velocity `w_b`), the body-frame angular velocity change of a unit impulse `I^-1 (r x d)`, the
/// speed change of a unit impulse `1/m + (r x d) . I^-1 (r x d)` and its inverse, the effective
/// mass.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Row {
    pub dir: Vector3<f64>,
    pub arm: Vector3<f64>,
    pub turn: Vector3<f64>,
    pub compliance: f64,
    pub effective: f64,
}

impl Row {
    /// The row of direction `dir` (world frame; `body_dir` the same in the body frame) at the
    /// body-frame point `r`.
    pub fn new(
        dir: Vector3<f64>,
        body_dir: &Vector3<f64>,
        r: &Vector3<f64>,
        inv_inertia_body: &Vector3<f64>,
    ) -> Self {
        let arm = r.cross(body_dir);
        let turn = inv_inertia_body.component_mul(&arm);
        let compliance = 1.0 / MASS + arm.dot(&turn);
        Self { dir, arm, turn, compliance, effective: 1.0 / compliance }
    }
}

/// The contacts of one sub-step and the solver's buffers, kept so that a step does not allocate.
#[derive(Clone, Debug, Default)]
pub(crate) struct ContactScratch {
    pub(super) points: Vec<Point>,
    /// `effective_i K_ij`, row-major.
    gains: Vec<f64>,
    /// `effective_i (speed_i(0) - bias_i)`.
    starts: Vec<f64>,
    impulses: Vec<f64>,
}

/// Runs the sweeps over `scratch.points` for a sub-step of `h` and applies the impulses to the
/// velocity `v` (world frame) and the angular velocity `w` (body frame).
pub(super) fn solve(
    params: &DroneParams,
    h: f64,
    scratch: &mut ContactScratch,
    v: &mut Vector3<f64>,
    w: &mut Vector3<f64>,
) {
    let points = scratch.points.as_slice();
    match points.len() {
        1 => solve_one(params, h, &points[0], v, w),
        2 => solve_fixed::<6>(params, h, points, v, w),
        3 => solve_fixed::<9>(params, h, points, v, w),
        4 => solve_fixed::<12>(params, h, points, v, w),
        _ => solve_any(params, h, scratch, v, w),
    }
}

/// `effective (speed(0) - bias)` of row `d` of `point`: its scaled speed before any impulse.
#[inline(always)]
fn start(params: &DroneParams, h: f64, point: &Point, d: usize, v: &Vector3<f64>, w: &Vector3<f64>) -> f64 {
    let row = &point.rows[d];
    let bias = if d == 0 { bias(params, h, point.depth) } else { 0.0 };
    row.effective * (v.dot(&row.dir) + w.dot(&row.arm) - bias)
}

/// The speed a normal row asks for at penetration `depth` (Bullet's
/// `setupMultiBodyContactConstraint`): the distance with the slop, `slop - depth`, is closed at
/// once while positive and at the ERP's share per sub-step once negative.
#[inline(always)]
fn bias(params: &DroneParams, h: f64, depth: f64) -> f64 {
    let distance = LINEAR_SLOP - depth;
    if distance > 0.0 {
        -distance / h
    } else {
        -distance * params.erp / h
    }
}

/// The residual of a friction pair whose impulses changed by `change_a`, `change_b`: Bullet
/// takes the sum of the two rows' speed changes.
#[inline(always)]
fn pair_residual(a: &Row, change_a: f64, b: &Row, change_b: f64) -> f64 {
    let speed = change_a * a.compliance + change_b * b.compliance;
    speed * speed
}

/// Whether every point moves away faster than its bias asks (each normal row's scaled speed is
/// at least zero): the first sweep would leave every impulse at zero (no normal impulse, so no
/// friction either) and stop there, so the sweeps are not needed at all.
#[inline(always)]
fn separating(starts: &[f64]) -> bool {
    starts.iter().step_by(3).all(|&s| s >= 0.0)
}

/// The residual of a row whose impulse changed by `change`: the square of its speed's change.
#[inline(always)]
fn squared_speed_change(row: &Row, change: f64) -> f64 {
    let speed = change * row.compliance;
    speed * speed
}

/// `effective_i K_ij`: how much a unit impulse on `other` changes `row`'s scaled speed.
#[inline(always)]
fn gain(row: &Row, other: &Row) -> f64 {
    row.effective * (row.dir.dot(&other.dir) * INV_MASS + row.arm.dot(&other.turn))
}

/// The sweeps for one point, written out: its three directions are orthonormal, so only the
/// moment arms couple its rows (`K_ij = a_i . I^-1 a_j` for `i != j`, symmetric), and a row's own
/// term cancels its old impulse (`effective_i K_ii = 1`). Equal to [`sweeps`] on one point up to
/// rounding (the unit test compares both with PyBullet's form).
/// The friction pair is worked out from the same impulses, so its two rows do not wait on each
/// other.
fn solve_one(params: &DroneParams, h: f64, point: &Point, v: &mut Vector3<f64>, w: &mut Vector3<f64>) {
    let [normal, first, second] = &point.rows;
    let s0 = start(params, h, point, 0, v, w);
    if s0 >= 0.0 {
        return;
    }
    let (s1, s2) = (start(params, h, point, 1, v, w), start(params, h, point, 2, v, w));
    let (k01, k02, k12) =
        (normal.arm.dot(&first.turn), normal.arm.dot(&second.turn), first.arm.dot(&second.turn));
    let (g01, g02) = (normal.effective * k01, normal.effective * k02);
    let (g10, g12) = (first.effective * k01, first.effective * k12);
    let (g20, g21) = (second.effective * k02, second.effective * k12);
    let (mut a, mut b, mut c) = (0.0f64, 0.0f64, 0.0f64);
    for _ in 0..params.iterations {
        let a_new = at_least(-s0 - g01 * b - g02 * c, 0.0);
        let (b_new, c_new) =
            cone(-s1 - g12 * c - g10 * a_new, -s2 - g21 * b - g20 * a_new, point.friction * a_new);
        let residual = at_least(
            squared_speed_change(normal, a_new - a),
            pair_residual(first, b_new - b, second, c_new - c),
        );
        (a, b, c) = (a_new, b_new, c_new);
        if residual <= RESIDUAL_THRESHOLD {
            break;
        }
    }
    apply([(normal, a), (first, b), (second, c)].into_iter(), v, w);
}

/// [`solve_any`] for `N / 3` points, its sums unrolled.
fn solve_fixed<const N: usize>(
    params: &DroneParams,
    h: f64,
    points: &[Point],
    v: &mut Vector3<f64>,
    w: &mut Vector3<f64>,
) {
    let points = &points[..N / 3];
    let rows: [&Row; N] = std::array::from_fn(|i| &points[i / 3].rows[i % 3]);
    let starts: [f64; N] = std::array::from_fn(|i| start(params, h, &points[i / 3], i % 3, v, w));
    if separating(&starts) {
        return;
    }
    // Plain loops: `array::from_fn` leaves its closure out of line here.
    let mut gains = [[0.0; N]; N];
    for (i, gains) in gains.iter_mut().enumerate() {
        for (j, gain_ij) in gains.iter_mut().enumerate() {
            *gain_ij = gain(rows[i], rows[j]);
        }
    }
    let mut impulses = [0.0; N];
    sweeps(params, points, gains.as_flattened(), &starts, &mut impulses);
    apply(rows.into_iter().zip(impulses), v, w);
}

/// The sweeps over any number of points.
fn solve_any(
    params: &DroneParams,
    h: f64,
    scratch: &mut ContactScratch,
    v: &mut Vector3<f64>,
    w: &mut Vector3<f64>,
) {
    let ContactScratch { points, gains, starts, impulses } = scratch;
    let n = 3 * points.len();
    gains.clear();
    starts.clear();
    let (v0, w0) = (*v, *w);
    starts.extend(points.iter().flat_map(|point| (0..3).map(move |d| start(params, h, point, d, &v0, &w0))));
    if separating(starts) {
        return;
    }
    for row in points.iter().flat_map(|p| &p.rows) {
        gains.extend(points.iter().flat_map(|p| &p.rows).map(|other| gain(row, other)));
    }
    impulses.clear();
    impulses.resize(n, 0.0);
    sweeps(params, points, gains, starts, impulses);
    apply(points.iter().flat_map(|p| &p.rows).zip(impulses.iter().copied()), v, w);
}

/// The sweeps in PyBullet's order on the impulses (row-major `gains`, `starts` and `impulses` of
/// the points' rows, three per point): every normal row, then every friction pair from the same
/// impulses. Inlined into each fixed size, where the number of rows is a constant.
#[inline(always)]
fn sweeps(params: &DroneParams, points: &[Point], gains: &[f64], starts: &[f64], impulses: &mut [f64]) {
    let n = starts.len();
    let scaled_speed = |i: usize, impulses: &[f64]| -> f64 {
        gains[i * n..(i + 1) * n].iter().zip(impulses).fold(starts[i], |sum, (g, l)| sum + g * l)
    };
    for _ in 0..params.iterations {
        let mut residual: f64 = 0.0;
        for (k, point) in points.iter().enumerate() {
            let old = impulses[3 * k];
            let total = at_least(old - scaled_speed(3 * k, impulses), 0.0);
            impulses[3 * k] = total;
            residual = at_least(residual, squared_speed_change(&point.rows[0], total - old));
        }
        for (k, point) in points.iter().enumerate() {
            let (a, b) = (3 * k + 1, 3 * k + 2);
            let (old_a, old_b) = (impulses[a], impulses[b]);
            let (new_a, new_b) = cone(
                old_a - scaled_speed(a, impulses),
                old_b - scaled_speed(b, impulses),
                point.friction * impulses[3 * k],
            );
            (impulses[a], impulses[b]) = (new_a, new_b);
            residual = at_least(
                residual,
                pair_residual(&point.rows[1], new_a - old_a, &point.rows[2], new_b - old_b),
            );
        }
        if residual <= RESIDUAL_THRESHOLD {
            break;
        }
    }
}

/// Applies the accumulated impulses of the rows to the velocities.
fn apply<'a>(rows: impl Iterator<Item = (&'a Row, f64)>, v: &mut Vector3<f64>, w: &mut Vector3<f64>) {
    for (row, impulse) in rows {
        *v += row.dir * (impulse * INV_MASS);
        *w += row.turn * impulse;
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::super::rotation::random_unit_box_vector;
    use super::*;

    /// The sweeps as PyBullet's `btMultiBodyConstraintSolver` writes them: each row's speed from
    /// the velocities, each impulse change applied to the velocities at once; the normal rows
    /// first, then each friction pair from the same velocities, clipped by the angle as
    /// `resolveConeFrictionConstraintRows` does; the slop as `setupMultiBodyContactConstraint`
    /// adds it.
    fn reference(params: &DroneParams, h: f64, points: &[Point], v: &mut Vector3<f64>, w: &mut Vector3<f64>) {
        let mut impulse = vec![[0.0f64; 3]; points.len()];
        let speed = |row: &Row, v: &Vector3<f64>, w: &Vector3<f64>| v.dot(&row.dir) + w.dot(&row.arm);
        for _ in 0..params.iterations {
            let mut residual: f64 = 0.0;
            for (point, impulse) in points.iter().zip(impulse.iter_mut()) {
                let row = &point.rows[0];
                let distance = -point.depth + 1e-5;
                let bias = if distance > 0.0 { -distance / h } else { -distance * params.erp / h };
                let total = (impulse[0] + (bias - speed(row, v, w)) * row.effective).max(0.0);
                let applied = total - impulse[0];
                impulse[0] = total;
                *v += row.dir * (applied / MASS);
                *w += row.turn * applied;
                residual = residual.max((applied / row.effective).powi(2));
            }
            for (point, impulse) in points.iter().zip(impulse.iter_mut()) {
                let (ra, rb) = (&point.rows[1], &point.rows[2]);
                let limit = point.friction * impulse[0];
                let sum_b = impulse[2] - speed(rb, v, w) * rb.effective;
                let sum_a = impulse[1] - speed(ra, v, w) * ra.effective;
                let (mut new_a, mut new_b) = (sum_a, sum_b);
                if sum_a * sum_a + sum_b * sum_b >= limit * limit {
                    let angle = sum_a.atan2(sum_b);
                    let (clip_a, clip_b) = ((limit * angle.sin()).abs(), (limit * angle.cos()).abs());
                    new_a = sum_a.clamp(-clip_a, clip_a);
                    new_b = sum_b.clamp(-clip_b, clip_b);
                }
                let (da, db) = (new_a - impulse[1], new_b - impulse[2]);
                (impulse[1], impulse[2]) = (new_a, new_b);
                *v += ra.dir * (da / MASS) + rb.dir * (db / MASS);
                *w += ra.turn * da + rb.turn * db;
                residual = residual.max((da / ra.effective + db / rb.effective).powi(2));
            }
            if residual <= 1e-7 {
                break;
            }
        }
    }

    #[test]
    fn the_sweeps_on_the_impulses_are_the_sweeps_on_the_velocities() {
        let params = DroneParams::default();
        let inv_inertia = Vector3::new(1.0 / 0.057, 1.0 / 0.057, 1.0 / 0.087);
        let mut rng = rand::rngs::StdRng::seed_from_u64(7);
        let mut scratch = ContactScratch::default();
        let mut pushed = 0;
        for trial in 0..3000 {
            // One to seven points (the fixed sizes and the general one) on one or two surfaces.
            let count = 1 + trial % 7;
            scratch.points.clear();
            for k in 0..count {
                let normal =
                    if k % 2 == 0 { Vector3::z() } else { random_unit_box_vector(&mut rng).normalize() };
                let first = normal.cross(&Vector3::y()).normalize();
                let dirs = [normal, first, normal.cross(&first)];
                let r = random_unit_box_vector(&mut rng) * 0.5;
                scratch.points.push(Point {
                    depth: rng.random_range(0.0..0.02),
                    link: k % 5,
                    ground: k % 2 == 0,
                    friction: 0.4,
                    rows: dirs.map(|d| Row::new(d, &d, &r, &inv_inertia)),
                });
            }
            let (v0, w0) = (random_unit_box_vector(&mut rng) * 3.0, random_unit_box_vector(&mut rng) * 5.0);
            let (mut v, mut w) = (v0, w0);
            solve(&params, 1.0 / 60.0, &mut scratch, &mut v, &mut w);
            let (mut v_ref, mut w_ref) = (v0, w0);
            reference(&params, 1.0 / 60.0, &scratch.points, &mut v_ref, &mut w_ref);
            // Equal up to rounding (both stop at the same sweep unless a residual lies within
            // rounding of the threshold).
            assert!(
                (v - v_ref).amax() < 1e-7 && (w - w_ref).amax() < 1e-6,
                "{count} points: {v:?} {w:?} vs {v_ref:?} {w_ref:?}"
            );
            pushed += usize::from((v - v0).norm() > 1e-3);
        }
        assert!(pushed > 1000, "most trials push: {pushed} of 3000");
    }
}
