//! Writes the golden MLP (weights from `tests/fixtures/mlp_golden.json`, loaded into an nn
//! `Mlp`) as a safetensors checkpoint with bare `state_dict` names, for the PyTorch side of the
//! interop check:
//! `cargo run -p nn --example export_golden -- /tmp/golden.safetensors && \
//!  .venv/bin/python scripts/check_safetensors_torch.py /tmp/golden.safetensors`

use nn::{Checkpoint, Mlp, Module};

fn flat(v: &serde_json::Value) -> Vec<f32> {
    match v {
        serde_json::Value::Array(a) => a.iter().flat_map(flat).collect(),
        v => vec![v.as_f64().unwrap_or(f64::NAN) as f32],
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args().nth(1).unwrap_or_else(|| "golden.safetensors".into());
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mlp_golden.json"))?;
    let golden: serde_json::Value = serde_json::from_str(&text)?;
    let mut net = Mlp::builder(5, 0).linear(8).layer_norm().tanh().linear(8).relu().linear(3).build();
    let params: Vec<(String, Vec<f32>)> =
        golden["params"].as_object().ok_or("no params")?.iter().map(|(k, v)| (k.clone(), flat(v))).collect();
    net.load_values(params.iter().map(|(k, v)| (k.as_str(), v.as_slice())))?;
    let mut ck = Checkpoint::new();
    ck.add_module("", &net);
    ck.save(&path)?;
    println!("wrote {path}");
    Ok(())
}
