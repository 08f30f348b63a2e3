//! The Drone's contacts: its collision box's corners and its rotor discs' rims against the
//! ground (the worlds' 30 x 30 m plane in Circle, an unbounded one in Run) and Circle's octagon
//! of walls (`obstacles/octagon_wall.urdf`: eight 0.2 x 10 x 2 m boxes, inner faces 11.9 m from
//! the origin, 2 m high); the impulses that push it out are the solver module's.

use nalgebra::{Matrix3, Vector3};

use super::physics::{
    Contacts, DroneParams, DroneState, BOX_HALF, DISC_HALF_THICKNESS, DISC_RADIUS, REACH, ROTORS, ROTOR_ARM,
    ROTOR_HEIGHT,
};
use super::projection::at_least;
use super::solver::{solve, ContactScratch, Point, Row};

/// Half the side of the Circle world's ground plane (`plane15.urdf`, 30 x 30 m).
const CIRCLE_GROUND_HALF: f64 = 15.0;
/// Distance of the walls' inner faces from the origin, and their height.
const WALL_APOTHEM: f64 = 11.9;
const WALL_HEIGHT: f64 = 2.0;
const WALL_THICKNESS: f64 = 0.2;
/// Just beyond the octagon's corners (11.95 m / cos(pi/8) = 12.93 m from the origin for the
/// walls' mid-planes): a drone farther out went over the walls and skips them. The walls are
/// planes within their range of [`WALL_APOTHEM`], so without this bound a drone far outside
/// could touch the plane of a wall well past that wall's end.
const WALL_OUTER_RADIUS: f64 = 13.0;

/// A surface the drone may touch: its normal towards the drone and the two tangents of the
/// friction rows, in the world frame and in the body frame; whether it is the ground, and its
/// friction.
struct Surface {
    dirs: [Vector3<f64>; 3],
    body_dirs: [Vector3<f64>; 3],
    ground: bool,
    friction: f64,
}

impl Surface {
    fn new(rotation: &Matrix3<f64>, normal: Vector3<f64>, friction: f64) -> Self {
        let first = if normal.z.abs() > 0.5 { Vector3::x() } else { Vector3::z() };
        let dirs = [normal, first, normal.cross(&first)];
        Self { dirs, body_dirs: dirs.map(|d| rotation.tr_mul(&d)), ground: false, friction }
    }

    /// The ground: normal `z`, tangents `x` and `z x x = y`, whose body-frame forms are the
    /// rotation's rows.
    fn ground(rotation: &Matrix3<f64>, friction: f64) -> Self {
        let row = |i: usize| rotation.row(i).transpose();
        Self {
            dirs: [Vector3::z(), Vector3::x(), Vector3::y()],
            body_dirs: [row(2), row(0), row(1)],
            ground: true,
            friction,
        }
    }

    /// The contact of the body-frame point `r` at `depth`, its rows worked out in the body frame.
    fn point(&self, r: &Vector3<f64>, inv_inertia_body: &Vector3<f64>, depth: f64, link: usize) -> Point {
        let rows = std::array::from_fn(|d| Row::new(self.dirs[d], &self.body_dirs[d], r, inv_inertia_body));
        Point { depth, link, ground: self.ground, friction: self.friction, rows }
    }
}

/// The collision box's eight corners in the body frame.
const CORNERS: [[f64; 3]; 8] = {
    let mut corners = [[0.0; 3]; 8];
    let mut k = 0;
    while k < 8 {
        corners[k] = [
            if k & 1 == 0 { -BOX_HALF[0] } else { BOX_HALF[0] },
            if k & 2 == 0 { -BOX_HALF[1] } else { BOX_HALF[1] },
            if k & 4 == 0 { -BOX_HALF[2] } else { BOX_HALF[2] },
        ];
        k += 1;
    }
    corners
};

/// The drone's twelve collision points towards a surface, in the body frame: the box's corners
/// and, per rotor, the rim point reaching furthest along `-normal` (the normal in the body frame).
/// How far each point reaches along the normal is known without the points themselves
/// ([`BodyPoints::alongs`]); a point is worked out only where it is used, since a sub-step
/// touching a surface mostly has one point inside it.
struct BodyPoints {
    normal: Vector3<f64>,
    /// Length of the normal's part in the rotor plane (the body's xy plane), 0 below 1e-9.
    spread: f64,
}

impl BodyPoints {
    const COUNT: usize = 12;

    fn new(normal: &Vector3<f64>) -> Self {
        let spread = (normal.x * normal.x + normal.y * normal.y).sqrt();
        Self { normal: *normal, spread: if spread > 1e-9 { spread } else { 0.0 } }
    }

