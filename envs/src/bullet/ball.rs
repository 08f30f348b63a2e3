//! The Ball agent's fitted dynamics.

use super::{octagon_contacts, Task};

/// Radius of the ball (m); the rolling constraint gives omega = (-v_y / r, v_x / r, 0).
pub(crate) const RADIUS: f64 = 0.5;

/// Coefficients of `dv/dt = gain a - coulomb v/|v| - linear v - quadratic |v| v`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BallParams {
    /// Acceleration per unit action (m/s^2); a rolling sphere gives 3.5 N / 0.42 kg = 8.33.
    pub gain: f64,
    /// Rolling-resistance deceleration (m/s^2), never reversing the velocity.
    pub coulomb: f64,
    /// Linear drag (1/s).
    pub linear: f64,
    /// Quadratic drag (1/m).
    pub quadratic: f64,
    /// Speed into a wall above which the ball bounces instead of sticking (m/s).
    pub bounce_speed: f64,
    /// Restitution of a bounce.
    pub restitution: f64,
}

impl BallParams {
    /// The coefficients for a task's physics (see the module docs for their provenance).
    pub fn for_task(task: Task) -> Self {
        match task {
            Task::Run => Self {
                gain: 8.2875,
                coulomb: 0.3126,
                linear: 0.0514,
                quadratic: 0.0498,
                bounce_speed: 2.0,
                restitution: 0.6,
            },
            Task::Circle => Self {
                gain: 8.109,
                coulomb: 0.0,
                linear: 0.134,
                quadratic: 0.0441,
                bounce_speed: 2.0,
                restitution: 0.6,
            },
        }
    }

    /// Advances `[x, y, vx, vy]` by one environment step of `dt` split into `substeps`.
    pub(crate) fn step(
        &self,
        s: [f64; 4],
        a: [f64; 2],
        dt: f64,
        substeps: usize,
        walls: bool,
    ) -> (f64, f64, f64, f64) {
        let [mut x, mut y, mut vx, mut vy] = s;
        let h = dt / substeps as f64;
        let mut speed = (vx * vx + vy * vy).sqrt();
        for _ in 0..substeps {
            vx += h * (self.gain * a[0] - self.linear * vx - self.quadratic * speed * vx);
            vy += h * (self.gain * a[1] - self.linear * vy - self.quadratic * speed * vy);
            speed = (vx * vx + vy * vy).sqrt();
            if speed > 0.0 && self.coulomb > 0.0 {
                let slowed = (speed - h * self.coulomb).max(0.0);
                vx *= slowed / speed;
                vy *= slowed / speed;
                speed = slowed;
            }
            x += h * vx;
            y += h * vy;
            if walls {
                let mut touched = false;
                octagon_contacts(&mut x, &mut y, |nx, ny| {
                    let vn = vx * nx + vy * ny;
                    if vn > 0.0 {
                        let after = if vn > self.bounce_speed { -self.restitution * vn } else { 0.0 };
                        vx += (after - vn) * nx;
                        vy += (after - vn) * ny;
                        touched = true;
                    }
                });
                if touched {
                    speed = (vx * vx + vy * vy).sqrt();
                }
            }
        }
        (x, y, vx, vy)
    }
}
