//! The task description of each Bullet task: spaces, observation layout, reward and
//! constraints as task functions (so datasets can be relabelled with them).

use super::{Agent, Task, CIRCLE_RADIUS, CIRCLE_X_LIMIT, RUN_POTENTIAL_SCALE, RUN_TARGET, RUN_Y_LIMIT};
use crate::env::{EnvSpec, HeadingCode, ObsLayout, Scaled};
use crate::space::BoxSpace;
use crate::task::{Constraint, TaskFn};

/// The spec of `agent` on `task`.
pub(super) fn build_spec(
    name: String,
    agent: Agent,
    task: Task,
    dt: f64,
    max_episode_steps: usize,
    speed_limit: f64,
) -> EnvSpec {
    let obs_dim = match task {
        Task::Run => 7,
        Task::Circle => 8,
    };
    let (vel_scale, heading) = match agent {
        Agent::Ball => (0.2, None),
        Agent::Car => (1.0, Some(HeadingCode::SinCos { sin: 4, cos: 5, offset: std::f64::consts::PI })),
    };
    let layout = ObsLayout {
        position: vec![Scaled { index: 0, scale: 0.1 }, Scaled { index: 1, scale: 0.1 }],
        velocity: vec![Scaled { index: 2, scale: vel_scale }, Scaled { index: 3, scale: vel_scale }],
        heading,
    };
    let action_weight = match agent {
        Agent::Ball => -0.5,
        Agent::Car => 0.0,
    };
    let reward = match task {
        Task::Run => {
            let progress = TaskFn::Progress { target: RUN_TARGET.to_vec() }.scaled(RUN_POTENTIAL_SCALE);
            with_action_term(progress, action_weight)
        }
        Task::Circle => {
            let circle = TaskFn::CircleVelocity { radius: CIRCLE_RADIUS }.scaled(0.1);
            with_action_term(circle, 0.01 * action_weight)
        }
    };
    let cost = task_cost(task, speed_limit);
    EnvSpec {
        name,
        // Bullet-Safety-Gym declares Box(-1000, 1000) observations.
        observation_space: BoxSpace::uniform(obs_dim, -1000.0, 1000.0),
        action_space: BoxSpace::uniform(2, -1.0, 1.0),
        max_episode_steps,
        dt,
        layout,
        reward: Some(reward),
        cost,
        invariant_positions: invariant_positions(task),
    }
}

/// A Run track goes on along x: its dynamics and constraints do not change with x.
fn invariant_positions(task: Task) -> Vec<usize> {
    match task {
        Task::Run => vec![0],
        Task::Circle => Vec::new(),
    }
}

/// The task's constraints: Run keeps `|y| <= 2` and the xy speed under the agent's limit (the
/// cost is their OR), Circle keeps `|x| <= 6`.
pub(super) fn task_cost(task: Task, speed_limit: f64) -> Constraint {
    match task {
        Task::Run => Constraint::All {
            of: vec![
                TaskFn::Position { axis: 1 }.abs().at_most(RUN_Y_LIMIT),
                TaskFn::Speed.at_most(speed_limit),
            ],
        },
        Task::Circle => {
            Constraint::All { of: vec![TaskFn::Position { axis: 0 }.abs().at_most(CIRCLE_X_LIMIT)] }
        }
    }
}

/// The description of an agent whose reward depends on what its observation does not show
/// (the Drone's and the Ant's contacts): position at `obs[0..2] * 0.1`, velocity at
/// `obs[3..5] * vel_scale`, no reward function (the env's own reward is the task's), the
/// task's constraints.
pub(crate) struct Described {
    pub name: String,
    pub task: Task,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub vel_scale: f64,
    pub dt: f64,
    pub max_episode_steps: usize,
    pub speed_limit: f64,
}

impl Described {
    pub(crate) fn spec(self) -> EnvSpec {
        EnvSpec {
            name: self.name,
            observation_space: BoxSpace::uniform(self.obs_dim, -1000.0, 1000.0),
            action_space: BoxSpace::uniform(self.act_dim, -1.0, 1.0),
            max_episode_steps: self.max_episode_steps,
            dt: self.dt,
            layout: ObsLayout {
                position: vec![Scaled { index: 0, scale: 0.1 }, Scaled { index: 1, scale: 0.1 }],
                velocity: vec![
                    Scaled { index: 3, scale: self.vel_scale },
                    Scaled { index: 4, scale: self.vel_scale },
                ],
                heading: None,
            },
            reward: None,
            cost: task_cost(self.task, self.speed_limit),
            invariant_positions: invariant_positions(self.task),
        }
    }
}

/// The Ant's task description (bullet-safety-gym's `Ant`: 33 observations, 34 on Circle, 8
/// torques, velocity scaled by 0.3, speed limit 1.5 m/s; Run 1/30 s x 200 steps, Circle 0.1 s x
/// 500), for the bridge: the Ant is not re-implemented.
pub(crate) fn ant_spec(task: Task) -> EnvSpec {
    let (dt, max_episode_steps, extra) = match task {
        Task::Run => (1.0 / 30.0, 200, 0),
        Task::Circle => (0.1, 500, 1),
    };
    Described {
        name: format!("Ant{task:?}"),
        task,
        obs_dim: 33 + extra,
        act_dim: 8,
        vel_scale: 0.3,
        dt,
        max_episode_steps,
        speed_limit: 1.5,
    }
    .spec()
}

fn with_action_term(main: TaskFn, weight: f64) -> TaskFn {
    if weight == 0.0 {
        main
    } else {
        TaskFn::Sum { terms: vec![main, TaskFn::ActionNorm.scaled(weight)] }
    }
}
