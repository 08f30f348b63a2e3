//! `tests/fixtures/mlp_golden.json`: PyTorch float64 values for
//! Linear(5,8) -> LayerNorm(8) -> Tanh -> Linear(8,8) -> ReLU -> Linear(8,3), the loss
//! `mean((y - t)^2) + 0.1 mean(logsumexp(y, 1))`, every gradient, and one Adam(lr 1e-2) step.

use nn::{loss, optim::Adam, Mlp, Module};
use serde_json::Value;

pub(crate) fn flat(v: &Value) -> Vec<f32> {
    match v {
        Value::Array(a) => a.iter().flat_map(flat).collect(),
        Value::Number(n) => vec![n.as_f64().expect("number") as f32],
        other => panic!("unexpected {other}"),
    }
}

pub(crate) fn assert_close(name: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{name}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let tol = 1e-5 * w.abs().max(1.0) + 2e-6;
        assert!((g - w).abs() <= tol, "{name}[{i}]: {g} vs PyTorch {w}");
    }
}

#[test]
fn mlp_forward_backward_and_adam_match_pytorch() {
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mlp_golden.json"))
            .expect("golden fixture");
    let golden: Value = serde_json::from_str(&text).expect("json");
    let x = flat(&golden["input"]);
    let target = flat(&golden["target"]);
    let batch = golden["input"].as_array().unwrap().len();

    let mut net = Mlp::builder(5, 0).linear(8).layer_norm().tanh().linear(8).relu().linear(3).build();
    let params: Vec<(String, Vec<f32>)> =
        golden["params"].as_object().unwrap().iter().map(|(k, v)| (k.clone(), flat(v))).collect();
    net.load_values(params.iter().map(|(k, v)| (k.as_str(), v.as_slice()))).unwrap();
    let mut names: Vec<&str> = net.params().iter().map(|p| p.name.as_str()).collect();
    names.sort_unstable();
    let golden_names: Vec<&str> = params.iter().map(|(k, _)| k.as_str()).collect(); // serde_json sorts keys
    assert_eq!(names, golden_names, "state_dict names");

    let y = net.forward(&x, batch).unwrap().to_vec();
    assert_close("output", &y, &flat(&golden["output"]));

    let mut dy = vec![0.0; y.len()];
    let l = loss::mse(&y, &target, 1.0, &mut dy) + loss::mean_logsumexp(&y, 3, 0.1, &mut dy);
    let want_loss = golden["loss"].as_f64().unwrap() as f32;
    assert!((l - want_loss).abs() <= 1e-5 * want_loss.abs(), "loss {l} vs {want_loss}");

    let dx = net.backward(&dy).unwrap().to_vec();
    assert_close("input_grad", &dx, &flat(&golden["input_grad"]));
    for p in net.params() {
        assert_close(&format!("grad {}", p.name), &p.grad, &flat(&golden["grads"][&p.name]));
    }

    let mut adam = Adam::new(1e-2);
    adam.step(&mut net.params_mut());
    for p in net.params() {
        assert_close(
            &format!("after Adam {}", p.name),
            &p.value,
            &flat(&golden["params_after_adam_step"][&p.name]),
        );
    }
}
