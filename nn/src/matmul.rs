//! Row-major matrix products on faer: the only kernels the layers need. This is the seam a GPU
//! backend would replace.

use std::num::NonZeroUsize;
use std::sync::atomic::{AtomicUsize, Ordering};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

/// Threads used by every matrix product and by the elementwise passes that split their rows;
/// 1 unless set with [`set_threads`].
static THREADS: AtomicUsize = AtomicUsize::new(1);

/// Sets the number of threads `nn` uses (0 is taken as 1). With 2, products and large
/// elementwise passes are split in two halves, one on the calling thread and one on
/// [`crate::pool`]'s spinning helper; very large products (over [`MIN_RAYON_MACS`]) with more
/// than 2 go to faer's rayon split.
pub fn set_threads(n: usize) {
    tracing::debug!(threads = n.max(1), "nn threads");
    THREADS.store(n.max(1), Ordering::Relaxed);
}

/// The number of threads `nn` uses.
pub fn threads() -> usize {
    THREADS.load(Ordering::Relaxed)
}

/// Runs `f` with `nn` on `n` threads, then restores the setting: a phase that runs its own
/// workers (the evaluation's runs) keeps `nn` from splitting products across them. The setting
/// is process-wide: call it from the thread that starts the phase, not from its workers (nested
/// calls with the same `n` inside are harmless).
pub fn with_threads<R>(n: usize, f: impl FnOnce() -> R) -> R {
    struct Restore(usize);
    impl Drop for Restore {
        fn drop(&mut self) {
            THREADS.store(self.0, Ordering::Relaxed);
        }
    }
    let _restore = Restore(threads());
    THREADS.store(n.max(1), Ordering::Relaxed);
    f()
}

/// Products of fewer multiply-adds than this are not split: the two halves' start and the wait
/// cost more than the half saved.
pub const MIN_SPLIT_MACS: usize = 1 << 18;

/// Products of more multiply-adds than this with more than 2 threads use faer's rayon split
/// (waking a pool thread costs 50-100 µs on a 2-vCPU VM: 512 x 41 x 256 took 77 µs on one
/// thread and 160 µs on two that way).
pub const MIN_RAYON_MACS: usize = 1 << 24;

/// How an `m x k x n` product runs given `threads`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Plan {
    Seq,
    Halves,
    Rayon(NonZeroUsize),
}

fn plan_for(threads: usize, m: usize, k: usize, n: usize) -> Plan {
    let macs = m.saturating_mul(k).saturating_mul(n);
    match threads {
        0 | 1 => Plan::Seq,
        t if t > 2 && macs >= MIN_RAYON_MACS => {
            Plan::Rayon(NonZeroUsize::new(t).unwrap_or(NonZeroUsize::MIN))
        }
        _ if macs >= MIN_SPLIT_MACS && m.max(n) >= 2 => Plan::Halves,
        _ => Plan::Seq,
    }
}

/// `c = a b` (any strides), `c` added to when `accum` is `Accum::Add`, by [`plan_for`].
fn product(c: MatMut<'_, f32>, accum: Accum, a: MatRef<'_, f32>, b: MatRef<'_, f32>) {
    let (m, k, n) = (a.nrows(), a.ncols(), b.ncols());
    match plan_for(threads(), m, k, n) {
        Plan::Seq => matmul(c, accum, a, b, 1.0f32, Par::Seq),
        Plan::Rayon(t) => matmul(c, accum, a, b, 1.0f32, Par::Rayon(t)),
        Plan::Halves if m >= n => {
            let (c0, c1) = c.split_at_row_mut(m / 2);
            let (a0, a1) = a.split_at_row(m / 2);
            crate::pool::join(
                || matmul(c0, accum, a0, b, 1.0f32, Par::Seq),
                || matmul(c1, accum, a1, b, 1.0f32, Par::Seq),
            );
        }
        Plan::Halves => {
            let (c0, c1) = c.split_at_col_mut(n / 2);
            let (b0, b1) = b.split_at_col(n / 2);
            crate::pool::join(
                || matmul(c0, accum, a, b0, 1.0f32, Par::Seq),
                || matmul(c1, accum, a, b1, 1.0f32, Par::Seq),
            );
        }
    }
}

/// `c (m x n) = alpha * a (m x k) * b^T` where `b` is `n x k` (both row-major), plus `c` when
/// `accumulate`.
pub fn a_bt(c: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, accumulate: bool) {
    let a = MatRef::from_row_major_slice(a, m, k);
    let b = MatRef::from_row_major_slice(b, n, k);
    let c = MatMut::from_row_major_slice_mut(c, m, n);
    product(c, accum(accumulate), a, b.transpose());
}

