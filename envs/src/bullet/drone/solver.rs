//! The sequential impulses that push the Drone out of what it touches, as PyBullet's multibody
//! solver (`btMultiBodyConstraintSolver`) runs them: non-penetration with an ERP bias and
//! PyBullet's linear slop, Coulomb friction in the implicit cone, no restitution; each sweep
//! solves every point's normal row, then every point's two friction rows together; at most
//! `numSolverIterations` sweeps, stopping early once no row's speed changed by more than the
//! residual threshold in a sweep.
//!
//! The drone is one rigid body, so a row's speed is a linear function of the impulses applied
//! so far: `speed_i = speed_i(0) + sum_j K_ij lambda_j` with `K_ij = d_i . d_j / m + a_i . I^-1
//! a_j` (`d` the row's direction, `a` its moment arm). The sweeps run on the rows' speeds
//! alone, each impulse change moving every speed by its column of `K` (worked out once), and
//! the velocities change once at the end: the same updates as applying each impulse change to
//! the velocities in turn, with a much shorter chain of dependent operations per row, which is
//! what a sweep waits on. Where a friction pair's cone factor is on that chain, the products
//! that do not need it are worked out before it (see [`solve_one`] and [`sweeps`]).

use nalgebra::Vector3;

use super::physics::{DroneParams, MASS};
use super::projection::{at_least, cone_scale};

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
    /// `effective_i K_ij` by columns (see [`gain_columns`]).
    columns: Vec<f64>,
    /// `effective_i (speed_i - bias_i)` after the impulses so far.
    speeds: Vec<f64>,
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
    (change_a * a.compliance + change_b * b.compliance).powi(2)
}

/// Whether every point moves away faster than its bias asks (each normal row's scaled speed is
/// at least zero): the first sweep would leave every impulse at zero (no normal impulse, so no
/// friction either) and stop there, so the sweeps are not needed at all.
#[inline(always)]
fn separating(speeds: &[f64]) -> bool {
    speeds.iter().step_by(3).all(|&s| s >= 0.0)
}

/// The residual of a row whose impulse changed by `change`: the square of its speed's change.
#[inline(always)]
fn squared_speed_change(row: &Row, change: f64) -> f64 {
    (change * row.compliance).powi(2)
}

/// The sweeps for one point, written out: its three directions are orthonormal, so only the
/// moment arms couple its rows (`K_ij = a_i . I^-1 a_j` for `i != j`, symmetric), and a row's own
/// term cancels its old impulse (`effective_i K_ii = 1`). Equal to [`sweeps`] on one point up to
/// rounding (the unit test compares both with PyBullet's form). The friction pair is worked out
/// from the same impulses, so its two rows do not wait on each other.
fn solve_one(params: &DroneParams, h: f64, point: &Point, v: &mut Vector3<f64>, w: &mut Vector3<f64>) {
    let [normal, first, second] = &point.rows;
    let s0 = start(params, h, point, 0, v, w);
    if s0 >= 0.0 || params.iterations == 0 {
        return;
    }
    let (s1, s2) = (start(params, h, point, 1, v, w), start(params, h, point, 2, v, w));
    let (k01, k02, k12) =
        (normal.arm.dot(&first.turn), normal.arm.dot(&second.turn), first.arm.dot(&second.turn));
    let (g01, g02) = (normal.effective * k01, normal.effective * k02);
    let (g10, g12) = (first.effective * k01, first.effective * k12);
    let (g20, g21) = (second.effective * k02, second.effective * k12);
    // The friction pair is kept as its unclipped impulses `(x, y)` and their cone factor, so
    // that the next normal impulse and the next unclipped pair need one product by the factor
    // after it is known (`g01 b + g02 c = scale (g01 x + g02 y)`), not three. The first sweep
    // starts from zero impulses (and `s0 < 0`), so it is written without its products by zero.
    let mut a = -s0;
    let (mut x, mut y) = (-s1 - g10 * a, -s2 - g20 * a);
    let mut scale = cone_scale(x * x + y * y, point.friction * a);
    let (mut b, mut c) = (x * scale, y * scale);
    let mut residual = at_least(squared_speed_change(normal, a), pair_residual(first, b, second, c));
    for _ in 1..params.iterations {
        if residual <= RESIDUAL_THRESHOLD {
            break;
        }
        let (on_normal, on_first, on_second) = (g01 * x + g02 * y, g12 * y, g21 * x);
        let a_new = at_least(-s0 - scale * on_normal, 0.0);
        x = (-s1 - scale * on_first) - g10 * a_new;
        y = (-s2 - scale * on_second) - g20 * a_new;
        scale = cone_scale(x * x + y * y, point.friction * a_new);
        let (b_new, c_new) = (x * scale, y * scale);
        residual = at_least(
            squared_speed_change(normal, a_new - a),
            pair_residual(first, b_new - b, second, c_new - c),
        );
        (a, b, c) = (a_new, b_new, c_new);
    }
    apply([(normal, a), (first, b), (second, c)].into_iter(), v, w);
}

