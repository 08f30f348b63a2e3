//! Causal multi-head self-attention, as PyTorch's `nn.MultiheadAttention(batch_first=True)`
//! computes it with a causal `attn_mask` and `need_weights=False`: one fused projection to
//! queries, keys and values (`in_proj_weight` `[3E, E]`), per head `softmax(Q K^T / sqrt(d_h))`
//! over the keys at or before each query, dropout on those weights, their average of the
//! values, the heads side by side through `out_proj`.
//!
//! A key padding mask is not needed for sequences padded at their end (how decision
//! transformers pad): under the causal mask no real position sees a later one, so the padded
//! keys change nothing at the real positions (the CDT golden test checks this against
//! PyTorch's masked attention).

use rand::Rng;

use super::dropout::Dropout;
use crate::error::{Error, Result};
use crate::layers::Linear;
use crate::param::Param;

/// Causal self-attention over sequences of `seq` rows of width `dim`, `heads` heads.
#[derive(Clone, Debug)]
pub struct CausalSelfAttention {
    /// The fused query/key/value projection (`"{prefix}.in_proj_weight"`, `"{prefix}.in_proj_bias"`).
    pub in_proj: Linear,
    /// The output projection (`"{prefix}.out_proj.weight"`, `.bias`).
    pub out_proj: Linear,
    /// Dropout on the attention weights.
    pub dropout: Dropout,
    heads: usize,
    qkv: Vec<f32>,
    probs: Vec<f32>,
    weights: Vec<f32>,
    ctx: Vec<f32>,
    dctx: Vec<f32>,
    dqkv: Vec<f32>,
    shape: (usize, usize),
}

/// The shapes every kernel needs.
#[derive(Clone, Copy)]
struct Dims {
    seq: usize,
    heads: usize,
    head_dim: usize,
}

impl Dims {
    fn dim(self) -> usize {
        self.heads * self.head_dim
    }
    /// Offset of head `h`'s attention matrix for batch element `b` (of the slice's first).
    fn attn(self, b: usize, h: usize) -> usize {
        (b * self.heads + h) * self.seq * self.seq
    }
}

impl CausalSelfAttention {
    /// PyTorch's initialisation: `in_proj_weight` Xavier-uniform, both biases 0, `out_proj`'s
    /// weight as a Linear's. `dim` must split into `heads` heads.
    pub fn new(
        prefix: &str,
        dim: usize,
        heads: usize,
        dropout: f32,
        seed: u64,
        rng: &mut impl Rng,
    ) -> Result<Self> {
        if heads == 0 || dim == 0 || !dim.is_multiple_of(heads) {
            return Err(Error::Config(format!("attention: width {dim} does not split into {heads} heads")));
        }
        let mut in_proj = Linear::new(prefix, dim, 3 * dim, rng);
        let bound = (6.0 / (4 * dim) as f32).sqrt();
        in_proj.weight.value.iter_mut().for_each(|w| *w = rng.random_range(-bound..bound));
        in_proj.bias.value.fill(0.0);
        in_proj.weight.name = format!("{prefix}.in_proj_weight");
        in_proj.bias.name = format!("{prefix}.in_proj_bias");
        let mut out_proj = Linear::new(&format!("{prefix}.out_proj"), dim, dim, rng);
        out_proj.bias.value.fill(0.0);
        Ok(CausalSelfAttention {
            in_proj,
            out_proj,
            dropout: Dropout::new(dropout, seed),
            heads,
            qkv: Vec::new(),
            probs: Vec::new(),
            weights: Vec::new(),
            ctx: Vec::new(),
            dctx: Vec::new(),
            dqkv: Vec::new(),
            shape: (0, 0),
        })
    }

    fn dims(&self, seq: usize) -> Dims {
        let dim = self.in_proj.input();
        Dims { seq, heads: self.heads, head_dim: dim / self.heads }
    }

    /// The four parameters, in `state_dict` order.
    pub fn params(&self) -> [&Param; 4] {
        [&self.in_proj.weight, &self.in_proj.bias, &self.out_proj.weight, &self.out_proj.bias]
    }

    /// The same, mutable.
    pub fn params_mut(&mut self) -> [&mut Param; 4] {
        let (i, o) = (&mut self.in_proj, &mut self.out_proj);
        [&mut i.weight, &mut i.bias, &mut o.weight, &mut o.bias]
    }