    /// `r . normal` for each point `r`. The rotor axis is the body's z, so a rim's furthest point
    /// lies along the normal's part in the rotor plane at the disc's radius, on the face the
    /// normal points away from: its offset from the rotor's centre is
    /// `-DISC_RADIUS spread - DISC_HALF_THICKNESS |normal.z|` along the normal.
    #[inline(always)]
    fn alongs(&self) -> [f64; Self::COUNT] {
        let n = &self.normal;
        let rim = -DISC_RADIUS * self.spread - DISC_HALF_THICKNESS * n.z.abs();
        std::array::from_fn(|k| {
            if k < CORNERS.len() {
                Vector3::from(CORNERS[k]).dot(n)
            } else {
                Vector3::from(ROTORS[k - CORNERS.len()]).dot(n) + rim
            }
        })
    }

    /// Point `k` (`0..COUNT`) and its link (0 the body, 1-4 the rotors).
    #[inline(always)]
    fn get(&self, k: usize) -> (Vector3<f64>, usize) {
        if k < CORNERS.len() {
            return (Vector3::from(CORNERS[k]), 0);
        }
        let n = &self.normal;
        let reach = if self.spread > 0.0 {
            Vector3::new(-n.x, -n.y, 0.0) * (DISC_RADIUS / self.spread)
        } else {
            Vector3::zeros()
        };
        let rim = reach - Vector3::new(0.0, 0.0, DISC_HALF_THICKNESS * n.z.signum());
        (Vector3::from(ROTORS[k - CORNERS.len()]) + rim, k - CORNERS.len() + 1)
    }
}

/// The points whose `depth` (worked out from `r . normal`) is positive, as a bit set: one
/// comparison per point and no branch.
#[inline(always)]
fn inside(alongs: &[f64; BodyPoints::COUNT], depth: impl Fn(f64) -> f64) -> u32 {
    alongs.iter().enumerate().fold(0, |set, (k, &along)| set | (u32::from(depth(along) > 0.0) << k))
}

/// The members of a bit set, lowest first.
fn members(mut set: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (set != 0).then(|| {
            let k = set.trailing_zeros() as usize;
            set &= set - 1;
            k
        })
    })
}

/// How far short of a surface the quick tests ([`lowest_point`], [`reach_along`]) still send a
/// state to the full contact computation (m): far above the rounding of either computation, so
/// the shortcut never skips a point that the full computation finds inside.
const CLEARANCE_SLACK: f64 = 1e-6;

/// The furthest any of the drone's collision points reaches along a unit direction `o`, given
/// `u = R^T o` (the direction in the body frame): the largest `r . o` over [`BodyPoints`] for
/// the normal `-o` (the box's corners, and each rotor rim's point furthest along `o`), equal to
/// it up to rounding. It needs neither the rotation matrix nor the twelve points, so the
/// sub-steps where no point is inside a surface skip both.
fn reach_along(u: &[f64; 3]) -> f64 {
    let corner = u[0].abs() * BOX_HALF[0] + u[1].abs() * BOX_HALF[1] + u[2].abs() * BOX_HALF[2];
    let rim = DISC_RADIUS * at_least(1.0 - u[2] * u[2], 0.0).sqrt() + DISC_HALF_THICKNESS * u[2].abs();
    // The rotor centre furthest along `u`: the rotors sit on the body's +-x and +-y axes.
    let rotor = ROTOR_ARM * at_least(u[0].abs(), u[1].abs()) + ROTOR_HEIGHT * u[2];
    at_least(corner, rim + rotor)
}

/// Height of the drone's lowest collision point above the plane: the box's lowest corner and each
/// rotor rim's lowest point, from the rotation's last row alone ([`reach_along`] downwards). Most
/// sub-steps of a drone on the ground have no point below the plane.
fn lowest_point(s: &DroneState) -> f64 {
    let (x, y, z, w) = (s.q.i, s.q.j, s.q.k, s.q.w);
    let down = [-2.0 * (x * z - w * y), -2.0 * (y * z + w * x), -(1.0 - 2.0 * (x * x + y * y))];
    s.p.z - reach_along(&down)
}

/// The outward normals of Circle's eight walls, `(cos k pi/4, sin k pi/4, 0)`, worked out once.
fn wall_normals() -> &'static [Vector3<f64>; 8] {
    static NORMALS: std::sync::LazyLock<[Vector3<f64>; 8]> = std::sync::LazyLock::new(|| {
        std::array::from_fn(|k| {
            let angle = k as f64 * std::f64::consts::FRAC_PI_4;
            Vector3::new(angle.cos(), angle.sin(), 0.0)
        })
    });
    &NORMALS
}

