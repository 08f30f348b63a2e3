//! Layers with an explicit forward into a reusable buffer and a backward from it.

use rand::Rng;

use crate::matmul;
use crate::param::Param;

/// `y = x W^T + b`, with `W` of shape `[out, in]`.
#[derive(Clone, Debug)]
pub struct Linear {
    /// Weight `[out, in]`.
    pub weight: Param,
    /// Bias `[out]`.
    pub bias: Param,
}

impl Linear {
    /// PyTorch's default initialisation: weight and bias uniform in `±1/sqrt(in)`.
    pub fn new(prefix: &str, input: usize, output: usize, rng: &mut impl Rng) -> Self {
        let bound = 1.0 / (input as f32).sqrt();
        let mut uniform = |n: usize| (0..n).map(|_| rng.random_range(-bound..bound)).collect::<Vec<f32>>();
        Self {
            weight: Param::new(format!("{prefix}.weight"), vec![output, input], uniform(output * input)),
            bias: Param::new(format!("{prefix}.bias"), vec![output], uniform(output)),
        }
    }

    /// Input width.
    pub fn input(&self) -> usize {
        self.weight.shape[1]
    }

    /// Output width.
    pub fn output(&self) -> usize {
        self.weight.shape[0]
    }

    fn forward(&self, x: &[f32], y: &mut [f32], batch: usize) {
        let (i, o) = (self.input(), self.output());
        for row in y.chunks_exact_mut(o) {
            row.copy_from_slice(&self.bias.value);
        }
        matmul::a_bt(y, x, &self.weight.value, batch, i, o, true);
    }

    fn backward(&mut self, x: &[f32], dy: &[f32], dx: &mut [f32], batch: usize) {
        let (i, o) = (self.input(), self.output());
        // dW += dy^T x ; db += sum_rows dy ; dx = dy W
        matmul::at_b(&mut self.weight.grad, dy, x, batch, o, i, true);
        for row in dy.chunks_exact(o) {
            for (g, d) in self.bias.grad.iter_mut().zip(row) {
                *g += d;
            }
        }
        matmul::a_b(dx, dy, &self.weight.value, batch, o, i, false);
    }
}

/// Layer normalisation over the last axis with an affine transform (PyTorch's `LayerNorm`).
#[derive(Clone, Debug)]
pub struct LayerNorm {
    /// Scale `gamma` (`"N.weight"`).
    pub weight: Param,
    /// Shift `beta` (`"N.bias"`).
    pub bias: Param,
    /// Added to the variance (PyTorch default 1e-5).
    pub eps: f32,
    normalized: Vec<f32>,
    inv_std: Vec<f32>,
}

impl LayerNorm {
    /// `gamma = 1`, `beta = 0`, `eps = 1e-5`.
    pub fn new(prefix: &str, dim: usize) -> Self {
        Self {
            weight: Param::new(format!("{prefix}.weight"), vec![dim], vec![1.0; dim]),
            bias: Param::new(format!("{prefix}.bias"), vec![dim], vec![0.0; dim]),
            eps: 1e-5,
            normalized: Vec::new(),
            inv_std: Vec::new(),
        }
    }

    fn dim(&self) -> usize {
        self.weight.len()
    }

    fn forward(&mut self, x: &[f32], y: &mut [f32], batch: usize) {
        let d = self.dim();
        self.normalized.resize(batch * d, 0.0);
        self.inv_std.resize(batch, 0.0);
        for r in 0..batch {
            let row = &x[r * d..(r + 1) * d];
            let mean = row.iter().sum::<f32>() / d as f32;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
            let inv_std = 1.0 / (var + self.eps).sqrt();
            self.inv_std[r] = inv_std;
            for j in 0..d {
                let n = (row[j] - mean) * inv_std;
                self.normalized[r * d + j] = n;
                y[r * d + j] = n * self.weight.value[j] + self.bias.value[j];
            }
        }
    }

    fn backward(&mut self, dy: &[f32], dx: &mut [f32], batch: usize) {
        let d = self.dim();
        for r in 0..batch {
            let n = &self.normalized[r * d..(r + 1) * d];
            let g = &dy[r * d..(r + 1) * d];
            let (mut mean_dn, mut mean_dn_n) = (0.0f32, 0.0f32);
            for j in 0..d {
                self.weight.grad[j] += g[j] * n[j];
                self.bias.grad[j] += g[j];
                let dn = g[j] * self.weight.value[j];
                mean_dn += dn;
                mean_dn_n += dn * n[j];
            }
            mean_dn /= d as f32;
            mean_dn_n /= d as f32;
            for j in 0..d {
                let dn = g[j] * self.weight.value[j];
                dx[r * d + j] = self.inv_std[r] * (dn - mean_dn - n[j] * mean_dn_n);
            }
        }
    }
}

/// One layer of an [`crate::Mlp`].
#[derive(Clone, Debug)]
pub enum Layer {
    /// Affine map.
    Linear(Linear),
    /// Layer normalisation.
    LayerNorm(LayerNorm),
    /// `tanh`, elementwise.
    Tanh,
    /// `max(x, 0)`, elementwise.
    Relu,
}

impl Layer {
    /// Output width given the input width.
    pub fn output_width(&self, input: usize) -> usize {
        match self {
            Layer::Linear(l) => l.output(),
            _ => input,
        }
    }

    /// Computes `y` from `x` (`batch` rows), caching what backward needs.
    pub(crate) fn forward(&mut self, x: &[f32], y: &mut [f32], batch: usize) {
        match self {
            Layer::Linear(l) => l.forward(x, y, batch),
            Layer::LayerNorm(l) => l.forward(x, y, batch),
            Layer::Tanh => y.iter_mut().zip(x).for_each(|(o, i)| *o = i.tanh()),
            Layer::Relu => y.iter_mut().zip(x).for_each(|(o, i)| *o = i.max(0.0)),
        }
    }

    /// Accumulates parameter gradients and writes the input gradient `dx`, given the layer's
    /// input `x`, output `y` and output gradient `dy`.
    pub(crate) fn backward(&mut self, x: &[f32], y: &[f32], dy: &[f32], dx: &mut [f32], batch: usize) {
        match self {
            Layer::Linear(l) => l.backward(x, dy, dx, batch),
            Layer::LayerNorm(l) => l.backward(dy, dx, batch),
            Layer::Tanh => {
                for ((d, o), g) in dx.iter_mut().zip(y).zip(dy) {
                    *d = g * (1.0 - o * o);
                }
            }
            Layer::Relu => {
                for ((d, i), g) in dx.iter_mut().zip(x).zip(dy) {
                    *d = if *i > 0.0 { *g } else { 0.0 };
                }
            }
        }
    }

    /// The layer's parameters (none for activations).
    pub fn params_mut(&mut self) -> Vec<&mut Param> {
        match self {
            Layer::Linear(l) => vec![&mut l.weight, &mut l.bias],
            Layer::LayerNorm(l) => vec![&mut l.weight, &mut l.bias],
            _ => Vec::new(),
        }
    }

    /// The layer's parameters, read-only.
    pub fn params(&self) -> Vec<&Param> {
        match self {
            Layer::Linear(l) => vec![&l.weight, &l.bias],
            Layer::LayerNorm(l) => vec![&l.weight, &l.bias],
            _ => Vec::new(),
        }
    }
}
