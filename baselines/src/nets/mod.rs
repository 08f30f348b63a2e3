//! The networks of OSRL's baselines (`osrl/common/net.py`), with parameter names as in its
//! PyTorch modules: ReLU MLPs, the ensemble Q critic (minimum over members), the squashed
//! Gaussian actor, the deterministic tanh actor and the VAE of the behaviour actions.

mod actor;
mod critic;
mod vae;

pub use actor::{DeterministicActor, GaussianActor};
pub use critic::QEnsemble;
pub use vae::Vae;

use nn::{Mlp, Module};

/// OSRL's `mlp([input] + hidden + [output], ReLU)`: Linear and ReLU pairs, a last Linear, and
/// a tanh when `tanh_out`. Parameter names `0.weight`, `2.weight`, ... as in `nn.Sequential`.
pub(crate) fn relu_mlp(
    input: usize,
    hidden: &[usize],
    output: Option<usize>,
    tanh_out: bool,
    seed: u64,
) -> Mlp {
    let mut b = Mlp::builder(input, seed);
    for &h in hidden {
        b = b.linear(h).relu();
    }
    if let Some(out) = output {
        b = b.linear(out);
    }
    if tanh_out {
        b = b.tanh();
    }
    b.build()
}

/// Renames parameters: `names[i]` replaces the `i`-th layer prefix (`"0"` -> `"e1"`), and
/// `prefix` (when not empty) goes in front of every name.
pub(crate) fn rename(net: &mut Mlp, names: &[(&str, &str)], prefix: &str) {
    for p in net.params_mut() {
        let (layer, rest) = p.name.split_once('.').unwrap_or((&p.name, ""));
        let layer = names.iter().find(|(from, _)| *from == layer).map_or(layer, |(_, to)| to).to_string();
        let name = if rest.is_empty() { layer } else { format!("{layer}.{rest}") };
        p.name = if prefix.is_empty() { name } else { format!("{prefix}.{name}") };
    }
}

/// A single Linear layer named `name.weight`, `name.bias`.
pub(crate) fn linear(input: usize, output: usize, name: &str, seed: u64) -> Mlp {
    let mut net = Mlp::builder(input, seed).linear(output).build();
    for p in net.params_mut() {
        let field = p.name.rsplit('.').next().unwrap_or("weight").to_string();
        p.name = format!("{name}.{field}");
    }
    net
}

/// Rows of `[a, b]` side by side.
pub(crate) fn concat(out: &mut Vec<f32>, a: &[f32], wa: usize, b: &[f32], wb: usize, rows: usize) {
    nn::ops::concat_rows(out, &[(a, wa), (b, wb)], rows);
}

/// `log(1 + exp(x))`, stable.
pub(crate) fn softplus(x: f32) -> f32 {
    if x > 20.0 {
        x
    } else {
        x.exp().ln_1p()
    }
}

/// `1 / (1 + exp(-x))`.
pub(crate) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}
