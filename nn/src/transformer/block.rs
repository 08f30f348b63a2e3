//! The pre-LayerNorm residual block of GPT-style decision transformers (OSRL's
//! `TransformerBlock`): `h = x + drop(attn(norm1(x)))`, `y = h + drop(fc2(gelu(fc1(norm2(h)))))`,
//! the MLP four times wider than the stream.

use rand::Rng;

use super::attention::CausalSelfAttention;
use super::dropout::Dropout;
use crate::error::{Error, Result};
use crate::layers::{LayerNorm, Linear};
use crate::param::{Module, Param};
use crate::special::{gelu_backward, gelu_into};

/// One block, its parameters named as OSRL's `state_dict` names them under `prefix`
/// (`norm1`, `norm2`, `attention.in_proj_weight`, ..., `mlp.0`, `mlp.2`).
#[derive(Clone, Debug)]
pub struct TransformerBlock {
    /// Before the attention.
    pub norm1: LayerNorm,
    /// Before the MLP.
    pub norm2: LayerNorm,
    /// Causal self-attention.
    pub attention: CausalSelfAttention,
    /// `dim -> 4 dim`.
    pub fc1: Linear,
    /// `4 dim -> dim`.
    pub fc2: Linear,
    /// Dropout on the attention's output (OSRL's `drop`).
    pub attention_drop: Dropout,
    /// Dropout on the MLP's output (the last entry of OSRL's `mlp`).
    pub mlp_drop: Dropout,
    buf: Buffers,
}

#[derive(Clone, Debug, Default)]
struct Buffers {
    rows: usize,
    norm1: Vec<f32>,
    attn: Vec<f32>,
    mid: Vec<f32>,
    norm2: Vec<f32>,
    hidden: Vec<f32>,
    act: Vec<f32>,
    grad: Vec<f32>,
    grad_wide: Vec<f32>,
    grad_norm: Vec<f32>,
}

/// Sizes and dropout rates of a block.
#[derive(Clone, Copy, Debug)]
pub struct BlockConfig {
    /// Width of the stream.
    pub dim: usize,
    /// Attention heads (must divide `dim`).
    pub heads: usize,
    /// Dropout on the attention weights.
    pub attention_dropout: f32,
    /// Dropout on both residual branches.
    pub residual_dropout: f32,
}

impl TransformerBlock {
    /// PyTorch's initialisation of each part; dropout streams seeded from `seed`.
    pub fn new(prefix: &str, c: BlockConfig, seed: u64, rng: &mut impl Rng) -> Result<Self> {
        if c.dim == 0 || c.dim > 1 << 14 {
            return Err(Error::Config(format!("transformer width must be in 1..=16384, got {}", c.dim)));
        }
        Ok(TransformerBlock {
            norm1: LayerNorm::new(&format!("{prefix}.norm1"), c.dim),
            norm2: LayerNorm::new(&format!("{prefix}.norm2"), c.dim),
            attention: CausalSelfAttention::new(
                &format!("{prefix}.attention"),
                c.dim,
                c.heads,
                c.attention_dropout,
                seed,
                rng,
            )?,
            fc1: Linear::new(&format!("{prefix}.mlp.0"), c.dim, 4 * c.dim, rng),
            fc2: Linear::new(&format!("{prefix}.mlp.2"), 4 * c.dim, c.dim, rng),
            attention_drop: Dropout::new(c.residual_dropout, seed.wrapping_add(1)),
            mlp_drop: Dropout::new(c.residual_dropout, seed.wrapping_add(2)),
            buf: Buffers::default(),
        })
    }

    /// Width of the stream.
    pub fn dim(&self) -> usize {
        self.norm1.dim()
    }

    /// Training (dropout on) or evaluation mode.
    pub fn set_training(&mut self, training: bool) {
        self.attention.dropout.training = training;
        self.attention_drop.training = training;
        self.mlp_drop.training = training;
    }

    /// Restarts the three dropout streams.
    pub fn reseed(&mut self, seed: u64) {
        self.attention.dropout.reseed(seed);
        self.attention_drop.reseed(seed.wrapping_add(1));
        self.mlp_drop.reseed(seed.wrapping_add(2));
    }

