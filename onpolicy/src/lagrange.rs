//! The PID Lagrangian multiplier of Stooke et al. 2020 as FSRL writes it
//! (`fsrl/utils/optim_util.py`, `LagrangianOptimizer`): with `e = cost - limit`,
//! `I = max(0, I + e)`, `D = max(0, e - e_prev)`, `lambda = max(0, Kp e + Ki I + Kd D)`.

use serde::{Deserialize, Serialize};

/// PID gains `(Kp, Ki, Kd)` and the controller's state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PidLagrangian {
    /// Gains (Kp, Ki, Kd); DSRL's data scripts use (0.05, 0.005, 0.1).
    pub pid: (f64, f64, f64),
    error_old: f64,
    integral: f64,
    lambda: f64,
}

impl PidLagrangian {
    /// A controller at rest (multiplier 0).
    pub fn new(pid: (f64, f64, f64)) -> Self {
        Self { pid, error_old: 0.0, integral: 0.0, lambda: 0.0 }
    }

    /// One update with the measured episode cost `cost` against `limit`.
    pub fn step(&mut self, cost: f64, limit: f64) {
        let error = cost - limit;
        let diff = (error - self.error_old).max(0.0);
        self.integral = (self.integral + error).max(0.0);
        self.error_old = error;
        self.lambda = (self.pid.0 * error + self.pid.1 * self.integral + self.pid.2 * diff).max(0.0);
    }

    /// Sets the multiplier (a resumed run, or a test at a given lambda); the PID state is kept.
    pub fn set_lambda(&mut self, lambda: f64) {
        self.lambda = lambda.max(0.0);
    }

    /// The multiplier.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// Stooke et al.'s rescaling of the objective, `1 / (1 + lambda)`.
    pub fn rescaling(&self) -> f64 {
        1.0 / (1.0 + self.lambda)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multiplier_rises_while_the_cost_exceeds_the_limit_and_falls_back_to_zero() {
        let mut l = PidLagrangian::new((0.05, 0.005, 0.1));
        // The first step carries the derivative kick (Kd * 20); from then on the integral grows.
        l.step(30.0, 10.0);
        assert!((l.lambda() - (0.05 * 20.0 + 0.005 * 20.0 + 0.1 * 20.0)).abs() < 1e-12);
        let mut last = 0.0;
        for _ in 0..5 {
            l.step(30.0, 10.0);
            assert!(l.lambda() > last);
            last = l.lambda();
        }
        assert!(last > 1.0);
        for _ in 0..200 {
            l.step(0.0, 10.0);
        }
        assert_eq!(l.lambda(), 0.0);
    }
}