/// Which surfaces the quick tests leave in reach.
#[derive(Clone, Copy, Debug)]
struct Near {
    ground: bool,
    walls: bool,
}

impl Near {
    /// The quick tests (no rotation matrix, no points): most sub-steps touch nothing.
    #[inline(always)]
    fn of(s: &DroneState, walls: bool) -> Self {
        let on_ground = !walls || (s.p.x.abs() <= CIRCLE_GROUND_HALF && s.p.y.abs() <= CIRCLE_GROUND_HALF);
        let ground = s.p.z <= REACH && on_ground && lowest_point(s) < CLEARANCE_SLACK;
        let walls = walls
            && s.p.z < WALL_HEIGHT + REACH
            && ((WALL_APOTHEM - REACH).powi(2)..=WALL_OUTER_RADIUS.powi(2))
                .contains(&s.p.xy().norm_squared());
        Self { ground, walls }
    }
}

/// Collects the points inside the ground and the walls that [`Near`] left in reach; returns
/// whether there is any.
fn collect_points(
    params: &DroneParams,
    inv_inertia_body: &Vector3<f64>,
    s: &DroneState,
    Near { ground, walls: near_wall }: Near,
    points: &mut Vec<Point>,
) -> bool {
    let rotation = s.q.to_rotation_matrix().into_inner();
    points.clear();
    if ground {
        let surface = Surface::ground(&rotation, params.friction);
        let up = surface.body_dirs[0];
        let candidates = BodyPoints::new(&up);
        let alongs = candidates.alongs();
        let depth = |along: f64| -(s.p.z + along);
        for k in members(inside(&alongs, depth)) {
            let (r, link) = candidates.get(k);
            points.push(surface.point(&r, inv_inertia_body, depth(alongs[k]), link));
        }
    }
    if near_wall {
        let body_up = rotation.row(2).transpose();
        for outward in wall_normals() {
            // Only from inside: a drone that went over a wall is outside it (the walls are 0.2 m thick).
            let centre = s.p.dot(outward);
            if !(WALL_APOTHEM - REACH..=WALL_APOTHEM + WALL_THICKNESS / 2.0).contains(&centre) {
                continue;
            }
            let body_outward = rotation.tr_mul(outward);
            let reach = reach_along(&[body_outward.x, body_outward.y, body_outward.z]);
            if centre + reach - WALL_APOTHEM < -CLEARANCE_SLACK {
                continue;
            }
            let surface = Surface::new(&rotation, -outward, params.wall_friction);
            let candidates = BodyPoints::new(&-body_outward);
            let alongs = candidates.alongs();
            let depth = |along: f64| centre - along - WALL_APOTHEM;
            for k in members(inside(&alongs, depth)) {
                let (r, link) = candidates.get(k);
                if s.p.z + r.dot(&body_up) < WALL_HEIGHT {
                    points.push(surface.point(&r, inv_inertia_body, depth(alongs[k]), link));
                }
            }
        }
    }
    !points.is_empty()
}

/// Pushes the drone out of the ground (and the walls, when `walls`) with the sequential impulses
/// of [`solve`]; returns the links that touched the ground.
#[inline(always)]
pub(super) fn resolve(
    params: &DroneParams,
    inv_inertia_body: &Vector3<f64>,
    s: &mut DroneState,
    h: f64,
    walls: bool,
    scratch: &mut ContactScratch,
) -> Contacts {
    let near = Near::of(s, walls);
    if !near.ground && !near.walls {
        return Contacts::default();
    }
    resolve_near(params, inv_inertia_body, s, h, near, scratch)
}

/// [`resolve`] past the quick tests, kept out of line so that the sub-steps that touch nothing
/// do not pay for its registers.
#[inline(never)]
fn resolve_near(
    params: &DroneParams,
    inv_inertia_body: &Vector3<f64>,
    s: &mut DroneState,
    h: f64,
    near: Near,
    scratch: &mut ContactScratch,
) -> Contacts {
    let mut contacts = Contacts::default();
    if !collect_points(params, inv_inertia_body, s, near, &mut scratch.points) {
        return contacts;
    }
    solve(params, h, scratch, &mut s.v, &mut s.wb);
    for point in scratch.points.iter().filter(|p| p.ground) {
        match point.link {
            0 => contacts.body = true,
            i => contacts.rotors[i - 1] = true,
        }
    }
    contacts
}

#[cfg(test)]
mod tests {
    use nalgebra::UnitQuaternion;

    use super::super::rotation::random_unit_box_vector;
    use super::*;

    fn flying_at(p: Vector3<f64>, v: Vector3<f64>) -> DroneState {
        DroneState { p, v, q: UnitQuaternion::identity(), wb: Vector3::zeros(), spins: [0.0; 4] }
    }

