//! A sequential MLP with reusable activation and gradient buffers.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::layers::{Layer, LayerNorm, Linear};
use crate::param::{Module, Param};

/// A sequence of layers, named like a PyTorch `nn.Sequential` (`"0.weight"`, `"1.bias"`, ...).
/// Buffers are allocated on the first call for a batch size and reused afterwards.
#[derive(Clone, Debug)]
pub struct Mlp {
    input: usize,
    layers: Vec<Layer>,
    /// `acts[0]` is the input, `acts[i + 1]` the output of layer `i`.
    acts: Vec<Vec<f32>>,
    grad_a: Vec<f32>,
    grad_b: Vec<f32>,
    batch: usize,
}

/// Builds an [`Mlp`] layer by layer.
#[derive(Clone, Debug)]
pub struct MlpBuilder {
    input: usize,
    width: usize,
    layers: Vec<Layer>,
    rng: ChaCha8Rng,
}

impl MlpBuilder {
    /// Appends a Linear layer to `output` units (PyTorch default initialisation).
    pub fn linear(mut self, output: usize) -> Self {
        let prefix = self.layers.len().to_string();
        self.layers.push(Layer::Linear(Linear::new(&prefix, self.width, output, &mut self.rng)));
        self.width = output;
        self
    }

    /// Appends a LayerNorm over the current width.
    pub fn layer_norm(mut self) -> Self {
        let prefix = self.layers.len().to_string();
        self.layers.push(Layer::LayerNorm(LayerNorm::new(&prefix, self.width)));
        self
    }

    /// Appends a tanh.
    pub fn tanh(mut self) -> Self {
        self.layers.push(Layer::Tanh);
        self
    }

    /// Appends a ReLU.
    pub fn relu(mut self) -> Self {
        self.layers.push(Layer::Relu);
        self
    }

    /// Finishes the network.
    pub fn build(self) -> Mlp {
        Mlp {
            input: self.input,
            acts: vec![Vec::new(); self.layers.len() + 1],
            layers: self.layers,
            grad_a: Vec::new(),
            grad_b: Vec::new(),
            batch: 0,
        }
    }
}

