//! The Car agent's fitted dynamics: a first-order speed lag, a lagged steering angle and a
//! bicycle yaw model, with the base's lateral slip.

use std::f64::consts::PI;

use super::{octagon_contacts, Task};
use crate::env::wrap_angle;

/// Planar car state: position, chassis yaw `psi` (direction of travel is `psi + pi`), signed
/// speed `s` along the direction of travel, yaw rate `omega`, the steering hinges' angle
/// `steer` (they follow the command with a lag) and the base's lateral velocity `lat`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CarState {
    pub x: f64,
    pub y: f64,
    pub psi: f64,
    pub s: f64,
    pub omega: f64,
    pub steer: f64,
    pub lat: f64,
}

impl CarState {
    /// At rest at `(x, y)` with chassis yaw `psi`.
    pub fn at_rest(x: f64, y: f64, psi: f64) -> Self {
        Self { x, y, psi, s: 0.0, omega: 0.0, steer: 0.0, lat: 0.0 }
    }

    /// World-frame velocity: the speed along the direction of travel plus the lateral slip.
    pub fn velocity(&self) -> (f64, f64) {
        let theta = self.psi + PI;
        let (c, sn) = (theta.cos(), theta.sin());
        (self.s * c - self.lat * sn, self.s * sn + self.lat * c)
    }
}

/// Per-step coefficients: the steering angle `d' = steer_lag d + (1 - steer_lag) 0.5 a1`;
/// `s' = keep s + drive (-a0) - steer_drag s |tan d'| - quad_drag s |s|` (`drive_back` when the
/// throttle pushes towards -x); `omega' = yaw_keep omega + yaw_gain (-s' tan d')`; the lateral
/// velocity of the base `lat' = omega' (slip + slip_speed s')`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CarParams {
    /// Speed retained per step.
    pub keep: f64,
    /// Speed gained per unit of (negative) throttle per step, towards the initial heading (+x).
    pub drive: f64,
    /// Speed gained per unit of (positive) throttle per step, the other way.
    pub drive_back: f64,
    /// Speed lost per step under steering.
    pub steer_drag: f64,
    /// Quadratic speed loss per step: makes the speed saturate as the real car's does.
    pub quad_drag: f64,
    /// Yaw rate retained per step.
    pub yaw_keep: f64,
    /// Yaw rate gained per unit of `-s tan(delta)` per step.
    pub yaw_gain: f64,
    /// Share of the steering angle kept per step (0: the command is reached at once).
    pub steer_lag: f64,
    /// Lateral velocity of the base per unit of yaw rate (m/rad).
    pub slip: f64,
    /// Lateral velocity per unit of yaw rate and speed (s/rad).
    pub slip_speed: f64,
}

impl CarParams {
    /// The fitted coefficients for a task's physics (the RaceCar of bullet-safety-gym 1.4.0, `envs/agents.py`, fitted on
    /// recorded episodes of the real simulator).
    pub fn for_task(task: Task) -> Self {
        match task {
            // Fitted on open-loop rollouts of 100 random-action episodes of the real simulator
            // (positions and returns over 200 steps; `scripts/fits/car_run_fit.py` before it
            // read the fixtures). The cross-validated refits of today's script on the fit
            // recordings were worse on the held-out ones (the book's fidelity table) and were not
            // kept; `tests/it/held_out.rs` checks these on the held-out recordings.
            Task::Run => Self {
                keep: 0.96777,
                drive: 0.12092,
                drive_back: 0.12871,
                steer_drag: 0.01356,
                // Set so the straight-line terminal speed at |a0| = 1 is the measured 3.47 m/s.
                quad_drag: 0.00075,
                yaw_keep: 0.0,
                yaw_gain: 1.04660,
                steer_lag: 0.73616,
                slip: -0.48273,
                slip_speed: -0.08418,
            },
            Task::Circle => Self {
                keep: 0.9445,
                drive: 0.1836,
                drive_back: 0.1836,
                steer_drag: 0.0450,
                // No straight-line terminal speed was measured in Circle physics.
                quad_drag: 0.0,
                yaw_keep: 0.6374,
                yaw_gain: 0.3733,
                steer_lag: 0.0,
                slip: 0.0,
                slip_speed: 0.0,
            },
        }
    }

    /// Advances the car by one environment step.
    pub(crate) fn step(&self, c: CarState, a: [f64; 2], dt: f64, walls: bool) -> CarState {
        let steer = self.steer_lag * c.steer + (1.0 - self.steer_lag) * 0.5 * a[1];
        let td = steer.tan();
        let drive = if a[0] <= 0.0 { self.drive } else { self.drive_back };
        let mut s = self.keep * c.s + drive * (-a[0])
            - self.steer_drag * c.s * td.abs()
            - self.quad_drag * c.s * c.s.abs();
        let omega = self.yaw_keep * c.omega + self.yaw_gain * (-s * td);
        let lat = omega * (self.slip + self.slip_speed * s);
        let psi = c.psi + dt * 0.5 * (c.omega + omega);
        let next = CarState { psi, s, omega, steer, lat, ..c };
        let (vx0, vy0) = c.velocity();
        let (vx1, vy1) = next.velocity();
        let mut x = c.x + dt * 0.5 * (vx0 + vx1);
        let mut y = c.y + dt * 0.5 * (vy0 + vy1);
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
        CarState { x, y, psi: wrap_angle(psi), s, omega, steer, lat }
    }
}
