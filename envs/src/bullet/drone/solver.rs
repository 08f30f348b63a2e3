//! The sequential impulses that push the Drone out of what it touches: non-penetration with an
//! ERP bias, Coulomb friction, no restitution, a fixed number of Gauss-Seidel sweeps over the
//! contact rows (PyBullet's solver, `numSolverIterations`), stopping early as PyBullet's
//! multibody solver does: once no row's speed changed by more than its residual threshold in a
//! sweep.
//!
//! The drone is one rigid body, so a row's speed is a linear function of the impulses applied
//! so far: `speed_i = speed_i(0) + sum_j K_ij lambda_j` with `K_ij = d_i . d_j / m + a_i . I^-1
//! a_j` (`d` the row's direction, `a` its moment arm). The sweeps run on the impulses alone
//! with `K` worked out once, and the velocities change once at the end: the same updates as
//! applying each impulse change to the velocities in turn, with a much shorter chain of
//! dependent operations per row, which is what a sweep waits on.

use nalgebra::Vector3;

use super::physics::{DroneParams, MASS};

/// `1 / m`, for products rather than divisions.
const INV_MASS: f64 = 1.0 / MASS;
/// The sweeps stop once the largest squared change of a row's speed in a sweep is at most this
/// ((m/s)^2): PyBullet's physics server sets `m_leastSquaresResidualThreshold = 1e-7`, and
/// `btMultiBodyConstraintSolver` takes the residual of a row as its impulse change over its
/// effective mass (`resolveSingleConstraintRowGeneric`), the largest square over the sweep's rows.
const RESIDUAL_THRESHOLD: f64 = 1e-7;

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
    let bias = if d == 0 { params.erp * point.depth / h } else { 0.0 };
    row.effective * (v.dot(&row.dir) + w.dot(&row.arm) - bias)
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

/// The accumulated impulse of row `d` from its unprojected update `unprojected` (the old impulse
/// less the row's scaled speed): the normal row never pulls, the friction rows stay within the
/// friction cone of the point's normal impulse `normal`.
#[inline(always)]
fn projected(d: usize, unprojected: f64, friction: f64, normal: f64) -> f64 {
    if d == 0 {
        at_least(unprojected, 0.0)
    } else {
        let limit = friction * normal;
        at_most(at_least(unprojected, -limit), limit)
    }
}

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

/// `min(x, high)` as one comparison (see [`at_least`]).
#[inline(always)]
pub(super) fn at_most(x: f64, high: f64) -> f64 {
    if x > high {
        high
    } else {
        x
    }
}

/// The sweeps for one point, written out: its three directions are orthonormal, so only the
/// moment arms couple its rows (`K_ij = a_i . I^-1 a_j` for `i != j`, symmetric), and a row's own
/// term cancels its old impulse (`effective_i K_ii = 1`). Equal to [`solve_fixed`] up to rounding.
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
        let a_new = projected(0, -s0 - g01 * b - g02 * c, 0.0, 0.0);
        let b_new = projected(1, -s1 - g12 * c - g10 * a_new, point.friction, a_new);
        let c_new = projected(2, -s2 - g20 * a_new - g21 * b_new, point.friction, a_new);
        let residual = at_least(
            at_least(squared_speed_change(normal, a_new - a), squared_speed_change(first, b_new - b)),
            squared_speed_change(second, c_new - c),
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
    for _ in 0..params.iterations {
        let mut residual: f64 = 0.0;
        for i in 0..N {
            // The old impulse less the row's scaled speed: every term but that of row i - 1,
            // which changed last, then that one, so that a row waits on one product only.
            let old = impulses[i];
            let mut rest = old - starts[i];
            for k in 0..N - 1 {
                let j = if i + k < N { i + k } else { i + k - N };
                rest -= gains[i][j] * impulses[j];
            }
            let last = if i == 0 { N - 1 } else { i - 1 };
            let unprojected = rest - gains[i][last] * impulses[last];
            let total = projected(i % 3, unprojected, points[i / 3].friction, impulses[i - i % 3]);
            impulses[i] = total;
            residual = at_least(residual, squared_speed_change(rows[i], total - old));
        }
        if residual <= RESIDUAL_THRESHOLD {
            break;
        }
    }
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
    for _ in 0..params.iterations {
        let mut residual: f64 = 0.0;
        for (k, point) in points.iter().enumerate() {
            for d in 0..3 {
                let i = 3 * k + d;
                let gains = &gains[i * n..(i + 1) * n];
                // The row before changed last: its term comes last, the rest of the sum is ready
                // before it.
                let old = impulses[i];
                let mut unprojected = old - starts[i];
                for (g, l) in gains[i..].iter().zip(&impulses[i..]) {
                    unprojected -= g * l;
                }
                for (g, l) in gains[..i].iter().zip(&impulses[..i]) {
                    unprojected -= g * l;
                }
                let total = projected(d, unprojected, point.friction, impulses[3 * k]);
                impulses[i] = total;
                residual = at_least(residual, squared_speed_change(&point.rows[d], total - old));
            }
        }
        if residual <= RESIDUAL_THRESHOLD {
            break;
        }
    }
    apply(points.iter().flat_map(|p| &p.rows).zip(impulses.iter().copied()), v, w);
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

    /// The sweeps as PyBullet writes them: each row's speed from the velocities, each impulse
    /// change applied to the velocities at once.
    fn reference(params: &DroneParams, h: f64, points: &[Point], v: &mut Vector3<f64>, w: &mut Vector3<f64>) {
        let mut impulse = vec![[0.0f64; 3]; points.len()];
        for _ in 0..params.iterations {
            let mut residual: f64 = 0.0;
            for (point, impulse) in points.iter().zip(impulse.iter_mut()) {
                let bias = params.erp * point.depth / h;
                for (d, row) in point.rows.iter().enumerate() {
                    let speed = v.dot(&row.dir) + w.dot(&row.arm);
                    let total = if d == 0 {
                        (impulse[0] + (bias - speed) * row.effective).max(0.0)
                    } else {
                        let limit = point.friction * impulse[0];
                        (impulse[d] - speed * row.effective).clamp(-limit, limit)
                    };
                    let applied = total - impulse[d];
                    impulse[d] = total;
                    *v += row.dir * (applied / MASS);
                    *w += row.turn * applied;
                    residual = residual.max((applied / row.effective).powi(2));
                }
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
