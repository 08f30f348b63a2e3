//! Layers with an explicit forward into a reusable buffer and a backward from it.

use rand::Rng;

use crate::activation::{sum, sum_zip, sum_zip3};
use crate::matmul;
use crate::param::Param;

/// Sizes from which the weight gradient copies `dy^T` instead of using a transposed operand.
const TRANSPOSE_MIN_ROWS_X_OUT: usize = 1 << 19;
const TRANSPOSE_MIN_IN: usize = 512;

/// `y = x W^T + b`, with `W` of shape `[out, in]`.
#[derive(Clone, Debug)]
pub struct Linear {
    /// Weight `[out, in]`.
    pub weight: Param,
    /// Bias `[out]`.
    pub bias: Param,
    /// Scratch for `dy^T` (a transposed operand is slower in faer than a copy plus a plain product).
    dy_t: Vec<f32>,
}

impl Linear {
    /// PyTorch's default initialisation: weight and bias uniform in `±1/sqrt(in)` (a layer
    /// without inputs has an empty weight and its bias in `±1`; callers check sizes first).
    pub fn new(prefix: &str, input: usize, output: usize, rng: &mut impl Rng) -> Self {
        let bound = 1.0 / (input.max(1) as f32).sqrt();
        let mut uniform = |n: usize| (0..n).map(|_| rng.random_range(-bound..bound)).collect::<Vec<f32>>();
        Self {
            weight: Param::new(format!("{prefix}.weight"), vec![output, input], uniform(output * input)),
            bias: Param::new(format!("{prefix}.bias"), vec![output], uniform(output)),
            dy_t: Vec::new(),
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

    /// `y = x W^T + b` for `batch` rows, sizes checked.
    pub fn apply(&self, x: &[f32], y: &mut [f32], batch: usize) -> crate::Result<()> {
        check_len("linear input", x.len(), batch * self.input())?;
        check_len("linear output", y.len(), batch * self.output())?;
        self.forward(x, y, batch);
        Ok(())
    }

    /// Accumulates the weight and bias gradients from the input `x` and output gradient `dy`,
    /// and writes the input gradient into `dx` when given; sizes checked.
    pub fn apply_backward(
        &mut self,
        x: &[f32],
        dy: &[f32],
        dx: Option<&mut [f32]>,
        batch: usize,
    ) -> crate::Result<()> {
        check_len("linear input", x.len(), batch * self.input())?;
        check_len("linear output gradient", dy.len(), batch * self.output())?;
        if let Some(dx) = &dx {
            check_len("linear input gradient", dx.len(), batch * self.input())?;
        }
        self.backward(x, dy, dx, batch, true);
        Ok(())
    }

    pub(crate) fn forward(&self, x: &[f32], y: &mut [f32], batch: usize) {
        let (i, o) = (self.input(), self.output());
        let bias = &self.bias.value;
        let fill = |y: &mut [f32]| y.chunks_exact_mut(o).for_each(|row| row.copy_from_slice(bias));
        match crate::pool::split_at(y.len(), o) {
            Some(mid) => {
                let (y0, y1) = y.split_at_mut(mid);
                crate::pool::join(|| fill(y0), || fill(y1));
            }
            None => fill(y),
        }
        matmul::a_bt(y, x, &self.weight.value, batch, i, o, true);
    }

    pub(crate) fn backward(
        &mut self,
        x: &[f32],
        dy: &[f32],
        dx: Option<&mut [f32]>,
        batch: usize,
        params: bool,
    ) {
        let (i, o) = (self.input(), self.output());
        if !params {
            if let Some(dx) = dx {
                matmul::a_b(dx, dy, &self.weight.value, batch, o, i, false);
            }
            return;
        }
        // dW += dy^T x ; db += sum_rows dy ; dx = dy W
        column_sums(&mut self.bias.grad, dy, o);
        if batch * o >= TRANSPOSE_MIN_ROWS_X_OUT && i >= TRANSPOSE_MIN_IN {
            // Measured at batch 1024, 1024 x 1024: 79 GF/s for the transposed operand,
            // 122 GF/s for a tiled copy plus a plain product; below these sizes the
            // transposed operand is as fast.
            self.dy_t.resize(o * batch, 0.0);
            matmul::transpose(&mut self.dy_t, dy, batch, o);
            matmul::a_b(&mut self.weight.grad, &self.dy_t, x, o, batch, i, true);
        } else {
            matmul::at_b(&mut self.weight.grad, dy, x, batch, o, i, true);
        }
        if let Some(dx) = dx {
            matmul::a_b(dx, dy, &self.weight.value, batch, o, i, false);
        }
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

    /// Width of the normalised rows.
    pub fn dim(&self) -> usize {
        self.weight.len()
    }

    /// Normalises `batch` rows of `x` into `y` (caching what the backward pass needs).
    pub fn apply(&mut self, x: &[f32], y: &mut [f32], batch: usize) -> crate::Result<()> {
        check_len("layer norm input", x.len(), batch * self.dim())?;
        check_len("layer norm output", y.len(), batch * self.dim())?;
        self.forward(x, y, batch);
        Ok(())
    }

    /// Accumulates the scale and shift gradients and writes the input gradient, after
    /// [`LayerNorm::apply`] on the same `batch`.
    pub fn apply_backward(&mut self, dy: &[f32], dx: &mut [f32], batch: usize) -> crate::Result<()> {
        check_len("layer norm output gradient", dy.len(), batch * self.dim())?;
        check_len("layer norm input gradient", dx.len(), batch * self.dim())?;
        check_len("layer norm cache", self.inv_std.len(), batch)?;
        self.backward(dy, Some(dx), batch, true);
        Ok(())
    }

    pub(crate) fn forward(&mut self, x: &[f32], y: &mut [f32], batch: usize) {
        let d = self.dim();
        self.normalized.resize(batch * d, 0.0);
        self.inv_std.resize(batch, 0.0);
        let (gamma, beta, eps) = (&self.weight.value[..], &self.bias.value[..], self.eps);
        let rows = |x: &[f32], y: &mut [f32], normalized: &mut [f32], inv_std: &mut [f32]| {
            let rows = x.chunks_exact(d).zip(y.chunks_exact_mut(d)).zip(normalized.chunks_exact_mut(d));
            for (inv_std, ((xr, yr), nr)) in inv_std.iter_mut().zip(rows) {
                let mean = sum(xr) / d as f32;
                let var = sum_zip(xr, xr, |a, _| (a - mean) * (a - mean)) / d as f32;
                *inv_std = 1.0 / (var + eps).sqrt();
                let s = *inv_std;
                for ((n, o), ((v, g), b)) in
                    nr.iter_mut().zip(yr.iter_mut()).zip(xr.iter().zip(gamma).zip(beta))
                {
                    *n = (v - mean) * s;
                    *o = *n * g + b;
                }
            }
        };
        match crate::pool::split_at(batch * d, d) {
            Some(mid) => {
                let r = mid / d;
                let (x0, x1) = x.split_at(mid);
                let (y0, y1) = y.split_at_mut(mid);
                let (n0, n1) = self.normalized.split_at_mut(mid);
                let (s0, s1) = self.inv_std.split_at_mut(r);
                crate::pool::join(|| rows(x0, y0, n0, s0), || rows(x1, y1, n1, s1));
            }
            None => rows(x, y, &mut self.normalized, &mut self.inv_std),
        }
    }

    pub(crate) fn backward(&mut self, dy: &[f32], dx: Option<&mut [f32]>, batch: usize, params: bool) {
        let d = self.dim();
        if params {
            // dgamma += sum_rows dy * normalized, dbeta += sum_rows dy, split by columns so
            // each column sums its rows in the same order on any number of threads.
            let normalized = &self.normalized[..batch * d];
            let grads = |cols: std::ops::Range<usize>, wg: &mut [f32], bg: &mut [f32]| {
                for (n, g) in normalized.chunks_exact(d).zip(dy.chunks_exact(d)) {
                    let (n, g) = (&n[cols.clone()], &g[cols.clone()]);
                    for ((wg, bg), (gi, ni)) in wg.iter_mut().zip(bg.iter_mut()).zip(g.iter().zip(n)) {
                        *wg += gi * ni;
                        *bg += gi;
                    }
                }
            };
            let (wg, bg) = (&mut self.weight.grad, &mut self.bias.grad);
            match crate::pool::column_split(batch * d, d) {
                Some(mid) => {
                    let (w0, w1) = wg.split_at_mut(mid);
                    let (b0, b1) = bg.split_at_mut(mid);
                    crate::pool::join(|| grads(0..mid, w0, b0), || grads(mid..d, w1, b1));
                }
                None => grads(0..d, wg, bg),
            }
        }
        let Some(dx) = dx else { return };
        let gamma = &self.weight.value[..];
        let rows = |dx: &mut [f32], dy: &[f32], normalized: &[f32], inv_std: &[f32]| {
            let rows = dx.chunks_exact_mut(d).zip(dy.chunks_exact(d)).zip(normalized.chunks_exact(d));
            for (s, ((dx, g), n)) in inv_std.iter().zip(rows) {
                let mean_dn = sum_zip(g, gamma, |gi, w| gi * w) / d as f32;
                let mean_dn_n = sum_zip3(g, gamma, n, |gi, w, ni| gi * w * ni) / d as f32;
                for ((o, (gi, ni)), w) in dx.iter_mut().zip(g.iter().zip(n)).zip(gamma) {
                    *o = s * (gi * w - mean_dn - ni * mean_dn_n);
                }
            }
        };
        let (normalized, inv_std) = (&self.normalized[..batch * d], &self.inv_std[..batch]);
        match crate::pool::split_at(batch * d, d) {
            Some(mid) => {
                let r = mid / d;
                let (dx0, dx1) = dx[..batch * d].split_at_mut(mid);
                let (g0, g1) = dy.split_at(mid);
                let (n0, n1) = normalized.split_at(mid);
                let (s0, s1) = inv_std.split_at(r);
                crate::pool::join(|| rows(dx0, g0, n0, s0), || rows(dx1, g1, n1, s1));
            }
            None => rows(&mut dx[..batch * d], dy, normalized, inv_std),
        }
    }
}

fn check_len(what: &'static str, found: usize, expected: usize) -> crate::Result<()> {
    if found == expected {
        Ok(())
    } else {
        Err(crate::Error::Shape { what, expected, found })
    }
}

/// `sums[j] += sum_rows m[r][j]` for the row-major `m` of width `width`, split by columns over
/// two threads when worth it (each column sums its rows in the same order either way).
fn column_sums(sums: &mut [f32], m: &[f32], width: usize) {
    let add = |cols: std::ops::Range<usize>, sums: &mut [f32]| {
        for row in m.chunks_exact(width) {
            for (g, d) in sums.iter_mut().zip(&row[cols.clone()]) {
                *g += d;
            }
        }
    };
    match crate::pool::column_split(m.len(), width) {
        Some(mid) => {
            let (s0, s1) = sums.split_at_mut(mid);
            crate::pool::join(|| add(0..mid, s0), || add(mid..width, s1));
        }
        None => add(0..width, sums),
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
            Layer::Tanh => crate::pool::map2(y, x, crate::activation::tanh_into),
            Layer::Relu => {
                crate::pool::map2(y, x, |y, x| y.iter_mut().zip(x).for_each(|(o, i)| *o = i.max(0.0)))
            }
        }
    }

    /// Accumulates parameter gradients (when `params`) and writes the input gradient `dx`
    /// (when given), given the layer's input `x`, output `y` and output gradient `dy`.
    pub(crate) fn backward(
        &mut self,
        x: &[f32],
        y: &[f32],
        dy: &[f32],
        dx: Option<&mut [f32]>,
        batch: usize,
        params: bool,
    ) {
        let dx = match self {
            Layer::Linear(l) => return l.backward(x, dy, dx, batch, params),
            Layer::LayerNorm(l) => return l.backward(dy, dx, batch, params),
            _ => match dx {
                Some(dx) => dx,
                None => return,
            },
        };
        match self {
            Layer::Linear(_) | Layer::LayerNorm(_) => {}
            Layer::Tanh => crate::pool::map3(dx, y, dy, |dx, y, dy| {
                for ((d, o), g) in dx.iter_mut().zip(y).zip(dy) {
                    *d = g * (1.0 - o * o);
                }
            }),
            // The output is positive exactly where the input was: reading y keeps it to the
            // same two streams as tanh's backward.
            // (A bit mask rather than a branch, so the loop vectorises; +0.0 where it is cut.)
            Layer::Relu => crate::pool::map3(dx, y, dy, |dx, y, dy| {
                for ((d, o), g) in dx.iter_mut().zip(y).zip(dy) {
                    let keep = u32::from(*o > 0.0).wrapping_neg();
                    *d = f32::from_bits(g.to_bits() & keep);
                }
            }),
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

    /// Calls `f` on each parameter of the layer.
    pub fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        match self {
            Layer::Linear(l) => {
                f(&mut l.weight);
                f(&mut l.bias);
            }
            Layer::LayerNorm(l) => {
                f(&mut l.weight);
                f(&mut l.bias);
            }
            _ => {}
        }
    }

    /// `self = (1 - tau) self + tau source` for layers of the same kind and shape.
    pub fn polyak_from(&mut self, source: &Layer, tau: f32) {
        let pairs: [(&mut Param, &Param); 2] = match (self, source) {
            (Layer::Linear(t), Layer::Linear(s)) => [(&mut t.weight, &s.weight), (&mut t.bias, &s.bias)],
            (Layer::LayerNorm(t), Layer::LayerNorm(s)) => {
                [(&mut t.weight, &s.weight), (&mut t.bias, &s.bias)]
            }
            _ => return,
        };
        for (t, s) in pairs {
            crate::pool::map2(&mut t.value, &s.value, |t, s| {
                t.iter_mut().zip(s).for_each(|(a, b)| *a += tau * (b - *a));
            });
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
