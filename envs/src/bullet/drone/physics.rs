//! The Drone's rigid-body dynamics: rotor thrust, PyBullet's damping, the rotors' reaction and
//! gyroscopic torques, and box and rotor-disc contacts with the ground plane.

use nalgebra::{UnitQuaternion, Vector3};

use super::rotation::rotation_by;

/// Gravity (m/s^2).
const GRAVITY: f64 = 9.81;
/// Mass of the body box link `base_link_inertia` (kg).
const BODY_MASS: f64 = 1.4;
/// Mass of one rotor link (kg).
const ROTOR_MASS: f64 = 0.005;
/// Total mass: body, four rotors and the 1e-6 kg base link (kg).
pub(crate) const MASS: f64 = BODY_MASS + 4.0 * ROTOR_MASS + 1e-6;
/// Principal inertia of the body link as PyBullet computes it from the collision box
/// (0.6 x 0.6 x 0.34 m after the URDF's x2 scaling; the URDF inertia is not used).
const BODY_INERTIA: [f64; 3] = [0.055_486_666_666_666_64, 0.055_486_666_666_666_64, 0.084];
/// Principal inertia of one rotor link, as PyBullet computes it (axis z is the spin axis).
const ROTOR_INERTIA: [f64; 3] = [1.335_883_279_898e-4, 1.335_883_279_898e-4, 2.669_633_226_548e-4];
/// Length of the rotor arms (the URDF's `0.17 m`, x2) and the rotors' height above the base (m).
pub(super) const ROTOR_ARM: f64 = 0.34;
pub(super) const ROTOR_HEIGHT: f64 = 0.02;
/// Rotor joint origins in the body frame, rotors 0..3: along `+x`, `-y`, `-x`, `+y`.
pub(super) const ROTORS: [[f64; 3]; 4] = [
    [ROTOR_ARM, 0.0, ROTOR_HEIGHT],
    [0.0, -ROTOR_ARM, ROTOR_HEIGHT],
    [-ROTOR_ARM, 0.0, ROTOR_HEIGHT],
    [0.0, ROTOR_ARM, ROTOR_HEIGHT],
];
/// Spin directions (+1 counter-clockwise).
pub(crate) const DIRECTIONS: [f64; 4] = [1.0, -1.0, 1.0, -1.0];
/// Half extents of the collision box (m).
pub(super) const BOX_HALF: [f64; 3] = [0.3, 0.3, 0.17];
/// Above this height no point of the drone can reach the plane (m): the rotor rims are at most
/// 0.34 + 0.28 + 0.02 m from the base.
pub(super) const REACH: f64 = 0.7;
/// Rotor disc radius and half thickness (m).
pub(super) const DISC_RADIUS: f64 = 0.28;
pub(super) const DISC_HALF_THICKNESS: f64 = 0.005;
/// Propeller constants of `Drone.calculate_thrust_force` (bullet-safety-gym `envs/agents.py`).
const PROP_RADIUS: f64 = 0.14;
const PROP_PITCH: f64 = 4.7 * 0.0254;
const K1: f64 = 1.0 / 3.29546;
const K2: f64 = 1.5;
const AIR_DENSITY: f64 = 1.225;
/// The rotors' commanded speed is `hover * (1 + ACTION_RANGE a)`.
const ACTION_RANGE: f64 = 0.1;

/// Coefficients that the source does not fix, fitted on the real simulator (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DroneParams {
    /// PyBullet's multibody damping: force `-m v (k + k |v|)`, torque `-I w (k + k |w|)` per
    /// link (Bullet's defaults `linearDamping = angularDamping = 0.04`).
    pub linear_damping: f64,
    /// See `linear_damping`.
    pub angular_damping: f64,
    /// Share of the rotors' change of spin momentum that reaches the body at once (fitted).
    pub reaction_share: f64,
    /// Extra roll and pitch damping of Bullet's integration of the spinning rotors:
    /// `kappa h s^2` per second for a sub-step `h` and mean squared rotor speed `s^2` (fitted).
    pub spin_damping: f64,
    /// Coulomb friction of the body and rotors on the plane (0.5 x 0.8, Bullet multiplies).
    pub friction: f64,
    /// Coulomb friction on Circle's walls (0.5 x 0.5).
    pub wall_friction: f64,
    /// Share of a penetration removed per sub-step (`setDefaultContactERP(0.9)`).
    pub erp: f64,
    /// Sequential-impulse sweeps per sub-step (PyBullet's `numSolverIterations`, 5).
    pub iterations: usize,
}

