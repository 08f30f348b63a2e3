//! OSRL's `EnsembleQCritic`: K ReLU MLPs on `[s, a]` (or `s`), predicting the minimum over
//! members; the loss is the sum over members of the mean squared error.

use nn::{Ensemble, Module, Param};

use super::relu_mlp;
use crate::error::Result;

/// K Q networks in one call.
#[derive(Clone, Debug)]
pub struct QEnsemble {
    net: Ensemble,
    input: usize,
    values: Vec<f32>,
    argmin: Vec<usize>,
    dy: Vec<f32>,
}

impl QEnsemble {
    /// `k` networks from `input` through `hidden` to one value; parameters named
    /// `q_nets.{k}.{layer}.weight`.
    pub fn new(k: usize, input: usize, hidden: &[usize], seed: u64) -> Self {
        let mut net = Ensemble::new(k, seed, |s| relu_mlp(input, hidden, Some(1), false, s));
        for p in net.params_mut() {
            p.name = format!("q_nets.{}", p.name);
        }
        QEnsemble { net, input, values: Vec::new(), argmin: Vec::new(), dy: Vec::new() }
    }

    /// Members.
    pub fn len(&self) -> usize {
        self.net.len()
    }

    /// Whether it has no member.
    pub fn is_empty(&self) -> bool {
        self.net.is_empty()
    }

    /// Input width.
    pub fn input(&self) -> usize {
        self.input
    }

    /// Every member on `x` (`rows x input`): `[K, rows]`, and the minimum over members per row
    /// (kept for [`QEnsemble::backward_min`]).
    pub fn forward(&mut self, x: &[f32], rows: usize) -> Result<(&[f32], &[f32])> {
        let k = self.net.len();
        let all = self.net.forward_shared(x, rows)?;
        self.values.clear();
        self.argmin.clear();
        for i in 0..rows {
            let (mut best, mut at) = (all[i], 0);
            for m in 1..k {
                if all[m * rows + i] < best {
                    (best, at) = (all[m * rows + i], m);
                }
            }
            self.values.push(best);
            self.argmin.push(at);
        }
        Ok((all, &self.values))
    }

    /// Backward of a loss on the minimum over members (the gradient goes to the member that
    /// was the minimum, as `torch.min` does): parameter gradients when `params`, and the input
    /// gradient (`rows x input`).
    pub fn backward_min(&mut self, d_min: &[f32], params: bool) -> Result<&[f32]> {
        let (k, rows) = (self.net.len(), self.argmin.len());
        self.dy.clear();
        self.dy.resize(k * rows, 0.0);
        for (i, (&m, &g)) in self.argmin.iter().zip(d_min).enumerate() {
            self.dy[m * rows + i] = g;
        }
        let dy = std::mem::take(&mut self.dy);
        let out =
            if params { self.net.backward_shared(&dy)? } else { self.net.backward_shared_input(&dy)? };
        self.dy = dy;
        Ok(out)
    }

    /// `sum_k mean_i (q_k(i) - target_i)^2` of the last forward's values, and its parameter
    /// gradients.
    pub fn mse_backward(&mut self, all: &[f32], target: &[f32]) -> Result<f32> {
        let (k, rows) = (self.net.len(), target.len());
        let mut loss = 0.0f64;
        self.dy.clear();
        for m in 0..k {
            for (q, t) in all[m * rows..(m + 1) * rows].iter().zip(target) {
                let d = q - t;
                loss += f64::from(d * d) / rows as f64;
                self.dy.push(2.0 * d / rows as f32);
            }
        }
        let dy = std::mem::take(&mut self.dy);
        self.net.backward_shared(&dy)?;
        self.dy = dy;
        Ok(loss as f32)
    }

    /// Polyak averaging from `source`.
    pub fn polyak_from(&mut self, source: &QEnsemble, tau: f32) {
        self.net.polyak_from(&source.net, tau);
    }
}

impl Module for QEnsemble {
    fn params(&self) -> Vec<&Param> {
        self.net.params()
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        self.net.params_mut()
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.net.visit_mut(f);
    }
}
