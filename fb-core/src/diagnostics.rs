//! How well a reward lies in the span of `B`. FB represents a reward `r(s')` as
//! `mean r + B(s')^T z_raw` (Touati and Ollivier 2021: with `E[B B^T] = I` in the data, `z_raw =
//! E[(r - mean r) B(s')]` is the least-squares fit). Two R^2 on the inference rows say whether a
//! zero-shot failure is the representation's (the reward is not in B's span) or the policy's:
//! the least-squares fit of the labels on `B(s')` (the best any z could do) and the fit the
//! inferred task itself implies.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::model::TaskVector;

/// The two fits' R^2 (1 for a constant reward, which the mean represents exactly).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpanFit {
    /// Least squares of the labels on `B(s')` with an intercept.
    pub least_squares: f64,
    /// `mean r + B(s')^T z_raw` with the inferred task's own vector.
    pub inferred: f64,
}

/// The R^2 of both fits of `labels` (`n`) from `b` (`n x d`, [`crate::Representation::embed_backward`])
/// and the task `infer_z` gave for them. Needs more rows than `d + 1`.
pub fn reward_span(b: &[f32], d: usize, labels: &[f32], task: &TaskVector) -> Result<SpanFit> {
    let n = labels.len();
    if d == 0 || b.len() != n * d {
        return Err(Error::Shape { what: "B rows for the reward span", expected: n * d, found: b.len() });
    }
    if task.raw.len() != d {
        return Err(Error::Shape {
            what: "task vector for the reward span",
            expected: d,
            found: task.raw.len(),
        });
    }
    if n <= d + 1 {
        return Err(Error::Config(format!("the reward span needs more than {} rows, got {n}", d + 1)));
    }
    let y = DVector::from_iterator(n, labels.iter().map(|&v| f64::from(v)));
    let total = (&y - DVector::repeat(n, y.mean())).norm_squared();
    let bm = DMatrix::from_row_iterator(n, d, b.iter().map(|&v| f64::from(v)));
    let inferred_residual = (0..n)
        .map(|i| {
            let fit = f64::from(task.mean_reward)
                + (0..d).map(|k| bm[(i, k)] * f64::from(task.raw[k])).sum::<f64>();
            (y[i] - fit).powi(2)
        })
        .sum::<f64>();
    // Least squares with an intercept, on centred columns, with a ridge far below the data's
    // scale so a collapsed B (rank below d) still solves.
    let mut centred = bm;
    for mut column in centred.column_iter_mut() {
        let mean = column.mean();
        column.add_scalar_mut(-mean);
    }
    let yc = &y - DVector::repeat(n, y.mean());
    let mut gram = centred.tr_mul(&centred);
    let ridge = 1e-9 * (gram.trace() / d as f64).max(1e-12);
    for k in 0..d {
        gram[(k, k)] += ridge;
    }
    let rhs = centred.tr_mul(&yc);
    let w = gram
        .cholesky()
        .ok_or_else(|| Error::Config("the reward span's normal equations are not positive definite".into()))?
        .solve(&rhs);
    let ls_residual = (&yc - &centred * w).norm_squared();
    let share = |residual: f64| if total > 0.0 { 1.0 - residual / total } else { 1.0 };
    Ok(SpanFit { least_squares: share(ls_residual), inferred: share(inferred_residual) })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Orthonormal-in-the-data B rows: `[cos t, sin t] * sqrt(2)` on a uniform grid of angles.
    fn circle(n: usize) -> Vec<f32> {
        (0..n)
            .flat_map(|i| {
                let t = std::f32::consts::TAU * i as f32 / n as f32;
                [t.cos() * 2f32.sqrt(), t.sin() * 2f32.sqrt()]
            })
            .collect()
    }

    fn task_for(b: &[f32], labels: &[f32]) -> TaskVector {
        let n = labels.len();
        let mean = labels.iter().sum::<f32>() / n as f32;
        let mut raw = vec![0.0f32; 2];
        for (row, &r) in b.chunks_exact(2).zip(labels) {
            raw[0] += (r - mean) * row[0] / n as f32;
            raw[1] += (r - mean) * row[1] / n as f32;
        }
        TaskVector::from_raw(raw, mean, 0.9)
    }

    #[test]
    fn a_reward_in_the_span_is_fitted_exactly_and_one_outside_it_is_not() {
        let n = 400;
        let b = circle(n);
        // r = 3 + 2 B_0 - B_1: in the span; both fits exact (the rows are orthonormal).
        let inside: Vec<f32> = b.chunks_exact(2).map(|r| 3.0 + 2.0 * r[0] - r[1]).collect();
        let fit = reward_span(&b, 2, &inside, &task_for(&b, &inside)).unwrap();
        assert!(fit.least_squares > 1.0 - 1e-9 && fit.inferred > 1.0 - 1e-6, "{fit:?}");
        // r = B_0^2 (cos^2, a second harmonic): orthogonal to both columns, nothing explained.
        let outside: Vec<f32> = b.chunks_exact(2).map(|r| r[0] * r[0]).collect();
        let fit = reward_span(&b, 2, &outside, &task_for(&b, &outside)).unwrap();
        assert!(fit.least_squares.abs() < 1e-6 && fit.inferred.abs() < 1e-6, "{fit:?}");
        // A task vector that is not the data's: the least squares stays exact, the inferred fit
        // drops below it.
        let wrong = TaskVector::from_raw(vec![-2.0, 1.0], 3.0, 0.9);
        let fit = reward_span(&b, 2, &inside, &wrong).unwrap();
        assert!(fit.least_squares > 1.0 - 1e-9 && fit.inferred < 0.0, "{fit:?}");
        // A constant reward: the mean is exact.
        let flat = vec![1.5f32; n];
        assert_eq!(reward_span(&b, 2, &flat, &task_for(&b, &flat)).unwrap().least_squares, 1.0);
    }

    #[test]
    fn shapes_and_too_few_rows_are_errors() {
        let b = circle(3);
        let labels = [1.0f32, 2.0, 3.0];
        let task = task_for(&b, &labels);
        assert!(reward_span(&b, 2, &labels, &task).unwrap_err().to_string().contains("more than 3"));
        assert!(reward_span(&b[..4], 2, &labels, &task).is_err());
        assert!(reward_span(&b, 2, &labels, &TaskVector::from_raw(vec![1.0], 0.0, 0.9)).is_err());
    }
}
