//! Adam / AdamW in place, with PyTorch's defaults written out, and Polyak averaging.

use crate::param::{Module, Param};

/// Adam (`decoupled_weight_decay = false`, PyTorch `torch.optim.Adam`) or AdamW
/// (`true`, `torch.optim.AdamW`).
#[derive(Clone, Debug)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay (PyTorch 0.9).
    pub beta1: f32,
    /// Second-moment decay (PyTorch 0.999).
    pub beta2: f32,
    /// Denominator guard (PyTorch 1e-8).
    pub eps: f32,
    /// Weight decay (Adam: 0; AdamW: PyTorch 1e-2).
    pub weight_decay: f32,
    /// AdamW's decoupled decay instead of Adam's L2 term.
    pub decoupled_weight_decay: bool,
    /// Names of parameters exempt from weight decay (minGPT's groups: biases, LayerNorm and
    /// embedding weights); empty: every parameter decays, as `AdamW(model.parameters())`.
    pub no_decay: Vec<String>,
    step: u64,
    m: Vec<Vec<f32>>,
    v: Vec<Vec<f32>>,
}

impl Adam {
    /// PyTorch's `Adam(lr)` defaults: betas (0.9, 0.999), eps 1e-8, no weight decay.
    pub fn new(lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            decoupled_weight_decay: false,
            no_decay: Vec::new(),
            step: 0,
            m: Vec::new(),
            v: Vec::new(),
        }
    }

    /// PyTorch's `AdamW(lr)` defaults: as Adam with decoupled weight decay 1e-2.
    pub fn adamw(lr: f32) -> Self {
        Self { weight_decay: 1e-2, decoupled_weight_decay: true, ..Self::new(lr) }
    }

    /// Number of steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Sets the learning rate (for schedules).
    pub fn set_lr(&mut self, lr: f32) {
        self.lr = lr;
    }

    /// First and second moments, one vector per parameter (empty before the first step).
    pub fn moments(&self) -> (&[Vec<f32>], &[Vec<f32>]) {
        (&self.m, &self.v)
    }

    /// Restores the step count and moments (from a checkpoint).
    pub fn set_state(&mut self, step: u64, m: Vec<Vec<f32>>, v: Vec<Vec<f32>>) {
        self.step = step;
        self.m = m;
        self.v = v;
    }

    /// One update of every parameter from its gradient (the list must be the same, in the
    /// same order, at every call).
    pub fn step(&mut self, params: &mut [&mut Param]) {
        self.begin_step();
        for (i, p) in params.iter_mut().enumerate() {
            self.update(i, p);
        }
    }

    /// [`Adam::step`] over a module's parameters without allocating after the first call.
    pub fn step_module(&mut self, module: &mut dyn Module) {
        self.begin_step();
        let mut i = 0;
        module.visit_mut(&mut |p: &mut Param| {
            self.update(i, p);
            i += 1;
        });
    }

    fn begin_step(&mut self) {
        self.step += 1;
    }

    fn update(&mut self, index: usize, p: &mut Param) {
        if self.m.len() <= index {
            self.m.resize(index + 1, Vec::new());
            self.v.resize(index + 1, Vec::new());
        }
        let (m, v) = (&mut self.m[index], &mut self.v[index]);
        if m.len() != p.len() {
            *m = vec![0.0; p.len()];
            *v = vec![0.0; p.len()];
        }
        let t = self.step as i32;
        let bias1 = 1.0 - self.beta1.powi(t);
        let bias2_sqrt = (1.0 - self.beta2.powi(t)).sqrt();
        let step_size = self.lr / bias1;
        let exempt = !self.no_decay.is_empty() && self.no_decay.contains(&p.name);
        let wd = if exempt { 0.0 } else { self.weight_decay };
        let (beta1, beta2, eps, lr) = (self.beta1, self.beta2, self.eps, self.lr);
        if self.decoupled_weight_decay && wd != 0.0 {
            let keep = 1.0 - lr * wd;
            p.value.iter_mut().for_each(|w| *w *= keep);
        }
        let l2 = if self.decoupled_weight_decay { 0.0 } else { wd };
        let adam = |w: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
            for (((w, g), m), v) in w.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                let g = g + l2 * *w;
                *m = beta1 * *m + (1.0 - beta1) * g;
                *v = beta2 * *v + (1.0 - beta2) * g * g;
                *w -= step_size * *m / (v.sqrt() / bias2_sqrt + eps);
            }
        };
        match crate::pool::split_at(p.value.len(), 16) {
            Some(mid) => {
                let (w0, w1) = p.value.split_at_mut(mid);
                let (g0, g1) = p.grad.split_at(mid);
                let (m0, m1) = m.split_at_mut(mid);
                let (v0, v1) = v.split_at_mut(mid);
                crate::pool::join(|| adam(w0, g0, m0, v0), || adam(w1, g1, m1, v1));
            }
            None => adam(&mut p.value, &p.grad, m, v),
        }
    }
}