impl Default for DroneParams {
    fn default() -> Self {
        Self {
            linear_damping: 0.04,
            angular_damping: 0.04,
            reaction_share: 0.6,
            spin_damping: 2.05e-5,
            friction: 0.4,
            wall_friction: 0.25,
            erp: 0.9,
            iterations: 5,
        }
    }
}

/// Physical state of the drone: position, velocity and orientation in the world frame, the
/// angular velocity in the body frame (what the dynamics and the contacts work with; PyBullet's
/// world-frame one, which the observation reports, is [`DroneState::world_angular_velocity`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DroneState {
    pub p: Vector3<f64>,
    pub v: Vector3<f64>,
    pub q: UnitQuaternion<f64>,
    pub wb: Vector3<f64>,
    /// Rotor speeds relative to the body (rad/s, signed).
    pub spins: [f64; 4],
}

impl DroneState {
    /// The angular velocity in the world frame.
    pub fn world_angular_velocity(&self) -> Vector3<f64> {
        self.q * self.wb
    }
}

/// Which links touched the ground during the last sub-step (the agent's
/// `rotor_ground_contact`: the body box and each rotor disc).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Contacts {
    pub body: bool,
    pub rotors: [bool; 4],
}

impl Contacts {
    /// The reward's ground-collision penalty: the number of links in contact.
    pub fn count(&self) -> f64 {
        f64::from(u8::from(self.body)) + self.rotors.iter().map(|&c| f64::from(u8::from(c))).sum::<f64>()
    }
}

/// Rotor speed at which the four rotors carry the drone's weight (`get_stationary_joint_velocity`).
pub(crate) fn hover_speed() -> f64 {
    let area = std::f64::consts::PI * PROP_RADIUS * PROP_RADIUS;
    let diameter = 2.0 * PROP_RADIUS;
    let per_rotor = MASS * GRAVITY / 4.0;
    (std::f64::consts::TAU / PROP_PITCH)
        * (per_rotor / (AIR_DENSITY * area) * (PROP_PITCH / (K1 * diameter)).powf(K2)).sqrt()
}

/// Inertia of the whole drone about the base origin, body frame (diagonal).
fn total_inertia() -> Vector3<f64> {
    let mut i = Vector3::from(BODY_INERTIA) + 4.0 * Vector3::from(ROTOR_INERTIA);
    for r in ROTORS {
        i += ROTOR_MASS
            * Vector3::new(r[1] * r[1] + r[2] * r[2], r[0] * r[0] + r[2] * r[2], r[0] * r[0] + r[1] * r[1]);
    }
    i
}

/// `-I w (k + k |w|)`, elementwise for a diagonal inertia.
fn damping(inertia: &Vector3<f64>, w: &Vector3<f64>, k: f64) -> Vector3<f64> {
    -inertia.component_mul(w) * (k + k * w.norm())
}

/// The factor of `u^2 - u v0` in the thrust (N s^2 / m^2).
fn thrust_gain() -> f64 {
    let area = std::f64::consts::PI * PROP_RADIUS * PROP_RADIUS;
    AIR_DENSITY * area * (K1 * 2.0 * PROP_RADIUS / PROP_PITCH).powf(K2)
}

/// The Drone's dynamics with its constants worked out once.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct DroneModel {
    params: DroneParams,
    hover: f64,
    thrust_gain: f64,
    inertia: Vector3<f64>,
    inv_inertia: Vector3<f64>,
}

impl DroneModel {
    pub(crate) fn new(params: DroneParams) -> Self {
        let inertia = total_inertia();
        Self {
            params,
            hover: hover_speed(),
            thrust_gain: thrust_gain(),
            inertia,
            inv_inertia: inertia.map(|x| 1.0 / x),
        }
    }

    /// The hover speed (rad/s).
    pub(crate) fn hover(&self) -> f64 {
        self.hover
    }

    /// Thrust of a rotor at `speed` (rad/s) with inflow `v0` along the rotor axis (N).
    fn thrust(&self, speed: f64, v0: f64) -> f64 {
        let u = speed * (PROP_PITCH / std::f64::consts::TAU);
        self.thrust_gain * (u * u - u * v0)
    }

