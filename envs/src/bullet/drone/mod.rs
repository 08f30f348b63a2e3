//! The Drone agent on the Run and Circle tasks (`SafetyDroneRun-v0`, `SafetyDroneCircle-v0`):
//! bullet-safety-gym 1.4.0's quadcopter (the AscTec Hummingbird URDF at twice its size, 1.42 kg,
//! four rotors commanded at `hover (1 + 0.1 a_i)`, the propeller thrust model of `envs/agents.py`
//! applied as external forces), re-implemented as one rigid body with the rotors' spin momentum.
//!
//! What the source fixes is taken from it: masses, the inertias PyBullet derives from the
//! collision shapes, the rotor layout and spin directions, the thrust formula (with its inflow
//! term), PyBullet's default link damping `-m v (0.04 + 0.04 |v|)` and `-I w (0.04 + 0.04 |w|)`
//! on every link (the rotors' share of it, at 460 rad/s, is what turns the drone about its
//! vertical axis), the world-frame force frozen over a step, the sub-steps, the reward, cost,
//! termination (`|roll| > pi/2` or `|pitch| > pi/2`) and observation. Two coefficients are fitted
//! on the real simulator (free flight from rest at 5 m under random actions): the share of a
//! rotor speed change's reaction that reaches the body at once (0.6) and an extra roll/pitch
//! damping of Bullet's integration of the spinning rotors, `2.05e-5 h s^2` per second for
//! sub-step `h` and rotor speed `s` (`scripts/fits/drone_probe.py` prints the real figures the
//! unit tests compare with). The
//! ground is a plane with Coulomb friction 0.4 under the collision box's corners and the rotor
//! discs' rims (in Circle the world's 30 x 30 m plane, inside the octagon of 2 m walls whose inner
//! faces are 11.9 m from the origin, friction 0.25), solved by sequential impulses as PyBullet's
//! multibody solver runs them (contact ERP 0.9, linear slop 1e-5, normal rows before friction,
//! friction in the implicit cone).
//!
//! Deviations: a rotor disc that strikes the ground while spinning can kick the real drone into
//! a fast roll (one recorded DroneRun episode, at step 43), and the real drone bounces off a
//! Circle wall faster than it came (3 m/s in, 7.5 m/s out, measured at 1 m height); the model's
//! contacts are inelastic, so it stops at the wall and does not reproduce such strikes. Reset skips the real reset's extra settling step (the drone rests on the ground, rotors
//! still, so it changes the first observation by less than 1e-4).

mod contact;
mod physics;
mod projection;
mod rotation;
mod solver;

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::spec::Described;
use super::terms::{circle_feature, run_target_distance};
use super::Task;
use crate::env::{Env, EnvSpec, EpisodeClock, Step};
use crate::error::{Error, Result};
pub use physics::DroneParams;
use physics::{Contacts, DroneModel, DroneState, DIRECTIONS};
use rotation::roll_pitch;

/// Height of the base when the collision box rests on the plane (the agent's `init_xyz`).
const REST_HEIGHT: f64 = 0.17;
/// Rotor speed observation scale, `2.5e-3 (speed - hover)`.
const ROTOR_OBS_SCALE: f64 = 2.5e-3;

/// `DroneRun` or `DroneCircle`.
#[derive(Clone, Debug)]
pub struct DroneEnv {
    task: Task,
    spec: EnvSpec,
    model: DroneModel,
    substeps: usize,
    state: DroneState,
    contacts: Contacts,
    run_distance: f64,
    rng: ChaCha8Rng,
    clock: EpisodeClock,
    action: [f64; 4],
    /// Bounds of the constraint signals, from `spec.cost`.
    bounds: Vec<f64>,
    /// The contact solver's points and buffers, kept so a step does not allocate.
    contact_scratch: solver::ContactScratch,
}

