//! Property tests of the exact projections against Clarabel, feasibility, idempotence and the
//! variational (KKT) inequality.

use proptest::prelude::*;
use safety_layer::projection::{project, project_clarabel, Polytope};

fn instance() -> impl Strategy<Value = (usize, Vec<f64>, Vec<f64>, Vec<f64>)> {
    (1usize..=4, 1usize..=3).prop_flat_map(|(n, k)| {
        (
            Just(n),
            prop::collection::vec(-1.0f64..1.0, n * k),
            prop::collection::vec(-0.8f64..0.8, k),
            prop::collection::vec(-2.0f64..2.0, n),
        )
    })
}

proptest! {
    // Fixed seed: CI checks the same 400 instances every run (change the seed to explore further).
    #![proptest_config(ProptestConfig {
        cases: 400,
        rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_213),
        ..ProptestConfig::default()
    })]

    #[test]
    fn agrees_with_clarabel_and_satisfies_kkt((n, g, b, x0) in instance()) {
        let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
        let p = Polytope { g: &g, b: &b, lo: &lo, hi: &hi };
        let ours = project(&x0, &p);
        match project_clarabel(&x0, &p) {
            Some(reference) => {
                prop_assert!(ours.feasible, "Clarabel found a solution, we reported infeasible");
                for (a, r) in ours.x.iter().zip(&reference.x) {
                    prop_assert!((a - r).abs() < 1e-6, "ours {:?} vs Clarabel {:?}", ours.x, reference.x);
                }
                prop_assert!(p.violation(&ours.x) <= 1e-8);
                // Variational inequality: (x0 - x) . (y - x) <= 0 for feasible y (here: the
                // projections of random points, which are feasible).
                for seed in 0..8 {
                    let y0: Vec<f64> = (0..n).map(|j| ((seed * 7 + j * 3) as f64 * 0.77).sin() * 1.5).collect();
                    let y = project(&y0, &p).x;
                    let ip: f64 = (0..n).map(|j| (x0[j] - ours.x[j]) * (y[j] - ours.x[j])).sum();
                    prop_assert!(ip <= 1e-7, "KKT inequality violated by {ip}");
                }
            }
            None => prop_assert!(!ours.feasible || p.violation(&ours.x) <= 1e-8),
        }
    }

    #[test]
    fn safe_actions_are_unchanged((n, g, b, x0) in instance()) {
        let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
        let p = Polytope { g: &g, b: &b, lo: &lo, hi: &hi };
        let first = project(&x0, &p);
        if first.feasible {
            let again = project(&first.x, &p);
            for (a, b) in again.x.iter().zip(&first.x) {
                prop_assert!((a - b).abs() < 1e-9);
            }
        }
    }
}

#[test]
fn infeasible_sets_return_the_least_violating_action() {
    // x <= -2 inside [-1, 1]: impossible; the least violating action is x = -1.
    let p = Polytope { g: &[1.0], b: &[-2.0], lo: &[-1.0], hi: &[1.0] };
    let r = project(&[0.5], &p);
    assert!(!r.feasible);
    assert!((r.x[0] + 1.0).abs() < 1e-6);
    // Two contradicting constraints x <= -0.5 and -x <= -0.5.
    let p = Polytope { g: &[1.0, 0.0, -1.0, 0.0], b: &[-0.5, -0.5], lo: &[-1.0, -1.0], hi: &[1.0, 1.0] };
    let r = project(&[0.3, 0.9], &p);
    assert!(!r.feasible);
    assert!(r.x[0].abs() < 1e-3, "{:?}", r.x);
}
