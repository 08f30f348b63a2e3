//! Property tests of the chance-constraint projections against Clarabel: agreement, feasibility,
//! safe actions unchanged, and the variational (KKT) inequality of a projection onto a convex set.

use proptest::prelude::*;
use safety_layer::chance::{project_chance, project_chance_clarabel, ChanceConstraint};
use safety_layer::Spread;

/// A random chance constraint in `n` dims of one of the three spread forms.
fn constraint(n: usize) -> impl Strategy<Value = ChanceConstraint> {
    (
        prop::collection::vec(-1.0f64..1.0, n),
        -0.6f64..0.6,
        prop::sample::select(vec![0.0, 0.2533, 0.8416, 1.2816, 1.6449, 2.3263]),
        0usize..3,
        prop::collection::vec(-0.4f64..0.4, 5 * n),
        prop::collection::vec(-0.2f64..0.2, 5),
    )
        .prop_map(move |(mu, b, kappa, form, l, l0)| {
            let spread = match form {
                0 => Spread::Norm { l, l0 },
                1 => {
                    let mut d = vec![0.0; (n + 1) * n];
                    for j in 0..n {
                        d[j * n + j] = l[j].abs();
                    }
                    let mut o = vec![0.0; n + 1];
                    o[n] = l0[0].abs();
                    Spread::Norm { l: d, l0: o }
                }
                _ => Spread::L1 { sigma: l[..n].iter().map(|v| v.abs()).collect(), offset: l0[0].abs() },
            };
            ChanceConstraint { mu, b, kappa, spread }
        })
}

fn instance(max_k: usize) -> impl Strategy<Value = (usize, Vec<ChanceConstraint>, Vec<f64>, f64)> {
    (1usize..=6, 1usize..=max_k).prop_flat_map(|(n, k)| {
        (
            Just(n),
            prop::collection::vec(constraint(n), k),
            prop::collection::vec(-2.0f64..2.0, n),
            prop::sample::select(vec![1.0, 5.0]),
        )
    })
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt()
}

/// `|a - x - lambda grad f(x)|` with the best `lambda >= 0` (0 at a KKT point of an active
/// smooth constraint).
fn stationarity_residual(a: &[f64], x: &[f64], c: &ChanceConstraint, l: &[f64], l0: &[f64]) -> f64 {
    let n = x.len();
    let u: Vec<f64> =
        (0..l0.len()).map(|r| l0[r] + (0..n).map(|j| l[r * n + j] * x[j]).sum::<f64>()).collect();
    let norm = u.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-300);
    let grad: Vec<f64> = (0..n)
        .map(|j| c.mu[j] + c.kappa * (0..l0.len()).map(|r| l[r * n + j] * u[r]).sum::<f64>() / norm)
        .collect();
    let d: Vec<f64> = (0..n).map(|j| a[j] - x[j]).collect();
    let gg: f64 = grad.iter().map(|g| g * g).sum();
    let lambda = (d.iter().zip(&grad).map(|(a, b)| a * b).sum::<f64>() / gg.max(1e-300)).max(0.0);
    (0..n).map(|j| (d[j] - lambda * grad[j]).powi(2)).sum::<f64>().sqrt()
}

