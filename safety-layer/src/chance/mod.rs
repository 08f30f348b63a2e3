//! Exact projection of an action onto chance constraints
//! `mu_i^T x + kappa_i std_i(x) <= b_i` intersected with the action box.
//!
//! - One constraint with a norm spread `std(x) = |L x + l0|` (the ensemble and diagonal forms):
//!   the nested one-dimensional method for a projection onto a second-order cone with a
//!   box (a scalar multiplier outside, a scalar proximal root inside), generalised to the
//!   affine term `l0`: diagonalise `L^T L = Q diag(s^2) Q^T` once, shift by the least-squares
//!   `w` with `L w ~ l0` so that `|L x + l0|^2 = |L (x + w)|^2 + r^2`, then for a multiplier
//!   `lambda` the inner problem is the proximal map of `rho sqrt(sum s_j^2 z_j^2 + r^2)`, whose
//!   solution is `z_j = v_j / (1 + tau s_j^2)` with `tau` the root of an increasing scalar
//!   equation; the outer constraint value is non-increasing in `lambda` and is bracketed by
//!   doubling, then solved by regula falsi (Illinois), returning the feasible side. Exact up to
//!   the root-finding tolerance; when the solution leaves the box, Clarabel takes over.
//! - One constraint with the conservative spread `offset + sum sigma_j |x_j|`: the same outer
//!   search with a separable inner map `clip(soft(a - lambda mu, lambda kappa sigma))`, exact
//!   with the box.
//! - Several constraints, or a binding box: Clarabel (second-order cones).
//! - Empty set: the action with the least squared violation, flagged infeasible.

// Dense index arithmetic on tiny matrices reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

mod conic;

pub use conic::{least_violating_chance, project_chance_clarabel};

use crate::ensemble::Spread;
use crate::projection::{Projection, TOL};

/// One chance constraint `mu^T x + kappa std(x) <= b`.
#[derive(Clone, Debug, PartialEq)]
pub struct ChanceConstraint {
    /// Mean sensitivity.
    pub mu: Vec<f64>,
    /// Right-hand side (bound minus margin minus the predicted offset).
    pub b: f64,
    /// Quantile multiplier `>= 0` (`PhiInv(p)`, possibly recalibrated).
    pub kappa: f64,
    /// The prediction's standard deviation as a function of the action.
    pub spread: Spread,
}