impl Mlp {
    /// Starts a network on inputs of width `input`, initialised from `seed`.
    pub fn builder(input: usize, seed: u64) -> MlpBuilder {
        MlpBuilder { input, width: input, layers: Vec::new(), rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// The FB-style network: Linear -> LayerNorm -> Tanh, then `hidden_layers - 1` Linear ->
    /// ReLU blocks, then a linear output.
    pub fn fb_style(input: usize, hidden: usize, hidden_layers: usize, output: usize, seed: u64) -> Mlp {
        let mut b = Mlp::builder(input, seed).linear(hidden).layer_norm().tanh();
        for _ in 1..hidden_layers.max(1) {
            b = b.linear(hidden).relu();
        }
        b.linear(output).build()
    }

    /// Input width.
    pub fn input_width(&self) -> usize {
        self.input
    }

    /// Output width.
    pub fn output_width(&self) -> usize {
        self.layers.iter().fold(self.input, |w, l| l.output_width(w))
    }

    /// The layers.
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    fn ensure_buffers(&mut self, batch: usize) {
        if self.batch == batch {
            return;
        }
        let mut width = self.input;
        self.acts[0].resize(batch * width, 0.0);
        let mut widest = width;
        for (i, layer) in self.layers.iter().enumerate() {
            width = layer.output_width(width);
            widest = widest.max(width);
            self.acts[i + 1].resize(batch * width, 0.0);
        }
        self.grad_a.resize(batch * widest, 0.0);
        self.grad_b.resize(batch * widest, 0.0);
        self.batch = batch;
    }

    /// Forward pass of `x` (`batch` rows of the input width); returns the output rows.
    pub fn forward(&mut self, x: &[f32], batch: usize) -> Result<&[f32]> {
        if x.len() != batch * self.input {
            return Err(Error::Shape { what: "mlp input", expected: batch * self.input, found: x.len() });
        }
        self.ensure_buffers(batch);
        self.acts[0].copy_from_slice(x);
        for i in 0..self.layers.len() {
            let (before, after) = self.acts.split_at_mut(i + 1);
            self.layers[i].forward(&before[i], &mut after[0], batch);
        }
        Ok(self.acts.last().expect("input buffer"))
    }

    /// The output rows of the last [`Mlp::forward`] (empty before the first).
    pub fn last_output(&self) -> &[f32] {
        self.acts.last().map_or(&[], Vec::as_slice)
    }

    /// Backward pass from the gradient of the output of the last [`Mlp::forward`]; accumulates
    /// parameter gradients and returns the input gradient.
    pub fn backward(&mut self, dy: &[f32]) -> Result<&[f32]> {
        self.backward_impl(dy, true, true)?;
        Ok(&self.grad_a[..self.batch * self.input])
    }

    /// [`Mlp::backward`] without the input gradient (as PyTorch skips it for an input that does
    /// not require grad): parameter gradients only, one product less.
    pub fn backward_params(&mut self, dy: &[f32]) -> Result<()> {
        self.backward_impl(dy, false, true)
    }

    /// The input gradient only, leaving every parameter gradient untouched (a stop-gradient
    /// on the parameters, e.g. through the critic in an actor update).
    pub fn backward_input(&mut self, dy: &[f32]) -> Result<&[f32]> {
        self.backward_impl(dy, true, false)?;
        Ok(&self.grad_a[..self.batch * self.input])
    }

    fn backward_impl(&mut self, dy: &[f32], input_grad: bool, params: bool) -> Result<()> {
        let batch = self.batch;
        let out_len = self.acts.last().map_or(0, Vec::len);
        if batch == 0 || dy.len() != out_len {
            return Err(Error::Shape { what: "mlp output gradient", expected: out_len, found: dy.len() });
        }
        self.grad_a[..dy.len()].copy_from_slice(dy);
        let mut width_out = self.output_width();
        for i in (0..self.layers.len()).rev() {
            let width_in = self.acts[i].len() / batch;
            let (x, y) = (&self.acts[i], &self.acts[i + 1]);
            let dx = (i > 0 || input_grad).then_some(&mut self.grad_b[..batch * width_in]);
            self.layers[i].backward(x, y, &self.grad_a[..batch * width_out], dx, batch, params);
            std::mem::swap(&mut self.grad_a, &mut self.grad_b);
            width_out = width_in;
        }
        Ok(())
    }

    /// Forward-mode product `J v`: the derivative of the last [`Mlp::forward`]'s output along
    /// the parameter direction `v` (flat, in [`Module::params`] order), written into `out`
    /// (`batch x output`). The input has no tangent. With a backward pass of the result this
    /// gives Gauss-Newton and Fisher-vector products exactly (TRPO's natural gradient).
    /// Linear, tanh and ReLU layers only; a LayerNorm is an error. Reuses the backward
    /// scratch buffers (a later backward overwrites them), so it allocates nothing.
    pub fn jvp_params(&mut self, v: &[f32], out: &mut [f32]) -> Result<()> {
        let batch = self.batch;
        let n = self.num_params();
        if v.len() != n {
            return Err(Error::Shape { what: "mlp parameter direction", expected: n, found: v.len() });
        }
        let out_len = self.acts.last().map_or(0, Vec::len);
        if batch == 0 || out.len() != out_len {
            return Err(Error::Shape { what: "mlp output tangent", expected: out_len, found: out.len() });
        }
        if self.layers.iter().any(|l| matches!(l, Layer::LayerNorm(_))) {
            return Err(Error::Unsupported("a forward-mode product through LayerNorm"));
        }
        // `grad_a` holds the tangent of the current activation; `None` while it is zero.
        let mut live = false;
        let mut offset = 0;
        for (i, layer) in self.layers.iter().enumerate() {
            let (x, y) = (&self.acts[i], &self.acts[i + 1]);
            match layer {
                Layer::Linear(l) => {
                    let (inp, o) = (l.input(), l.output());
                    let (dw, rest) = v[offset..].split_at(inp * o);
                    let db = &rest[..o];
                    offset += inp * o + o;
                    let t_out = &mut self.grad_b[..batch * o];
                    t_out.chunks_exact_mut(o).for_each(|row| row.copy_from_slice(db));
                    crate::matmul::a_bt(t_out, x, dw, batch, inp, o, true);
                    if live {
                        crate::matmul::a_bt(
                            t_out,
                            &self.grad_a[..batch * inp],
                            &l.weight.value,
                            batch,
                            inp,
                            o,
                            true,
                        );
                    }
                    std::mem::swap(&mut self.grad_a, &mut self.grad_b);
                    live = true;
                }
                Layer::Tanh if live => {
                    let t = &mut self.grad_a[..y.len()];
                    t.iter_mut().zip(y).for_each(|(t, y)| *t *= 1.0 - y * y);
                }
                Layer::Relu if live => {
                    let t = &mut self.grad_a[..y.len()];
                    t.iter_mut().zip(y).for_each(|(t, y)| {
                        if *y <= 0.0 {
                            *t = 0.0;
                        }
                    });
                }
                _ => {}
            }
        }
        if live {
            out.copy_from_slice(&self.grad_a[..out_len]);
        } else {
            out.fill(0.0);
        }
        Ok(())
    }

    /// Prefixes every parameter name with `prefix.` (e.g. `"3.0.weight"` for ensemble member 3).
    pub fn prefix_names(&mut self, prefix: &str) {
        for p in self.params_mut() {
            p.name = format!("{prefix}.{}", p.name);
        }
    }

    /// Re-initialises every Linear layer with orthogonal weights of the given gain and zero
    /// biases (the initialisation of the FB reference code), seeded.
    pub fn init_orthogonal(&mut self, gain: f32, seed: u64) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for layer in &mut self.layers {
            if let Layer::Linear(l) = layer {
                let (rows, cols) = (l.output(), l.input());
                l.weight.value = crate::init::orthogonal(rows, cols, gain, &mut rng);
                l.bias.value.fill(0.0);
            }
        }
    }
}

impl Module for Mlp {
    fn params(&self) -> Vec<&Param> {
        self.layers.iter().flat_map(Layer::params).collect()
    }

    fn params_mut(&mut self) -> Vec<&mut Param> {
        self.layers.iter_mut().flat_map(Layer::params_mut).collect()
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        for layer in &mut self.layers {
            layer.visit_mut(f);
        }
    }
}

impl Mlp {
    /// Polyak averaging from `source` (same architecture), in place, allocation-free:
    /// `self = (1 - tau) self + tau source`.
    pub fn polyak_from(&mut self, source: &Mlp, tau: f32) {
        for (t, s) in self.layers.iter_mut().zip(&source.layers) {
            t.polyak_from(s, tau);
        }
    }
}
