//! The three networks of FB on the `nn` core: F (two heads over LayerNorm+tanh embeddings of
//! (s, a) and (s, z)), B (normalised to radius sqrt(d)) and the tanh actor.

use nn::ops::{column_block, concat_rows};
use nn::{Ensemble, Mlp, Module, Param};

use crate::error::Result;
use crate::loss::{sphere_project, sphere_project_backward};

/// An embedding: Linear -> LayerNorm -> tanh -> Linear -> ReLU (the reference's "ntanh" first
/// layer, then a ReLU feature layer).
fn embedding(input: usize, hidden: usize, seed: u64) -> Mlp {
    let mut m = Mlp::builder(input, seed).linear(hidden).layer_norm().tanh().linear(hidden).relu().build();
    m.init_orthogonal(1.0, seed);
    m
}

/// Linear -> ReLU -> Linear -> ReLU -> Linear (F's heads and the actor's trunk).
fn trunk(input: usize, hidden: usize, output: usize, seed: u64, tanh: bool) -> Mlp {
    let b = Mlp::builder(input, seed).linear(hidden).relu().linear(hidden).relu().linear(output);
    let mut m = if tanh { b.tanh().build() } else { b.build() };
    m.init_orthogonal(1.0, seed);
    m
}

/// `fill(r, row)` for every `width`-wide row of `out`, in two halves on two threads when large.
fn fill_rows(out: &mut [f32], width: usize, fill: impl Fn(usize, &mut [f32]) + Sync) {
    let run = |part: &mut [f32], first: usize| {
        part.chunks_exact_mut(width).enumerate().for_each(|(i, row)| fill(first + i, row));
    };
    match nn::pool::split_at(out.len(), width) {
        Some(mid) => {
            let (top, bottom) = out.split_at_mut(mid);
            nn::pool::join(|| run(top, 0), || run(bottom, mid / width));
        }
        None => run(out, 0),
    }
}

fn named(mut m: Mlp, prefix: &str) -> Mlp {
    m.prefix_names(prefix);
    m
}

/// F(s, a, z) with two heads sharing the embeddings. Outputs are head-major `[2, rows, d]`.
#[derive(Clone, Debug)]
pub struct ForwardNet {
    embed_sa: Mlp,
    embed_sz: Mlp,
    heads: Ensemble,
    dims: (usize, usize, usize, usize),
    x_sa: Vec<f32>,
    x_sz: Vec<f32>,
    h: Vec<f32>,
    dh_part: Vec<f32>,
    d_act: Vec<f32>,
    /// How many copies of the (s, z) rows the last forward pass tiled ([`ForwardNet::forward_tiled`]).
    copies: usize,
}

impl ForwardNet {
    /// F for observations of `obs`, actions of `act`, embeddings of `d`, hidden width `hidden`.
    pub fn new(obs: usize, act: usize, d: usize, hidden: usize, seed: u64) -> Self {
        ForwardNet {
            embed_sa: named(embedding(obs + act, hidden, seed), "embed_sa"),
            embed_sz: named(embedding(obs + d, hidden, seed + 1), "embed_sz"),
            heads: {
                let mut e = Ensemble::new(2, seed + 2, |s| trunk(2 * hidden, hidden, d, s, false));
                e.members_mut().iter_mut().for_each(|m| m.prefix_names("heads"));
                e
            },
            dims: (obs, act, d, hidden),
            x_sa: Vec::new(),
            x_sz: Vec::new(),
            h: Vec::new(),
            dh_part: Vec::new(),
            d_act: Vec::new(),
            copies: 1,
        }
    }

    /// `[F_1; F_2]` for `rows` rows of `obs`, `action`, `z`: `[2, rows, d]`.
    pub fn forward(&mut self, obs: &[f32], action: &[f32], z: &[f32], rows: usize) -> Result<&[f32]> {
        self.forward_tiled(obs, action, z, rows, 1)
    }

    /// F for `copies * n` rows whose (s, z) are the `n` rows of `obs` and `z` repeated `copies`
    /// times (copy-major) and whose actions are the `copies * n` rows of `action`: VC-FB's
    /// candidate actions. The (s, z) embedding is computed once per distinct row, and its
    /// gradient summed over the copies, instead of `copies` times. `[2, copies * n, d]`.
    pub fn forward_tiled(
        &mut self,
        obs: &[f32],
        action: &[f32],
        z: &[f32],
        n: usize,
        copies: usize,
    ) -> Result<&[f32]> {
        let (o, a, d, hidden) = self.dims;
        let rows = n * copies;
        if copies == 0 {
            return Err(crate::Error::Config("F on tiled rows needs at least one copy".into()));
        }
        for (what, expected, found) in [
            ("F observations", n * o, obs.len()),
            ("F task vectors", n * d, z.len()),
            ("F actions (every copy)", rows * a, action.len()),
        ] {
            if found != expected {
                return Err(crate::Error::Shape { what, expected, found });
            }
        }
        self.x_sa.resize(rows * (o + a), 0.0);
        fill_rows(&mut self.x_sa, o + a, |r, x| {
            x[..o].copy_from_slice(&obs[(r % n) * o..(r % n + 1) * o]);
            x[o..].copy_from_slice(&action[r * a..(r + 1) * a]);
        });
        concat_rows(&mut self.x_sz, &[(obs, o), (z, d)], n);
        let e_sa = self.embed_sa.forward(&self.x_sa, rows)?;
        let e_sz = self.embed_sz.forward(&self.x_sz, n)?;
        self.h.resize(rows * 2 * hidden, 0.0);
        fill_rows(&mut self.h, 2 * hidden, |r, h| {
            h[..hidden].copy_from_slice(&e_sa[r * hidden..(r + 1) * hidden]);
            h[hidden..].copy_from_slice(&e_sz[(r % n) * hidden..(r % n + 1) * hidden]);
        });
        self.copies = copies;
        Ok(self.heads.forward_shared(&self.h, rows)?)
    }

