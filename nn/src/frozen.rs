//! A trained [`Mlp`] frozen for inference on a few rows at a time, on one core.
//!
//! A model-predictive filter rolls a handful of plans through a small network one step at a
//! time: hundreds of products of 1 to 30 rows by a 64-wide layer per decision. At that size
//! faer's general product spends more time packing its operands than multiplying (about
//! 0.4 us per 64 x 64 layer for one row, where the multiply-adds take a tenth of that).
//! [`FrozenMlp`] keeps each linear layer's weights transposed and zero-padded to a multiple of
//! [`LANES`] columns, so a row's output is its bias plus the input's entries times whole rows of
//! the transposed weights: fused multiply-adds over contiguous, aligned-width slices, no
//! packing, no horizontal sums. Each output is accumulated in the input's order with a fused
//! multiply-add whatever the vector width, so the result is the same on AVX2 and AVX-512. It
//! is a copy: later training of the source network does not reach it.

use pulp::{Arch, Simd, WithSimd};

use crate::error::{Error, Result};
use crate::layers::Layer;
use crate::Mlp;

/// Padded output columns up to which a layer's sums are split in two (see [`Affine`]).
const NARROW: usize = 2 * LANES;

/// Columns of every padded weight row: the widest vector (16 single-precision lanes).
pub const LANES: usize = 16;

/// One stage of a [`FrozenMlp`].
#[derive(Clone, Debug)]
enum Stage {
    /// `y = b + x W^T` with `weights_t` = `W^T`, `input x padded`, zero beyond the output width.
    Linear {
        input: usize,
        padded: usize,
        weights_t: Vec<f32>,
        bias: Vec<f32>,
    },
    Relu,
    Tanh,
}

/// The inference copy of an [`Mlp`] made of linear, ReLU and tanh layers.
#[derive(Clone, Debug)]
pub struct FrozenMlp {
    stages: Vec<Stage>,
    input: usize,
    output: usize,
    arch: Arch,
    front: Vec<f32>,
    back: Vec<f32>,
    out: Vec<f32>,
}

impl FrozenMlp {
    /// Copies `net`'s weights; fails on a layer kind it does not run (layer normalisation).
    pub fn new(net: &Mlp) -> Result<Self> {
        let mut stages = Vec::with_capacity(net.layers().len());
        let mut width = net.input_width();
        for layer in net.layers() {
            stages.push(match layer {
                Layer::Linear(l) => {
                    let (input, output) = (l.input(), l.output());
                    let padded = output.div_ceil(LANES) * LANES;
                    let mut weights_t = vec![0.0f32; input * padded];
                    for (o, row) in l.weight.value.chunks_exact(input).enumerate() {
                        for (i, &w) in row.iter().enumerate() {
                            weights_t[i * padded + o] = w;
                        }
                    }
                    let mut bias = vec![0.0f32; padded];
                    bias[..output].copy_from_slice(&l.bias.value);
                    Stage::Linear { input, padded, weights_t, bias }
                }
                Layer::Relu => Stage::Relu,
                Layer::Tanh => Stage::Tanh,
                Layer::LayerNorm(_) => {
                    return Err(Error::Config(
                        "a frozen network runs linear, ReLU and tanh layers only".into(),
                    ))
                }
            });
            width = layer.output_width(width);
        }
        Ok(FrozenMlp {
            stages,
            input: net.input_width(),
            output: width,
            arch: Arch::new(),
            front: Vec::new(),
            back: Vec::new(),
            out: Vec::new(),
        })
    }

    /// Input width.
    pub fn input_width(&self) -> usize {
        self.input
    }

    /// Output width.
    pub fn output_width(&self) -> usize {
        self.output
    }

    /// The outputs of `rows` rows of `x` (`rows x input`, row-major), `rows x output`.
    pub fn forward(&mut self, x: &[f32], rows: usize) -> Result<&[f32]> {
        if x.len() != rows * self.input {
            return Err(Error::Shape {
                what: "frozen mlp input",
                expected: rows * self.input,
                found: x.len(),
            });
        }
        self.front.clear();
        self.front.extend_from_slice(x);
        // Row stride of `front`: the input's width, then each linear layer's padded width.
        let mut stride = self.input;
        for stage in &self.stages {
            match stage {
                Stage::Linear { input, padded, weights_t, bias } => {
                    self.back.resize(rows * padded, 0.0);
                    self.arch.dispatch(Affine {
                        x: &self.front,
                        stride,
                        input: *input,
                        weights_t,
                        bias,
                        y: &mut self.back,
                        rows,
                    });
                    std::mem::swap(&mut self.front, &mut self.back);
                    stride = *padded;
                }
                Stage::Relu => self.front.iter_mut().for_each(|v| *v = v.max(0.0)),
                Stage::Tanh => self.front.iter_mut().for_each(|v| *v = crate::activation::tanh(*v)),
            }
        }
        self.out.clear();
        for r in 0..rows {
            self.out.extend_from_slice(&self.front[r * stride..r * stride + self.output]);
        }
        Ok(&self.out)
    }
}

/// `y[r] = bias + sum_i x[r][i] * weights_t[i]` for every row, each `y` row `bias.len()` wide.
struct Affine<'a> {
    x: &'a [f32],
    stride: usize,
    input: usize,
    weights_t: &'a [f32],
    bias: &'a [f32],
    y: &'a mut [f32],
    rows: usize,
}

