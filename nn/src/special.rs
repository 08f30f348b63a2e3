//! Vectorisable `exp`, `erf` and the exact GELU (PyTorch's `nn.GELU()`, `approximate="none"`)
//! with its derivative: the softmax of attention and the transformer's MLP blocks run these
//! over tens of millions of elements a step, where libm's scalar calls would dominate.

/// `e^x` in f32: `x = k ln 2 + r` with `|r| <= ln 2 / 2` (Cody-Waite, two-part `ln 2`), a
/// degree-7 Taylor polynomial for `e^r`, `2^k` built from its bits. Within 2 ulp of the exact value on
/// `[-87, 88]` (see the test); inputs are clamped there, so `exp(-inf)` is about `1.6e-38`, not 0
/// (every caller here multiplies or normalises it away).
#[inline]
pub fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_359_4;
    const LN2_LO: f32 = -2.121_944_4e-4;
    let x = x.clamp(-87.0, 88.0);
    let k = (x * LOG2E).round();
    let r = (x - k * LN2_HI) - k * LN2_LO;
    const C: [f32; 8] =
        [1.0, 1.0, 0.5, 1.666_666_6e-1, 4.166_666_6e-2, 8.333_333e-3, 1.388_888_9e-3, 1.984_127e-4];
    let p = C.iter().rev().fold(0.0, |acc, &c| acc * r + c);
    // k is in [-126, 127] after the clamp, so the exponent field stays in range.
    let scale = f32::from_bits(((k as i32 + 127) as u32) << 23);
    p * scale
}

/// `erf(x)` in f32 as a 13/8 rational approximation on `[-4, 4]` (Eigen's and XLA's float kernel;
/// `erf` is `+-1` in f32 outside), branch-free: within 1e-6 of the exact value (see the test).
#[inline]
#[allow(clippy::excessive_precision)] // Eigen's coefficients as published
pub fn erf(x: f32) -> f32 {
    const A1: f32 = -1.609_603_3e-2;
    const A3: f32 = -2.954_599_8e-3;
    const A5: f32 = -7.349_906e-4;
    const A7: f32 = -5.692_506_4e-5;
    const A9: f32 = -2.101_024e-6;
    const A11: f32 = 2.770_681_4e-8;
    const A13: f32 = -2.726_142_3e-10;
    const B0: f32 = -1.426_473_9e-2;
    const B2: f32 = -7.373_329_2e-3;
    const B4: f32 = -1.682_827e-3;
    const B6: f32 = -2.133_740_6e-4;
    const B8: f32 = -1.456_607_2e-5;
    let c = x.clamp(-4.0, 4.0);
    let x2 = c * c;
    let p = ((((((A13 * x2 + A11) * x2 + A9) * x2 + A7) * x2 + A5) * x2 + A3) * x2 + A1) * c;
    let q = (((B8 * x2 + B6) * x2 + B4) * x2 + B2) * x2 + B0;
    p / q
}

const FRAC_1_SQRT_2: f32 = std::f32::consts::FRAC_1_SQRT_2;
/// `1 / sqrt(2 pi)`.
const INV_SQRT_2PI: f32 = 0.398_942_3;

/// `GELU(x) = x Phi(x) = x (1 + erf(x / sqrt 2)) / 2`.
#[inline]
pub fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * FRAC_1_SQRT_2))
}

/// `GELU'(x) = Phi(x) + x phi(x)`.
#[inline]
pub fn gelu_grad(x: f32) -> f32 {
    let cdf = 0.5 * (1.0 + erf(x * FRAC_1_SQRT_2));
    cdf + x * INV_SQRT_2PI * exp(-0.5 * x * x)
}

/// `y = GELU(x)` elementwise (output first, as [`crate::pool::map2`] takes it).
pub fn gelu_into(y: &mut [f32], x: &[f32]) {
    for (o, i) in y.iter_mut().zip(x) {
        *o = gelu(*i);
    }
}

/// `dx = GELU'(x) dy` elementwise, given GELU's input `x`.
pub fn gelu_backward(dx: &mut [f32], x: &[f32], dy: &[f32]) {
    for ((d, v), g) in dx.iter_mut().zip(x).zip(dy) {
        *d = gelu_grad(*v) * g;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// erf by its Taylor series in f64 (|x| <= 4: the terms' cancellation leaves ~1e-10).
    fn erf_series(x: f64) -> f64 {
        let (mut term, mut sum) = (x, x);
        for n in 1..200 {
            term *= -x * x / n as f64;
            sum += term / (2 * n + 1) as f64;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    }

    #[test]
    fn fast_exp_is_within_two_ulp() {
        let mut x = -87.0f32;
        while x < 88.0 {
            let exact = (x as f64).exp();
            let rel = ((exp(x) as f64 - exact) / exact).abs();
            assert!(rel < 2.5e-7, "exp({x}): relative error {rel}");
            x += 7.3e-3;
        }
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(f32::NEG_INFINITY) < 1e-37 && exp(-1000.0) >= 0.0);
    }

    #[test]
    fn fast_erf_matches_the_series() {
        let mut worst = 0.0f64;
        let mut x = -4.5f32;
        while x < 4.5 {
            let exact = if x.abs() > 4.0 { x.signum() as f64 } else { erf_series(x as f64) };
            worst = worst.max((erf(x) as f64 - exact).abs());
            x += 1.1e-3;
        }
        assert!(worst < 1e-6, "worst absolute error {worst}");
        assert_eq!(erf(0.0), 0.0);
        assert_eq!(erf(-1.0), -erf(1.0));
    }

    #[test]
    fn gelu_gradient_matches_finite_differences() {
        for &x in &[-5.0f32, -2.0, -0.7, -0.1, 0.0, 0.3, 1.0, 2.5, 6.0] {
            let h = 1e-3f64;
            let f = |v: f64| 0.5 * v * (1.0 + erf_series((v / 2f64.sqrt()).clamp(-4.0, 4.0)));
            let fd = (f(x as f64 + h) - f(x as f64 - h)) / (2.0 * h);
            assert!((gelu_grad(x) as f64 - fd).abs() < 2e-5, "x {x}: {} vs {fd}", gelu_grad(x));
            assert!((gelu(x) as f64 - f(x as f64)).abs() < 2e-6);
        }
    }
}