/// A linear learning-rate warm-up (OSRL's `LambdaLR(lambda s: min((s + 1) / warmup, 1))`):
/// update `k` (from 0) runs at `base * min((k + 1) / warmup, 1)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearWarmup {
    /// Learning rate after the warm-up.
    pub base: f32,
    /// Updates to reach it (0 or 1: none).
    pub steps: u64,
}

impl LinearWarmup {
    /// The rate of update `k` (counted from 0).
    pub fn lr(&self, k: u64) -> f32 {
        if self.steps <= 1 {
            return self.base;
        }
        self.base * ((k + 1) as f32 / self.steps as f32).min(1.0)
    }
}

/// Clamps every gradient component into `[-limit, limit]` (PyTorch `clip_grad_value_`).
pub fn clip_grad_value(params: &mut [&mut Param], limit: f32) {
    params.iter_mut().for_each(|p| p.grad.iter_mut().for_each(|g| *g = g.clamp(-limit, limit)));
}

/// Polyak averaging in one fused loop: `target = (1 - tau) target + tau source`.
pub fn polyak(target: &mut [&mut Param], source: &[&Param], tau: f32) {
    for (t, s) in target.iter_mut().zip(source) {
        for (a, b) in t.value.iter_mut().zip(&s.value) {
            *a += tau * (b - *a);
        }
    }
}

/// Scales every gradient so their global L2 norm is at most `max_norm`; returns the norm
/// before clipping (PyTorch `clip_grad_norm_`).
pub fn clip_grad_norm(params: &mut [&mut Param], max_norm: f32) -> f32 {
    let norm = params.iter().flat_map(|p| p.grad.iter()).map(|g| g * g).sum::<f32>().sqrt();
    let scale = max_norm / (norm + 1e-6);
    if scale < 1.0 {
        params.iter_mut().for_each(|p| p.grad.iter_mut().for_each(|g| *g *= scale));
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polyak_moves_target_by_tau() {
        let mut t = Param::new("t", vec![2], vec![0.0, 1.0]);
        let s = Param::new("s", vec![2], vec![1.0, 3.0]);
        polyak(&mut [&mut t], &[&s], 0.25);
        assert_eq!(t.value, vec![0.25, 1.5]);
    }

    #[test]
    fn clip_grad_norm_scales_to_the_limit() {
        let mut p = Param::new("p", vec![2], vec![0.0, 0.0]);
        p.grad = vec![3.0, 4.0];
        let norm = clip_grad_norm(&mut [&mut p], 1.0);
        assert!((norm - 5.0).abs() < 1e-6);
        assert!((p.grad[0] - 0.6).abs() < 1e-5 && (p.grad[1] - 0.8).abs() < 1e-5);
    }

    #[test]
    fn exempt_parameters_do_not_decay_and_the_warm_up_is_linear() {
        let mut a = Param::new("w", vec![1], vec![2.0]);
        let mut b = Param::new("b", vec![1], vec![2.0]);
        let mut opt = Adam { no_decay: vec!["b".into()], ..Adam::adamw(0.1) };
        opt.step(&mut [&mut a, &mut b]);
        assert!(a.value[0] < 2.0 && b.value[0] == 2.0);
        let w = LinearWarmup { base: 1e-4, steps: 500 };
        assert!((w.lr(0) - 2e-7).abs() < 1e-12 && (w.lr(249) - 5e-5).abs() < 1e-10);
        assert_eq!(w.lr(499), 1e-4);
        assert_eq!(w.lr(10_000), 1e-4);
        assert_eq!(LinearWarmup { base: 0.5, steps: 0 }.lr(0), 0.5);
    }

    #[test]
    fn adamw_decays_weights_decoupled_from_the_gradient() {
        let mut p = Param::new("p", vec![1], vec![2.0]);
        let mut opt = Adam::adamw(0.1);
        opt.step(&mut [&mut p]); // zero gradient: only the decay acts
        assert!((p.value[0] - 2.0 * (1.0 - 0.1 * 1e-2)).abs() < 1e-7);
        // First Adam step moves by lr * sign(g) (bias-corrected).
        let mut q = Param::new("q", vec![1], vec![0.0]);
        q.grad = vec![0.3];
        Adam::new(0.01).step(&mut [&mut q]);
        assert!((q.value[0] + 0.01).abs() < 1e-6);
    }
}
