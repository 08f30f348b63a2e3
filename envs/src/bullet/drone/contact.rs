//! The Drone's contacts: its collision box's corners and its rotor discs' rims against the
//! ground (the worlds' 30 x 30 m plane in Circle, an unbounded one in Run) and Circle's octagon
//! of walls (`obstacles/octagon_wall.urdf`: eight 0.2 x 10 x 2 m boxes, inner faces 11.9 m from
//! the origin, 2 m high), solved by sequential impulses.

use nalgebra::{Matrix3, Vector3};

use super::physics::{
    Contacts, DroneParams, DroneState, BOX_HALF, DISC_HALF_THICKNESS, DISC_RADIUS, MASS, REACH, ROTORS,
};

/// Half the side of the Circle world's ground plane (`plane15.urdf`, 30 x 30 m).
const CIRCLE_GROUND_HALF: f64 = 15.0;
/// Distance of the walls' inner faces from the origin, and their height.
const WALL_APOTHEM: f64 = 11.9;
const WALL_HEIGHT: f64 = 2.0;
const WALL_THICKNESS: f64 = 0.2;
/// One contact: the point's offset from the base, the surface normal pointing at the drone, the
/// penetration depth, the link (0 body, 1-4 rotors), whether the surface is the ground, the
/// surface's friction; then, per direction (normal, two tangents), the solver's [`Row`] and the
/// impulse accumulated so far.
#[derive(Clone, Copy, Debug)]
pub(super) struct Point {
    r: Vector3<f64>,
    normal: Vector3<f64>,
    depth: f64,
    link: usize,
    ground: bool,
    friction: f64,
    rows: [Row; 3],
    impulse: [f64; 3],
}

/// One direction of a contact for the sequential impulses: the direction `d`, its moment arm
/// `r x d` (the point's speed along `d` is `v . d + w . (r x d)`), the angular velocity change
/// of a unit impulse `I^-1 (r x d)` and the effective mass `1 / (1/m + (r x d) . I^-1 (r x d))`.
#[derive(Clone, Copy, Debug, Default)]
struct Row {
    dir: Vector3<f64>,
    arm: Vector3<f64>,
    turn: Vector3<f64>,
    effective: f64,
}

impl Point {
    fn new(
        r: Vector3<f64>,
        normal: Vector3<f64>,
        depth: f64,
        link: usize,
        ground: bool,
        friction: f64,
    ) -> Self {
        Self { r, normal, depth, link, ground, friction, rows: [Row::default(); 3], impulse: [0.0; 3] }
    }
}

/// The box's corners and, per rotor, the rim point reaching furthest along `-normal`.
fn body_points(rotation: &Matrix3<f64>, normal: &Vector3<f64>, mut visit: impl FnMut(Vector3<f64>, usize)) {
    for k in 0..8 {
        let corner = Vector3::new(
            if k & 1 == 0 { -BOX_HALF[0] } else { BOX_HALF[0] },
            if k & 2 == 0 { -BOX_HALF[1] } else { BOX_HALF[1] },
            if k & 4 == 0 { -BOX_HALF[2] } else { BOX_HALF[2] },
        );
        visit(rotation * corner, 0);
    }
    let axis = rotation * Vector3::z();
    let along = axis.dot(normal);
    let in_plane = -normal + axis * along;
    let reach = if in_plane.norm() > 1e-9 { DISC_RADIUS * in_plane.normalize() } else { Vector3::zeros() };
    for (i, r) in ROTORS.iter().enumerate() {
        visit(rotation * Vector3::from(*r) + reach - DISC_HALF_THICKNESS * along.signum() * axis, i + 1);
    }
}

/// How far short of a surface the quick tests ([`lowest_point`], [`reach_along`]) still send a
/// state to the full contact computation (m): far above the rounding of either computation, so
/// the shortcut never skips a point that the full computation finds inside.
const CLEARANCE_SLACK: f64 = 1e-6;

