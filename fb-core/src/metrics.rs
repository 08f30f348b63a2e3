//! What one update reports: every loss term and the diagnostics (a line of the metrics file).

use nn::matmul;
use serde::{Deserialize, Serialize};

/// Every loss term and diagnostic of one update (a line of the metrics file).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Update number (1-based).
    pub step: u64,
    /// Off-diagonal TD term, summed over heads.
    pub fb_offdiag: f32,
    /// Diagonal term (-mean M_ii), summed over heads.
    pub fb_diag: f32,
    /// Orthonormality penalty (weighted).
    pub ortho: f32,
    /// max |B^T B / N - I| over the batch: the orthonormality diagnostic.
    pub orth_linf: f32,
    /// The VC penalty P summed over heads (0 for plain FB).
    pub vc_penalty: f32,
    /// alpha used this update (0 for plain FB).
    pub alpha: f32,
    /// Mean over the batch of the aggregated F(s, pi(s, z), z)^T z.
    pub q_mean: f32,
    /// Actor loss (-q_mean).
    pub actor_loss: f32,
}

/// `max |B^T B / N - I|`: how far the batch covariance of B is from the identity.
pub(crate) fn orth_linf(b: &[f32], n: usize, d: usize) -> f32 {
    let mut cov = vec![0.0f32; d * d];
    matmul::at_b(&mut cov, b, b, n, d, d, false);
    let mut worst = 0.0f32;
    for i in 0..d {
        for j in 0..d {
            let target = if i == j { 1.0 } else { 0.0 };
            worst = worst.max((cov[i * d + j] / n as f32 - target).abs());
        }
    }
    worst
}