    /// Accumulates parameter gradients from `d_out` (`[2, rows, d]`).
    pub fn backward(&mut self, d_out: &[f32]) -> Result<()> {
        let hidden = self.dims.3;
        let dh = self.heads.backward_shared(d_out)?;
        column_block(&mut self.dh_part, dh, 2 * hidden, 0, hidden);
        self.embed_sa.backward_params(&self.dh_part)?;
        // The (s, z) half, summed over the copies of each distinct row (in copy order).
        let n = dh.len() / (2 * hidden) / self.copies;
        self.dh_part.clear();
        self.dh_part.resize(n * hidden, 0.0);
        for (r, row) in dh.chunks_exact(2 * hidden).enumerate() {
            let acc = &mut self.dh_part[(r % n) * hidden..(r % n + 1) * hidden];
            acc.iter_mut().zip(&row[hidden..]).for_each(|(s, g)| *s += g);
        }
        self.embed_sz.backward_params(&self.dh_part)?;
        Ok(())
    }

    /// The gradient with respect to the action only (`[rows, act]`), leaving every parameter
    /// gradient of F untouched: the actor's loss must not train F.
    pub fn backward_action(&mut self, d_out: &[f32]) -> Result<&[f32]> {
        let (o, a, _, hidden) = self.dims;
        let dh = self.heads.backward_shared_input(d_out)?;
        column_block(&mut self.dh_part, dh, 2 * hidden, 0, hidden);
        let dx = self.embed_sa.backward_input(&self.dh_part)?;
        column_block(&mut self.d_act, dx, o + a, o, a);
        Ok(&self.d_act)
    }

    /// Polyak averaging from `source`.
    pub fn polyak_from(&mut self, source: &ForwardNet, tau: f32) {
        self.embed_sa.polyak_from(&source.embed_sa, tau);
        self.embed_sz.polyak_from(&source.embed_sz, tau);
        self.heads.polyak_from(&source.heads, tau);
    }
}

impl Module for ForwardNet {
    fn params(&self) -> Vec<&Param> {
        let mut p = self.embed_sa.params();
        p.extend(self.embed_sz.params());
        p.extend(self.heads.params());
        p
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut p = self.embed_sa.params_mut();
        p.extend(self.embed_sz.params_mut());
        p.extend(self.heads.params_mut());
        p
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.embed_sa.visit_mut(f);
        self.embed_sz.visit_mut(f);
        self.heads.visit_mut(f);
    }
}

/// B(s) = sqrt(d) b(s) / |b(s)| with b: Linear -> LayerNorm -> tanh -> Linear -> ReLU -> Linear.
#[derive(Clone, Debug)]
pub struct BackwardNet {
    net: Mlp,
    d: usize,
    out: Vec<f32>,
    norms: Vec<f32>,
    d_raw: Vec<f32>,
}

impl BackwardNet {
    /// B for observations of `obs` into `d` dimensions.
    pub fn new(obs: usize, d: usize, hidden: usize, seed: u64) -> Self {
        let mut net = Mlp::fb_style(obs, hidden, 2, d, seed);
        net.init_orthogonal(1.0, seed);
        BackwardNet { net: named(net, "b"), d, out: Vec::new(), norms: Vec::new(), d_raw: Vec::new() }
    }

    /// Normalised B of `rows` observations: `[rows, d]`.
    pub fn forward(&mut self, obs: &[f32], rows: usize) -> Result<&[f32]> {
        let raw = self.net.forward(obs, rows)?;
        sphere_project(raw, self.d, &mut self.out, &mut self.norms);
        Ok(&self.out)
    }

    /// Accumulates parameter gradients from `dL/dB` of the last forward.
    pub fn backward(&mut self, d_b: &[f32]) -> Result<()> {
        sphere_project_backward(&self.out, &self.norms, self.d, d_b, &mut self.d_raw);
        self.net.backward_params(&self.d_raw)?;
        Ok(())
    }

    /// Polyak averaging from `source`.
    pub fn polyak_from(&mut self, source: &BackwardNet, tau: f32) {
        self.net.polyak_from(&source.net, tau);
    }
}