/// [`solve_any`] for `N / 3` points, its loops of constant length.
fn solve_fixed<const N: usize>(
    params: &DroneParams,
    h: f64,
    points: &[Point],
    v: &mut Vector3<f64>,
    w: &mut Vector3<f64>,
) {
    let points = &points[..N / 3];
    let rows: [&Row; N] = std::array::from_fn(|i| &points[i / 3].rows[i % 3]);
    let mut speeds: [f64; N] = std::array::from_fn(|i| start(params, h, &points[i / 3], i % 3, v, w));
    if separating(&speeds) {
        return;
    }
    let mut columns = [[0.0; N]; N];
    gain_columns(N, |i| rows[i], columns.as_flattened_mut());
    let mut impulses = [0.0; N];
    sweeps(params, points, columns.as_flattened(), &mut speeds, &mut impulses);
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
    let ContactScratch { points, columns, speeds, impulses } = scratch;
    let n = 3 * points.len();
    let (v0, w0) = (*v, *w);
    speeds.clear();
    speeds.extend(points.iter().flat_map(|point| (0..3).map(move |d| start(params, h, point, d, &v0, &w0))));
    if separating(speeds) {
        return;
    }
    columns.resize(n * n, 0.0);
    gain_columns(n, |i| &points[i / 3].rows[i % 3], columns);
    impulses.clear();
    impulses.resize(n, 0.0);
    sweeps(params, points, columns, speeds, impulses);
    apply(points.iter().flat_map(|p| &p.rows).zip(impulses.iter().copied()), v, w);
}

/// `effective_i K_ij` for the `n` rows `row(i)`, by columns (`columns[j n + i]`: how much a unit
/// impulse on row `j` changes row `i`'s scaled speed), each `K_ij = K_ji` worked out once.
#[inline(always)]
fn gain_columns<'a>(n: usize, row: impl Fn(usize) -> &'a Row, columns: &mut [f64]) {
    for j in 0..n {
        let other = row(j);
        for i in 0..=j {
            let this = row(i);
            let k = this.dir.dot(&other.dir) * INV_MASS + this.arm.dot(&other.turn);
            columns[j * n + i] = this.effective * k;
            columns[i * n + j] = other.effective * k;
        }
    }
}

/// The sweeps in PyBullet's order (every normal row, then every friction pair from the same
/// impulses) on the rows' scaled speeds `speeds` (`effective_i (speed_i - bias_i)`, three rows
/// per point): a row's new impulse is read from its speed, and its change moves every row's
/// speed by its column of `columns`. Each row waits only on the last change before it, not on a
/// sum over every impulse. Inlined into each fixed size, where the number of rows is a constant.
#[inline(always)]
fn sweeps(params: &DroneParams, points: &[Point], columns: &[f64], speeds: &mut [f64], impulses: &mut [f64]) {
    let n = speeds.len();
    let push = |speeds: &mut [f64], j: usize, change: f64| {
        for (speed, gain) in speeds.iter_mut().zip(&columns[j * n..(j + 1) * n]) {
            *speed += gain * change;
        }
    };
    for _ in 0..params.iterations {
        let mut residual: f64 = 0.0;
        for (k, point) in points.iter().enumerate() {
            let i = 3 * k;
            let old = impulses[i];
            let total = at_least(old - speeds[i], 0.0);
            impulses[i] = total;
            residual = at_least(residual, squared_speed_change(&point.rows[0], total - old));
            push(speeds, i, total - old);
        }
        for (k, point) in points.iter().enumerate() {
            let (a, b) = (3 * k + 1, 3 * k + 2);
            let (old_a, old_b) = (impulses[a], impulses[b]);
            let (x, y) = (old_a - speeds[a], old_b - speeds[b]);
            let scale = cone_scale(x * x + y * y, point.friction * impulses[3 * k]);
            let (new_a, new_b) = (x * scale, y * scale);
            (impulses[a], impulses[b]) = (new_a, new_b);
            residual = at_least(
                residual,
                pair_residual(&point.rows[1], new_a - old_a, &point.rows[2], new_b - old_b),
            );
            // The pair's changes `scale (x, y) - old` move each speed by `scale (g_a x + g_b y)
            // - (g_a old_a + g_b old_b)`: all but one product and one sum are known before the
            // cone's factor.
            let (column_a, column_b) = (&columns[a * n..(a + 1) * n], &columns[b * n..(b + 1) * n]);
            for ((speed, g_a), g_b) in speeds.iter_mut().zip(column_a).zip(column_b) {
                *speed = (*speed - (g_a * old_a + g_b * old_b)) + scale * (g_a * x + g_b * y);
            }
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
