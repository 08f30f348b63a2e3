//! Matrix helpers of the FB loss: `M = A B^T` with its gradients, and the diagonal and
//! off-diagonal reductions, on reusable buffers (no N x N allocation per step).

use crate::matmul;

/// `M = A B^T` for `A: [n, d]`, `B: [m, d]`, kept in a reusable buffer with its gradients.
#[derive(Clone, Debug, Default)]
pub struct Gram {
    m: Vec<f32>,
    da: Vec<f32>,
    db: Vec<f32>,
    dims: (usize, usize, usize),
}

impl Gram {
    /// Computes and returns `M = A B^T` (`[n, m]`).
    pub fn forward(&mut self, a: &[f32], b: &[f32], n: usize, m: usize, d: usize) -> &[f32] {
        self.m.resize(n * m, 0.0);
        self.dims = (n, m, d);
        matmul::a_bt(&mut self.m, a, b, n, d, m, false);
        &self.m
    }

    /// The last `M`.
    pub fn value(&self) -> &[f32] {
        &self.m
    }

    /// Given `dL/dM`, returns `(dL/dA, dL/dB) = (dM B, dM^T A)`.
    pub fn backward(&mut self, dm: &[f32], a: &[f32], b: &[f32]) -> (&[f32], &[f32]) {
        let (n, m, d) = self.dims;
        self.da.resize(n * d, 0.0);
        self.db.resize(m * d, 0.0);
        matmul::a_b(&mut self.da, dm, b, n, m, d, false);
        matmul::at_b(&mut self.db, dm, a, n, m, d, false);
        (&self.da, &self.db)
    }
}

/// `weight * mean_{i != j} x_ij^2` over a square `[n, n]` matrix; adds the gradient into
/// `grad` and returns the value. Needs `n >= 2`.
pub fn offdiag_sq_mean(x: &[f32], n: usize, weight: f32, grad: &mut [f32]) -> f32 {
    let count = (n * (n - 1)) as f32;
    let mut sum = 0.0f32;
    for i in 0..n {
        for j in 0..n {
            if i != j {
                let v = x[i * n + j];
                sum += v * v;
                grad[i * n + j] += weight * 2.0 * v / count;
            }
        }
    }
    weight * sum / count
}

/// `weight * mean_i x_ii` over a square `[n, n]` matrix; adds the gradient into `grad`.
pub fn diag_mean(x: &[f32], n: usize, weight: f32, grad: &mut [f32]) -> f32 {
    let mut sum = 0.0f32;
    for i in 0..n {
        sum += x[i * n + i];
        grad[i * n + i] += weight / n as f32;
    }
    weight * sum / n as f32
}
