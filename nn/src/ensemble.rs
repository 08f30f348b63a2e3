//! A batched ensemble of K identical MLPs (the two F heads, the M cost-model members).

use crate::error::{Error, Result};
use crate::mlp::Mlp;
use crate::param::{Module, Param};

/// K identical-shape MLPs evaluated in one call, on one shared input or on one input per
/// member. Outputs are stacked member-major: `[K, batch, out]`. Parameter names are
/// `"{k}.{layer}.weight"`, as in a PyTorch `nn.ModuleList`.
#[derive(Clone, Debug)]
pub struct Ensemble {
    members: Vec<Mlp>,
    out: Vec<f32>,
    dx: Vec<f32>,
    batch: usize,
}

impl Ensemble {
    /// Builds `k` members with `make(member_seed)`; member `i` gets seed `seed + i`.
    pub fn new(k: usize, seed: u64, make: impl Fn(u64) -> Mlp) -> Self {
        let members = (0..k)
            .map(|i| {
                let mut m = make(seed.wrapping_add(i as u64));
                m.prefix_names(&i.to_string());
                m
            })
            .collect();
        Self { members, out: Vec::new(), dx: Vec::new(), batch: 0 }
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether the ensemble has no member.
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The members.
    pub fn members(&self) -> &[Mlp] {
        &self.members
    }

    /// The members, mutable.
    pub fn members_mut(&mut self) -> &mut [Mlp] {
        &mut self.members
    }

    fn widths(&self) -> (usize, usize) {
        self.members.first().map_or((0, 0), |m| (m.input_width(), m.output_width()))
    }

    /// Every member on the same input `x` (`batch` rows); returns `[K, batch, out]`.
    pub fn forward_shared(&mut self, x: &[f32], batch: usize) -> Result<&[f32]> {
        let (_, out) = self.widths();
        self.out.resize(self.members.len() * batch * out, 0.0);
        self.batch = batch;
        for (m, o) in self.members.iter_mut().zip(self.out.chunks_exact_mut(batch * out)) {
            o.copy_from_slice(m.forward(x, batch)?);
        }
        Ok(&self.out)
    }

    /// Member `k` on its own input rows `xs[k]` (`xs` is `[K, batch, in]`); returns
    /// `[K, batch, out]`.
    pub fn forward_each(&mut self, xs: &[f32], batch: usize) -> Result<&[f32]> {
        let (inp, out) = self.widths();
        let k = self.members.len();
        if xs.len() != k * batch * inp {
            return Err(Error::Shape { what: "ensemble inputs", expected: k * batch * inp, found: xs.len() });
        }
        self.out.resize(k * batch * out, 0.0);
        self.batch = batch;
        for ((m, x), o) in self
            .members
            .iter_mut()
            .zip(xs.chunks_exact(batch * inp))
            .zip(self.out.chunks_exact_mut(batch * out))
        {
            o.copy_from_slice(m.forward(x, batch)?);
        }
        Ok(&self.out)
    }

    /// Backward from `dy` (`[K, batch, out]`); returns the per-member input gradients
    /// `[K, batch, in]`.
    pub fn backward_each(&mut self, dy: &[f32]) -> Result<&[f32]> {
        self.backward_each_impl(dy, true)
    }

    fn backward_each_impl(&mut self, dy: &[f32], params: bool) -> Result<&[f32]> {
        let (inp, out) = self.widths();
        let (k, batch) = (self.members.len(), self.batch);
        if batch == 0 || dy.len() != k * batch * out {
            return Err(Error::Shape {
                what: "ensemble output gradient",
                expected: k * batch * out,
                found: dy.len(),
            });
        }
        self.dx.resize(k * batch * inp, 0.0);
        for ((m, g), d) in self
            .members
            .iter_mut()
            .zip(dy.chunks_exact(batch * out))
            .zip(self.dx.chunks_exact_mut(batch * inp))
        {
            d.copy_from_slice(if params { m.backward(g)? } else { m.backward_input(g)? });
        }
        Ok(&self.dx)
    }

    /// Backward after [`Ensemble::forward_shared`]: the input gradient summed over members
    /// (`[batch, in]`).
    pub fn backward_shared(&mut self, dy: &[f32]) -> Result<&[f32]> {
        self.backward_shared_impl(dy, true)
    }

    /// [`Ensemble::backward_shared`] without touching any parameter gradient.
    pub fn backward_shared_input(&mut self, dy: &[f32]) -> Result<&[f32]> {
        self.backward_shared_impl(dy, false)
    }

    fn backward_shared_impl(&mut self, dy: &[f32], params: bool) -> Result<&[f32]> {
        let (inp, _) = self.widths();
        let batch = self.batch;
        self.backward_each_impl(dy, params)?;
        let (first, rest) = self.dx.split_at_mut(batch * inp);
        for member in rest.chunks_exact(batch * inp) {
            first.iter_mut().zip(member).for_each(|(a, b)| *a += b);
        }
        Ok(&self.dx[..batch * inp])
    }
}

impl Module for Ensemble {
    fn params(&self) -> Vec<&Param> {
        self.members.iter().flat_map(|m| m.params()).collect()
    }

    fn params_mut(&mut self) -> Vec<&mut Param> {
        self.members.iter_mut().flat_map(|m| m.params_mut()).collect()
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        for m in &mut self.members {
            m.visit_mut(f);
        }
    }
}

impl Ensemble {
    /// Polyak averaging from `source` (same shape), member by member.
    pub fn polyak_from(&mut self, source: &Ensemble, tau: f32) {
        for (t, s) in self.members.iter_mut().zip(&source.members) {
            t.polyak_from(s, tau);
        }
    }
}