impl ChanceConstraint {
    /// `mu^T x + kappa std(x)`.
    pub fn value(&self, x: &[f64]) -> f64 {
        dot(&self.mu, x) + self.kappa * self.spread.at(x)
    }
    /// `max(0, value - b)`.
    pub fn violation(&self, x: &[f64]) -> f64 {
        (self.value(x) - self.b).max(0.0)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn in_box(x: &[f64], lo: &[f64], hi: &[f64]) -> bool {
    x.iter().zip(lo.iter().zip(hi)).all(|(v, (l, h))| *v >= l - TOL && *v <= h + TOL)
}

fn clip(x: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    x.iter().zip(lo.iter().zip(hi)).map(|(v, (l, h))| v.clamp(*l, *h)).collect()
}

/// The projection of `a` onto `{x : every constraint holds} ∩ [lo, hi]`.
pub fn project_chance(a: &[f64], constraints: &[ChanceConstraint], lo: &[f64], hi: &[f64]) -> Projection {
    let holds = |x: &[f64]| constraints.iter().all(|c| c.value(x) <= c.b + TOL * (1.0 + c.b.abs()));
    if in_box(a, lo, hi) && holds(a) {
        return Projection { x: a.to_vec(), feasible: true };
    }
    if let [c] = constraints {
        match &c.spread {
            Spread::L1 { sigma, offset } => return project_l1(a, c, sigma, *offset, lo, hi),
            Spread::Norm { l, l0 } => {
                if let Some(x) = project_norm(a, &c.mu, c.b, c.kappa, l, l0) {
                    if in_box(&x, lo, hi) {
                        return Projection { x: clip(&x, lo, hi), feasible: true };
                    }
                }
            }
        }
    }
    project_chance_clarabel(a, constraints, lo, hi)
        .unwrap_or_else(|| least_violating_chance(a, constraints, lo, hi))
}

/// The inner map of the conservative form: `clip(soft(a - lambda mu, lambda kappa sigma))`.
fn l1_point(
    a: &[f64],
    c: &ChanceConstraint,
    sigma: &[f64],
    lambda: f64,
    lo: &[f64],
    hi: &[f64],
    x: &mut [f64],
) {
    for j in 0..a.len() {
        let v = a[j] - lambda * c.mu[j];
        let t = lambda * c.kappa * sigma[j];
        let s = v.signum() * (v.abs() - t).max(0.0);
        x[j] = s.clamp(lo[j], hi[j]);
    }
}

fn project_l1(
    a: &[f64],
    c: &ChanceConstraint,
    sigma: &[f64],
    offset: f64,
    lo: &[f64],
    hi: &[f64],
) -> Projection {
    let n = a.len();
    let b = c.b - c.kappa * offset;
    let value =
        |x: &[f64]| dot(&c.mu, x) + c.kappa * sigma.iter().zip(x).map(|(s, v)| s * v.abs()).sum::<f64>();
    let mut x = vec![0.0; n];
    let g = |lambda: f64, x: &mut [f64]| {
        l1_point(a, c, sigma, lambda, lo, hi, x);
        value(x) - b
    };
    let scale = dot(&c.mu, &c.mu) + c.kappa * c.kappa * dot(sigma, sigma);
    let g0 = g(0.0, &mut x);
    if g0 <= 0.0 {
        return Projection { x, feasible: true };
    }
    let lambda = bracket_and_solve(g0, (g0 / scale.max(1e-300)).max(1e-300), |l| g(l, &mut x));
    match lambda {
        Some(l) => {
            g(l, &mut x);
            Projection { x, feasible: true }
        }
        None => {
            // The map's limit minimises the constraint over the box: the least-violating action.
            g(1e200, &mut x);
            Projection { x, feasible: false }
        }
    }
}

/// Brackets the root of the non-increasing `g` (with `g(0) = g0 > 0`) by doubling from `start`,
/// then narrows it by regula falsi (Illinois); returns a `lambda` with `g(lambda) <= 0`, or
/// `None` when no finite one exists.
fn bracket_and_solve(g0: f64, start: f64, mut g: impl FnMut(f64) -> f64) -> Option<f64> {
    let (mut lo, mut g_lo) = (0.0, g0);
    let mut hi = start;
    let mut g_hi = g(hi);
    let mut doublings = 0;
    // `g_hi > 0` or NaN (an overflowing lambda): keep bracketing.
    while g_hi > 0.0 || g_hi.is_nan() {
        lo = hi;
        g_lo = g_hi;
        hi *= 4.0;
        g_hi = g(hi);
        doublings += 1;
        if doublings > 600 || !hi.is_finite() {
            return None;
        }
    }
    let mut side = 0i8;
    for _ in 0..200 {
        if hi - lo <= 1e-15 * hi || g_hi > -1e-13 {
            break;
        }
        let mut t = (lo * g_hi - hi * g_lo) / (g_hi - g_lo);
        if !(t > lo && t < hi) {
            t = 0.5 * (lo + hi);
        }
        let gt = g(t);
        if gt > 0.0 {
            lo = t;
            g_lo = gt;
            if side == -1 {
                g_hi *= 0.5;
            }
            side = -1;
        } else {
            hi = t;
            g_hi = gt;
            if side == 1 {
                g_lo *= 0.5;
            }
            side = 1;
        }
    }
    Some(hi)
}

/// Eigen-decomposition of a symmetric `n x n` matrix (row-major) by nalgebra's
/// `SymmetricEigen` (stack-allocated up to 4 x 4). Returns the eigenvalues and the
/// eigenvectors as the columns of a row-major matrix.
pub(crate) fn symmetric_eigen(m: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    fn out<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::storage::Storage<f64, R, C>>(
        values: impl Iterator<Item = f64>,
        vectors: &nalgebra::Matrix<f64, R, C, S>,
        n: usize,
    ) -> (Vec<f64>, Vec<f64>) {
        let rows = (0..n).flat_map(|i| (0..n).map(move |j| (i, j))).map(|(i, j)| vectors[(i, j)]).collect();
        (values.collect(), rows)
    }
    macro_rules! fixed {
        ($n:literal) => {{
            let e = nalgebra::SMatrix::<f64, $n, $n>::from_row_slice(m).symmetric_eigen();
            out(e.eigenvalues.iter().copied(), &e.eigenvectors, n)
        }};
    }
    match n {
        1 => fixed!(1),
        2 => fixed!(2),
        3 => fixed!(3),
        4 => fixed!(4),
        _ => {
            let e = nalgebra::DMatrix::from_row_slice(n, n, m).symmetric_eigen();
            out(e.eigenvalues.iter().copied(), &e.eigenvectors, n)
        }
    }
}

/// The proximal map of `rho sqrt(sum s2_j z_j^2 + r2)` at `v`, written into `z`; `hint` is a
/// starting guess for the scalar root `tau` (0: none) and receives the root found.
fn prox(v: &[f64], s2: &[f64], r2: f64, rho: f64, z: &mut [f64], hint: &mut f64) {
    let n = v.len();
    if rho <= 0.0 {
        z.copy_from_slice(v);
        return;
    }
    if r2 <= 0.0 {
        let q: f64 = (0..n).filter(|&j| s2[j] > 0.0).map(|j| v[j] * v[j] / s2[j]).sum();
        if q <= rho * rho {
            for j in 0..n {
                z[j] = if s2[j] > 0.0 { 0.0 } else { v[j] };
            }
            return;
        }
    }
    // phi(tau) = tau sqrt(sum s2 v^2 / (1 + tau s2)^2 + r2), increasing from 0.
    let phi = |tau: f64| -> (f64, f64) {
        let (mut s, mut ds) = (r2, 0.0);
        for j in 0..n {
            let d = 1.0 + tau * s2[j];
            let t = s2[j] * v[j] * v[j] / (d * d);
            s += t;
            ds -= 2.0 * t * s2[j] / d;
        }
        let root = s.sqrt();
        (tau * root, root + tau * ds / (2.0 * root.max(1e-300)))
    };
    // Safeguarded Newton from the previous outer iteration's root (the root moves little
    // between them), or from a lower bound of it.
    let total: f64 = r2 + (0..n).map(|j| s2[j] * v[j] * v[j]).sum::<f64>();
    let (mut lo, mut hi) = (0.0, f64::INFINITY);
    let mut tau = if *hint > 0.0 { *hint } else { rho / total.sqrt().max(1e-300) };
    for _ in 0..200 {
        let (f, df) = phi(tau);
        if (f - rho).abs() <= 1e-14 * rho {
            break;
        }
        if f < rho {
            lo = tau;
        } else {
            hi = tau;
        }
        let mut next = tau - (f - rho) / df;
        if !(next > lo && next < hi) {
            next = if hi.is_finite() { 0.5 * (lo + hi) } else { 2.0 * tau };
        }
        if hi.is_finite() && hi - lo <= 1e-14 * hi {
            break;
        }
        tau = next;
    }
    *hint = tau;
    for j in 0..n {
        z[j] = v[j] / (1.0 + tau * s2[j]);
    }
}

/// The projection onto `mu^T x + kappa |L x + l0| <= b` without a box; `None` when the set is
/// empty.
fn project_norm(a: &[f64], mu: &[f64], b: f64, kappa: f64, l: &[f64], l0: &[f64]) -> Option<Vec<f64>> {
    let n = a.len();
    let rows = l0.len();
    let mut m = vec![0.0; n * n];
    for r in 0..rows {
        let row = &l[r * n..(r + 1) * n];
        for i in 0..n {
            for j in 0..n {
                m[i * n + j] += row[i] * row[j];
            }
        }
    }
    let (lam, q) = symmetric_eigen(&m, n);
    let lam_max = lam.iter().copied().fold(0.0f64, f64::max);
    let s2: Vec<f64> = lam.iter().map(|&v| if v > 1e-12 * lam_max && v > 0.0 { v } else { 0.0 }).collect();
    // L^T l0 in the eigenbasis, the shift w and the residual r^2 = |l0|^2 - |L w|^2.
    let lt_l0: Vec<f64> = (0..n).map(|i| (0..rows).map(|r| l[r * n + i] * l0[r]).sum()).collect();
    let p: Vec<f64> = (0..n).map(|j| (0..n).map(|i| q[i * n + j] * lt_l0[i]).sum()).collect();
    let wq: Vec<f64> = (0..n).map(|j| if s2[j] > 0.0 { p[j] / s2[j] } else { 0.0 }).collect();
    let r2 = (dot(l0, l0) - (0..n).map(|j| wq[j] * p[j]).sum::<f64>()).max(0.0);
    let w: Vec<f64> = (0..n).map(|i| (0..n).map(|j| q[i * n + j] * wq[j]).sum()).collect();
    let to_q =
        |x: &[f64]| -> Vec<f64> { (0..n).map(|j| (0..n).map(|i| q[i * n + j] * x[i]).sum()).collect() };
    let aw: Vec<f64> = a.iter().zip(&w).map(|(a, w)| a + w).collect();
    let az = to_q(&aw);
    let muz = to_q(mu);
    let bz = b + dot(mu, &w);
    let f = |z: &[f64]| dot(&muz, z) + kappa * (r2 + (0..n).map(|j| s2[j] * z[j] * z[j]).sum::<f64>()).sqrt();
    let mut z = vec![0.0; n];
    let mut v = vec![0.0; n];
    let mut hint = 0.0;
    let mut g = |lambda: f64, z: &mut [f64]| {
        for j in 0..n {
            v[j] = az[j] - lambda * muz[j];
        }
        prox(&v, &s2, r2, lambda * kappa, z, &mut hint);
        f(z) - bz
    };
    let g0 = g(0.0, &mut z);
    if g0 > 0.0 {
        let scale = dot(mu, mu) + kappa * kappa * s2.iter().sum::<f64>();
        let lambda = bracket_and_solve(g0, (g0 / scale.max(1e-300)).max(1e-300), |t| g(t, &mut z))?;
        g(lambda, &mut z);
    }
    Some((0..n).map(|i| (0..n).map(|j| q[i * n + j] * z[j]).sum::<f64>() - w[i]).collect())
}