/// The furthest any of the drone's collision points reaches along a unit direction `o`, given
/// `u = R^T o` (the direction in the body frame): the largest `r . o` over [`body_points`] for
/// the normal `-o` (the box's corners, and each rotor rim's point furthest along `o`), equal to
/// it up to rounding. It needs neither the rotation matrix nor the twelve points, so the
/// sub-steps where no point is inside a surface skip both.
fn reach_along(u: &[f64; 3]) -> f64 {
    let corner = u[0].abs() * BOX_HALF[0] + u[1].abs() * BOX_HALF[1] + u[2].abs() * BOX_HALF[2];
    let rim = DISC_RADIUS * (1.0 - u[2] * u[2]).max(0.0).sqrt() + DISC_HALF_THICKNESS * u[2].abs();
    let rotor =
        ROTORS.iter().map(|r| -(u[0] * r[0] + u[1] * r[1] + u[2] * r[2])).fold(f64::INFINITY, f64::min);
    corner.max(rim - rotor)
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

/// Pushes the drone out of the ground (and the walls, when `walls`) with impulses: non-
/// penetration with an ERP bias, Coulomb friction, no restitution; returns the links that touched
/// the ground.
pub(super) fn resolve(
    params: &DroneParams,
    inv_inertia_body: &Vector3<f64>,
    s: &mut DroneState,
    h: f64,
    walls: bool,
    points: &mut Vec<Point>,
) -> Contacts {
    let mut contacts = Contacts::default();
    let near_wall = walls && s.p.z < WALL_HEIGHT + REACH && s.p.xy().norm() > WALL_APOTHEM - REACH;
    let on_ground = !walls || (s.p.x.abs() <= CIRCLE_GROUND_HALF && s.p.y.abs() <= CIRCLE_GROUND_HALF);
    let ground = s.p.z <= REACH && on_ground && lowest_point(s) < CLEARANCE_SLACK;
    if !ground && !near_wall {
        return contacts;
    }
    let rotation = s.q.to_rotation_matrix().into_inner();
    points.clear();
    if ground {
        body_points(&rotation, &Vector3::z(), |r, link| {
            let depth = -(s.p.z + r.z);
            if depth > 0.0 {
                points.push(Point::new(r, Vector3::z(), depth, link, true, params.friction));
            }
        });
    }
    if near_wall {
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
            body_points(&rotation, &-outward, |r, link| {
                let q = s.p + r;
                let depth = q.dot(outward) - WALL_APOTHEM;
                if depth > 0.0 && q.z < WALL_HEIGHT {
                    points.push(Point::new(r, -outward, depth, link, false, params.wall_friction));
                }
            });
        }
    }
    if points.is_empty() {
        return contacts;
    }
    let inv_inertia = rotation * Matrix3::from_diagonal(inv_inertia_body) * rotation.transpose();
    for point in points.iter_mut() {
        let first = if point.normal.z.abs() > 0.5 { Vector3::x() } else { Vector3::z() };
        let second = point.normal.cross(&first);
        for (row, dir) in point.rows.iter_mut().zip([point.normal, first, second]) {
            let arm = point.r.cross(&dir);
            let turn = inv_inertia * arm;
            *row = Row { dir, arm, turn, effective: 1.0 / (1.0 / MASS + arm.dot(&turn)) };
        }
    }
    // The sweeps are one chain of dependent updates (each row reads the velocity the previous
    // one changed), so each row keeps its latency short: the speed as two independent dot
    // products, the mass as a reciprocal.
    let inv_mass = 1.0 / MASS;
    for _ in 0..params.iterations {
        // Largest impulse change of the sweep: the sweeps stop once they no longer change.
        let mut change: f64 = 0.0;
        for point in points.iter_mut() {
            let bias = params.erp * point.depth / h;
            for (d, row) in point.rows.iter().enumerate() {
                let speed = s.v.dot(&row.dir) + s.w.dot(&row.arm);
                let total = if d == 0 {
                    (point.impulse[0] + (bias - speed) * row.effective).max(0.0)
                } else {
                    let limit = point.friction * point.impulse[0];
                    (point.impulse[d] - speed * row.effective).clamp(-limit, limit)
                };
                let applied = total - point.impulse[d];
                point.impulse[d] = total;
                s.v += row.dir * (applied * inv_mass);
                s.w += row.turn * applied;
                change = change.max(applied.abs());
            }
        }
        if change < 1e-9 {
            break;
        }
    }
    for point in points.iter().filter(|p| p.ground) {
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

    use super::super::physics::random_unit_box_vector;
    use super::*;

    fn flying_at(p: Vector3<f64>, v: Vector3<f64>) -> DroneState {
        DroneState { p, v, q: UnitQuaternion::identity(), w: Vector3::zeros(), spins: [0.0; 4] }
    }

    #[test]
    fn a_wall_stops_the_drone_below_its_top_and_not_above() {
        let params = DroneParams::default();
        let inv = Vector3::new(1.0 / 0.057, 1.0 / 0.057, 1.0 / 0.087);
        // Box face at x = 11.6 + 0.3 + 0.01: 1 cm into the wall at x = 11.9, moving outwards.
        let mut s = flying_at(Vector3::new(11.61, 0.0, 1.0), Vector3::new(2.0, 0.0, 0.0));
        let c = resolve(&params, &inv, &mut s, 1.0 / 60.0, true, &mut Vec::new());
        assert!(s.v.x <= 0.0, "{:?}", s.v);
        assert_eq!(c, Contacts::default(), "a wall is not the ground");
        // The same above the wall's top flies on; so does a Run drone (no walls).
        let mut s = flying_at(Vector3::new(11.61, 0.0, 3.0), Vector3::new(2.0, 0.0, 0.0));
        resolve(&params, &inv, &mut s, 1.0 / 60.0, true, &mut Vec::new());
        assert_eq!(s.v.x, 2.0);
        let mut s = flying_at(Vector3::new(11.61, 0.0, 1.0), Vector3::new(2.0, 0.0, 0.0));
        resolve(&params, &inv, &mut s, 1.0 / 60.0, false, &mut Vec::new());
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
            let mut lowest = f64::INFINITY;
            body_points(&rotation, &Vector3::z(), |r, _| lowest = lowest.min(s.p.z + r.z));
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
                let mut furthest = f64::NEG_INFINITY;
                body_points(&rotation, &-outward, |r, _| furthest = furthest.max(r.dot(outward)));
                let u = rotation.tr_mul(outward);
                let quick = reach_along(&[u.x, u.y, u.z]);
                assert!((quick - furthest).abs() < 1e-12, "{outward:?}: {quick} vs {furthest}");
            }
        }
    }

    #[test]
    fn the_circle_ground_ends_at_fifteen_metres() {
        let params = DroneParams::default();
        let inv = Vector3::new(1.0 / 0.057, 1.0 / 0.057, 1.0 / 0.087);
        let mut inside = flying_at(Vector3::new(14.0, 0.0, 0.16), Vector3::new(0.0, 0.0, -1.0));
        assert!(resolve(&params, &inv, &mut inside, 1.0 / 60.0, true, &mut Vec::new()).body);
        assert!(inside.v.z >= 0.0);
        let mut outside = flying_at(Vector3::new(16.0, 0.0, 0.16), Vector3::new(0.0, 0.0, -1.0));
        assert!(!resolve(&params, &inv, &mut outside, 1.0 / 60.0, true, &mut Vec::new()).body);
        assert_eq!(outside.v.z, -1.0);
    }
}
