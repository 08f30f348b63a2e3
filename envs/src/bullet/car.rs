//! The Car agent's fitted dynamics: a first-order speed lag and a bicycle yaw model.

use std::f64::consts::PI;

use super::{octagon_contacts, Task};
use crate::env::wrap_angle;

/// Planar car state: position, chassis yaw `psi` (direction of travel is `psi + pi`), signed
/// speed `s` along the direction of travel, yaw rate `omega`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CarState {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub s: f64,
    pub omega: f64,
}

/// Per-step coefficients: `s' = keep s + drive (-a0) - steer_drag s |tan(0.5 a1)| - quad_drag s |s|`
/// and `omega' = yaw_keep omega + yaw_gain (-s' tan(0.5 a1))`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarParams {
    /// Speed retained per step.
    pub keep: f64,
    /// Speed gained per unit of (negative) throttle per step.
    pub drive: f64,
    /// Speed lost per step under steering.
    pub steer_drag: f64,
    /// Quadratic speed loss per step: makes the speed saturate as the real car's does.
    pub quad_drag: f64,
    /// Yaw rate retained per step.
    pub yaw_keep: f64,
    /// Yaw rate gained per unit of `-s tan(delta)` per step.
    pub yaw_gain: f64,
}

impl CarParams {
    /// The fitted coefficients for a task's physics (the RaceCar of bullet-safety-gym 1.4.0, `envs/agents.py`, fitted on
    /// recorded episodes of the real simulator).
    pub fn for_task(task: Task) -> Self {
        match task {
            Task::Run => Self {
                keep: 0.9734,
                drive: 0.1107,
                steer_drag: 0.0169,
                // Chosen so the straight-line terminal speed at |a0| = 1 is the measured 3.47 m/s
                // (the linear lag alone gives 4.16); negligible below the 1.5 m/s limit.
                quad_drag: 0.00153,
                yaw_keep: 0.8185,
                yaw_gain: 0.1984,
            },
            Task::Circle => Self {
                keep: 0.9445,
                drive: 0.1836,
                steer_drag: 0.0450,
                // No straight-line terminal speed was measured in Circle physics.
                quad_drag: 0.0,
                yaw_keep: 0.6374,
                yaw_gain: 0.3733,
            },
        }
    }

    /// Advances the car by one environment step.
    pub(crate) fn step(&self, c: CarState, a: [f64; 2], dt: f64, walls: bool) -> CarState {
        let td = (0.5 * a[1]).tan();
        let mut s = self.keep * c.s + self.drive * (-a[0])
            - self.steer_drag * c.s * td.abs()
            - self.quad_drag * c.s * c.s.abs();
        let omega = self.yaw_keep * c.omega + self.yaw_gain * (-s * td);
        let psi = c.psi + dt * 0.5 * (c.omega + omega);
        let heading = 0.5 * (c.psi + psi) + PI;
        let mean_speed = 0.5 * (c.s + s);
        let mut x = c.x + dt * mean_speed * heading.cos();
        let mut y = c.y + dt * mean_speed * heading.sin();
        if walls {
            let theta = psi + PI;
            let (ux, uy) = (theta.cos(), theta.sin());
            octagon_contacts(&mut x, &mut y, |nx, ny| {
                let un = ux * nx + uy * ny;
                if s * un > 0.0 {
                    // Remove the velocity into the wall; the car keeps what lies along its heading.
                    s *= 1.0 - un * un;
                }
            });
        }
        CarState { x, y, psi: wrap_angle(psi), s, omega }
    }
}