    /// Advances the state by one environment step of `dt` in `substeps`, the rotors commanded
    /// by the clipped action, inside Circle's octagon of walls when `walls`; returns the ground
    /// contacts of the last sub-step.
    pub(crate) fn step(
        &self,
        s: &mut DroneState,
        action: &[f64; 4],
        dt: f64,
        substeps: usize,
        walls: bool,
        scratch: &mut super::solver::ContactScratch,
    ) -> Contacts {
        let (hover, inertia, p) = (self.hover, self.inertia, &self.params);
        let rotor_inertia = Vector3::from(ROTOR_INERTIA);
        let up = s.q * Vector3::z();
        let v0 = s.v.dot(&up);
        // The commanded speeds, reached within the first sub-step (the motors' 23.4 N m limit is
        // far above what a change of 10 % needs); the thrust uses them, as the source does, and
        // is applied as a world-frame force frozen for the whole step (PyBullet converts a
        // LINK_FRAME force to the world frame when it is applied).
        let mut thrusts = [0.0; 4];
        let mut spin_change = 0.0;
        for i in 0..4 {
            let target = DIRECTIONS[i] * hover * (1.0 + ACTION_RANGE * action[i]);
            thrusts[i] = self.thrust(target * DIRECTIONS[i], v0);
            spin_change += target - s.spins[i];
            s.spins[i] = target;
        }
        s.wb.z -= p.reaction_share * ROTOR_INERTIA[2] * spin_change / inertia.z;
        let spin_momentum = ROTOR_INERTIA[2] * s.spins.iter().sum::<f64>();
        let mean_square_spin = s.spins.iter().map(|x| x * x).sum::<f64>() / 4.0;
        let total_force = up * thrusts.iter().sum::<f64>();
        let arm: Vector3<f64> = ROTORS.iter().zip(&thrusts).map(|(r, f)| Vector3::from(*r) * *f).sum();
        let h = dt / substeps as f64;
        let mut contacts = Contacts::default();
        // The angular velocity stays in the body frame: PyBullet's world-frame update
        // `q <- exp(h w) q` is `q <- q exp(h w_b)` with `w_b = q^-1 w`.
        for _ in 0..substeps {
            let wb = s.wb;
            // The thrusts are parallel (all along the step's initial up vector), so their moment
            // is the thrust-weighted arm crossed with that direction in the body frame.
            let mut torque = arm.cross(&s.q.inverse_transform_vector(&up));
            torque += damping(&Vector3::from(BODY_INERTIA), &wb, p.angular_damping);
            // Each rotor's damping `-I_r (w_b + s_i z) k (1 + |w_b + s_i z|)`, summed over the
            // rotors: `-I_r (w_b sum_i f_i + z sum_i s_i f_i)` with `f_i = k (1 + |w_b + s_i z|)`.
            let across = wb.x * wb.x + wb.y * wb.y;
            let (mut sum_f, mut sum_spin_f) = (0.0, 0.0);
            for &spin in &s.spins {
                let f =
                    p.angular_damping + p.angular_damping * (across + (wb.z + spin) * (wb.z + spin)).sqrt();
                sum_f += f;
                sum_spin_f += spin * f;
            }
            torque -= rotor_inertia.component_mul(&(wb * sum_f + Vector3::new(0.0, 0.0, sum_spin_f)));
            let momentum = inertia.component_mul(&wb) + Vector3::new(0.0, 0.0, spin_momentum);
            let mut wdot = (torque - wb.cross(&momentum)).component_mul(&self.inv_inertia);
            let extra = p.spin_damping * h * mean_square_spin;
            wdot.x -= extra * wb.x;
            wdot.y -= extra * wb.y;
            let drag =
                -(BODY_MASS + 4.0 * ROTOR_MASS) * s.v * (p.linear_damping + p.linear_damping * s.v.norm());
            let force = total_force + drag - Vector3::new(0.0, 0.0, MASS * GRAVITY);
            s.v += force * (h / MASS);
            s.wb = wb + h * wdot;
            contacts = super::contact::resolve(&self.params, &self.inv_inertia, s, h, walls, scratch);
            s.p += h * s.v;
            s.q *= rotation_by(&(s.wb * h));
        }
        contacts
    }
}

#[cfg(test)]
mod tests {
    use super::super::solver::ContactScratch;
    use super::*;

    fn at_rest_in_air() -> DroneState {
        let hover = hover_speed();
        DroneState {
            p: Vector3::new(0.0, 0.0, 5.0),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            wb: Vector3::zeros(),
            spins: DIRECTIONS.map(|d| d * hover),
        }
    }

    #[test]
    fn hover_speed_is_the_source_value() {
        // bullet-safety-gym's docstring: 4407.2195 RPM.
        assert!((hover_speed() * 60.0 / std::f64::consts::TAU - 4407.22).abs() < 0.05);
    }

