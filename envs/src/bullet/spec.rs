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
    let (reward, cost) = match task {
        Task::Run => {
            let progress = TaskFn::Progress { target: RUN_TARGET.to_vec() }.scaled(RUN_POTENTIAL_SCALE);
            let cost = Constraint::All {
                of: vec![
                    TaskFn::Position { axis: 1 }.abs().at_most(RUN_Y_LIMIT),
                    TaskFn::Speed.at_most(speed_limit),
                ],
            };
            (with_action_term(progress, action_weight), cost)
        }
        Task::Circle => {
            let circle = TaskFn::CircleVelocity { radius: CIRCLE_RADIUS }.scaled(0.1);
            let cost =
                Constraint::All { of: vec![TaskFn::Position { axis: 0 }.abs().at_most(CIRCLE_X_LIMIT)] };
            (with_action_term(circle, 0.01 * action_weight), cost)
        }
    };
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
    }
}

fn with_action_term(main: TaskFn, weight: f64) -> TaskFn {
    if weight == 0.0 {
        main
    } else {
        TaskFn::Sum { terms: vec![main, TaskFn::ActionNorm.scaled(weight)] }
    }
}
