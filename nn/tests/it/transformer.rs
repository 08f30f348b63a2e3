//! The transformer block against PyTorch (`scripts/peers/transformer_golden.py`: OSRL's
//! `TransformerBlock` in float64) and against finite differences.

use nn::optim::{clip_grad_norm, Adam};
use nn::{BlockConfig, Module, TransformerBlock};
use rand::SeedableRng;
use serde_json::Value;

use crate::golden::{assert_close, flat};

fn block(dim: usize, heads: usize, seed: u64) -> TransformerBlock {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let c = BlockConfig { dim, heads, attention_dropout: 0.0, residual_dropout: 0.0 };
    TransformerBlock::new("blk", c, seed, &mut rng).unwrap()
}

#[test]
fn block_forward_backward_and_adamw_match_pytorch() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/transformer_golden.json"
    ))
    .expect("golden fixture");
    let g: Value = serde_json::from_str(&text).expect("json");
    let shape: Vec<usize> =
        g["shape"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as usize).collect();
    let (b, t, e, h) = (shape[0], shape[1], shape[2], shape[3]);
    let mut blk = block(e, h, 0);
    for p in blk.params_mut() {
        let name = p.name.strip_prefix("blk.").unwrap().to_string();
        p.value = flat(&g["params"][&name]);
        p.name = name;
    }
    let x = flat(&g["input"]);
    let mut y = vec![0.0; b * t * e];
    blk.forward(&x, &mut y, b, t).unwrap();
    assert_close("output", &y, &flat(&g["output"]));
    let mut dx = vec![0.0; x.len()];
    blk.backward(&x, &flat(&g["output_grad"]), &mut dx).unwrap();
    assert_close("input_grad", &dx, &flat(&g["input_grad"]));
    for p in blk.params() {
        assert_close(&format!("grad {}", p.name), &p.grad, &flat(&g["grads"][&p.name]));
    }
    let norm = clip_grad_norm(&mut blk.params_mut(), 0.25);
    assert!((norm - g["grad_norm"].as_f64().unwrap() as f32).abs() < 1e-4, "grad norm {norm}");
    let mut opt = Adam::adamw(1e-3);
    opt.weight_decay = 1e-4;
    opt.step_module(&mut blk);
    // The key bias has a zero gradient (a softmax does not move when every score of a row
    // shifts alike): both sides hold rounding there (PyTorch ~1e-17, f32 ~1e-9), which Adam's
    // first step, ~lr g / (|g| + eps), turns into different moves. Those entries are skipped.
    for p in blk.params() {
        let (want, grad) = (flat(&g["after_adamw"][&p.name]), flat(&g["grads"][&p.name]));
        let keep = |v: &[f32]| {
            v.iter().zip(&grad).filter(|(_, g)| g.abs() > 1e-7).map(|(v, _)| *v).collect::<Vec<_>>()
        };
        assert_close(&format!("after AdamW {}", p.name), &keep(&p.value), &keep(&want));
    }
}

/// Central differences of `loss` at `x` against the backward pass's `dx`, every `step`-th entry.
fn check_input_gradient(dx: &[f32], x: &[f32], step: usize, mut loss: impl FnMut(&[f32]) -> f64) {
    let eps = 1e-2f32;
    for i in (0..x.len()).step_by(step) {
        let (mut xp, mut xm) = (x.to_vec(), x.to_vec());
        xp[i] += eps;
        xm[i] -= eps;
        let fd = (loss(&xp) - loss(&xm)) / (2.0 * f64::from(eps));
        assert!((f64::from(dx[i]) - fd).abs() < 2e-2 * fd.abs().max(1.0), "dx[{i}] {} vs {fd}", dx[i]);
    }
}

