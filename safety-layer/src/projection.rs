//! Exact Euclidean projection of an action onto `{x : G x <= b} ∩ [lo, hi]`.
//!
//! - One constraint: the box-constrained half-space projection in closed form up to a
//!   one-dimensional search over the breakpoints of `lambda -> g^T clip(x0 - lambda g)`
//!   (exact, no iteration tolerance).
//! - Several constraints: active-set enumeration (every set of at most n linearly independent
//!   rows of `[G; box]`; the KKT point with non-negative multipliers that is feasible is the
//!   optimum, since the problem is strictly convex), for instances with at most
//!   [`MAX_ACTIVE_SETS`] candidate sets; Clarabel beyond.
//! - Empty set: the least-violating action (minimal squared violation over the box, nearest to
//!   the input among those), flagged infeasible.

// Dense index arithmetic on tiny matrices reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};

/// Candidate active sets above which the projection uses Clarabel (measured: enumeration beats
/// Clarabel up to about this many sets, e.g. K <= 4 constraints in n <= 2 action dims).
pub const MAX_ACTIVE_SETS: usize = 64;

/// Feasibility tolerance of the projections.
pub const TOL: f64 = 1e-9;

/// The result of one projection.
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    /// The projected action.
    pub x: Vec<f64>,
    /// Whether the constraint set was non-empty (false: `x` is the least-violating action).
    pub feasible: bool,
}

/// Half-spaces `G x <= b` (`G` is `k x n`, row-major) and a box.
#[derive(Clone, Debug, PartialEq)]
pub struct Polytope<'a> {
    /// Constraint rows.
    pub g: &'a [f64],
    /// Right-hand sides.
    pub b: &'a [f64],
    /// Lower corner of the box.
    pub lo: &'a [f64],
    /// Upper corner of the box.
    pub hi: &'a [f64],
}

