//! The forward-mode product `Mlp::jvp_params` against central differences of the output along
//! a random parameter direction, and its refusal of LayerNorm.

use nn::{Mlp, Module};
use rand::{Rng, SeedableRng};

fn outputs_along(net: &mut Mlp, x: &[f32], batch: usize, v: &[f32], t: f32) -> Vec<f32> {
    let mut moved = net.clone();
    let mut k = 0;
    moved.visit_mut(&mut |p| {
        for w in p.value.iter_mut() {
            *w += t * v[k];
            k += 1;
        }
    });
    moved.forward(x, batch).unwrap().to_vec()
}

#[test]
fn jvp_matches_central_differences_for_tanh_and_relu_nets() {
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let nets = [
        Mlp::builder(5, 1).linear(16).relu().linear(16).relu().linear(3).tanh().build(),
        Mlp::builder(4, 2).linear(8).tanh().linear(2).build(),
    ];
    for mut net in nets {
        let batch = 7;
        let x: Vec<f32> = (0..batch * net.input_width()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let v: Vec<f32> = (0..net.num_params()).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y = net.forward(&x, batch).unwrap().to_vec();
        let mut jv = vec![0.0; y.len()];
        net.jvp_params(&v, &mut jv).unwrap();
        let h = 1e-3;
        let plus = outputs_along(&mut net, &x, batch, &v, h);
        let minus = outputs_along(&mut net, &x, batch, &v, -h);
        let mut worst = 0.0f32;
        for i in 0..y.len() {
            let fd = (plus[i] - minus[i]) / (2.0 * h);
            worst = worst.max((fd - jv[i]).abs() / (1.0 + fd.abs()));
        }
        assert!(worst < 2e-2, "J v differs from central differences by {worst}");
    }
}

#[test]
fn jvp_refuses_layer_norm_and_wrong_sizes() {
    let mut net = Mlp::fb_style(3, 8, 2, 2, 0);
    net.forward(&[0.1; 6], 2).unwrap();
    let v = vec![0.0; net.num_params()];
    let err = net.jvp_params(&v, &mut [0.0; 4]).unwrap_err();
    assert!(err.to_string().contains("LayerNorm"), "{err}");
    let mut plain = Mlp::builder(3, 0).linear(2).build();
    plain.forward(&[0.1; 6], 2).unwrap();
    assert!(plain.jvp_params(&[0.0; 3], &mut [0.0; 4]).is_err());
    assert!(plain.jvp_params(&[0.0; 8], &mut [0.0; 3]).is_err());
}
