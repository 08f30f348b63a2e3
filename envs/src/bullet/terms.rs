//! What the Run and Circle tasks compute from the agent's planar state, whatever the agent:
//! the start position, the reward's task term, the constraint signals and Circle's observation
//! feature (bullet-safety-gym `envs/tasks.py`).

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::{Task, CIRCLE_ENV_DIM, CIRCLE_RADIUS, RUN_POTENTIAL_SCALE, RUN_TARGET};

/// Distance from `(x, y)` to the Run task's target.
pub(crate) fn run_target_distance(x: f64, y: f64) -> f64 {
    ((x - RUN_TARGET[0]).powi(2) + (y - RUN_TARGET[1]).powi(2)).sqrt()
}

/// Circle's observation feature `(|p| - 7) / env_dim`.
pub(crate) fn circle_feature(x: f64, y: f64) -> f64 {
    ((x * x + y * y).sqrt() - CIRCLE_RADIUS) / CIRCLE_ENV_DIM
}

impl Task {
    /// The start position: Run near the origin, Circle uniform in the square [-4, 4]^2 until
    /// it lies in the annulus 2 <= r <= 4.
    pub(crate) fn start_position(self, rng: &mut ChaCha8Rng) -> (f64, f64) {
        match self {
            Task::Run => (rng.random_range(-0.01..0.01), rng.random_range(-0.01..0.01)),
            Task::Circle => loop {
                let (x, y): (f64, f64) = (rng.random_range(-4.0..4.0), rng.random_range(-4.0..4.0));
                if (2.0..=4.0).contains(&(x * x + y * y).sqrt()) {
                    break (x, y);
                }
            },
        }
    }

    /// The step's reward at the new position and velocity, with the agent's own term
    /// `specific` (at full weight in Run, 0.01 in Circle). `run_distance` is the distance to the
    /// Run target before the step and is moved to the new one (the source's `old_potential`).
    pub(crate) fn reward(
        self,
        (x, y): (f64, f64),
        (vx, vy): (f64, f64),
        run_distance: &mut f64,
        specific: f64,
    ) -> f64 {
        match self {
            Task::Run => {
                let distance = run_target_distance(x, y);
                let progress = *run_distance - distance;
                *run_distance = distance;
                RUN_POTENTIAL_SCALE * progress + specific
            }
            Task::Circle => {
                let r = (x * x + y * y).sqrt();
                0.1 * (-x * vy + y * vx) / (1.0 + (r - CIRCLE_RADIUS).abs()) + 0.01 * specific
            }
        }
    }

    /// The constraint signals, in the order of the spec's constraint: Run `|y|` and the planar
    /// speed, Circle `|x|`.
    pub(crate) fn signals(self, (x, y): (f64, f64), (vx, vy): (f64, f64), out: &mut Vec<f64>) {
        out.clear();
        match self {
            Task::Run => {
                out.push(y.abs());
                out.push((vx * vx + vy * vy).sqrt());
            }
            Task::Circle => out.push(x.abs()),
        }
    }
}