impl Module for BackwardNet {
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

/// The deterministic policy mu(s, z) = tanh(trunk([embed(s), embed(s, z)])).
#[derive(Clone, Debug)]
pub struct ActorNet {
    embed_s: Mlp,
    embed_sz: Mlp,
    trunk: Mlp,
    dims: (usize, usize, usize, usize),
    x_sz: Vec<f32>,
    h: Vec<f32>,
    dh_part: Vec<f32>,
}

impl ActorNet {
    /// The actor for observations of `obs`, actions of `act`, z of `d`.
    pub fn new(obs: usize, act: usize, d: usize, hidden: usize, seed: u64) -> Self {
        ActorNet {
            embed_s: named(embedding(obs, hidden, seed), "embed_s"),
            embed_sz: named(embedding(obs + d, hidden, seed + 1), "embed_sz"),
            trunk: named(trunk(2 * hidden, hidden, act, seed + 2, true), "trunk"),
            dims: (obs, act, d, hidden),
            x_sz: Vec::new(),
            h: Vec::new(),
            dh_part: Vec::new(),
        }
    }

    /// mu(s, z) in (-1, 1) for `rows` rows: `[rows, act]`.
    pub fn forward(&mut self, obs: &[f32], z: &[f32], rows: usize) -> Result<&[f32]> {
        let (o, _, d, hidden) = self.dims;
        concat_rows(&mut self.x_sz, &[(obs, o), (z, d)], rows);
        let e_s = self.embed_s.forward(obs, rows)?;
        let e_sz = self.embed_sz.forward(&self.x_sz, rows)?;
        concat_rows(&mut self.h, &[(e_s, hidden), (e_sz, hidden)], rows);
        Ok(self.trunk.forward(&self.h, rows)?)
    }

    /// Accumulates parameter gradients from `dL/dmu` of the last forward.
    pub fn backward(&mut self, d_mu: &[f32]) -> Result<()> {
        let hidden = self.dims.3;
        let dh = self.trunk.backward(d_mu)?;
        column_block(&mut self.dh_part, dh, 2 * hidden, 0, hidden);
        self.embed_s.backward_params(&self.dh_part)?;
        column_block(&mut self.dh_part, dh, 2 * hidden, hidden, hidden);
        self.embed_sz.backward_params(&self.dh_part)?;
        Ok(())
    }
}

impl Module for ActorNet {
    fn params(&self) -> Vec<&Param> {
        let mut p = self.embed_s.params();
        p.extend(self.embed_sz.params());
        p.extend(self.trunk.params());
        p
    }
    fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut p = self.embed_s.params_mut();
        p.extend(self.embed_sz.params_mut());
        p.extend(self.trunk.params_mut());
        p
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        self.embed_s.visit_mut(f);
        self.embed_sz.visit_mut(f);
        self.trunk.visit_mut(f);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// F on tiled (s, z) rows equals F on the rows written out, outputs and every gradient.
    #[test]
    fn tiled_rows_match_repeated_rows() {
        let (o, a, d, h, n, copies) = (5, 2, 4, 32, 6, 3);
        let obs: Vec<f32> = (0..n * o).map(|i| (i as f32 * 0.37).sin()).collect();
        let z: Vec<f32> = (0..n * d).map(|i| (i as f32 * 0.21).cos()).collect();
        let act: Vec<f32> = (0..copies * n * a).map(|i| (i as f32 * 0.13).sin()).collect();
        let repeat = |x: &[f32]| x.repeat(copies);
        let d_out: Vec<f32> = (0..2 * copies * n * d).map(|i| (i as f32 * 0.07).cos() * 0.1).collect();
        let mut tiled = ForwardNet::new(o, a, d, h, 9);
        let mut plain = tiled.clone();
        let y_tiled = tiled.forward_tiled(&obs, &act, &z, n, copies).unwrap().to_vec();
        let y_plain = plain.forward(&repeat(&obs), &act, &repeat(&z), copies * n).unwrap().to_vec();
        assert!(y_tiled.iter().zip(&y_plain).all(|(x, y)| (x - y).abs() < 1e-6));
        tiled.zero_grad();
        plain.zero_grad();
        tiled.backward(&d_out).unwrap();
        plain.backward(&d_out).unwrap();
        for (pt, pp) in tiled.params().iter().zip(plain.params()) {
            let scale = pp.grad.iter().map(|g| g.abs()).fold(1e-3, f32::max);
            let worst = pt.grad.iter().zip(&pp.grad).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
            assert!(worst <= 1e-5 * scale, "{}: {worst}", pp.name);
        }
        assert!(tiled.forward_tiled(&obs, &act[..a], &z, n, copies).is_err(), "too few actions");
        assert!(tiled.forward_tiled(&obs[..o], &act, &z, n, copies).is_err(), "too few observations");
        assert!(tiled.forward_tiled(&obs, &act, &z, n, 0).is_err(), "no copy");
    }
}