impl Polytope<'_> {
    fn n(&self) -> usize {
        self.lo.len()
    }
    fn k(&self) -> usize {
        self.b.len()
    }
    fn row(&self, i: usize) -> &[f64] {
        &self.g[i * self.n()..(i + 1) * self.n()]
    }
    /// Largest violation of `x` (0 when inside).
    pub fn violation(&self, x: &[f64]) -> f64 {
        let mut v = 0.0f64;
        for i in 0..self.k() {
            v = v.max(dot(self.row(i), x) - self.b[i]);
        }
        for j in 0..self.n() {
            v = v.max(self.lo[j] - x[j]).max(x[j] - self.hi[j]);
        }
        v
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn clip(x: &[f64], lo: &[f64], hi: &[f64]) -> Vec<f64> {
    x.iter().zip(lo.iter().zip(hi)).map(|(v, (l, h))| v.clamp(*l, *h)).collect()
}

/// Projects `x0` onto the polytope.
pub fn project(x0: &[f64], p: &Polytope) -> Projection {
    let boxed = clip(x0, p.lo, p.hi);
    if p.violation(&boxed) <= TOL {
        return Projection { x: boxed, feasible: true };
    }
    match p.k() {
        1 => project_one(x0, p),
        _ if active_set_count(p.k(), p.n()) <= MAX_ACTIVE_SETS => {
            project_enumerate(x0, p).unwrap_or_else(|| least_violating(x0, p))
        }
        _ => project_clarabel(x0, p).unwrap_or_else(|| least_violating(x0, p)),
    }
}

/// One half-space and the box: `x(lambda) = clip(x0 - lambda g)`, `phi(lambda) = g^T x(lambda)`
/// is non-increasing and piecewise linear; find `phi(lambda*) = b` between breakpoints.
fn project_one(x0: &[f64], p: &Polytope) -> Projection {
    let (g, b) = (p.row(0), p.b[0]);
    let n = p.n();
    // The smallest g^T x over the box; above b means the set is empty.
    let vertex: Vec<f64> = (0..n)
        .map(|j| {
            if g[j] > 0.0 {
                p.lo[j]
            } else if g[j] < 0.0 {
                p.hi[j]
            } else {
                x0[j].clamp(p.lo[j], p.hi[j])
            }
        })
        .collect();
    if dot(g, &vertex) > b + TOL {
        return Projection { x: vertex, feasible: false };
    }
    let mut breaks: Vec<f64> = Vec::with_capacity(2 * n);
    for j in 0..n {
        if g[j] != 0.0 {
            for bound in [p.lo[j], p.hi[j]] {
                let l = (x0[j] - bound) / g[j];
                if l > 0.0 {
                    breaks.push(l);
                }
            }
        }
    }
    breaks.push(0.0);
    breaks.sort_by(f64::total_cmp);
    let phi = |l: f64| -> f64 { (0..n).map(|j| g[j] * (x0[j] - l * g[j]).clamp(p.lo[j], p.hi[j])).sum() };
    let mut lambda = *breaks.last().unwrap_or(&0.0);
    for w in breaks.windows(2) {
        let (l0, l1) = (w[0], w[1]);
        let (p0, p1) = (phi(l0), phi(l1));
        if p1 <= b {
            // Linear on [l0, l1]: interpolate exactly.
            lambda = if p0 - p1 > 0.0 { l0 + (p0 - b) / (p0 - p1) * (l1 - l0) } else { l1 };
            break;
        }
    }
    if phi(lambda) > b + TOL {
        // Beyond the last breakpoint phi is constant (all moving coordinates are clipped).
        lambda = *breaks.last().unwrap_or(&0.0);
    }
    let x: Vec<f64> = (0..n).map(|j| (x0[j] - lambda * g[j]).clamp(p.lo[j], p.hi[j])).collect();
    Projection { x, feasible: true }
}

/// Candidate active sets: at most n rows, at most one bound per coordinate.
fn active_set_count(k: usize, n: usize) -> usize {
    let choose = |a: usize, b: usize| -> usize {
        if b > a {
            return 0;
        }
        (0..b).fold(1usize, |c, i| c.saturating_mul(a - i) / (i + 1))
    };
    let mut total = 0usize;
    for size in 0..=n {
        for bounds in 0..=size.min(n) {
            let rows = choose(k, size - bounds).saturating_mul(choose(n, bounds)).saturating_mul(1 << bounds);
            total = total.saturating_add(rows);
        }
    }
    total
}

/// Row `r` of `[G; box]`: the k constraints, then `x_j <= hi_j` and `-x_j <= -lo_j`.
fn stacked_row(p: &Polytope, r: usize, out: &mut [f64]) -> f64 {
    let (k, n) = (p.k(), p.n());
    out.iter_mut().for_each(|v| *v = 0.0);
    if r < k {
        out.copy_from_slice(p.row(r));
        p.b[r]
    } else if r < k + n {
        out[r - k] = 1.0;
        p.hi[r - k]
    } else {
        out[r - k - n] = -1.0;
        -p.lo[r - k - n]
    }
}

/// Solves the small SPD-or-singular system `a y = rhs` (`m x m`, row-major) in place by
/// nalgebra's LU with partial pivoting (stack-allocated up to 4 x 4); `None` when a pivot is
/// below 1e-12 (singular).
fn solve(a: &[f64], rhs: &mut [f64], m: usize) -> Option<()> {
    macro_rules! lu_solve {
        ($matrix:expr, $vector:expr) => {{
            let lu = $matrix.lu();
            if lu.u().diagonal().iter().any(|d: &f64| d.abs() < 1e-12) {
                return None;
            }
            let y = lu.solve(&$vector)?;
            rhs.copy_from_slice(y.as_slice());
            Some(())
        }};
    }
    macro_rules! fixed {
        ($m:literal) => {
            lu_solve!(
                nalgebra::SMatrix::<f64, $m, $m>::from_row_slice(a),
                nalgebra::SVector::<f64, $m>::from_column_slice(rhs)
            )
        };
    }
    match m {
        1 => fixed!(1),
        2 => fixed!(2),
        3 => fixed!(3),
        4 => fixed!(4),
        _ => lu_solve!(nalgebra::DMatrix::from_row_slice(m, m, a), nalgebra::DVector::from_column_slice(rhs)),
    }
}

/// Active-set enumeration: the feasible KKT point among all sets of at most n rows.
fn project_enumerate(x0: &[f64], p: &Polytope) -> Option<Projection> {
    let (k, n) = (p.k(), p.n());
    let m = k + 2 * n;
    let mut rows = vec![0.0; m * n];
    let mut rhs = vec![0.0; m];
    for r in 0..m {
        rhs[r] = stacked_row(p, r, &mut rows[r * n..(r + 1) * n]);
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut set: Vec<usize> = Vec::with_capacity(n);
    // Buffers reused by every candidate set (at most n rows each).
    let (mut gram, mut lam, mut x) = (vec![0.0; n * n], vec![0.0; n], vec![0.0; n]);
    let mut visit = |set: &[usize]| {
        let s = set.len();
        // (A_S A_S^T) lambda = A_S x0 - b_S ; x = x0 - A_S^T lambda.
        let (gram, lam) = (&mut gram[..s * s], &mut lam[..s]);
        for (a, &i) in set.iter().enumerate() {
            for (c, &j) in set.iter().enumerate() {
                gram[a * s + c] = dot(&rows[i * n..(i + 1) * n], &rows[j * n..(j + 1) * n]);
            }
            lam[a] = dot(&rows[i * n..(i + 1) * n], x0) - rhs[i];
        }
        if s > 0 && solve(gram, lam, s).is_none() {
            return;
        }
        if lam.iter().any(|&l| l < -1e-10) {
            return;
        }
        x.copy_from_slice(x0);
        for (a, &i) in set.iter().enumerate() {
            for j in 0..n {
                x[j] -= lam[a] * rows[i * n + j];
            }
        }
        if p.violation(&x) <= 1e-9 {
            let d: f64 = x.iter().zip(x0).map(|(a, b)| (a - b) * (a - b)).sum();
            if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
                best = Some((d, x.clone()));
            }
        }
    };
    // Sets of at most n rows; both bounds of one coordinate are never active together.
    fn subsets(start: usize, k: usize, n: usize, set: &mut Vec<usize>, visit: &mut dyn FnMut(&[usize])) {
        visit(set);
        if set.len() == n {
            return;
        }
        for i in start..k + 2 * n {
            if i >= k + n && set.contains(&(i - n)) {
                continue;
            }
            set.push(i);
            subsets(i + 1, k, n, set, visit);
            set.pop();
        }
    }
    subsets(0, k, n, &mut set, &mut visit);
    best.map(|(_, x)| Projection { x, feasible: true })
}

/// The same projection with Clarabel (the reference oracle, and the path for large instances).
/// `None` when Clarabel reports the set empty or fails.
pub fn project_clarabel(x0: &[f64], p: &Polytope) -> Option<Projection> {
    let (k, n) = (p.k(), p.n());
    let pmat = CscMatrix::identity(n);
    let q: Vec<f64> = x0.iter().map(|v| -v).collect();
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(k + 2 * n);
    let mut b = Vec::with_capacity(k + 2 * n);
    let mut tmp = vec![0.0; n];
    for r in 0..k + 2 * n {
        b.push(stacked_row(p, r, &mut tmp));
        rows.push(tmp.clone());
    }
    let a = CscMatrix::from(&rows);
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        ..DefaultSettings::default()
    };
    let cones = [NonnegativeConeT(k + 2 * n)];
    let mut solver = DefaultSolver::new(&pmat, &q, &a, &b, &cones, settings).ok()?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => {
            Some(Projection { x: clip(&solver.solution.x, p.lo, p.hi), feasible: true })
        }
        _ => None,
    }
}

