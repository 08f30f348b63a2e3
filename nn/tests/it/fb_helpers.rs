//! The FB matrix helpers against `tests/fixtures/fb_loss_golden.json` (PyTorch float64): the
//! measure loss `sum_k 0.5 mean_offdiag((F_k B^T - disc_i Mbar)^2) - mean(diag(F_k B^T))`, the
//! orthonormality loss `mean_offdiag((B B^T)^2) - 2 mean(diag(B B^T))`, and their gradients.

use nn::matrix::{diag_mean, offdiag_sq_mean, Gram};
use proptest::prelude::*;
use serde_json::Value;

use crate::golden::{assert_close, flat};

#[test]
fn fb_measure_and_ortho_losses_match_pytorch() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/fb_loss_golden.json"))
            .expect("fixture");
    let g: Value = serde_json::from_str(&text).unwrap();
    let n = g["N"].as_u64().unwrap() as usize;
    let d = g["d"].as_u64().unwrap() as usize;
    let b = flat(&g["B"]);
    let mbar = flat(&g["Mbar"]);
    let disc = flat(&g["discount"]);

    let mut gram = Gram::default();
    let mut grad_b = vec![0.0f32; n * d];
    let mut fb_loss = 0.0;
    for head in ["F1", "F2"] {
        let f = flat(&g[head]);
        let m = gram.forward(&f, &b, n, n, d).to_vec();
        let diff: Vec<f32> = (0..n * n).map(|ij| m[ij] - disc[ij / n] * mbar[ij]).collect();
        let mut dm = vec![0.0f32; n * n];
        fb_loss += offdiag_sq_mean(&diff, n, 0.5, &mut dm); // d diff / d M = 1
        fb_loss += diag_mean(&m, n, -1.0, &mut dm); // - mean(diag M)
        let (df, db) = gram.backward(&dm, &f, &b);
        assert_close(&format!("grad_{head}"), df, &flat(&g[&format!("grad_{head}")]));
        grad_b.iter_mut().zip(db).for_each(|(a, v)| *a += v);
    }
    let want = g["fb_loss"].as_f64().unwrap() as f32;
    assert!((fb_loss - want).abs() < 1e-5 * want.abs().max(1.0), "fb loss {fb_loss} vs {want}");

    let c = gram.forward(&b, &b, n, n, d).to_vec();
    let mut dc = vec![0.0f32; n * n];
    let ortho = offdiag_sq_mean(&c, n, 1.0, &mut dc) + diag_mean(&c, n, -2.0, &mut dc);
    let want = g["ortho_loss"].as_f64().unwrap() as f32;
    assert!((ortho - want).abs() < 1e-5 * want.abs().max(1.0), "ortho {ortho} vs {want}");
    // B appears on both sides of B B^T: its gradient is dC B + dC^T B.
    let (da, db) = gram.backward(&dc, &b, &b);
    grad_b.iter_mut().zip(da.iter().zip(db)).for_each(|(a, (x, y))| *a += x + y);
    assert_close("grad_B", &grad_b, &flat(&g["grad_B"]));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn gram_gradients_match_finite_differences(n in 2usize..6, m in 2usize..6, d in 1usize..5, seed in 0u64..500) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let a: Vec<f32> = (0..n * d).map(|_| rng.random_range(-1.0..1.0)).collect();
        let b: Vec<f32> = (0..m * d).map(|_| rng.random_range(-1.0..1.0)).collect();
        let w: Vec<f32> = (0..n * m).map(|_| rng.random_range(-1.0..1.0)).collect();
        // L = sum_ij w_ij M_ij, so dL/dM = w.
        let loss = |a: &[f32], b: &[f32]| -> f32 {
            let mut g = Gram::default();
            g.forward(a, b, n, m, d).iter().zip(&w).map(|(x, y)| x * y).sum()
        };
        let mut gram = Gram::default();
        gram.forward(&a, &b, n, m, d);
        let (da, db) = gram.backward(&w, &a, &b);
        let (da, db) = (da.to_vec(), db.to_vec());
        let h = 1e-2f32; // L is bilinear: central differences are exact up to rounding
        for k in 0..a.len() {
            let (mut up, mut down) = (a.clone(), a.clone());
            up[k] += h; down[k] -= h;
            prop_assert!(((loss(&up, &b) - loss(&down, &b)) / (2.0 * h) - da[k]).abs() < 2e-3);
        }
        for k in 0..b.len() {
            let (mut up, mut down) = (b.clone(), b.clone());
            up[k] += h; down[k] -= h;
            prop_assert!(((loss(&a, &up) - loss(&a, &down)) / (2.0 * h) - db[k]).abs() < 2e-3);
        }
    }

    #[test]
    fn masks_split_the_sum(n in 2usize..7, seed in 0u64..500) {
        use rand::{Rng, SeedableRng};
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let x: Vec<f32> = (0..n * n).map(|_| rng.random_range(-2.0..2.0)).collect();
        let mut g = vec![0.0; n * n];
        let off = offdiag_sq_mean(&x, n, 1.0, &mut g) * (n * (n - 1)) as f32;
        let diag_sq: f32 = (0..n).map(|i| x[i * n + i].powi(2)).sum();
        let all: f32 = x.iter().map(|v| v * v).sum();
        prop_assert!((off + diag_sq - all).abs() < 1e-3);
        let dm = diag_mean(&x, n, 1.0, &mut g) * n as f32;
        prop_assert!((dm - (0..n).map(|i| x[i * n + i]).sum::<f32>()).abs() < 1e-4);
    }
}
