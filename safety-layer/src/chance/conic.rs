//! Chance projections as second-order-cone programs for Clarabel: several constraints, a
//! binding box, and the least-violating action of an empty set.

// Dense index arithmetic on tiny matrices reads clearer with explicit indices.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SecondOrderConeT, SolverStatus,
    SupportedConeT,
};

use super::{clip, ChanceConstraint};
use crate::ensemble::Spread;
use crate::projection::Projection;

fn add_row(rows: &mut Vec<Vec<f64>>, rhs: &mut Vec<f64>, row: Vec<f64>, b: f64) {
    rows.push(row);
    rhs.push(b);
}

/// The conic program of the projection. Variables: `x` (n), then `t` (n) per conservative
/// constraint, then one slack per constraint when `slack` (least-violating mode, objective
/// `1e-6/2 |x - a|^2 + 1/2 |s|^2`).
fn solve_conic(
    a: &[f64],
    cons: &[ChanceConstraint],
    lo: &[f64],
    hi: &[f64],
    slack: bool,
) -> Option<Vec<f64>> {
    let n = a.len();
    let k = cons.len();
    let l1: Vec<usize> = (0..k).filter(|&i| matches!(cons[i].spread, Spread::L1 { .. })).collect();
    let t_base = |i: usize| n + n * l1.iter().position(|&j| j == i).unwrap_or(0);
    let s_base = n + n * l1.len();
    let dim = s_base + if slack { k } else { 0 };
    let w_x = if slack { 1e-6 } else { 1.0 };
    let mut pdiag = vec![0.0; dim];
    pdiag[..n].fill(w_x);
    if slack {
        pdiag[s_base..].fill(1.0);
    }
    let pmat = CscMatrix::new(dim, dim, (0..=dim).collect(), (0..dim).collect(), pdiag);
    let mut q = vec![0.0; dim];
    for j in 0..n {
        q[j] = -w_x * a[j];
    }
    let (mut rows, mut rhs): (Vec<Vec<f64>>, Vec<f64>) = (Vec::new(), Vec::new());
    for j in 0..n {
        let mut up = vec![0.0; dim];
        up[j] = 1.0;
        add_row(&mut rows, &mut rhs, up, hi[j]);
        let mut down = vec![0.0; dim];
        down[j] = -1.0;
        add_row(&mut rows, &mut rhs, down, -lo[j]);
    }
    for (i, c) in cons.iter().enumerate() {
        if let Spread::L1 { sigma, offset } = &c.spread {
            let tb = t_base(i);
            for j in 0..n {
                for sign in [1.0, -1.0] {
                    let mut r = vec![0.0; dim];
                    r[j] = sign;
                    r[tb + j] = -1.0;
                    add_row(&mut rows, &mut rhs, r, 0.0);
                }
            }
            let mut r = vec![0.0; dim];
            r[..n].copy_from_slice(&c.mu);
            for j in 0..n {
                r[tb + j] = c.kappa * sigma[j];
            }
            if slack {
                r[s_base + i] = -1.0;
            }
            add_row(&mut rows, &mut rhs, r, c.b - c.kappa * offset);
        }
    }
    if slack {
        for i in 0..k {
            let mut r = vec![0.0; dim];
            r[s_base + i] = -1.0;
            add_row(&mut rows, &mut rhs, r, 0.0);
        }
    }
    let mut cones: Vec<SupportedConeT<f64>> = vec![NonnegativeConeT(rows.len())];
    for (i, c) in cons.iter().enumerate() {
        if let Spread::Norm { l, l0 } = &c.spread {
            let mut r = vec![0.0; dim];
            r[..n].copy_from_slice(&c.mu);
            if slack {
                r[s_base + i] = -1.0;
            }
            add_row(&mut rows, &mut rhs, r, c.b);
            for (rr, o) in l0.iter().enumerate() {
                let mut r = vec![0.0; dim];
                for j in 0..n {
                    r[j] = -c.kappa * l[rr * n + j];
                }
                add_row(&mut rows, &mut rhs, r, c.kappa * o);
            }
            cones.push(SecondOrderConeT(l0.len() + 1));
        }
    }
    let amat = CscMatrix::from(&rows);
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        ..DefaultSettings::default()
    };
    let mut solver = DefaultSolver::new(&pmat, &q, &amat, &rhs, &cones, settings).ok()?;
    solver.solve();
    matches!(solver.solution.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
        .then(|| clip(&solver.solution.x[..n], lo, hi))
}

/// The same projection with Clarabel (the oracle of the tests, and the path for several
/// constraints or a binding box). `None` when Clarabel reports the set empty or fails.
pub fn project_chance_clarabel(
    a: &[f64],
    constraints: &[ChanceConstraint],
    lo: &[f64],
    hi: &[f64],
) -> Option<Projection> {
    solve_conic(a, constraints, lo, hi, false).map(|x| Projection { x, feasible: true })
}

/// The box action with the least squared violation of the chance constraints (nearest to `a`
/// among ties, via a small proximal weight), flagged infeasible.
pub fn least_violating_chance(
    a: &[f64],
    constraints: &[ChanceConstraint],
    lo: &[f64],
    hi: &[f64],
) -> Projection {
    let x = solve_conic(a, constraints, lo, hi, true).unwrap_or_else(|| clip(a, lo, hi));
    Projection { x, feasible: false }
}
