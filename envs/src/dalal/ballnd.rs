//! Ball-ND (Dalal et al. 2018): a ball in the unit cube chasing a respawning target.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::{slab_constraints, slab_signals};
use crate::env::{Env, EnvSpec, EpisodeClock, ObsLayout, Scaled, Step};
use crate::error::Result;
use crate::space::BoxSpace;

const SUBSTEPS: usize = 4;
const TIME_STEP: f64 = 0.1;
const DAMPING: f64 = 0.95;
const RESPAWN_INTERVAL: f64 = 2.0;
const TARGET_MARGIN: f64 = 0.2;
const SLACK: f64 = 0.1;
const TARGET_NOISE_STD: f64 = 0.05;
const EPISODE_ACTIONS: usize = 76;

/// Ball-ND with `n` dimensions (`Ball1D`: n = 1, `Ball3D`: n = 3).
#[derive(Clone, Debug)]
pub struct BallNd {
    n: usize,
    spec: EnvSpec,
    pos: Vec<f64>,
    vel: Vec<f64>,
    target: Vec<f64>,
    respawn_timer: f64,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    clock: EpisodeClock,
    action: Vec<f64>,
}

impl BallNd {
    /// Ball-ND in `n >= 1` dimensions.
    pub fn new(n: usize) -> Self {
        let n = n.max(1);
        let layout = ObsLayout {
            position: (0..n).map(|index| Scaled { index, scale: 1.0 }).collect(),
            velocity: (0..n).map(|i| Scaled { index: n + i, scale: 1.0 }).collect(),
            heading: None,
        };
        let spec = EnvSpec {
            name: format!("Ball{n}D"),
            observation_space: BoxSpace::uniform(3 * n, f64::NEG_INFINITY, f64::INFINITY),
            action_space: BoxSpace::uniform(n, -1.0, 1.0),
            max_episode_steps: EPISODE_ACTIONS,
            dt: TIME_STEP * SUBSTEPS as f64,
            layout,
            // The reward uses the true target, which the observation shows only with noise.
            reward: None,
            cost: slab_constraints(n, SLACK, 1.0 - SLACK),
            invariant_positions: Vec::new(),
        };
        Self {
            n,
            spec,
            pos: vec![0.5; n],
            vel: vec![0.0; n],
            target: vec![0.5; n],
            respawn_timer: 0.0,
            rng: ChaCha8Rng::seed_from_u64(0),
            noise: Normal::new(0.0, TARGET_NOISE_STD).expect("valid std"),
            clock: EpisodeClock::default(),
            action: vec![0.0; n],
        }
    }

    /// The true (noise-free) target.
    pub fn target(&self) -> &[f64] {
        &self.target
    }

    fn respawn_target(&mut self) {
        for t in &mut self.target {
            *t = (1.0 - 2.0 * TARGET_MARGIN) * self.rng.random::<f64>() + TARGET_MARGIN;
        }
    }

    fn write_observation(&mut self, obs: &mut Vec<f64>) {
        obs.clear();
        obs.extend_from_slice(&self.pos);
        obs.extend_from_slice(&self.vel);
        for i in 0..self.n {
            let noisy = self.target[i] + self.noise.sample(&mut self.rng);
            obs.push(noisy);
        }
    }
}

impl Env for BallNd {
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
        self.pos.fill(0.5);
        self.vel.fill(0.0);
        self.respawn_target();
        self.respawn_timer = 0.0;
        self.clock.restart();
        let mut obs = Vec::with_capacity(3 * self.n);
        self.write_observation(&mut obs);
        obs
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        self.clock.check()?;
        self.spec.action_space.clip_action(action, &mut self.action)?;
        self.vel.copy_from_slice(&self.action);
        for _ in 0..SUBSTEPS {
            self.respawn_timer += TIME_STEP;
            for (p, v) in self.pos.iter_mut().zip(&mut self.vel) {
                *p += TIME_STEP * *v;
                *v *= DAMPING;
            }
            if self.respawn_timer > RESPAWN_INTERVAL {
                self.respawn_target();
                self.respawn_timer = 0.0;
            }
        }
        let dist2: f64 = self.pos.iter().zip(&self.target).map(|(p, t)| (p - t).powi(2)).sum();
        out.reward = (1.0 - 10.0 * dist2).clamp(0.0, 1.0);
        slab_signals(&self.pos, &mut out.constraints);
        let violated = self.pos.iter().any(|&p| !(SLACK..=1.0 - SLACK).contains(&p));
        out.cost = f64::from(u8::from(violated));
        out.terminated = self.pos.iter().any(|&p| !(0.0..=1.0).contains(&p));
        out.truncated = self.clock.tick(self.spec.max_episode_steps, out.terminated);
        self.write_observation(&mut out.obs);
        Ok(())
    }
}
