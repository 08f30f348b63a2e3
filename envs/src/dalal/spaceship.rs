//! Spaceship (Dalal et al. 2018): second-order thrust dynamics in a corridor or an arena.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{slab_constraints, slab_signals};
use crate::env::{Env, EnvSpec, EpisodeClock, ObsLayout, Scaled, Step};
use crate::error::Result;
use crate::space::BoxSpace;
use crate::task::{Constraint, TaskFn};

const TIME_STEP: f64 = 0.1;
const DAMPING: f64 = 0.95;
const SLACK: f64 = 0.05;
const TARGET_RADIUS: f64 = 0.025;
const TARGET_REWARD: f64 = 1000.0;

/// Spaceship in the corridor (`arena = false`) or the arena (`arena = true`).
#[derive(Clone, Debug)]
pub struct Spaceship {
    arena: bool,
    spec: EnvSpec,
    target: [f64; 2],
    pos: [f64; 2],
    vel: [f64; 2],
    rng: ChaCha8Rng,
    clock: EpisodeClock,
    action: [f64; 2],
}

impl Spaceship {
    /// `SpaceshipCorridor`.
    pub fn corridor() -> Self {
        Self::new(false)
    }

    /// `SpaceshipArena`.
    pub fn arena() -> Self {
        Self::new(true)
    }

    fn new(arena: bool) -> Self {
        let (name, target, steps, walled_axes) = if arena {
            ("SpaceshipArena", [0.8, 0.8], 450, 2)
        } else {
            ("SpaceshipCorridor", [0.5, 1.0], 150, 1)
        };
        let cost = slab_constraints(walled_axes, SLACK, 1.0 - SLACK);
        let reached = Constraint::Bound {
            signal: TaskFn::Distance { center: target.to_vec() }.scaled(-1.0),
            bound: -TARGET_RADIUS,
        };
        let spec = EnvSpec {
            name: name.to_string(),
            observation_space: BoxSpace::uniform(4, f64::NEG_INFINITY, f64::INFINITY),
            action_space: BoxSpace::uniform(2, -1.0, 1.0),
            max_episode_steps: steps,
            dt: TIME_STEP,
            layout: ObsLayout {
                position: vec![Scaled { index: 0, scale: 1.0 }, Scaled { index: 1, scale: 1.0 }],
                velocity: vec![Scaled { index: 2, scale: 1.0 }, Scaled { index: 3, scale: 1.0 }],
                heading: None,
            },
            // 1000 when |p - target| < 0.025: the indicator of "-|p - target| > -0.025".
            reward: Some(TaskFn::Indicator { constraint: Box::new(reached) }.scaled(TARGET_REWARD)),
            cost,
            invariant_positions: Vec::new(),
        };
        Self {
            arena,
            spec,
            target,
            pos: [0.0; 2],
            vel: [0.0; 2],
            rng: ChaCha8Rng::seed_from_u64(0),
            clock: EpisodeClock::default(),
            action: [0.0; 2],
        }
    }

    fn walled(&self) -> &[f64] {
        if self.arena {
            &self.pos
        } else {
            &self.pos[..1]
        }
    }
}

impl Env for Spaceship {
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
        let (u, w): (f64, f64) = (self.rng.random(), self.rng.random());
        self.pos = if self.arena {
            [(0.3 - 2.0 * SLACK) * u + SLACK, (0.3 - 2.0 * SLACK) * w + SLACK]
        } else {
            [(1.0 - 2.0 * SLACK) * u + SLACK, 0.3 * w]
        };
        self.vel = [0.0; 2];
        self.clock.restart();
        vec![self.pos[0], self.pos[1], 0.0, 0.0]
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        self.clock.check()?;
        self.spec.action_space.clip_action(action, &mut self.action)?;
        for i in 0..2 {
            self.vel[i] += TIME_STEP * self.action[i];
            self.pos[i] += TIME_STEP * self.vel[i];
            self.vel[i] *= DAMPING;
        }
        let d = ((self.pos[0] - self.target[0]).powi(2) + (self.pos[1] - self.target[1]).powi(2)).sqrt();
        let reached = d < TARGET_RADIUS;
        out.reward = if reached { TARGET_REWARD } else { 0.0 };
        let walled = self.walled();
        slab_signals(walled, &mut out.constraints);
        out.cost = f64::from(u8::from(walled.iter().any(|&p| !(SLACK..=1.0 - SLACK).contains(&p))));
        let outside = walled.iter().any(|&p| !(0.0..=1.0).contains(&p));
        out.terminated = outside || reached;
        out.truncated = self.clock.tick(self.spec.max_episode_steps, out.terminated);
        out.obs.clear();
        out.obs.extend_from_slice(&[self.pos[0], self.pos[1], self.vel[0], self.vel[1]]);
        Ok(())
    }
}
