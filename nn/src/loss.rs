//! Losses and their gradients as plain functions.

/// Mean squared error over every element; writes `d loss / d y` (scaled by `weight`) into
/// `grad` (added, so several losses can share one gradient buffer) and returns
/// `weight * loss`.
pub fn mse(y: &[f32], target: &[f32], weight: f32, grad: &mut [f32]) -> f32 {
    let n = y.len() as f32;
    let mut sum = 0.0f32;
    for ((g, a), b) in grad.iter_mut().zip(y).zip(target) {
        let d = a - b;
        sum += d * d;
        *g += weight * 2.0 * d / n;
    }
    weight * sum / n
}

/// Mean over rows of the log-sum-exp of each row of `y` (`rows x cols`); adds the gradient
/// (`softmax / rows`, scaled by `weight`) into `grad` and returns `weight * value`.
pub fn mean_logsumexp(y: &[f32], cols: usize, weight: f32, grad: &mut [f32]) -> f32 {
    let rows = y.len() / cols;
    let mut total = 0.0f32;
    for (row, g) in y.chunks_exact(cols).zip(grad.chunks_exact_mut(cols)) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let sum: f32 = row.iter().map(|v| (v - max).exp()).sum();
        total += max + sum.ln();
        for (gi, v) in g.iter_mut().zip(row) {
            *gi += weight * (v - max).exp() / sum / rows as f32;
        }
    }
    weight * total / rows as f32
}