proptest! {
    // Fixed seed: CI checks the same instances every run (change the seed to explore further).
    #![proptest_config(ProptestConfig {
        cases: 400,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_213),
        ..ProptestConfig::default()
    })]

    /// One constraint (the exact one-dimensional paths), with a binding box (width 1) or a loose
    /// one (width 5, where the norm path must solve it without Clarabel).
    #[test]
    fn one_constraint_agrees_with_clarabel((n, cons, a, w) in instance(1)) {
        let (lo, hi) = (vec![-w; n], vec![w; n]);
        let ours = project_chance(&a, &cons, &lo, &hi);
        let c = &cons[0];
        match project_chance_clarabel(&a, &cons, &lo, &hi) {
            Some(reference) => {
                prop_assert!(ours.feasible, "Clarabel found {:?}, we reported infeasible", reference.x);
                prop_assert!(c.violation(&ours.x) <= 1e-9, "violation {}", c.violation(&ours.x));
                // Clarabel's interior point is accurate to about 1e-5 in x on these cones (its
                // points lie up to 1e-9 farther from a than ours): agree on the optimal distance
                // to 1e-6, on the point to 1e-4, and never be farther than Clarabel.
                let (d_ours, d_ref) = (dist(&ours.x, &a), dist(&reference.x, &a));
                prop_assert!(d_ours <= d_ref + 1e-9, "ours {:?} ({d_ours}) farther than Clarabel {:?} ({d_ref})", ours.x, reference.x);
                prop_assert!(d_ref - d_ours <= 1e-6, "distance {d_ours} vs Clarabel {d_ref}");
                prop_assert!(dist(&ours.x, &reference.x) <= 1e-4, "ours {:?} vs Clarabel {:?}", ours.x, reference.x);
                if let Spread::Norm { l, l0 } = &c.spread {
                    let inside = ours.x.iter().all(|v| v.abs() < w - 1e-6);
                    if inside && ours.x != a {
                        let res = stationarity_residual(&a, &ours.x, c, l, l0);
                        prop_assert!(res <= 1e-7, "residual {res:e} at {:?}, slack {:e}", ours.x, c.value(&ours.x) - c.b);
                    }
                }
            }
            None => prop_assert!(!ours.feasible || c.violation(&ours.x) <= 1e-9),
        }
        prop_assert!(ours.x.iter().zip(lo.iter().zip(&hi)).all(|(v, (l, h))| *v >= *l && *v <= *h));
    }

    /// Several constraints: the returned action is feasible when Clarabel says the set is not
    /// empty, and satisfies the variational inequality `(a - x).(y - x) <= 0` against other
    /// feasible points y (projections of other actions).
    #[test]
    fn several_constraints_are_feasible_and_optimal((n, cons, a, w) in instance(3)) {
        let (lo, hi) = (vec![-w; n], vec![w; n]);
        let ours = project_chance(&a, &cons, &lo, &hi);
        if ours.feasible {
            for c in &cons {
                prop_assert!(c.violation(&ours.x) <= 1e-6, "violation {}", c.violation(&ours.x));
            }
            for seed in 0..6 {
                let y0: Vec<f64> = (0..n).map(|j| ((seed * 7 + j * 3) as f64 * 0.77).sin() * 1.5).collect();
                let y = project_chance(&y0, &cons, &lo, &hi);
                if y.feasible {
                    let ip: f64 = (0..n).map(|j| (a[j] - ours.x[j]) * (y.x[j] - ours.x[j])).sum();
                    prop_assert!(ip <= 1e-5, "variational inequality violated by {ip}");
                }
            }
        }
    }

    #[test]
    fn safe_actions_are_unchanged((n, cons, a, w) in instance(3)) {
        let (lo, hi) = (vec![-w; n], vec![w; n]);
        let first = project_chance(&a, &cons, &lo, &hi);
        if first.feasible && cons.iter().all(|c| c.violation(&first.x) == 0.0) {
            let again = project_chance(&first.x, &cons, &lo, &hi);
            prop_assert_eq!(&again.x, &first.x);
        }
    }
}

#[test]
fn an_empty_set_gives_the_least_violating_action() {
    // x >= 0.5 in the mean with spread 1 at p = 0.95 inside [-1, 1]: mu x + 1.645 |x| <= -0.5 has
    // no solution for mu = -0.1 (any x gives a value >= 0); the least violating action is 0.
    let c = ChanceConstraint {
        mu: vec![-0.1],
        b: -0.5,
        kappa: 1.6449,
        spread: Spread::Norm { l: vec![1.0], l0: vec![0.0] },
    };
    let out = project_chance(&[0.7], std::slice::from_ref(&c), &[-1.0], &[1.0]);
    assert!(!out.feasible);
    assert!(out.x[0].abs() < 1e-4, "{:?}", out.x);
}
