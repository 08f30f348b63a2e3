//! Where one FB update's time goes at the CPU preset: each network pass and the N x N work,
//! timed separately (medians), beside the full update.
//!
//! `cargo run --release -p fb-core --example profile_update [THREADS]` (default 1)

use std::time::Instant;

use fb_core::loss::{measure_loss, ortho_loss};
use fb_core::{ActorNet, BackwardNet, FbConfig, ForwardNet};

fn median_ms(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn main() {
    let threads = std::env::args().nth(1).and_then(|t| t.parse().ok()).unwrap_or(1);
    nn::set_threads(threads);
    let c = FbConfig::default();
    let (n, d, h, o, a) = (c.batch, c.z_dim, c.hidden, 7, 2);
    let obs: Vec<f32> = (0..11 * n * o).map(|i| (i as f32 * 0.37).sin()).collect();
    let act: Vec<f32> = (0..11 * n * a).map(|i| (i as f32 * 0.11).cos()).collect();
    let z: Vec<f32> = (0..11 * n * d).map(|i| (i as f32 * 0.07).sin()).collect();
    let mut f = ForwardNet::new(o, a, d, h, 0);
    let mut b = BackwardNet::new(o, d, h, 1);
    let mut pi = ActorNet::new(o, a, d, h, 2);
    let reps = 15;
    let rows = |k: usize| k * n;
    let f_fwd = median_ms(reps, || {
        f.forward(&obs[..rows(1) * o], &act[..rows(1) * a], &z[..rows(1) * d], n).unwrap();
    });
    let d_out = vec![0.01f32; 2 * n * d];
    let f_bwd = median_ms(reps, || {
        f.forward(&obs[..rows(1) * o], &act[..rows(1) * a], &z[..rows(1) * d], n).unwrap();
        f.backward(&d_out).unwrap();
    }) - f_fwd;
    let f_bwd_act = median_ms(reps, || {
        f.forward(&obs[..rows(1) * o], &act[..rows(1) * a], &z[..rows(1) * d], n).unwrap();
        f.backward_action(&d_out).unwrap();
    }) - f_fwd;
    let pi_fwd = median_ms(reps, || {
        pi.forward(&obs[..n * o], &z[..n * d], n).unwrap();
    });
    let d_mu = vec![0.01f32; n * a];
    let pi_bwd = median_ms(reps, || {
        pi.forward(&obs[..n * o], &z[..n * d], n).unwrap();
        pi.backward(&d_mu).unwrap();
    }) - pi_fwd;
    let b_fwd = median_ms(reps, || {
        b.forward(&obs[..n * o], n).unwrap();
    });
    let d_b = vec![0.01f32; n * d];
    let b_bwd = median_ms(reps, || {
        b.forward(&obs[..n * o], n).unwrap();
        b.backward(&d_b).unwrap();
    }) - b_fwd;
    let fb = vec![0.1f32; n * d];
    let (mut m, mut dm) = (vec![0.0f32; n * n], vec![0.0f32; n * n]);
    let mut grad = vec![0.0f32; n * d];
    let nxn = median_ms(reps, || {
        // Per head: M = F B^T, the loss, dF = dM B, dB += dM^T F; then C = B B^T and its terms.
        for _ in 0..2 {
            nn::matmul::a_bt(&mut m, &fb, &fb, n, d, n, false);
            measure_loss(&m, &m, &vec![0.98; n], n, &mut dm);
            nn::matmul::a_b(&mut grad, &dm, &fb, n, n, d, true);
            nn::matmul::at_b(&mut grad, &dm, &fb, n, n, d, true);
        }
        nn::matmul::a_bt(&mut m, &fb, &fb, n, d, n, false);
        ortho_loss(&m, n, 1.0, &mut dm);
        nn::matmul::a_b(&mut grad, &dm, &fb, n, n, d, true);
        // Target: two grams and the min.
        nn::matmul::a_bt(&mut m, &fb, &fb, n, d, n, false);
        nn::matmul::a_bt(&mut dm, &fb, &fb, n, d, n, false);
    });
    let vc_rows = 11 * n;
    let d_vc = vec![0.01f32; 2 * vc_rows * d];
    let f_vc = median_ms(5, || {
        f.forward(&obs, &act, &z, vc_rows).unwrap();
        f.backward(&d_vc).unwrap();
    });
    // One FB update: F fwd+bwd (online), F fwd (target), F fwd + action backward (actor step),
    // actor fwd x3 (target action, actor step) + bwd, B fwd x3 (mix, target, online) + bwd.
    let parts = [
        ("F online forward + backward", f_fwd + f_bwd),
        ("F target forward", f_fwd),
        ("F actor-step forward + action gradient", f_fwd + f_bwd_act),
        ("actor forward x2 + backward", 2.0 * pi_fwd + pi_bwd),
        ("B forward x3 + backward", 3.0 * b_fwd + b_bwd),
        ("N x N matrices (5 grams, losses, 5 gradient products)", nxn),
    ];
    let total: f64 = parts.iter().map(|p| p.1).sum();
    println!("CPU preset (hidden {h}, d {d}, batch {n}), {} thread(s), medians in ms:", nn::threads());
    for (name, ms) in parts {
        println!("  {name:<56} {ms:7.2}  ({:4.1} %)", 100.0 * ms / total);
    }
    println!("  {:<56} {total:7.2}", "sum of parts (one FB update)");
    let mut data = datasets::Dataset::new(o, a);
    for i in 0..5000 {
        let s: Vec<f64> = (0..o).map(|j| ((i * 7 + j) as f64 * 0.37).sin()).collect();
        let s2: Vec<f64> = (0..o).map(|j| ((i * 7 + j) as f64 * 0.41).cos()).collect();
        let u: Vec<f64> = (0..a).map(|j| ((i * 2 + j) as f64 * 0.13).sin()).collect();
        data.push(&s, &u, &s2, 0.0, 0.0, false, i % 100 == 99);
    }
    let mut trainer = fb_core::FbTrainer::for_dataset(c.clone(), &data).unwrap();
    let mut sampler = datasets::Sampler::new(&data, 0).unwrap();
    let batch = sampler.sample(n);
    let mut states = Vec::new();
    sampler.sample_states_into(n, &mut states);
    let full = median_ms(reps, || {
        trainer.update(&batch, &states).unwrap();
    });
    println!("  {:<56} {full:7.2}", "measured: one full FB update");
    println!("  {:<56} {f_vc:7.2}", "VC-FB: F forward + backward on 11 N rows (batch + candidates)");
}
