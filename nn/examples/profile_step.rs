//! Where a training step's time goes: zero_grad, forward (+ loss), backward, Adam, at the two
//! sizes of the performance target.
//! `cargo run --release -p nn --example profile_step`

use nn::{loss, optim::Adam, Mlp, Module};
use std::time::Instant;
fn main() {
    for (hidden, batch) in [(256usize, 512usize), (1024, 1024)] {
        let (inp, out) = (41, 32);
        let mut net = Mlp::fb_style(inp, hidden, 2, out, 0);
        let mut adam = Adam::new(1e-4);
        let x: Vec<f32> = (0..batch * inp).map(|i| (i as f32 * 0.37).sin()).collect();
        let t: Vec<f32> = (0..batch * out).map(|i| (i as f32 * 0.11).cos()).collect();
        let mut dy = vec![0.0; batch * out];
        let (mut tf, mut tb, mut ta, mut tz) = (0.0, 0.0, 0.0, 0.0);
        for it in 0..30 {
            let s = Instant::now();
            net.zero_grad();
            let s1 = Instant::now();
            let y = net.forward(&x, batch).unwrap();
            dy.fill(0.0);
            loss::mse(y, &t, 1.0, &mut dy);
            let s2 = Instant::now();
            net.backward_params(&dy).unwrap();
            let s3 = Instant::now();
            adam.step_module(&mut net);
            let s4 = Instant::now();
            if it >= 10 {
                tz += (s1 - s).as_secs_f64();
                tf += (s2 - s1).as_secs_f64();
                tb += (s3 - s2).as_secs_f64();
                ta += (s4 - s3).as_secs_f64();
            }
        }
        println!(
            "h{hidden} b{batch}: zero {:.2} ms, fwd {:.2} ms, bwd {:.2} ms, adam {:.2} ms",
            tz * 50.0,
            tf * 50.0,
            tb * 50.0,
            ta * 50.0
        );
    }
}