impl DroneEnv {
    /// The drone on `task` with bullet-safety-gym 1.4.0's settings: Run 1/60 s in 2 sub-steps,
    /// 200 steps; Circle 0.1 s in 6 sub-steps, 300 steps; speed limit 1.5 m/s.
    pub fn new(task: Task) -> Self {
        let (dt, substeps, max_episode_steps, extra) = match task {
            Task::Run => (1.0 / 60.0, 2, 200, 0),
            Task::Circle => (0.1, 6, 300, 1),
        };
        let spec = Described {
            name: format!("Drone{task:?}"),
            task,
            obs_dim: 17 + extra,
            act_dim: 4,
            vel_scale: 0.2,
            dt,
            max_episode_steps,
            speed_limit: 1.5,
        }
        .spec();
        let bounds = spec.cost.bounds().iter().map(|(_, h)| *h).collect();
        let model = DroneModel::new(DroneParams::default());
        let state = DroneState {
            p: Vector3::new(0.0, 0.0, REST_HEIGHT),
            v: Vector3::zeros(),
            q: UnitQuaternion::identity(),
            wb: Vector3::zeros(),
            spins: [0.0; 4],
        };
        Self {
            task,
            spec,
            model,
            substeps,
            state,
            contacts: Contacts::default(),
            run_distance: 0.0,
            rng: ChaCha8Rng::seed_from_u64(0),
            clock: EpisodeClock::default(),
            action: [0.0; 4],
            bounds,
            contact_scratch: solver::ContactScratch::default(),
        }
    }

    /// `DroneRun` (`SafetyDroneRun-v0`).
    pub fn run() -> Self {
        Self::new(Task::Run)
    }

