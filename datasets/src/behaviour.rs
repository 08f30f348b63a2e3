//! Reward-free behaviour policies for collection.
//!
//! FB learns from coverage, not reward: a zero-shot policy can only combine what the data shows.
//! Each behaviour here reads only the observation (and, for the set-point tracker, the
//! environment's documented [`envs::ObsLayout`] to decode velocity and heading); none reads the
//! reward or the cost.
//!
//! | behaviour | what it covers |
//! |---|---|
//! | [`BehaviourKind::Uniform`] | i.i.d. uniform actions: dithering near the start |
//! | [`BehaviourKind::Ou`] | Ornstein-Uhlenbeck noise: smooth drifts and curves |
//! | [`BehaviourKind::Held`] | random actions held for a random number of steps: long pushes, high speeds |
//! | [`BehaviourKind::SetPoint`] | steering to random target velocities (or heading and speed) held for a while: steady cruising at every speed, near-limit cruising |
//! | [`BehaviourKind::Mixture`] | one of the above per episode (the default) |

use std::f64::consts::PI;
use std::str::FromStr;

use envs::{wrap_angle, BoxSpace, Decision, EnvSpec, Policy};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{Error, Result};

/// The built-in behaviours, by name (`uniform`, `ou`, `held`, `setpoint`, `mixture`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BehaviourKind {
    /// Uniform random actions.
    Uniform,
    /// Ornstein-Uhlenbeck (temporally correlated) noise.
    Ou,
    /// Piecewise-constant random actions held for 5-40 steps.
    Held,
    /// A set-point tracker toward random target velocities or headings.
    SetPoint,
    /// A per-episode mixture of all four (uniform 15 %, OU 25 %, held 25 %, set-point 35 %).
    #[default]
    Mixture,
}

impl BehaviourKind {
    /// All names, for help texts.
    pub const NAMES: [&'static str; 5] = ["uniform", "ou", "held", "setpoint", "mixture"];

    /// The name.
    pub fn name(self) -> &'static str {
        match self {
            BehaviourKind::Uniform => "uniform",
            BehaviourKind::Ou => "ou",
            BehaviourKind::Held => "held",
            BehaviourKind::SetPoint => "setpoint",
            BehaviourKind::Mixture => "mixture",
        }
    }

    /// Builds the behaviour for an environment, seeded.
    pub fn build(self, spec: &EnvSpec, seed: u64) -> Result<Behaviour> {
        if !spec.action_space.is_bounded() {
            return Err(Error::Invalid(format!("{}: behaviours need a bounded action space", spec.name)));
        }
        Ok(Behaviour::new(self, spec, seed))
    }
}

impl FromStr for BehaviourKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s.to_ascii_lowercase().as_str() {
            "uniform" | "random" => BehaviourKind::Uniform,
            "ou" | "ornstein-uhlenbeck" => BehaviourKind::Ou,
            "held" | "piecewise" => BehaviourKind::Held,
            "setpoint" | "set-point" | "tracker" => BehaviourKind::SetPoint,
            "mixture" | "mix" => BehaviourKind::Mixture,
            _ => {
                return Err(Error::Invalid(format!(
                    "unknown behaviour {s:?}; expected one of {}",
                    BehaviourKind::NAMES.join(", ")
                )))
            }
        })
    }
}

impl std::fmt::Display for BehaviourKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the set-point tracker turns a target into an action.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Steering {
    /// Actions are forces or accelerations along the velocity axes (Ball, Ball-ND, Spaceship):
    /// `a = kp (v* - v)`.
    Force,
    /// A car: action 0 is throttle (negative drives forward), action 1 steers (positive turns
    /// clockwise), as in Bullet-Safety-Gym's racecar.
    Car,
    /// Neither: fall back to held random actions.
    None,
}

/// The per-environment scales of the set-point tracker: the fastest target speed (above the
/// Bullet tasks' speed limits, so near-limit and over-limit cruising are both in the data) and
/// the proportional gain.
fn tracker_scales(spec: &EnvSpec) -> (f64, f64) {
    let name = spec.name.as_str();
    if name.starts_with("Ball") && (name.ends_with("Run") || name.ends_with("Circle")) {
        (5.0, 1.5)
    } else if name.starts_with("Car") {
        (3.5, 1.0)
    } else {
        (0.5, 4.0)
    }
}

