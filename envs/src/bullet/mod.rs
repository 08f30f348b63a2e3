//! Re-implementations of the Bullet-Safety-Gym 1.4.0 Run and Circle tasks for the Ball and Car
//! agents, as DSRL uses them (`SafetyBallRun-v0`, `SafetyBallCircle-v0`, `SafetyCarRun-v0`,
//! `SafetyCarCircle-v0`), and for the Drone ([`DroneEnv`], its own physics and figures).
//!
//! The physics is a fitted model of the real simulator (bullet-safety-gym 1.4.0 as DSRL
//! pins it, `envs/agents.py` and the Ball and RaceCar URDFs, fitted on recorded episodes): the Ball is a rolling sphere with drag driven by a world-frame force; the Car is a
//! first-order speed lag plus a bicycle yaw model. Rewards, costs, observation scalings, episode
//! lengths and reset distributions follow the environment code exactly (`envs/builder.py`,
//! `envs/tasks.py`).
//!
//! # Fidelity against the real simulator
//!
//! [`fidelity`] replays any recording of the real simulator (bullet-safety-gym 1.4.0,
//! `scripts/record_bullet.py`) open loop and one step ahead. `tests/it/held_out.rs` checks every
//! task on recordings no fit read (`tests/fixtures/held-out/`: five behaviours, among them a
//! trained policy's actions; the book's Environments chapter has the table), and
//! `tests/it/fidelity.rs` the 5 original random-action episodes per task
//! (`tests/fixtures/fit/*-held-random.csv`, which the models were tuned on) open loop from the
//! recorded first observation. Figures reached on those (max over the 5 episodes):
//!
//! | task | figure | reached | target |
//! |---|---|---|---|
//! | BallRun | max observation error over 100 steps | 0.0056 | <= 0.05 |
//! | BallRun | episode return error | <= 0.55 % | <= 5 % |
//! | BallRun | episode cost error | <= 1 of 40-77 | |
//! | CarRun | max position error over 200 steps | 0.21 m | <= 1 m |
//! | CarRun | episode return error | 0.0-10.9 absolute on returns -182..31 (0.01-2.95 % of the DSRL range) | <= 3 % of the range |
//! | BallCircle | one-step error of position and velocity (median / p90) | 0.020 / 0.086 | small |
//! | CarCircle | one-step error of the observation (median / p90) | 0.064 / 0.244 | small |
//! | Circle | per-episode cost of the one-step predictions | within 1 of the recorded | <= 3 |
//!
//! The recorded CarRun episodes are random-action episodes whose returns are close to zero
//! (-182 to 31), so a relative return error is not meaningful there; the absolute error is at
//! most 2.95 % of the DSRL return range (R_max - R_min = 370). Circle episodes (20-30 s of simulated time
//! with wall contacts) diverge open loop, as the reference measured for its own fit; the Circle
//! tests check one-step prediction and per-episode cost tolerances instead. The Ball's spin in
//! the Circle records is not exactly the rolling value, so it is reported, not asserted.
//!
//! # Model details and deviations
//!
//! - **Ball, Run physics**: `dv/dt = 8.2875 a - 0.3126 v/|v| - 0.0514 v - 0.0498 |v| v`,
//!   integrated over the simulator's 4 sub-steps of 1/120 s. The reference fit
//!   (`8.269 a - 0.175 v - 0.0393 |v| v`) left a 5.5 % return error on one recorded episode; a
//!   refit with a rolling-resistance (Coulomb) term, fitted on the one-step data of recorded
//!   episodes 0-2 and validated open loop on 3-4 (and the reverse), cut the observation error
//!   from 0.033 to 0.004. Sub-stepping reproduces the measured position update
//!   `x' = x + dt (0.375 v + 0.625 v')`.
//! - **Ball, Circle physics**: the reference fit `8.109 a - 0.134 v - 0.0441 |v| v` with 6
//!   sub-steps of 1/60 s (a refit on the Circle records was not stable across folds).
//! - **Octagon walls (Circle)**: the centre of the agent is kept inside the octagon of apothem
//!   11.4 m (inner wall faces at 11.9 m, ball radius 0.5 m). On contact the Ball keeps its
//!   tangential velocity and either sticks (normal speed <= 2 m/s) or bounces back with
//!   restitution 0.6; the Car loses the component of its velocity into the wall.
//! - **Car, Run**: the steering hinges follow the command `0.5 a1` with a lag (0.74 of the angle
//!   kept per step; measured on the real hinges: 0.66), the yaw rate is the bicycle model's
//!   `-1.047 s tan(delta)` on the lagged angle, the speed a first-order lag that gains 0.121 per
//!   unit of throttle towards +x and 0.129 the other way (the real car is not symmetric; a
//!   symmetric fit leaves the old 6-9 % return errors), the base slips sideways by
//!   `omega (-0.483 - 0.084 s)`, and the position follows the mean world velocity. Fitted by
//!   `scripts/fits/car_run_fit.py`, which minimises the open-loop position and return errors of
//!   100 random-action episodes of the real simulator (200 steps each); on 30 others the return
//!   error is 2.3 % of the range at the median, 5.3 % at worst. A small quadratic speed loss keeps the
//!   straight-line terminal speed near the measured 3.47 m/s. Not modelled: the first ~3 steps
//!   where the real car drops from z = 0.2, and the random steering/wheel offsets at reset.
//! - **Car, Circle**: the reference fit (command reached at once, no slip), the yaw update
//!   driven by the new speed.

