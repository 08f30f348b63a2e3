//! Every loss term and its gradient against PyTorch (float64) values in
//! `tests/fixtures/fb_loss_golden.json` (PyTorch float64 values of the same batch).

use fb_core::loss::{measure_loss, ortho_loss, vc_penalty};
use serde_json::Value;

fn golden() -> Value {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/fb_loss_golden.json"))
            .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn matrix(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|row| match row.as_array() {
            Some(r) => r.iter().map(|x| x.as_f64().unwrap() as f32).collect::<Vec<_>>(),
            None => vec![row.as_f64().unwrap() as f32],
        })
        .collect()
}

fn close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * (1.0 + y.abs()), "{what}[{i}]: {x} vs {y}");
    }
}

/// `A B^T` for row-major `A: [n, d]`, `B: [m, d]`.
fn a_bt(a: &[f32], b: &[f32], n: usize, m: usize, d: usize) -> Vec<f32> {
    let mut out = vec![0.0; n * m];
    nn::matmul::a_bt(&mut out, a, b, n, d, m, false);
    out
}

#[test]
fn measure_and_ortho_losses_and_their_gradients_match_pytorch() {
    let g = golden();
    let (n, d) = (g["N"].as_u64().unwrap() as usize, g["d"].as_u64().unwrap() as usize);
    let (f1, f2, b, m_bar) = (matrix(&g["F1"]), matrix(&g["F2"]), matrix(&g["B"]), matrix(&g["Mbar"]));
    let discount = matrix(&g["discount"]);
    let mut fb = 0.0;
    let mut d_b = vec![0.0f32; n * d];
    let mut grads = Vec::new();
    for f in [&f1, &f2] {
        let m = a_bt(f, &b, n, n, d);
        let mut dm = vec![0.0; n * n];
        let (off, diag) = measure_loss(&m, &m_bar, &discount, n, &mut dm);
        fb += off + diag;
        let mut d_f = vec![0.0; n * d];
        nn::matmul::a_b(&mut d_f, &dm, &b, n, n, d, false);
        nn::matmul::at_b(&mut d_b, &dm, f, n, n, d, true);
        grads.push(d_f);
    }
    let c = a_bt(&b, &b, n, n, d);
    let mut dc = vec![0.0; n * n];
    let ortho = ortho_loss(&c, n, 1.0, &mut dc);
    dc.iter_mut().for_each(|v| *v *= 2.0);
    nn::matmul::a_b(&mut d_b, &dc, &b, n, n, d, true);

    assert!((fb - g["fb_loss"].as_f64().unwrap() as f32).abs() < 1e-5, "fb loss {fb}");
    assert!((ortho - g["ortho_loss"].as_f64().unwrap() as f32).abs() < 1e-5, "ortho {ortho}");
    assert!((fb + ortho - g["total"].as_f64().unwrap() as f32).abs() < 1e-5);
    close(&grads[0], &matrix(&g["grad_F1"]), 1e-5, "dL/dF1");
    close(&grads[1], &matrix(&g["grad_F2"]), 1e-5, "dL/dF2");
    close(&d_b, &matrix(&g["grad_B"]), 1e-5, "dL/dB");
}

#[test]
fn diagonal_term_has_the_reference_sign() {
    // M = I-like: a larger diagonal must lower the loss (the infom port had +diag).
    let n = 3;
    let mut dm = vec![0.0; 9];
    let (_, diag) =
        measure_loss(&[2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0], &[0.0; 9], &[0.9; 3], n, &mut dm);
    assert_eq!(diag, -2.0);
    assert!(dm[0] < 0.0 && dm[4] < 0.0);
}

#[test]
fn vc_penalty_and_its_gradients_match_pytorch() {
    let g = golden();
    let n = g["N"].as_u64().unwrap() as usize;
    let q_cand = matrix(&g["Qcand"]);
    let q_data = matrix(&g["Qdata"]);
    assert_eq!(q_cand.len(), 10 * n);
    let (mut dc, mut dd) = (vec![0.0; 10 * n], vec![0.0; n]);
    let p = vc_penalty(&q_cand, &q_data, n, 2, 1.0, &mut dc, &mut dd);
    assert!((p - g["vc_penalty"].as_f64().unwrap() as f32).abs() < 1e-5, "{p}");
    close(&dc, &matrix(&g["grad_Qcand"]), 1e-5, "dP/dQcand");
    close(&dd, &matrix(&g["grad_Qdata"]), 1e-5, "dP/dQdata");
}

mod finite_differences {
    use fb_core::loss::{measure_loss, ortho_loss};
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};

    fn random(rng: &mut rand::rngs::StdRng, len: usize) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]
        /// `dL/dM` of the measure loss and `dL/dC` of the orthonormality penalty against central
        /// differences (both losses are quadratic in their input: the differences are exact up
        /// to rounding).
        #[test]
        fn fb_loss_gradients_match_finite_differences(n in 2usize..7, seed in 0u64..500) {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let (m, target) = (random(&mut rng, n * n), random(&mut rng, n * n));
            let discount: Vec<f32> = (0..n).map(|_| rng.random_range(0.0..1.0)).collect();
            let measure = |m: &[f32]| {
                let (off, diag) = measure_loss(m, &target, &discount, n, &mut vec![0.0; n * n]);
                off + diag
            };
            let ortho = |c: &[f32]| ortho_loss(c, n, 0.7, &mut vec![0.0; n * n]);
            let mut dm = vec![0.0; n * n];
            measure_loss(&m, &target, &discount, n, &mut dm);
            let mut dc = vec![0.0; n * n];
            ortho_loss(&m, n, 0.7, &mut dc);
            let h = 1e-2f32;
            for k in 0..n * n {
                let (mut up, mut down) = (m.clone(), m.clone());
                up[k] += h;
                down[k] -= h;
                prop_assert!(((measure(&up) - measure(&down)) / (2.0 * h) - dm[k]).abs() < 2e-3);
                prop_assert!(((ortho(&up) - ortho(&down)) / (2.0 * h) - dc[k]).abs() < 2e-3);
            }
        }
    }
}
