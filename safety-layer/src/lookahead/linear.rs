//! [`LinearDynamics`]: `s' = A s + B a`, exact where the system is known (the tests' double
//! integrator).

use super::Dynamics;
use crate::error::Result;

/// `s' = A s + B a` (row-major `A` of `d x d`, `B` of `d x n`), one member.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearDynamics {
    /// `A`, row-major.
    pub a: Vec<f64>,
    /// `B`, row-major.
    pub b: Vec<f64>,
    /// Observation width d.
    pub d: usize,
    /// Action width n.
    pub n: usize,
}

impl LinearDynamics {
    /// The double integrator `p' = p + dt v + dt^2/2 a`, `v' = v + dt a` (state `[p, v]`).
    pub fn double_integrator(dt: f64) -> Self {
        LinearDynamics { a: vec![1.0, dt, 0.0, 1.0], b: vec![0.5 * dt * dt, dt], d: 2, n: 1 }
    }
}

impl Dynamics for LinearDynamics {
    fn obs_dim(&self) -> usize {
        self.d
    }
    fn act_dim(&self) -> usize {
        self.n
    }
    fn members(&self) -> usize {
        1
    }
    fn step(&mut self, _: usize, obs: &[f64], actions: &[f64], rows: usize, next: &mut [f64]) -> Result<()> {
        let (d, n) = (self.d, self.n);
        for r in 0..rows {
            let (s, a) = (&obs[r * d..(r + 1) * d], &actions[r * n..(r + 1) * n]);
            for i in 0..d {
                let row_a = &self.a[i * d..(i + 1) * d];
                let row_b = &self.b[i * n..(i + 1) * n];
                next[r * d + i] = row_a.iter().zip(s).map(|(x, y)| x * y).sum::<f64>()
                    + row_b.iter().zip(a).map(|(x, y)| x * y).sum::<f64>();
            }
        }
        Ok(())
    }
}
