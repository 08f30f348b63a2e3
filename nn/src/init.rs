//! Seeded initialisations.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// An orthogonal `rows x cols` matrix (row-major) times `gain`, as `torch.nn.init.orthogonal_`:
/// the Q factor of a Gaussian matrix, with the signs of R's diagonal folded in so the result is
/// uniformly distributed. Rows are orthonormal when `rows <= cols`, columns otherwise.
pub fn orthogonal(rows: usize, cols: usize, gain: f32, rng: &mut impl Rng) -> Vec<f32> {
    // Orthonormalise the vectors of the longer side's transpose: `short` vectors of `long` length.
    let (short, long) = if rows <= cols { (rows, cols) } else { (cols, rows) };
    let mut q: Vec<Vec<f64>> =
        (0..short).map(|_| (0..long).map(|_| StandardNormal.sample(rng)).collect()).collect();
    // Modified Gram-Schmidt in f64; R's diagonal is the norm (positive), matching QR with the
    // sign correction applied.
    for i in 0..short {
        for j in 0..i {
            let dot: f64 = q[i].iter().zip(&q[j]).map(|(a, b)| a * b).sum();
            let qj = q[j].clone();
            q[i].iter_mut().zip(&qj).for_each(|(a, b)| *a -= dot * b);
        }
        let norm = q[i].iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-300);
        q[i].iter_mut().for_each(|a| *a /= norm);
    }
    let mut out = vec![0.0f32; rows * cols];
    for r in 0..rows {
        for c in 0..cols {
            let v = if rows <= cols { q[r][c] } else { q[c][r] };
            out[r * cols + c] = gain * v as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn orthogonal_rows_or_columns() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        for (rows, cols) in [(4, 9), (9, 4), (6, 6)] {
            let w = orthogonal(rows, cols, 1.0, &mut rng);
            let (n, dot): (usize, Box<dyn Fn(usize, usize) -> f32>) = if rows <= cols {
                (rows, Box::new(|a, b| (0..cols).map(|c| w[a * cols + c] * w[b * cols + c]).sum()))
            } else {
                (cols, Box::new(|a, b| (0..rows).map(|r| w[r * cols + a] * w[r * cols + b]).sum()))
            };
            for a in 0..n {
                for b in 0..n {
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot(a, b) - want).abs() < 1e-5, "{rows}x{cols} ({a},{b})");
                }
            }
        }
    }
}