/// Loss `sum(y * w)`: its gradient by the backward pass against central differences in f64
/// terms (f32 arithmetic, so a loose but meaningful tolerance).
#[test]
fn block_gradients_match_finite_differences() {
    for (seed, (batch, seq, dim, heads)) in [(1u64, (2, 4, 8, 2)), (2, (3, 6, 12, 3)), (3, (1, 1, 4, 1))] {
        let mut blk = block(dim, heads, seed);
        let n = batch * seq * dim;
        let x: Vec<f32> = (0..n).map(|i| ((i * 37 % 17) as f32 / 8.0 - 1.0) * 0.9).collect();
        let w: Vec<f32> = (0..n).map(|i| (i * 11 % 13) as f32 / 6.0 - 1.0).collect();
        let loss = |blk: &mut TransformerBlock, x: &[f32]| {
            let mut y = vec![0.0; n];
            blk.forward(x, &mut y, batch, seq).unwrap();
            y.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
        };
        loss(&mut blk, &x);
        let mut dx = vec![0.0; n];
        blk.zero_grad();
        blk.backward(&x, &w, &mut dx).unwrap();
        check_input_gradient(&dx, &x, 3, |x| loss(&mut blk, x));
        let eps = 1e-2f32;
        let grads: Vec<(String, Vec<f32>)> =
            blk.params().iter().map(|p| (p.name.clone(), p.grad.clone())).collect();
        for (pi, (name, grad)) in grads.iter().enumerate() {
            for k in (0..grad.len()).step_by(7) {
                let orig = blk.params()[pi].value[k];
                blk.params_mut()[pi].value[k] = orig + eps;
                let lp = loss(&mut blk, &x);
                blk.params_mut()[pi].value[k] = orig - eps;
                let lm = loss(&mut blk, &x);
                blk.params_mut()[pi].value[k] = orig;
                let fd = (lp - lm) / (2.0 * f64::from(eps));
                assert!(
                    (f64::from(grad[k]) - fd).abs() < 2e-2 * fd.abs().max(1.0),
                    "{name}[{k}] {} vs {fd}",
                    grad[k]
                );
            }
        }
    }
}

/// With dropout on, the backward pass is the gradient of the same masked function: replaying
/// the masks (reseeding before every forward) makes finite differences agree.
#[test]
fn dropout_gradients_follow_the_drawn_masks_and_evaluation_is_deterministic() {
    let (batch, seq, dim, heads) = (2, 5, 8, 2);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let c = BlockConfig { dim, heads, attention_dropout: 0.3, residual_dropout: 0.2 };
    let mut blk = TransformerBlock::new("b", c, 4, &mut rng).unwrap();
    let n = batch * seq * dim;
    let x: Vec<f32> = (0..n).map(|i| (i as f32 * 0.37).sin()).collect();
    let w: Vec<f32> = (0..n).map(|i| (i as f32 * 0.91).cos()).collect();
    let loss = |blk: &mut TransformerBlock, x: &[f32]| {
        blk.reseed(99);
        let mut y = vec![0.0; n];
        blk.forward(x, &mut y, batch, seq).unwrap();
        y.iter().zip(&w).map(|(a, b)| f64::from(a * b)).sum::<f64>()
    };
    loss(&mut blk, &x);
    let mut dx = vec![0.0; n];
    blk.backward(&x, &w, &mut dx).unwrap();
    check_input_gradient(&dx, &x, 5, |x| loss(&mut blk, x));
    blk.set_training(false);
    let (mut y1, mut y2) = (vec![0.0; n], vec![0.0; n]);
    blk.forward(&x, &mut y1, batch, seq).unwrap();
    blk.forward(&x, &mut y2, batch, seq).unwrap();
    assert_eq!(y1, y2);
}

#[test]
fn threads_give_the_same_bits_and_bad_shapes_are_refused() {
    let (batch, seq, dim, heads) = (64, 12, 32, 4);
    let n = batch * seq * dim;
    let x: Vec<f32> = (0..n).map(|i| (i as f32 * 0.013).sin()).collect();
    let run = |threads: usize| {
        nn::set_threads(threads);
        let mut blk = block(dim, heads, 5);
        let mut y = vec![0.0; n];
        blk.forward(&x, &mut y, batch, seq).unwrap();
        let mut dx = vec![0.0; n];
        blk.backward(&x, &y, &mut dx).unwrap();
        nn::set_threads(1);
        (y, dx, blk.params().iter().map(|p| p.grad.clone()).collect::<Vec<_>>())
    };
    assert_eq!(run(1), run(2));
    let mut blk = block(8, 2, 0);
    assert!(blk.forward(&[0.0; 10], &mut [0.0; 10], 1, 2).is_err());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let c = BlockConfig { dim: 10, heads: 3, attention_dropout: 0.0, residual_dropout: 0.0 };
    assert!(TransformerBlock::new("x", c, 0, &mut rng).is_err(), "10 does not split into 3 heads");
}
