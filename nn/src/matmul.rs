//! Row-major matrix products on faer: the only kernels the layers need. This is the seam a GPU
//! backend would replace.

use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicUsize, Ordering};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Threads used by every matrix product; 1 (measured fastest at these sizes on 2 vCPUs) unless
/// set with [`set_threads`].
static THREADS: AtomicUsize = AtomicUsize::new(1);

/// Sets the number of threads the matrix products use (0 is taken as 1). More than one runs
/// the products on rayon's global pool.
pub fn set_threads(n: usize) {
    tracing::debug!(threads = n.max(1), "matrix-product threads");
    THREADS.store(n.max(1), Ordering::Relaxed);
}

/// The number of threads the matrix products use.
pub fn threads() -> usize {
    THREADS.load(Ordering::Relaxed)
}

/// Products of fewer multiply-adds than this run on one thread whatever [`set_threads`] says:
/// handing half of one to another thread costs 50-100 µs on a 2-vCPU VM, more than it saves
/// (measured on a row-major `a b^T`: 512 x 41 x 256 took 77 µs on one thread and 160 µs on two;
/// 512 x 256 x 256 483 / 499 µs; 1024 x 1024 x 1024 14.8 / 9.4 ms).
pub const MIN_PARALLEL_MACS: usize = 1 << 24;

fn par(m: usize, k: usize, n: usize) -> Par {
    par_for(threads(), m, k, n)
}

/// The parallelism of an `m x k x n` product given `threads`.
fn par_for(threads: usize, m: usize, k: usize, n: usize) -> Par {
    match NonZeroUsize::new(threads) {
        Some(t) if t.get() > 1 && m.saturating_mul(k).saturating_mul(n) >= MIN_PARALLEL_MACS => Par::Rayon(t),
        _ => Par::Seq,
    }
}

/// `c (m x n) = alpha * a (m x k) * b^T` where `b` is `n x k` (both row-major), plus `c` when
/// `accumulate`.
pub fn a_bt(c: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, accumulate: bool) {
    let a = MatRef::from_row_major_slice(a, m, k);
    let b = MatRef::from_row_major_slice(b, n, k);
    let c = MatMut::from_row_major_slice_mut(c, m, n);
    matmul(c, accum(accumulate), a, b.transpose(), 1.0f32, par(m, k, n));
}

/// `c (m x n) = a (m x k) * b (k x n)`, plus `c` when `accumulate`.
pub fn a_b(c: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, accumulate: bool) {
    let a = MatRef::from_row_major_slice(a, m, k);
    let b = MatRef::from_row_major_slice(b, k, n);
    let c = MatMut::from_row_major_slice_mut(c, m, n);
    matmul(c, accum(accumulate), a, b, 1.0f32, par(m, k, n));
}

/// `c (m x n) = a^T b` where `a` is `k x m` and `b` is `k x n`, plus `c` when `accumulate`.
pub fn at_b(c: &mut [f32], a: &[f32], b: &[f32], k: usize, m: usize, n: usize, accumulate: bool) {
    let a = MatRef::from_row_major_slice(a, k, m);
    let b = MatRef::from_row_major_slice(b, k, n);
    let c = MatMut::from_row_major_slice_mut(c, m, n);
    matmul(c, accum(accumulate), a.transpose(), b, 1.0f32, par(m, k, n));
}

/// Writes the transpose of the row-major `rows x cols` matrix `a` into `out` (`cols x rows`),
/// in 32 x 32 tiles so both sides stay in cache.
pub fn transpose(out: &mut [f32], a: &[f32], rows: usize, cols: usize) {
    const TILE: usize = 32;
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            for c in c0..(c0 + TILE).min(cols) {
                let dst = &mut out[c * rows + r0..c * rows + (r0 + TILE).min(rows)];
                for (k, d) in dst.iter_mut().enumerate() {
                    *d = a[(r0 + k) * cols + c];
                }
            }
        }
    }
}

fn accum(accumulate: bool) -> Accum {
    if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_large_products_use_more_than_one_thread() {
        assert!(matches!(par_for(2, 512, 41, 256), Par::Seq));
        assert!(matches!(par_for(2, 512, 256, 256), Par::Rayon(t) if t.get() == 2));
        assert!(matches!(par_for(1, 1024, 1024, 1024), Par::Seq));
        assert!(matches!(par_for(0, 1024, 1024, 1024), Par::Seq));
        assert!(matches!(par_for(2, usize::MAX, 2, 2), Par::Rayon(_)), "no overflow");
    }

    #[test]
    fn products_match_the_naive_loops() {
        let (m, k, n) = (3, 4, 2);
        let a: Vec<f32> = (0..m * k).map(|i| i as f32 * 0.5 - 2.0).collect();
        let b: Vec<f32> = (0..n * k).map(|i| 1.0 - i as f32 * 0.25).collect();
        let mut c = vec![0.0; m * n];
        a_bt(&mut c, &a, &b, m, k, n, false);
        for i in 0..m {
            for j in 0..n {
                let want: f32 = (0..k).map(|p| a[i * k + p] * b[j * k + p]).sum();
                assert!((c[i * n + j] - want).abs() < 1e-5);
            }
        }
        let bt: Vec<f32> = (0..k * n).map(|idx| b[(idx % n) * k + idx / n]).collect(); // k x n
        let mut c2 = vec![1.0; m * n];
        a_b(&mut c2, &a, &bt, m, k, n, true);
        for (x, y) in c2.iter().zip(&c) {
            assert!((x - (y + 1.0)).abs() < 1e-5);
        }
        let mut g = vec![0.0; k * n];
        at_b(&mut g, &a, &c, m, k, n, false); // (k x m)^T? a is m x k: a^T c is k x n
        for p in 0..k {
            for j in 0..n {
                let want: f32 = (0..m).map(|i| a[i * k + p] * c[i * n + j]).sum();
                assert!((g[p * n + j] - want).abs() < 1e-4);
            }
        }
    }
}
