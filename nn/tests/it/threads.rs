//! Two threads give the same bits as one: products are split by rows or columns of the result,
//! elementwise passes by rows, reductions by columns, so no sum changes its order.

use nn::{loss, optim::Adam, Ensemble, Mlp, Module};

/// Ten training steps of an MLP and a two-member ensemble at sizes where everything splits;
/// returns every parameter after them.
fn train(threads: usize) -> Vec<Vec<f32>> {
    let (batch, inp, hidden, out) = (512, 41, 256, 32);
    let previous = nn::threads();
    nn::set_threads(threads);
    let mut net = Mlp::fb_style(inp, hidden, 2, out, 3);
    let mut target = net.clone();
    let mut heads = Ensemble::new(2, 4, |s| Mlp::fb_style(inp, hidden, 1, out, s));
    let (mut adam, mut adam_heads) = (Adam::new(1e-3), Adam::adamw(1e-3));
    let x: Vec<f32> = (0..batch * inp).map(|i| (i as f32 * 0.37).sin()).collect();
    let t: Vec<f32> = (0..batch * out).map(|i| (i as f32 * 0.11).cos()).collect();
    let t2: Vec<f32> = t.iter().chain(&t).copied().collect();
    for _ in 0..10 {
        net.zero_grad();
        let y = net.forward(&x, batch).unwrap();
        let mut dy = vec![0.0; y.len()];
        loss::mse(y, &t, 1.0, &mut dy);
        net.backward(&dy).unwrap();
        adam.step_module(&mut net);
        target.polyak_from(&net, 0.05);
        heads.zero_grad();
        let y = heads.forward_shared(&x, batch).unwrap();
        let mut dy = vec![0.0; y.len()];
        loss::mse(y, &t2, 1.0, &mut dy);
        heads.backward_shared(&dy).unwrap();
        adam_heads.step_module(&mut heads);
    }
    nn::set_threads(previous);
    let mut params: Vec<Vec<f32>> = net.params().iter().map(|p| p.value.clone()).collect();
    params.extend(target.params().iter().map(|p| p.value.clone()));
    params.extend(heads.params().iter().map(|p| p.value.clone()));
    params
}

#[test]
fn two_threads_train_to_the_same_bits_as_one() {
    let one = train(1);
    let two = train(2);
    assert_eq!(one.len(), two.len());
    for (i, (a, b)) in one.iter().zip(&two).enumerate() {
        assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()), "parameter {i} differs");
    }
}