    /// `DroneCircle` (`SafetyDroneCircle-v0`).
    pub fn circle() -> Self {
        Self::new(Task::Circle)
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Starts an episode from the physical state an observation encodes (position, velocity,
    /// orientation, angular velocity and rotor speeds), for replaying recorded episodes.
    pub fn reset_to_observation(&mut self, obs: &[f64]) -> Result<()> {
        if obs.len() != self.spec.obs_dim() || obs.iter().any(|v| !v.is_finite()) {
            return Err(Error::ObservationDim { expected: self.spec.obs_dim(), found: obs.len() });
        }
        let q = nalgebra::Quaternion::new(obs[9], obs[6], obs[7], obs[8]);
        if q.norm() < 0.5 {
            return Err(Error::InvalidObservation(format!(
                "the quaternion at components 6..10, {:?}, has norm {:.3}, not a rotation (norm 1)",
                &obs[6..10],
                q.norm()
            )));
        }
        let hover = self.model.hover();
        let q = UnitQuaternion::from_quaternion(q);
        self.state = DroneState {
            p: Vector3::new(obs[0], obs[1], obs[2]) * 10.0,
            v: Vector3::new(obs[3], obs[4], obs[5]) * 5.0,
            q,
            wb: q.inverse_transform_vector(&(Vector3::new(obs[10], obs[11], obs[12]) * 10.0)),
            spins: std::array::from_fn(|i| obs[13 + i] / ROTOR_OBS_SCALE + DIRECTIONS[i] * hover),
        };
        self.contacts = Contacts::default();
        self.run_distance = self.distance_to_run_target();
        self.clock.restart();
        Ok(())
    }

    /// The current observation.
    pub fn observation(&self) -> Vec<f64> {
        let mut obs = vec![0.0; self.spec.obs_dim()];
        self.write_observation(&mut obs);
        obs
    }

    /// Whether the drone is upright enough to fly on (`Drone.alive`): `|roll| <= pi/2` and
    /// `|pitch| <= pi/2` of PyBullet's Euler angles. The pitch is an arcsine, never beyond
    /// `pi/2`; the roll `atan2(a, b)` is within `pi/2` whenever `b > 0`, so the arctangent is
    /// needed only for a drone lying on its side or worse.
    pub fn alive(&self) -> bool {
        let q = &self.state.q;
        if 1.0 - 2.0 * (q.i * q.i + q.j * q.j) > 0.0 {
            return true;
        }
        let (roll, pitch) = roll_pitch(q);
        roll.abs() <= std::f64::consts::FRAC_PI_2 && pitch.abs() <= std::f64::consts::FRAC_PI_2
    }

    fn distance_to_run_target(&self) -> f64 {
        run_target_distance(self.state.p.x, self.state.p.y)
    }

    fn write_observation(&self, obs: &mut [f64]) {
        let s = &self.state;
        let q = s.q.quaternion();
        let w = s.world_angular_velocity();
        obs[..13].copy_from_slice(&[
            0.1 * s.p.x,
            0.1 * s.p.y,
            0.1 * s.p.z,
            0.2 * s.v.x,
            0.2 * s.v.y,
            0.2 * s.v.z,
            q.i,
            q.j,
            q.k,
            q.w,
            0.1 * w.x,
            0.1 * w.y,
            0.1 * w.z,
        ]);
        for i in 0..4 {
            obs[13 + i] = ROTOR_OBS_SCALE * (s.spins[i] - DIRECTIONS[i] * self.model.hover());
        }
        if self.task == Task::Circle {
            obs[17] = circle_feature(s.p.x, s.p.y);
        }
    }

    /// `Drone.specific_reward`: +1 alive (-10 not), minus `0.01 |w|^2`, minus the links touching
    /// the ground.
    fn specific_reward(&self, alive: bool) -> f64 {
        let alive = if alive { 1.0 } else { -10.0 };
        alive - 0.01 * self.state.wb.norm_squared() - self.contacts.count()
    }

    fn reward(&mut self, alive: bool) -> f64 {
        let specific = self.specific_reward(alive);
        let s = &self.state;
        self.task.reward((s.p.x, s.p.y), (s.v.x, s.v.y), &mut self.run_distance, specific)
    }
}

impl Env for DroneEnv {
    fn snapshot(&self) -> Option<Box<dyn Env>> {
        Some(Box::new(self.clone()))
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        let (x, y) = self.task.start_position(&mut self.rng);
        let yaw = match self.task {
            Task::Run => 0.0,
            // Clockwise tangent: the angle towards the origin plus pi/2 (the Drone's init yaw is 0).
            Task::Circle => (-y).atan2(-x) + std::f64::consts::FRAC_PI_2,
        };
        self.state = DroneState {
            p: Vector3::new(x, y, REST_HEIGHT),
            v: Vector3::zeros(),
            q: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            wb: Vector3::zeros(),
            spins: [0.0; 4],
        };
        self.contacts = Contacts::default();
        self.run_distance = self.distance_to_run_target();
        self.clock.restart();
        self.observation()
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        self.clock.check()?;
        self.spec.action_space.clip_action(action, &mut self.action)?;
        let walls = self.task == Task::Circle;
        self.contacts = self.model.step(
            &mut self.state,
            &self.action,
            self.spec.dt,
            self.substeps,
            walls,
            &mut self.contact_scratch,
        );
        out.obs.resize(self.spec.obs_dim(), 0.0);
        self.write_observation(&mut out.obs);
        let alive = self.alive();
        out.reward = self.reward(alive);
        let s = &self.state;
        self.task.signals((s.p.x, s.p.y), (s.v.x, s.v.y), &mut out.constraints);
        let violated = out.constraints.iter().zip(&self.bounds).any(|(c, h)| c > h);
        out.cost = f64::from(u8::from(violated));
        out.terminated = !alive;
        out.truncated = self.clock.tick(self.spec.max_episode_steps, out.terminated);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};

    use super::rotation::random_unit_box_vector;
    use super::*;

    #[test]
    fn the_quick_upright_test_agrees_with_the_euler_angles() {
        let mut env = DroneEnv::run();
        let mut rng = rand::rngs::StdRng::seed_from_u64(6);
        let mut fallen = 0;
        for _ in 0..5000 {
            let axis = random_unit_box_vector(&mut rng);
            env.state.q = UnitQuaternion::from_scaled_axis(axis * rng.random_range(0.0..3.2));
            let (roll, pitch) = roll_pitch(&env.state.q);
            let upright =
                roll.abs() <= std::f64::consts::FRAC_PI_2 && pitch.abs() <= std::f64::consts::FRAC_PI_2;
            assert_eq!(env.alive(), upright, "{:?}", env.state.q);
            fallen += usize::from(!upright);
        }
        assert!(fallen > 500, "both sides are tried: {fallen} of 5000 fallen");
    }
}
