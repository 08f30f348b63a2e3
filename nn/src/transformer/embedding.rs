//! A lookup table of learned rows (PyTorch's `nn.Embedding`): the forward pass adds row
//! `index[r]` to output row `r`, the backward pass scatters the rows' gradients back.

use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::error::{Error, Result};
use crate::param::Param;

/// `num` rows of width `dim`; the weight is `"{prefix}.weight"`, `[num, dim]`.
#[derive(Clone, Debug)]
pub struct Embedding {
    /// The table.
    pub weight: Param,
}

impl Embedding {
    /// A table with entries drawn from `N(0, std^2)` (PyTorch's default is `std = 1`).
    pub fn new(prefix: &str, num: usize, dim: usize, std: f32, rng: &mut impl Rng) -> Self {
        let normal =
            Normal::new(0.0f32, std.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 1.0).expect("unit"));
        let value = (0..num * dim).map(|_| normal.sample(rng)).collect();
        Embedding { weight: Param::new(format!("{prefix}.weight"), vec![num, dim], value) }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.weight.shape[0]
    }

    /// Row width.
    pub fn dim(&self) -> usize {
        self.weight.shape[1]
    }

    fn check(&self, index: &[usize], out: usize) -> Result<()> {
        let d = self.dim();
        if out != index.len() * d {
            return Err(Error::Shape { what: "embedding output", expected: index.len() * d, found: out });
        }
        match index.iter().find(|&&i| i >= self.rows()) {
            Some(&i) => Err(Error::Config(format!("embedding index {i} outside 0..{}", self.rows()))),
            None => Ok(()),
        }
    }

    /// `out[r] += weight[index[r]]` for every row `r`.
    pub fn forward_add(&self, index: &[usize], out: &mut [f32]) -> Result<()> {
        self.check(index, out.len())?;
        let d = self.dim();
        for (row, &i) in out.chunks_exact_mut(d).zip(index) {
            row.iter_mut().zip(&self.weight.value[i * d..(i + 1) * d]).for_each(|(o, w)| *o += w);
        }
        Ok(())
    }

    /// `grad[index[r]] += dy[r]` for every row `r`.
    pub fn backward(&mut self, index: &[usize], dy: &[f32]) -> Result<()> {
        self.check(index, dy.len())?;
        let d = self.dim();
        for (row, &i) in dy.chunks_exact(d).zip(index) {
            self.weight.grad[i * d..(i + 1) * d].iter_mut().zip(row).for_each(|(g, v)| *g += v);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn adds_rows_and_scatters_gradients_including_repeats() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut e = Embedding::new("t", 4, 3, 1.0, &mut rng);
        let index = [2, 0, 2];
        let mut out = vec![1.0f32; 9];
        e.forward_add(&index, &mut out).unwrap();
        assert_eq!(out[0], 1.0 + e.weight.value[6]);
        assert_eq!(out[3], 1.0 + e.weight.value[0]);
        e.backward(&index, &[1.0; 9]).unwrap();
        assert_eq!(&e.weight.grad[6..9], &[2.0; 3]);
        assert_eq!(&e.weight.grad[3..6], &[0.0; 3]);
        assert!(e.forward_add(&[4], &mut [0.0; 3]).is_err(), "index out of range");
        assert!(e.forward_add(&[1], &mut [0.0; 2]).is_err(), "wrong width");
    }
}
