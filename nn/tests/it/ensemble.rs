//! The batched ensemble: members match standalone MLPs, gradients are exact.

use nn::{loss, Ensemble, Mlp, Module};

fn member(seed: u64) -> Mlp {
    Mlp::fb_style(4, 8, 2, 3, seed)
}

#[test]
fn shared_input_members_equal_standalone_networks() {
    let mut ens = Ensemble::new(3, 10, member);
    let x: Vec<f32> = (0..5 * 4).map(|i| (i as f32 * 0.37).sin()).collect();
    let y = ens.forward_shared(&x, 5).unwrap().to_vec();
    for k in 0..3 {
        let mut alone = member(10 + k as u64);
        let want = alone.forward(&x, 5).unwrap();
        assert_eq!(&y[k * 15..(k + 1) * 15], want, "member {k}");
    }
    assert_eq!(ens.params()[0].name, "0.0.weight");
    assert_eq!(ens.params().last().unwrap().name, "2.5.bias");
}

#[test]
fn shared_backward_sums_member_input_gradients() {
    let mut ens = Ensemble::new(2, 0, member);
    let x: Vec<f32> = (0..3 * 4).map(|i| (i as f32 * 0.7).cos()).collect();
    let y = ens.forward_shared(&x, 3).unwrap().to_vec();
    let t = vec![0.5f32; y.len()];
    let mut dy = vec![0.0; y.len()];
    loss::mse(&y, &t, 1.0, &mut dy);
    let dx = ens.backward_shared(&dy).unwrap().to_vec();

    let mut sum = vec![0.0f32; x.len()];
    for k in 0..2 {
        let mut alone = member(k as u64);
        let yk = alone.forward(&x, 3).unwrap().to_vec();
        let dyk = &dy[k * yk.len()..(k + 1) * yk.len()];
        let dxk = alone.backward(dyk).unwrap();
        sum.iter_mut().zip(dxk).for_each(|(a, b)| *a += b);
        for (p, q) in alone.params().iter().zip(ens.members()[k].params()) {
            assert_eq!(p.grad, q.grad, "{}", q.name);
        }
    }
    for (a, b) in dx.iter().zip(&sum) {
        assert!((a - b).abs() < 1e-6);
    }
}

#[test]
fn per_member_inputs_and_shape_errors() {
    let mut ens = Ensemble::new(2, 0, member);
    let xs: Vec<f32> = (0..2 * 3 * 4).map(|i| i as f32 * 0.01).collect();
    let y = ens.forward_each(&xs, 3).unwrap().to_vec();
    let mut m1 = member(1);
    assert_eq!(&y[9..], m1.forward(&xs[12..], 3).unwrap());
    assert!(ens.forward_each(&xs[1..], 3).is_err());
    assert!(ens.backward_each(&[0.0; 5]).is_err());
}