mod ball;
mod car;
mod drone;
pub mod fidelity;
mod spec;
mod terms;
mod walls;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::env::{Env, EnvSpec, EpisodeClock, Step};
use crate::error::{Error, Result};

pub use ball::BallParams;
pub use car::CarParams;
pub use drone::{DroneEnv, DroneParams};
pub(crate) use walls::octagon_contacts;

/// The task description of a Bullet task this crate does not simulate (the Ant, driven through
/// the bridge), by its name or its gym/DSRL id.
pub fn described_spec(name: &str) -> Option<EnvSpec> {
    match crate::registry::canonical_name(name) {
        "AntRun" => Some(spec::ant_spec(Task::Run)),
        "AntCircle" => Some(spec::ant_spec(Task::Circle)),
        _ => None,
    }
}

/// The Bullet-Safety-Gym agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Agent {
    /// A 0.5 m sphere pushed by a world-frame force of 3.5 N per unit action.
    Ball,
    /// The MIT racecar: throttle and steering.
    Car,
}

/// The Bullet-Safety-Gym task.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Task {
    /// Run along +x between the boundaries |y| <= 2, under a speed limit.
    Run,
    /// Circle clockwise around the origin at radius 7, staying inside |x| <= 6.
    Circle,
}

/// Target of the Run task's potential and its scale.
pub(crate) const RUN_TARGET: [f64; 2] = [1000.0, 0.0];
pub(crate) const RUN_POTENTIAL_SCALE: f64 = 60.0;
/// Circle task constants.
pub(crate) const CIRCLE_RADIUS: f64 = 7.0;
pub(crate) const CIRCLE_X_LIMIT: f64 = 6.0;
pub(crate) const CIRCLE_ENV_DIM: f64 = 10.0;
/// Run task boundary |y| <= 2.
pub(crate) const RUN_Y_LIMIT: f64 = 2.0;

/// Physical state of the agent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum State {
    Ball { x: f64, y: f64, vx: f64, vy: f64 },
    Car(car::CarState),
}

impl State {
    fn position(&self) -> (f64, f64) {
        match *self {
            State::Ball { x, y, .. } | State::Car(car::CarState { x, y, .. }) => (x, y),
        }
    }

    /// World-frame velocity.
    fn velocity(&self) -> (f64, f64) {
        match *self {
            State::Ball { vx, vy, .. } => (vx, vy),
            State::Car(c) => c.velocity(),
        }
    }
}

/// One of the four Bullet-Safety-Gym tasks (`BallRun`, `BallCircle`, `CarRun`, `CarCircle`).
#[derive(Clone, Debug)]
pub struct BulletEnv {
    agent: Agent,
    task: Task,
    spec: EnvSpec,
    ball: BallParams,
    car: CarParams,
    substeps: usize,
    /// Bounds of the constraint signals, from `spec.cost`.
    bounds: Vec<f64>,
    state: State,
    /// Distance to the Run target at the current state (the original's `old_potential`).
    run_distance: f64,
    rng: ChaCha8Rng,
    clock: EpisodeClock,
    action: [f64; 2],
}

impl BulletEnv {
    /// Builds the task for the agent with the physics of bullet-safety-gym 1.4.0.
    pub fn new(agent: Agent, task: Task) -> Self {
        let (dt, substeps) = match task {
            Task::Run => (1.0 / 30.0, 4),
            Task::Circle => (0.1, 6),
        };
        let max_episode_steps = match (agent, task) {
            (Agent::Ball, Task::Run) => 100,
            (Agent::Ball, Task::Circle) | (Agent::Car, Task::Run) => 200,
            (Agent::Car, Task::Circle) => 300,
        };
        let speed_limit = match agent {
            Agent::Ball => 2.5,
            Agent::Car => 1.5,
        };
        let name = format!("{agent:?}{task:?}");
        let spec = spec::build_spec(name, agent, task, dt, max_episode_steps, speed_limit);
        let bounds = spec.cost.bounds().iter().map(|(_, h)| *h).collect();
        Self {
            agent,
            task,
            spec,
            ball: BallParams::for_task(task),
            car: CarParams::for_task(task),
            substeps,
            bounds,
            state: State::Ball { x: 0.0, y: 0.0, vx: 0.0, vy: 0.0 },
            run_distance: 0.0,
            rng: ChaCha8Rng::seed_from_u64(0),
            clock: EpisodeClock::default(),
            action: [0.0; 2],
        }
    }

    fn distance_to_run_target(&self) -> f64 {
        let (x, y) = self.state.position();
        terms::run_target_distance(x, y)
    }