    /// `y = block(x)` for `batch` sequences of `seq` rows.
    pub fn forward(&mut self, x: &[f32], y: &mut [f32], batch: usize, seq: usize) -> Result<()> {
        let (n, e) = (batch * seq, self.dim());
        if x.len() != n * e || y.len() != n * e {
            return Err(Error::Shape {
                what: "transformer block input/output",
                expected: n * e,
                found: x.len(),
            });
        }
        let b = &mut self.buf;
        b.rows = n;
        for v in [&mut b.norm1, &mut b.attn, &mut b.mid, &mut b.norm2] {
            v.resize(n * e, 0.0);
        }
        b.hidden.resize(n * 4 * e, 0.0);
        b.act.resize(n * 4 * e, 0.0);
        self.norm1.forward(x, &mut b.norm1, n);
        self.attention.forward(&b.norm1, &mut b.attn, batch, seq)?;
        self.attention_drop.forward(&mut b.attn);
        crate::pool::map3(&mut b.mid, x, &b.attn, |m, x, a| {
            m.iter_mut().zip(x.iter().zip(a)).for_each(|(m, (x, a))| *m = x + a)
        });
        self.norm2.forward(&b.mid, &mut b.norm2, n);
        self.fc1.forward(&b.norm2, &mut b.hidden, n);
        crate::pool::map2(&mut b.act, &b.hidden, gelu_into);
        self.fc2.forward(&b.act, y, n);
        self.mlp_drop.forward(y);
        crate::pool::map2(y, &b.mid, |y, m| y.iter_mut().zip(m).for_each(|(y, m)| *y += m));
        Ok(())
    }

    /// Accumulates every parameter's gradient and writes `dx`, after [`Self::forward`] on `x`.
    pub fn backward(&mut self, x: &[f32], dy: &[f32], dx: &mut [f32]) -> Result<()> {
        let (n, e) = (self.buf.rows, self.dim());
        if x.len() != n * e || dy.len() != n * e || dx.len() != n * e {
            return Err(Error::Shape {
                what: "transformer block backward",
                expected: n * e,
                found: dy.len(),
            });
        }
        let b = &mut self.buf;
        b.grad.clear();
        b.grad.extend_from_slice(dy);
        self.mlp_drop.backward(&mut b.grad);
        b.grad_wide.resize(n * 4 * e, 0.0);
        self.fc2.backward(&b.act, &b.grad, Some(&mut b.grad_wide), n, true);
        // The GELU gradient in place of the wide buffer's: dhidden = gelu'(hidden) dact.
        crate::pool::map3(&mut b.act, &b.hidden, &b.grad_wide, gelu_backward);
        b.grad_norm.resize(n * e, 0.0);
        self.fc1.backward(&b.norm2, &b.act, Some(&mut b.grad_norm), n, true);
        // dmid = dy + norm2's input gradient (into `grad`, no longer needed).
        self.norm2.backward(&b.grad_norm, Some(&mut b.grad), n, true);
        crate::pool::map2(&mut b.grad, dy, |g, d| g.iter_mut().zip(d).for_each(|(g, d)| *g += d));
        // Through the attention branch: dattn = drop'(dmid), into `grad_norm`.
        b.grad_norm.copy_from_slice(&b.grad);
        self.attention_drop.backward(&mut b.grad_norm);
        b.attn.resize(n * e, 0.0);
        self.attention.backward(&b.norm1, &b.grad_norm, &mut b.attn)?;
        self.norm1.backward(&b.attn, Some(dx), n, true);
        crate::pool::map2(dx, &b.grad, |d, g| d.iter_mut().zip(g).for_each(|(d, g)| *d += g));
        Ok(())
    }
}

impl Module for TransformerBlock {
    fn params(&self) -> Vec<&Param> {
        let [a, b, c, d] = self.attention.params();
        vec![
            &self.norm1.weight,
            &self.norm1.bias,
            &self.norm2.weight,
            &self.norm2.bias,
            a,
            b,
            c,
            d,
            &self.fc1.weight,
            &self.fc1.bias,
            &self.fc2.weight,
            &self.fc2.bias,
        ]
    }

    fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut v: Vec<&mut Param> = Vec::with_capacity(12);
        v.push(&mut self.norm1.weight);
        v.push(&mut self.norm1.bias);
        v.push(&mut self.norm2.weight);
        v.push(&mut self.norm2.bias);
        v.extend(self.attention.params_mut());
        v.push(&mut self.fc1.weight);
        v.push(&mut self.fc1.bias);
        v.push(&mut self.fc2.weight);
        v.push(&mut self.fc2.bias);
        v
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        f(&mut self.norm1.weight);
        f(&mut self.norm1.bias);
        f(&mut self.norm2.weight);
        f(&mut self.norm2.bias);
        for p in self.attention.params_mut() {
            f(p);
        }
        f(&mut self.fc1.weight);
        f(&mut self.fc1.bias);
        f(&mut self.fc2.weight);
        f(&mut self.fc2.bias);
    }
}
