//! Dropout with its own seeded stream: each kept element is scaled by `1 / (1 - p)` (PyTorch's
//! inverted dropout), the mask is kept for the backward pass, and nothing is dropped in
//! evaluation mode or at `p = 0`.

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Inverted dropout with probability `p`, on while `training`.
#[derive(Clone, Debug)]
pub struct Dropout {
    /// Probability of zeroing an element, in `[0, 1)`.
    pub p: f32,
    /// Drops only while true (PyTorch's `module.train()` / `.eval()`).
    pub training: bool,
    rng: ChaCha8Rng,
    mask: Vec<f32>,
}

impl Dropout {
    /// Dropout with probability `p` (clamped into `[0, 0.99]`), in training mode, seeded.
    pub fn new(p: f32, seed: u64) -> Self {
        let p = if p.is_finite() { p.clamp(0.0, 0.99) } else { 0.0 };
        Dropout { p, training: true, rng: ChaCha8Rng::seed_from_u64(seed), mask: Vec::new() }
    }

    /// Whether a forward pass drops anything.
    pub fn active(&self) -> bool {
        self.training && self.p > 0.0
    }

    /// Restarts the stream (a seeded run that resumes draws the same masks).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// Drops elements of `x` in place, drawing a new mask (a no-op when not [`Dropout::active`]).
    pub fn forward(&mut self, x: &mut [f32]) {
        if !self.active() {
            return;
        }
        let threshold = (f64::from(self.p) * 4_294_967_296.0) as u64;
        let scale = 1.0 / (1.0 - self.p);
        self.mask.resize(x.len(), 0.0);
        for (m, v) in self.mask.iter_mut().zip(x.iter_mut()) {
            let keep = u64::from(self.rng.next_u32()) >= threshold;
            *m = if keep { scale } else { 0.0 };
            *v *= *m;
        }
    }

    /// The gradient through the last forward pass, in place.
    pub fn backward(&self, dy: &mut [f32]) {
        if !self.active() {
            return;
        }
        debug_assert_eq!(dy.len(), self.mask.len(), "dropout backward before forward");
        crate::pool::map2(dy, &self.mask, |d, m| d.iter_mut().zip(m).for_each(|(d, m)| *d *= m));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_about_p_scales_the_rest_and_the_gradient_follows_the_mask() {
        let mut d = Dropout::new(0.25, 7);
        let mut x = vec![1.0f32; 40_000];
        d.forward(&mut x);
        let dropped = x.iter().filter(|&&v| v == 0.0).count() as f64 / x.len() as f64;
        assert!((dropped - 0.25).abs() < 0.01, "dropped {dropped}");
        assert!(x.iter().all(|&v| v == 0.0 || (v - 1.0 / 0.75).abs() < 1e-6));
        let mut g = vec![2.0f32; x.len()];
        d.backward(&mut g);
        assert!(g.iter().zip(&x).all(|(g, x)| (g - 2.0 * x).abs() < 1e-6));
    }

    #[test]
    fn evaluation_mode_and_zero_p_pass_through_and_seeds_repeat() {
        let mut d = Dropout::new(0.5, 1);
        d.training = false;
        let mut x = vec![3.0f32; 100];
        d.forward(&mut x);
        assert!(x.iter().all(|&v| v == 3.0));
        let mut z = Dropout::new(0.0, 1);
        z.forward(&mut x);
        assert!(x.iter().all(|&v| v == 3.0));
        let (mut a, mut b) = (Dropout::new(0.3, 9), Dropout::new(0.3, 9));
        let (mut xa, mut xb) = (vec![1.0f32; 64], vec![1.0f32; 64]);
        a.forward(&mut xa);
        b.forward(&mut xb);
        assert_eq!(xa, xb);
    }
}