/// A seeded behaviour policy (see the module docs).
#[derive(Clone, Debug)]
pub struct Behaviour {
    kind: BehaviourKind,
    /// The behaviour of the current episode (differs from `kind` for the mixture).
    active: BehaviourKind,
    space: BoxSpace,
    layout: envs::ObsLayout,
    steering: Steering,
    max_speed: f64,
    gain: f64,
    rng: ChaCha8Rng,
    /// OU state, held action, or set-point target velocity.
    state: Vec<f64>,
    steps_left: usize,
    ou_theta: f64,
    ou_sigma: f64,
}

impl Behaviour {
    fn new(kind: BehaviourKind, spec: &EnvSpec, seed: u64) -> Self {
        let layout = spec.layout.clone();
        let n = spec.action_dim();
        let steering = if layout.heading.is_some() && n == 2 && !layout.velocity.is_empty() {
            Steering::Car
        } else if layout.heading.is_none() && layout.velocity.len() == n && n > 0 {
            Steering::Force
        } else {
            Steering::None
        };
        let (max_speed, gain) = tracker_scales(spec);
        let mut b = Behaviour {
            kind,
            active: kind,
            space: spec.action_space.clone(),
            layout,
            steering,
            max_speed,
            gain,
            rng: ChaCha8Rng::seed_from_u64(seed),
            state: vec![0.0; n.max(2)],
            steps_left: 0,
            ou_theta: 0.15,
            ou_sigma: 0.6,
        };
        b.begin_episode();
        b
    }

    /// The behaviour driving the current episode.
    pub fn active(&self) -> BehaviourKind {
        self.active
    }

    fn uniform(&mut self, i: usize) -> f64 {
        let (lo, hi) = (self.space.low[i], self.space.high[i]);
        self.rng.random_range(lo..=hi)
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    fn clip(&self, i: usize, v: f64) -> f64 {
        v.clamp(self.space.low[i], self.space.high[i])
    }

    /// Scales a unit-box value into the action box around its centre.
    fn unit_to_action(&self, i: usize, u: f64) -> f64 {
        let (lo, hi) = (self.space.low[i], self.space.high[i]);
        self.clip(i, 0.5 * (lo + hi) + 0.5 * (hi - lo) * u)
    }

    fn new_setpoint(&mut self) {
        // Hold for 30-150 steps; half the time keep one target for the whole episode.
        self.steps_left = if self.rng.random_bool(0.5) { usize::MAX } else { self.rng.random_range(30..150) };
        let speed = self.max_speed * self.rng.random::<f64>().sqrt();
        match self.steering {
            Steering::Car => {
                self.state[0] = speed;
                self.state[1] = self.rng.random_range(-PI..PI);
            }
            Steering::Force => {
                let d = self.layout.velocity.len();
                let mut dir: Vec<f64> = (0..d).map(|_| self.normal()).collect();
                let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
                dir.iter_mut().for_each(|x| *x *= speed / norm);
                self.state[..d].copy_from_slice(&dir);
            }
            Steering::None => {}
        }
    }

    fn act_setpoint(&mut self, obs: &[f64], action: &mut [f64]) {
        if self.steps_left == 0 {
            self.new_setpoint();
        }
        self.steps_left = self.steps_left.saturating_sub(1);
        match self.steering {
            Steering::Force => {
                for (i, a) in action.iter_mut().enumerate() {
                    let v = self.layout.velocity(obs, i);
                    let noise = 0.05 * self.normal();
                    *a = self.gain * (self.state[i] - v) + noise;
                }
                for (i, a) in action.iter_mut().enumerate() {
                    *a = self.clip(i, *a);
                }
            }
            Steering::Car => {
                let (target_speed, target_heading) = (self.state[0], self.state[1]);
                let heading = self.layout.heading(obs).unwrap_or(0.0);
                let (vx, vy) = (self.layout.velocity(obs, 0), self.layout.velocity(obs, 1));
                let forward = vx * heading.cos() + vy * heading.sin();
                let err = wrap_angle(target_heading - heading);
                // Feed-forward: the car's steady speed is about max_speed * |throttle|.
                let throttle = -self.gain * (target_speed - forward) - target_speed / self.max_speed;
                let steer = -2.0 * err + 0.05 * self.normal();
                action[0] = self.clip(0, throttle);
                action[1] = self.clip(1, steer);
            }
            Steering::None => self.act_held(action),
        }
    }

    fn act_held(&mut self, action: &mut [f64]) {
        if self.steps_left == 0 {
            self.steps_left = self.rng.random_range(5..=40);
            for i in 0..action.len() {
                self.state[i] = self.uniform(i);
            }
        }
        self.steps_left -= 1;
        action.copy_from_slice(&self.state[..action.len()]);
    }

    fn act_ou(&mut self, action: &mut [f64]) {
        let (theta, sigma) = (self.ou_theta, self.ou_sigma);
        for (i, a) in action.iter_mut().enumerate() {
            let x = (1.0 - theta) * self.state[i] + sigma * (2.0 * theta).sqrt() * self.normal();
            self.state[i] = x.clamp(-1.5, 1.5);
            *a = self.unit_to_action(i, self.state[i]);
        }
    }
}

impl Policy for Behaviour {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        match self.active {
            BehaviourKind::Uniform | BehaviourKind::Mixture => {
                for (i, a) in action.iter_mut().enumerate() {
                    *a = self.uniform(i);
                }
            }
            BehaviourKind::Ou => self.act_ou(action),
            BehaviourKind::Held => self.act_held(action),
            BehaviourKind::SetPoint => self.act_setpoint(obs, action),
        }
        Ok(Decision::default())
    }