    /// `y = attention(x)` for `batch` sequences of `seq` rows (`x` and `y`: `batch * seq * dim`).
    pub fn forward(&mut self, x: &[f32], y: &mut [f32], batch: usize, seq: usize) -> Result<()> {
        let d = self.dims(seq);
        let (n, e) = (batch * seq, d.dim());
        if x.len() != n * e || y.len() != n * e || seq == 0 {
            return Err(Error::Shape {
                what: "attention input/output",
                expected: n * e,
                found: x.len().min(y.len()),
            });
        }
        self.shape = (batch, seq);
        self.qkv.resize(n * 3 * e, 0.0);
        self.in_proj.forward(x, &mut self.qkv, n);
        self.probs.resize(batch * d.heads * seq * seq, 0.0);
        let half = batch / 2;
        let split = crate::pool::split_at(n * e * seq, e).is_some() && half > 0;
        let (qkv, probs) = (&self.qkv[..], &mut self.probs[..]);
        if split {
            let (q0, q1) = qkv.split_at(half * seq * 3 * e);
            let (p0, p1) = probs.split_at_mut(d.attn(half, 0));
            crate::pool::join(|| softmax_scores(q0, p0, d), || softmax_scores(q1, p1, d));
        } else {
            softmax_scores(qkv, probs, d);
        }
        let active = self.dropout.active();
        if active {
            self.weights.clear();
            self.weights.extend_from_slice(&self.probs);
            self.dropout.forward(&mut self.weights);
        }
        let w = if active { &self.weights[..] } else { &self.probs[..] };
        self.ctx.resize(n * e, 0.0);
        let (qkv, ctx) = (&self.qkv[..], &mut self.ctx[..]);
        if split {
            let (c0, c1) = ctx.split_at_mut(half * seq * e);
            let (q0, q1) = qkv.split_at(half * seq * 3 * e);
            let (w0, w1) = w.split_at(d.attn(half, 0));
            crate::pool::join(|| weighted_values(q0, w0, c0, d), || weighted_values(q1, w1, c1, d));
        } else {
            weighted_values(qkv, w, ctx, d);
        }
        self.out_proj.forward(&self.ctx, y, n);
        Ok(())
    }

    /// Accumulates every parameter's gradient and writes `dx`, after [`Self::forward`] on `x`.
    pub fn backward(&mut self, x: &[f32], dy: &[f32], dx: &mut [f32]) -> Result<()> {
        let (batch, seq) = self.shape;
        let d = self.dims(seq);
        let (n, e) = (batch * seq, d.dim());
        if x.len() != n * e || dy.len() != n * e || dx.len() != n * e {
            return Err(Error::Shape { what: "attention backward", expected: n * e, found: dy.len() });
        }
        self.dctx.resize(n * e, 0.0);
        self.out_proj.backward(&self.ctx, dy, Some(&mut self.dctx), n, true);
        self.dqkv.clear();
        self.dqkv.resize(n * 3 * e, 0.0);
        let active = self.dropout.active();
        if !active {
            self.weights.resize(self.probs.len(), 0.0);
        }
        let half = batch / 2;
        let split = crate::pool::split_at(n * e * seq, e).is_some() && half > 0;
        // Pass 1: dV = W^T dctx and dW = dctx V^T (into `weights`, over the dropped weights).
        {
            let (qkv, dctx, dqkv, w, p) =
                (&self.qkv[..], &self.dctx[..], &mut self.dqkv[..], &mut self.weights[..], &self.probs[..]);
            if split {
                let (r3, a) = (half * seq * 3 * e, d.attn(half, 0));
                let (q0, q1) = qkv.split_at(r3);
                let (g0, g1) = dctx.split_at(half * seq * e);
                let (dq0, dq1) = dqkv.split_at_mut(r3);
                let (w0, w1) = w.split_at_mut(a);
                let (p0, p1) = p.split_at(a);
                crate::pool::join(
                    || values_backward(q0, g0, dq0, w0, p0, active, d),
                    || values_backward(q1, g1, dq1, w1, p1, active, d),
                );
            } else {
                values_backward(qkv, dctx, dqkv, w, p, active, d);
            }
        }
        self.dropout.backward(&mut self.weights);
        // Pass 2: through the softmax to dQ, dK.
        {
            let (qkv, dqkv, w, p) =
                (&self.qkv[..], &mut self.dqkv[..], &mut self.weights[..], &self.probs[..]);
            if split {
                let (r3, a) = (half * seq * 3 * e, d.attn(half, 0));
                let (q0, q1) = qkv.split_at(r3);
                let (dq0, dq1) = dqkv.split_at_mut(r3);
                let (w0, w1) = w.split_at_mut(a);
                let (p0, p1) = p.split_at(a);
                crate::pool::join(
                    || scores_backward(q0, dq0, w0, p0, d),
                    || scores_backward(q1, dq1, w1, p1, d),
                );
            } else {
                scores_backward(qkv, dqkv, w, p, d);
            }
        }
        self.in_proj.backward(x, &self.dqkv, Some(dx), n, true);
        Ok(())
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for ((s, xi), yi) in acc.iter_mut().zip(x).zip(y) {
            *s += xi * yi;
        }
    }
    acc.iter().sum::<f32>() + tail
}

fn axpy(y: &mut [f32], a: f32, x: &[f32]) {
    y.iter_mut().zip(x).for_each(|(y, x)| *y += a * x);
}