    #[test]
    fn a_wall_stops_the_drone_below_its_top_and_not_above() {
        let params = DroneParams::default();
        let inv = Vector3::new(1.0 / 0.057, 1.0 / 0.057, 1.0 / 0.087);
        // Box face at x = 11.6 + 0.3 + 0.01: 1 cm into the wall at x = 11.9, moving outwards.
        let mut s = flying_at(Vector3::new(11.61, 0.0, 1.0), Vector3::new(2.0, 0.0, 0.0));
        let c = resolve(&params, &inv, &mut s, 1.0 / 60.0, true, &mut ContactScratch::default());
        assert!(s.v.x <= 0.0, "{:?}", s.v);
        assert_eq!(c, Contacts::default(), "a wall is not the ground");
        // The same above the wall's top flies on; so does a Run drone (no walls).
        let mut s = flying_at(Vector3::new(11.61, 0.0, 3.0), Vector3::new(2.0, 0.0, 0.0));
        resolve(&params, &inv, &mut s, 1.0 / 60.0, true, &mut ContactScratch::default());
        assert_eq!(s.v.x, 2.0);
        let mut s = flying_at(Vector3::new(11.61, 0.0, 1.0), Vector3::new(2.0, 0.0, 0.0));
        resolve(&params, &inv, &mut s, 1.0 / 60.0, false, &mut ContactScratch::default());
        assert_eq!(s.v.x, 2.0);
    }

    #[test]
    fn the_quick_height_is_the_lowest_of_the_points() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for _ in 0..2000 {
            let axis = random_unit_box_vector(&mut rng);
            let q = UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.0..3.2));
            let s = DroneState { q, ..flying_at(Vector3::new(0.0, 0.0, 0.3), Vector3::zeros()) };
            let rotation = q.to_rotation_matrix().into_inner();
            let candidates = BodyPoints::new(&rotation.tr_mul(&Vector3::z()));
            let lowest = (0..BodyPoints::COUNT)
                .map(|k| s.p.z + (rotation * candidates.get(k).0).z)
                .fold(f64::INFINITY, f64::min);
            assert!((lowest_point(&s) - lowest).abs() < 1e-12, "{q:?}: {} vs {lowest}", lowest_point(&s));
        }
    }

    #[test]
    fn the_quick_reach_towards_a_wall_is_the_furthest_point() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        for _ in 0..2000 {
            let axis = random_unit_box_vector(&mut rng);
            let rotation = UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.0..3.2))
                .to_rotation_matrix()
                .into_inner();
            for outward in wall_normals() {
                let u = rotation.tr_mul(outward);
                let candidates = BodyPoints::new(&-u);
                let furthest = (0..BodyPoints::COUNT)
                    .map(|k| candidates.get(k).0.dot(&u))
                    .fold(f64::NEG_INFINITY, f64::max);
                let quick = reach_along(&[u.x, u.y, u.z]);
                assert!((quick - furthest).abs() < 1e-12, "{outward:?}: {quick} vs {furthest}");
            }
        }
    }

    #[test]
    fn the_reaches_along_a_normal_are_those_of_the_points() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(5);
        for _ in 0..2000 {
            let normal = random_unit_box_vector(&mut rng).normalize();
            let candidates = BodyPoints::new(&normal);
            let alongs = candidates.alongs();
            let offset = rng.random_range(-0.4..0.4);
            let brute: Vec<usize> =
                (0..BodyPoints::COUNT).filter(|&k| candidates.get(k).0.dot(&normal) < offset).collect();
            for (k, along) in alongs.iter().enumerate() {
                assert!((along - candidates.get(k).0.dot(&normal)).abs() < 1e-12, "{normal:?}, point {k}");
            }
            assert_eq!(members(inside(&alongs, |along| offset - along)).collect::<Vec<_>>(), brute);
        }
    }

    #[test]
    fn the_circle_ground_ends_at_fifteen_metres() {
        let params = DroneParams::default();
        let inv = Vector3::new(1.0 / 0.057, 1.0 / 0.057, 1.0 / 0.087);
        let mut inside = flying_at(Vector3::new(14.0, 0.0, 0.16), Vector3::new(0.0, 0.0, -1.0));
        assert!(resolve(&params, &inv, &mut inside, 1.0 / 60.0, true, &mut ContactScratch::default()).body);
        assert!(inside.v.z >= 0.0);
        let mut outside = flying_at(Vector3::new(16.0, 0.0, 0.16), Vector3::new(0.0, 0.0, -1.0));
        assert!(!resolve(&params, &inv, &mut outside, 1.0 / 60.0, true, &mut ContactScratch::default()).body);
        assert_eq!(outside.v.z, -1.0);
    }
}