impl WithSimd for Affine<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(mut self, simd: S) {
        let vectors = self.bias.len() / S::F32_LANES;
        // A narrow layer (the output) has too few vectors to hide the multiply-add latency on
        // one row: its sums are split in two over the even and odd inputs, on every path, so
        // a row's result never depends on how many rows come with it. Narrow is counted in
        // columns, not vectors, so the choice (and the result) is the same at every width.
        if self.bias.len() <= NARROW {
            self.rows_by::<S, 2, 1, 1>(simd, vectors);
        } else {
            self.rows_by::<S, 1, 2, 8>(simd, vectors);
        }
    }
}

impl Affine<'_> {
    /// Every row: four at a time with `WIDE` vectors per block, then one at a time with
    /// `SINGLE` vectors per block (single vectors for the rest), `P` partial sums each.
    #[inline(always)]
    fn rows_by<S: Simd, const P: usize, const WIDE: usize, const SINGLE: usize>(
        &mut self,
        simd: S,
        vectors: usize,
    ) {
        let mut r = 0;
        while r + 4 <= self.rows {
            let mut v = 0;
            while v + WIDE <= vectors {
                self.block::<S, 4, WIDE, P>(simd, r, v);
                v += WIDE;
            }
            while v < vectors {
                self.block::<S, 4, 1, P>(simd, r, v);
                v += 1;
            }
            r += 4;
        }
        while r < self.rows {
            let mut v = 0;
            while v + SINGLE <= vectors {
                self.block::<S, 1, SINGLE, P>(simd, r, v);
                v += SINGLE;
            }
            while v < vectors {
                self.block::<S, 1, 1, P>(simd, r, v);
                v += 1;
            }
            r += 1;
        }
    }

    /// Rows `r..r + R`, output vectors `v..v + V`, with `P` partial sums over the inputs
    /// (input `i` into sum `i % P`, the bias in the first, added up in order at the end): the
    /// sums stay in registers over the whole input.
    #[inline(always)]
    fn block<S: Simd, const R: usize, const V: usize, const P: usize>(
        &mut self,
        simd: S,
        r: usize,
        v: usize,
    ) {
        let (width, input) = (self.bias.len(), self.input);
        let bias = &S::as_simd_f32s(self.bias).0[v..v + V];
        let x: [&[f32]; R] = std::array::from_fn(|k| {
            let at = (r + k) * self.stride;
            &self.x[at..at + input]
        });
        let zero = simd.splat_f32s(0.0);
        let mut acc = [[[zero; V]; R]; P];
        for row in acc[0].iter_mut() {
            row.copy_from_slice(bias);
        }
        let mut rows = self.weights_t.chunks_exact(width).enumerate();
        'inputs: loop {
            for part in acc.iter_mut() {
                let Some((i, weights)) = rows.next() else { break 'inputs };
                let w = &S::as_simd_f32s(weights).0[v..v + V];
                for (row, x) in part.iter_mut().zip(&x) {
                    let xi = simd.splat_f32s(x[i]);
                    for (a, &w) in row.iter_mut().zip(w) {
                        *a = simd.mul_add_e_f32s(xi, w, *a);
                    }
                }
            }
        }
        for (k, x) in acc[0].iter().enumerate() {
            let at = (r + k) * width;
            let y = &mut S::as_mut_simd_f32s(&mut self.y[at..at + width]).0[v..v + V];
            for (j, out) in y.iter_mut().enumerate() {
                *out = (1..P).fold(x[j], |s, p| simd.add_f32s(s, acc[p][k][j]));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frozen_network_gives_its_source_outputs_for_any_row_count() {
        let mut net = Mlp::builder(9, 3).linear(64).relu().linear(37).tanh().linear(7).build();
        let mut frozen = FrozenMlp::new(&net).expect("linear, relu and tanh");
        assert_eq!((frozen.input_width(), frozen.output_width()), (9, 7));
        for rows in [1usize, 2, 5, 31] {
            let x: Vec<f32> = (0..rows * 9).map(|i| ((i * 37 % 23) as f32 - 11.0) / 7.0).collect();
            let want = net.forward(&x, rows).expect("forward").to_vec();
            let got = frozen.forward(&x, rows).expect("forward");
            assert_eq!(got.len(), want.len());
            for (a, b) in got.iter().zip(&want) {
                assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "{a} against {b} at {rows} rows");
            }
        }
        // A row's outputs are the same bits whatever rows come with it.
        let x: Vec<f32> = (0..7 * 9).map(|i| ((i * 13 % 17) as f32 - 8.0) / 3.0).collect();
        let batch = frozen.forward(&x, 7).expect("forward").to_vec();
        for r in 0..7 {
            let one = frozen.forward(&x[r * 9..(r + 1) * 9], 1).expect("forward");
            assert_eq!(one, &batch[r * 7..(r + 1) * 7], "row {r}");
        }
        assert!(frozen.forward(&[0.0; 8], 1).is_err());
        assert_eq!(frozen.forward(&[], 0).expect("no rows").len(), 0);
    }

    #[test]
    fn layer_normalisation_is_refused() {
        let net = Mlp::builder(4, 0).linear(8).layer_norm().relu().linear(2).build();
        assert!(FrozenMlp::new(&net).is_err());
    }
}
