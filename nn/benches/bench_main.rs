//! One training step (forward, backward, Adam) of the FB-style MLP at the sizes of the
//! performance target. `fbsafe bench mlp --python .venv/bin/python` runs the same sizes beside
//! PyTorch (`scripts/peers/mlp_step_torch.py`) and prints the ratio. Then inference on a few
//! rows, the look-ahead filter's dynamics network (9-64-64-7): the general forward pass beside
//! its [`FrozenMlp`] copy.
#![allow(missing_docs)] // criterion_group! generates an undocumented function

use criterion::{criterion_group, criterion_main, Criterion};
use nn::{loss, optim::Adam, FrozenMlp, Mlp, Module};

fn train_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("mlp_train_step");
    group.sample_size(20);
    for (hidden, batch) in [(256usize, 512usize), (1024, 1024)] {
        let (inp, out) = (41, 32);
        let mut net = Mlp::fb_style(inp, hidden, 2, out, 0);
        let mut adam = Adam::new(1e-4);
        let x: Vec<f32> = (0..batch * inp).map(|i| (i as f32 * 0.37).sin()).collect();
        let t: Vec<f32> = (0..batch * out).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut dy = vec![0.0; batch * out];
        group.bench_function(format!("h{hidden}_b{batch}"), |b| {
            b.iter(|| {
                net.zero_grad();
                let y = net.forward(&x, batch).unwrap();
                dy.fill(0.0);
                let l = loss::mse(y, &t, 1.0, &mut dy);
                net.backward(&dy).unwrap();
                adam.step_module(&mut net);
                l
            })
        });
    }
    group.finish();
}

fn few_rows(c: &mut Criterion) {
    let mut group = c.benchmark_group("mlp_few_rows");
    group.sample_size(30);
    let mut net = Mlp::builder(9, 0).linear(64).relu().linear(64).relu().linear(7).build();
    let mut frozen = FrozenMlp::new(&net).unwrap();
    for rows in [1usize, 2, 4, 16, 28, 64] {
        let x: Vec<f32> = (0..rows * 9).map(|i| (i as f32 * 0.37).sin()).collect();
        group.bench_function(format!("forward_r{rows}"), |b| b.iter(|| net.forward(&x, rows).unwrap()[0]));
        group.bench_function(format!("frozen_r{rows}"), |b| b.iter(|| frozen.forward(&x, rows).unwrap()[0]));
    }
    group.finish();
}

criterion_group!(benches, train_step, few_rows);
criterion_main!(benches);