/// The box action with the least squared violation `sum_i max(0, g_i^T x - b_i)^2` (nearest to
/// `x0` among ties, via a small proximal weight), solved with Clarabel.
pub fn least_violating(x0: &[f64], p: &Polytope) -> Projection {
    let (k, n) = (p.k(), p.n());
    // Variables [x (n), s (k)]: min 1e-6/2 |x - x0|^2 + 1/2 |s|^2, G x - s <= b, s >= 0, box.
    let dim = n + k;
    let mut pdiag = vec![1e-6; n];
    pdiag.extend(std::iter::repeat_n(1.0, k));
    let pmat = CscMatrix::new(dim, dim, (0..=dim).collect(), (0..dim).collect(), pdiag);
    let mut q: Vec<f64> = x0.iter().map(|v| -1e-6 * v).collect();
    q.extend(std::iter::repeat_n(0.0, k));
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut b = Vec::new();
    for i in 0..k {
        let mut r = p.row(i).to_vec();
        r.extend((0..k).map(|j| if j == i { -1.0 } else { 0.0 }));
        rows.push(r);
        b.push(p.b[i]);
    }
    for i in 0..k {
        let mut r = vec![0.0; dim];
        r[n + i] = -1.0;
        rows.push(r);
        b.push(0.0);
    }
    for j in 0..n {
        let mut up = vec![0.0; dim];
        up[j] = 1.0;
        rows.push(up);
        b.push(p.hi[j]);
        let mut down = vec![0.0; dim];
        down[j] = -1.0;
        rows.push(down);
        b.push(-p.lo[j]);
    }
    let a = CscMatrix::from(&rows);
    let cones = [NonnegativeConeT(rows.len())];
    let settings = DefaultSettings { verbose: false, ..DefaultSettings::default() };
    let x = DefaultSolver::new(&pmat, &q, &a, &b, &cones, settings)
        .ok()
        .and_then(|mut s| {
            s.solve();
            matches!(s.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
                .then(|| s.solution.x[..n].to_vec())
        })
        .unwrap_or_else(|| clip(x0, p.lo, p.hi));
    Projection { x: clip(&x, p.lo, p.hi), feasible: false }
}