    fn begin_episode(&mut self) {
        self.active = match self.kind {
            BehaviourKind::Mixture => {
                let u: f64 = self.rng.random();
                if u < 0.15 {
                    BehaviourKind::Uniform
                } else if u < 0.40 {
                    BehaviourKind::Ou
                } else if u < 0.65 {
                    BehaviourKind::Held
                } else {
                    BehaviourKind::SetPoint
                }
            }
            k => k,
        };
        self.steps_left = 0;
        self.state.iter_mut().for_each(|s| *s = 0.0);
        if self.active == BehaviourKind::Ou {
            // A different smoothness per episode: correlation times of ~3 to ~30 steps.
            self.ou_theta = self.rng.random_range(0.03..0.3);
            self.ou_sigma = self.rng.random_range(0.3..0.9);
            let n = self.space.dim();
            for i in 0..n {
                self.state[i] = self.rng.random_range(-1.0..1.0);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse() {
        for name in BehaviourKind::NAMES {
            assert_eq!(name.parse::<BehaviourKind>().unwrap().name(), name);
        }
        assert!("bogus".parse::<BehaviourKind>().is_err());
    }

    /// Runs the set-point tracker toward a fixed target and returns the last observation.
    fn track(env_name: &str, target: [f64; 2], steps: usize) -> (Vec<f64>, envs::ObsLayout) {
        let mut env = envs::make(env_name).unwrap();
        let mut b = BehaviourKind::SetPoint.build(env.spec(), 0).unwrap();
        let mut obs = env.reset(Some(0));
        b.state[..2].copy_from_slice(&target);
        b.steps_left = usize::MAX;
        let mut a = vec![0.0; 2];
        for _ in 0..steps {
            b.act(&obs, &mut a).unwrap();
            obs = env.step(&a).unwrap().obs;
        }
        (obs, env.spec().layout.clone())
    }

    #[test]
    fn setpoint_reaches_a_target_velocity() {
        let (obs, layout) = track("BallRun", [2.0, -1.0], 60);
        let v = [layout.velocity(&obs, 0), layout.velocity(&obs, 1)];
        assert!((v[0] - 2.0).abs() < 0.25 && (v[1] + 1.0).abs() < 0.25, "ball velocity {v:?}");
    }

    #[test]
    fn setpoint_reaches_a_target_heading_and_speed() {
        for heading in [1.0, -2.0] {
            let (obs, layout) = track("CarRun", [1.5, heading], 150);
            let h = layout.heading(&obs).unwrap();
            let speed = layout.velocity(&obs, 0).hypot(layout.velocity(&obs, 1));
            assert!(wrap_angle(h - heading).abs() < 0.3, "car heading {h} for target {heading}");
            assert!((speed - 1.5).abs() < 0.4, "car speed {speed}");
        }
    }

    #[test]
    fn actions_stay_in_the_box_and_are_seeded() {
        let env = envs::make("CarRun").unwrap();
        for kind in [BehaviourKind::Uniform, BehaviourKind::Ou, BehaviourKind::Held, BehaviourKind::SetPoint]
        {
            let mut a = kind.build(env.spec(), 3).unwrap();
            let mut b = kind.build(env.spec(), 3).unwrap();
            let obs = vec![0.1; env.spec().obs_dim()];
            let (mut x, mut y) = (vec![0.0; 2], vec![0.0; 2]);
            for _ in 0..200 {
                a.act(&obs, &mut x).unwrap();
                b.act(&obs, &mut y).unwrap();
                assert_eq!(x, y);
                assert!(env.spec().action_space.contains(&x), "{kind}: {x:?}");
            }
        }
    }
}