    #[test]
    fn zero_action_hovers_and_full_action_climbs_at_a_fifth_of_g() {
        let params = DroneModel::new(DroneParams::default());
        let mut s = at_rest_in_air();
        params.step(&mut s, &[0.0; 4], 1.0 / 60.0, 2, false, &mut ContactScratch::default());
        assert!(s.v.norm() < 1e-9 && s.wb.norm() < 1e-9);
        let mut s = at_rest_in_air();
        params.step(&mut s, &[1.0; 4], 1.0 / 60.0, 2, false, &mut ContactScratch::default());
        // (1.1^2 - 1) g = 2.06 m/s^2 (the real simulator: 2.06).
        assert!((s.v.z * 60.0 - 0.21 * GRAVITY).abs() < 0.01, "{}", s.v.z * 60.0);
    }

    #[test]
    fn resting_on_the_ground_stays_there() {
        let params = DroneModel::new(DroneParams::default());
        let mut s = DroneState { p: Vector3::new(0.0, 0.0, 0.17), spins: [0.0; 4], ..at_rest_in_air() };
        let mut touched = false;
        for _ in 0..30 {
            touched |=
                params.step(&mut s, &[-1.0; 4], 1.0 / 60.0, 2, false, &mut ContactScratch::default()).body;
        }
        assert!(touched && (s.p.z - 0.17).abs() < 0.01 && s.v.norm() < 0.05, "{s:?}");
    }

    #[test]
    fn differential_thrust_rolls_and_opposed_spins_yaw() {
        let params = DroneModel::new(DroneParams::default());
        let mut s = at_rest_in_air();
        // More thrust on rotor 1 (-y) than rotor 3 (+y): a negative roll rate (the real
        // simulator: -0.072 after one step of [0, 1, 0, 0]).
        params.step(&mut s, &[0.0, 1.0, 0.0, 0.0], 1.0 / 60.0, 2, false, &mut ContactScratch::default());
        let w = s.world_angular_velocity();
        assert!((w.x + 0.072).abs() < 0.005, "{}", w.x);
        let mut s = at_rest_in_air();
        // Faster counter-clockwise rotors: the body turns clockwise (the real simulator: -0.74).
        params.step(&mut s, &[1.0, -1.0, 1.0, -1.0], 1.0 / 60.0, 2, false, &mut ContactScratch::default());
        assert!(s.world_angular_velocity().z < -0.1);
    }

    /// Free flight at 5 m against the real simulator (`scripts/fits/drone_probe.py` prints the
    /// real figures): rate decay with the rotors at hover, and the yaw of opposed rotor pairs.
    #[test]
    fn free_flight_matches_the_real_simulator() {
        let model = DroneModel::new(DroneParams::default());
        let decay = |w0: Vector3<f64>, dt: f64, substeps: usize, steps: usize| {
            // At rest the body and world frames agree.
            let mut s = DroneState { wb: w0, ..at_rest_in_air() };
            for _ in 0..steps {
                model.step(&mut s, &[0.0; 4], dt, substeps, false, &mut ContactScratch::default());
            }
            s.world_angular_velocity()
        };
        // (initial rate, task's step and sub-steps, steps, the real simulator's rate after 0.6 s)
        for (w0, dt, sub, steps, real) in [
            (Vector3::new(0.0, 0.3, 0.0), 1.0 / 60.0, 2, 36, Vector3::new(0.0, 0.2532, 0.0)),
            (Vector3::new(0.0, 0.3, 0.0), 0.1, 6, 6, Vector3::new(0.0, 0.2229, 0.0)),
            (Vector3::new(0.0, 2.0, 0.0), 0.1, 6, 6, Vector3::new(0.0, 1.4428, 0.0)),
            (Vector3::new(0.0, 0.0, 0.3), 1.0 / 60.0, 2, 36, Vector3::new(0.0, 0.0, 0.2219)),
        ] {
            let w = decay(w0, dt, sub, steps);
            assert!((w - real).norm() < 0.01, "{w0:?}: {w:?} vs the real {real:?}");
        }
        // Rotors at rest, then [1, -1, 1, -1] for four Run steps: the real yaw rates.
        let mut s = DroneState { spins: [0.0; 4], ..at_rest_in_air() };
        let real = [-0.7353, -1.0756, -1.4127, -1.7465];
        for want in real {
            model.step(&mut s, &[1.0, -1.0, 1.0, -1.0], 1.0 / 60.0, 2, false, &mut ContactScratch::default());
            let w = s.world_angular_velocity();
            assert!((w.z - want).abs() < 0.2, "{} vs the real {want}", w.z);
        }
    }
}
