//! safetensors checkpoints: a file PyTorch wrote loads into our MLP and gives the golden output;
//! our files round-trip with optimizer state; bad files are clear errors.

use nn::{optim::Adam, Checkpoint, Mlp, Module};
use serde_json::Value;

use crate::golden::{assert_close, flat};

fn golden() -> Value {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mlp_golden.json"))
            .unwrap();
    serde_json::from_str(&text).unwrap()
}

fn golden_shape(seed: u64) -> Mlp {
    Mlp::builder(5, seed).linear(8).layer_norm().tanh().linear(8).relu().linear(3).build()
}

#[test]
fn a_pytorch_written_state_dict_loads_and_reproduces_the_golden_output() {
    // Written by scripts/make_nn_safetensors_fixture.py with safetensors.torch.save_file.
    let ck = Checkpoint::load(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mlp_golden.safetensors"))
        .unwrap();
    assert_eq!(ck.meta("writer"), Some("torch"));
    let mut net = golden_shape(99);
    ck.restore_module("", &mut net).unwrap();
    let g = golden();
    let y = net.forward(&flat(&g["input"]), 4).unwrap();
    assert_close("output", y, &flat(&g["output"]));
}

#[test]
fn model_and_adam_state_round_trip_and_training_resumes_identically() {
    let g = golden();
    let x = flat(&g["input"]);
    let t = flat(&g["target"]);
    let train = |net: &mut Mlp, adam: &mut Adam, steps: usize| {
        for _ in 0..steps {
            net.zero_grad();
            let y = net.forward(&x, 4).unwrap().to_vec();
            let mut dy = vec![0.0; y.len()];
            nn::loss::mse(&y, &t, 1.0, &mut dy);
            net.backward(&dy).unwrap();
            adam.step(&mut net.params_mut());
        }
    };
    let mut net = golden_shape(1);
    let mut adam = Adam::new(1e-2);
    train(&mut net, &mut adam, 3);

    let dir = std::env::temp_dir().join(format!("nn-ck-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.safetensors");
    let mut ck = Checkpoint::new();
    ck.add_module("net", &net);
    ck.add_adam("adam", &adam, &net);
    ck.set_meta("hidden", 8);
    ck.save(&path).unwrap();
    assert!(!path.with_extension("safetensors.tmp").exists(), "temporary file renamed away");

    let loaded = Checkpoint::load(&path).unwrap();
    assert_eq!(loaded.meta("hidden"), Some("8"));
    let mut net2 = golden_shape(2);
    let mut adam2 = Adam::new(1e-2);
    loaded.restore_module("net", &mut net2).unwrap();
    loaded.restore_adam("adam", &mut adam2, &net2).unwrap();
    assert_eq!(adam2.steps(), 3);

    train(&mut net, &mut adam, 2);
    train(&mut net2, &mut adam2, 2);
    for (a, b) in net.params().iter().zip(net2.params()) {
        assert_eq!(a.value, b.value, "{} after resuming", a.name);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_checkpoints_are_errors() {
    assert!(matches!(Checkpoint::load("/nonexistent/x.safetensors"), Err(nn::Error::Io(_))));
    assert!(matches!(Checkpoint::from_bytes(b"not a safetensors file"), Err(nn::Error::Checkpoint(_))));
    let mut small = Checkpoint::new();
    small.add_module("", &Mlp::builder(5, 0).linear(4).build());
    let bytes = small.to_bytes().unwrap();
    let back = Checkpoint::from_bytes(&bytes).unwrap();
    let mut net = golden_shape(0);
    let err = back.restore_module("", &mut net).unwrap_err();
    assert!(err.to_string().contains("0.weight"), "{err}");
}
