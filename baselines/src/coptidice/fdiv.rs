//! The f-divergences of COptiDICE with the derivatives autograd takes of OSRL's expressions
//! (`get_f_div_fn` in `osrl/algorithms/coptidice.py`), so gradients agree with PyTorch's.

use super::FDivergence;

impl FDivergence {
    /// `f(x)`.
    pub fn f(self, x: f32) -> f32 {
        match self {
            FDivergence::Chi2 => 0.5 * (x - 1.0).powi(2),
            FDivergence::Softchi if x < 1.0 => x * ((x + 1e-10).ln() - 1.0) + 1.0,
            FDivergence::Softchi => 0.5 * (x - 1.0).powi(2),
            FDivergence::Kl => x * (x + 1e-10).ln(),
        }
    }

    /// `f'(x)`.
    pub fn df(self, x: f32) -> f32 {
        match self {
            FDivergence::Chi2 => x - 1.0,
            FDivergence::Softchi if x < 1.0 => (x + 1e-10).ln() - 1.0 + x / (x + 1e-10),
            FDivergence::Softchi => x - 1.0,
            FDivergence::Kl => (x + 1e-10).ln() + x / (x + 1e-10),
        }
    }

    /// `(f')^{-1}(y)` and its derivative.
    pub fn df_inv(self, y: f32) -> (f32, f32) {
        match self {
            FDivergence::Chi2 => (y + 1.0, 1.0),
            FDivergence::Softchi if y < 0.0 => (y.exp(), y.exp()),
            FDivergence::Softchi => (y + 1.0, 1.0),
            FDivergence::Kl => ((y - 1.0).exp(), (y - 1.0).exp()),
        }
    }

    /// `w = relu((f')^{-1}(e / alpha))` and `dw/de`.
    pub fn weight(self, e: f32, alpha: f32) -> (f32, f32) {
        let (v, dv) = self.df_inv(e / alpha);
        if v > 0.0 {
            (v, dv / alpha)
        } else {
            (0.0, 0.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::FDivergence;

    #[test]
    fn derivatives_match_finite_differences() {
        for f in [FDivergence::Chi2, FDivergence::Softchi, FDivergence::Kl] {
            for x in [0.2f32, 0.7, 1.3, 2.5] {
                let h = 1e-3;
                let fd = (f.f(x + h) - f.f(x - h)) / (2.0 * h);
                assert!((fd - f.df(x)).abs() < 2e-3, "{f:?} f'({x}): {fd} vs {}", f.df(x));
            }
            for y in [-1.5f32, -0.3, 0.4, 1.2] {
                let h = 1e-3;
                let fd = (f.df_inv(y + h).0 - f.df_inv(y - h).0) / (2.0 * h);
                assert!((fd - f.df_inv(y).1).abs() < 2e-3, "{f:?} inverse at {y}");
                // The inverse inverts f'.
                assert!((f.df(f.df_inv(y).0) - y).abs() < 1e-3, "{f:?} f'(f'^-1({y}))");
            }
        }
    }
}