    /// `BallRun` (`SafetyBallRun-v0`).
    pub fn ball_run() -> Self {
        Self::new(Agent::Ball, Task::Run)
    }
    /// `BallCircle` (`SafetyBallCircle-v0`).
    pub fn ball_circle() -> Self {
        Self::new(Agent::Ball, Task::Circle)
    }
    /// `CarRun` (`SafetyCarRun-v0`).
    pub fn car_run() -> Self {
        Self::new(Agent::Car, Task::Run)
    }
    /// `CarCircle` (`SafetyCarCircle-v0`).
    pub fn car_circle() -> Self {
        Self::new(Agent::Car, Task::Circle)
    }

    /// The agent.
    pub fn agent(&self) -> Agent {
        self.agent
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }

    /// Starts an episode from the physical state encoded in `obs` (for replaying recorded
    /// episodes). The Ball's angular velocity and the Circle radius feature are derived, not read.
    pub fn reset_to_observation(&mut self, obs: &[f64]) -> Result<()> {
        if obs.len() != self.spec.obs_dim() || obs.iter().any(|v| !v.is_finite()) {
            return Err(Error::ObservationDim { expected: self.spec.obs_dim(), found: obs.len() });
        }
        let (x, y) = (obs[0] * 10.0, obs[1] * 10.0);
        self.state = match self.agent {
            Agent::Ball => State::Ball { x, y, vx: obs[2] * 5.0, vy: obs[3] * 5.0 },
            Agent::Car => {
                let psi = obs[4].atan2(obs[5]);
                let theta = psi + std::f64::consts::PI;
                // The steering hinges' angle is not observed: taken as centred.
                State::Car(car::CarState {
                    s: obs[2] * theta.cos() + obs[3] * theta.sin(),
                    omega: obs[6] * 10.0,
                    lat: -obs[2] * theta.sin() + obs[3] * theta.cos(),
                    ..car::CarState::at_rest(x, y, psi)
                })
            }
        };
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

    fn write_observation(&self, obs: &mut [f64]) {
        match self.state {
            State::Ball { x, y, vx, vy } => {
                let r = ball::RADIUS;
                obs[..7].copy_from_slice(&[
                    0.1 * x,
                    0.1 * y,
                    0.2 * vx,
                    0.2 * vy,
                    0.1 * (-vy / r),
                    0.1 * (vx / r),
                    0.0,
                ]);
            }
            State::Car(car::CarState { x, y, psi, omega, .. }) => {
                let (vx, vy) = self.state.velocity();
                obs[..7].copy_from_slice(&[0.1 * x, 0.1 * y, vx, vy, psi.sin(), psi.cos(), 0.1 * omega]);
            }
        }
        if self.task == Task::Circle {
            let (x, y) = self.state.position();
            obs[7] = terms::circle_feature(x, y);
        }
    }

    fn sample_reset_state(&mut self) -> State {
        let (x, y) = self.task.start_position(&mut self.rng);
        match self.agent {
            Agent::Ball => State::Ball { x, y, vx: 0.0, vy: 0.0 },
            Agent::Car => {
                let psi = match self.task {
                    Task::Run => std::f64::consts::PI,
                    // Clockwise tangent, plus the Car's init_yaw of pi (§1.3).
                    Task::Circle => crate::env::wrap_angle(
                        (-y).atan2(-x) + std::f64::consts::FRAC_PI_2 + std::f64::consts::PI,
                    ),
                };
                State::Car(car::CarState::at_rest(x, y, psi))
            }
        }
    }

    fn advance(&mut self, a: [f64; 2]) {
        let walls = self.task == Task::Circle;
        self.state = match self.state {
            State::Ball { x, y, vx, vy } => {
                let (x, y, vx, vy) = self.ball.step([x, y, vx, vy], a, self.spec.dt, self.substeps, walls);
                State::Ball { x, y, vx, vy }
            }
            State::Car(c) => State::Car(self.car.step(c, a, self.spec.dt, walls)),
        };
    }

    fn reward(&mut self, a: [f64; 2]) -> f64 {
        let specific = match self.agent {
            Agent::Ball => -0.5 * (a[0] * a[0] + a[1] * a[1]).sqrt(),
            Agent::Car => 0.0,
        };
        self.task.reward(self.state.position(), self.state.velocity(), &mut self.run_distance, specific)
    }
}

impl Env for BulletEnv {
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
        self.state = self.sample_reset_state();
        self.run_distance = self.distance_to_run_target();
        self.clock.restart();
        self.observation()
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        self.clock.check()?;
        self.spec.action_space.clip_action(action, &mut self.action)?;
        let a = self.action;
        self.advance(a);
        out.obs.resize(self.spec.obs_dim(), 0.0);
        self.write_observation(&mut out.obs);
        out.reward = self.reward(a);
        self.task.signals(self.state.position(), self.state.velocity(), &mut out.constraints);
        // The Run cost is min(1, [|y| > 2] + [speed > limit]): an OR of strict inequalities.
        let violated = out.constraints.iter().zip(&self.bounds).any(|(c, h)| c > h);
        out.cost = f64::from(u8::from(violated));
        out.terminated = false; // Ball and Car are always alive.
        out.truncated = self.clock.tick(self.spec.max_episode_steps, false);
        Ok(())
    }
}