/// The causal softmax of `Q K^T / sqrt(d_h)` of every head of the slice's batch elements.
fn softmax_scores(qkv: &[f32], probs: &mut [f32], d: Dims) {
    let (e, dh, s) = (d.dim(), d.head_dim, d.seq);
    let scale = 1.0 / (dh as f32).sqrt();
    for (b, item) in qkv.chunks_exact(s * 3 * e).enumerate() {
        for h in 0..d.heads {
            let base = d.attn(b, h);
            for i in 0..s {
                let q = &item[i * 3 * e + h * dh..][..dh];
                let row = &mut probs[base + i * s..][..s];
                let mut max = f32::NEG_INFINITY;
                for (j, p) in row[..=i].iter_mut().enumerate() {
                    *p = dot(q, &item[j * 3 * e + e + h * dh..][..dh]) * scale;
                    max = max.max(*p);
                }
                let mut total = 0.0;
                for p in &mut row[..=i] {
                    *p = crate::special::exp(*p - max);
                    total += *p;
                }
                let inv = 1.0 / total;
                row[..=i].iter_mut().for_each(|p| *p *= inv);
                row[i + 1..].fill(0.0);
            }
        }
    }
}

/// `ctx[i, head h] = sum_j w[h, i, j] v[j, head h]`.
fn weighted_values(qkv: &[f32], w: &[f32], ctx: &mut [f32], d: Dims) {
    let (e, dh, s) = (d.dim(), d.head_dim, d.seq);
    for (b, (item, out)) in qkv.chunks_exact(s * 3 * e).zip(ctx.chunks_exact_mut(s * e)).enumerate() {
        out.fill(0.0);
        for h in 0..d.heads {
            let base = d.attn(b, h);
            for i in 0..s {
                let o = &mut out[i * e + h * dh..][..dh];
                for j in 0..=i {
                    axpy(o, w[base + i * s + j], &item[j * 3 * e + 2 * e + h * dh..][..dh]);
                }
            }
        }
    }
}

/// `dV[j] += sum_i w[i, j] dctx[i]`; `w[i, j] <- dctx[i] . V[j]` (the weights' gradient). The
/// dropped weights are `w` itself when dropout is on, else the softmax `p`.
fn values_backward(
    qkv: &[f32],
    dctx: &[f32],
    dqkv: &mut [f32],
    w: &mut [f32],
    p: &[f32],
    dropped: bool,
    d: Dims,
) {
    let (e, dh, s) = (d.dim(), d.head_dim, d.seq);
    let items =
        qkv.chunks_exact(s * 3 * e).zip(dctx.chunks_exact(s * e)).zip(dqkv.chunks_exact_mut(s * 3 * e));
    for (b, ((item, g), dq)) in items.enumerate() {
        for h in 0..d.heads {
            let base = d.attn(b, h);
            for i in 0..s {
                let gi = &g[i * e + h * dh..][..dh];
                for j in 0..=i {
                    let k = base + i * s + j;
                    let weight = if dropped { w[k] } else { p[k] };
                    axpy(&mut dq[j * 3 * e + 2 * e + h * dh..][..dh], weight, gi);
                    w[k] = dot(gi, &item[j * 3 * e + 2 * e + h * dh..][..dh]);
                }
            }
        }
    }
}

/// Through the softmax: `dS = P (dP - rowsum(P dP))`, then `dQ = dS K / sqrt(d_h)` and
/// `dK = dS^T Q / sqrt(d_h)`; `w` holds `dP` on entry.
fn scores_backward(qkv: &[f32], dqkv: &mut [f32], w: &mut [f32], p: &[f32], d: Dims) {
    let (e, dh, s) = (d.dim(), d.head_dim, d.seq);
    let scale = 1.0 / (dh as f32).sqrt();
    for (b, (item, dq)) in qkv.chunks_exact(s * 3 * e).zip(dqkv.chunks_exact_mut(s * 3 * e)).enumerate() {
        for h in 0..d.heads {
            let base = d.attn(b, h);
            for i in 0..s {
                let (prow, grow) = (&p[base + i * s..][..=i], &mut w[base + i * s..][..=i]);
                let inner: f32 = prow.iter().zip(grow.iter()).map(|(p, g)| p * g).sum();
                for (g, p) in grow.iter_mut().zip(prow) {
                    *g = p * (*g - inner) * scale;
                }
                for (j, &ds) in grow.iter().enumerate() {
                    let (qi, kj) = (i * 3 * e + h * dh, j * 3 * e + e + h * dh);
                    let (lo, hi) = dq.split_at_mut(kj.max(qi));
                    if kj > qi {
                        axpy(&mut lo[qi..][..dh], ds, &item[kj..][..dh]);
                        axpy(&mut hi[..dh], ds, &item[qi..][..dh]);
                    } else {
                        axpy(&mut hi[..dh], ds, &item[kj..][..dh]);
                        axpy(&mut lo[kj..][..dh], ds, &item[qi..][..dh]);
                    }
                }
            }
        }
    }
}