/// `c (m x n) = a (m x k) * b (k x n)`, plus `c` when `accumulate`.
pub fn a_b(c: &mut [f32], a: &[f32], b: &[f32], m: usize, k: usize, n: usize, accumulate: bool) {
    let a = MatRef::from_row_major_slice(a, m, k);
    let b = MatRef::from_row_major_slice(b, k, n);
    let c = MatMut::from_row_major_slice_mut(c, m, n);
    product(c, accum(accumulate), a, b);
}

/// `c (m x n) = a^T b` where `a` is `k x m` and `b` is `k x n`, plus `c` when `accumulate`.
pub fn at_b(c: &mut [f32], a: &[f32], b: &[f32], k: usize, m: usize, n: usize, accumulate: bool) {
    let a = MatRef::from_row_major_slice(a, k, m);
    let b = MatRef::from_row_major_slice(b, k, n);
    let c = MatMut::from_row_major_slice_mut(c, m, n);
    product(c, accum(accumulate), a.transpose(), b);
}

/// Writes the transpose of the row-major `rows x cols` matrix `a` into `out` (`cols x rows`),
/// in 32 x 32 tiles so both sides stay in cache; two halves of the columns on two threads when
/// large.
pub fn transpose(out: &mut [f32], a: &[f32], rows: usize, cols: usize) {
    match crate::pool::split_at(rows * cols, rows) {
        Some(mid) => {
            let (o0, o1) = out[..rows * cols].split_at_mut(mid);
            let c = mid / rows;
            crate::pool::join(
                || transpose_cols(o0, a, rows, cols, 0..c),
                || transpose_cols(o1, a, rows, cols, c..cols),
            );
        }
        None => transpose_cols(out, a, rows, cols, 0..cols),
    }
}

/// Rows `cols.start..cols.end` of the transpose (`out` holds just those rows).
fn transpose_cols(out: &mut [f32], a: &[f32], rows: usize, width: usize, cols: std::ops::Range<usize>) {
    const TILE: usize = 32;
    for r0 in (0..rows).step_by(TILE) {
        for c0 in cols.clone().step_by(TILE) {
            for c in c0..(c0 + TILE).min(cols.end) {
                let at = (c - cols.start) * rows;
                let dst = &mut out[at + r0..at + (r0 + TILE).min(rows)];
                for (k, d) in dst.iter_mut().enumerate() {
                    *d = a[(r0 + k) * width + c];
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
    fn only_products_worth_it_are_split() {
        assert_eq!(plan_for(2, 512, 41, 256), Plan::Halves);
        assert_eq!(plan_for(2, 64, 8, 64), Plan::Seq);
        assert_eq!(plan_for(1, 1024, 1024, 1024), Plan::Seq);
        assert_eq!(plan_for(0, 1024, 1024, 1024), Plan::Seq);
        assert_eq!(plan_for(2, usize::MAX, 2, 2), Plan::Halves, "no overflow");
        assert_eq!(plan_for(2, 1, usize::MAX, 1), Plan::Seq, "nothing to split");
        assert!(matches!(plan_for(4, 1024, 1024, 1024), Plan::Rayon(t) if t.get() == 4));
        assert_eq!(plan_for(4, 512, 41, 256), Plan::Halves);
    }

    #[test]
    fn split_products_equal_one_thread_products() {
        let (m, k, n) = (301, 97, 211);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 37) % 101) as f32 * 0.01 - 0.5).collect();
        let b: Vec<f32> = (0..n * k).map(|i| ((i * 53) % 89) as f32 * 0.01 - 0.4).collect();
        let bt: Vec<f32> = (0..k * n).map(|idx| b[(idx % n) * k + idx / n]).collect();
        let at: Vec<f32> = (0..k * m).map(|idx| a[(idx % m) * k + idx / m]).collect();
        let run = |threads: usize| {
            set_threads(threads);
            let (mut c1, mut c2, mut c3) = (vec![0.5; m * n], vec![0.0; m * n], vec![0.0; m * n]);
            a_bt(&mut c1, &a, &b, m, k, n, true);
            a_b(&mut c2, &a, &bt, m, k, n, false);
            at_b(&mut c3, &at, &bt, k, m, n, false);
            (c1, c2, c3)
        };
        let one = run(1);
        let two = run(2);
        set_threads(1);
        assert_eq!(one, two, "a row or column split changes no element's sum");
        let (rows, cols) = (700, 301);
        let mut t1 = vec![0.0; rows * cols];
        let mut t2 = vec![0.0; rows * cols];
        let x: Vec<f32> = (0..rows * cols).map(|i| i as f32).collect();
        set_threads(1);
        transpose(&mut t1, &x, rows, cols);
        set_threads(2);
        transpose(&mut t2, &x, rows, cols);
        set_threads(1);
        assert_eq!(t1, t2);
        assert!((0..rows).all(|r| (0..cols).all(|c| t1[c * rows + r] == x[r * cols + c])));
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
