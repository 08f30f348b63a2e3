//! Fit `y = sin(3x)` with the FB-style MLP and Adam, printing the loss: the smallest complete
//! training loop on `nn`.
//! `cargo run --release -p nn --example fit_sine`

use nn::{loss, optim::Adam, Mlp, Module};

fn main() -> Result<(), nn::Error> {
    let batch = 256;
    let x: Vec<f32> = (0..batch).map(|i| -1.0 + 2.0 * i as f32 / (batch - 1) as f32).collect();
    let target: Vec<f32> = x.iter().map(|v| (3.0 * v).sin()).collect();
    let mut net = Mlp::fb_style(1, 64, 2, 1, 0);
    let mut adam = Adam::new(3e-3);
    let mut dy = vec![0.0; batch];
    for step in 0..=2000 {
        net.zero_grad();
        let y = net.forward(&x, batch)?;
        dy.fill(0.0);
        let l = loss::mse(y, &target, 1.0, &mut dy);
        net.backward_params(&dy)?;
        adam.step_module(&mut net);
        if step % 500 == 0 {
            println!("step {step:4}: mse {l:.6}");
        }
    }
    Ok(())
}
