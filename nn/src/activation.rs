//! Elementwise activations written so the compiler vectorises them.

/// `tanh` as a 13/6 rational approximation on [-7.9988, 7.9988] (Eigen's float kernel), with
/// `tanh(x) = x` below 4e-4: branch-free, vectorisable, within 4 ulp (5e-7 relative, see the test) of the
/// exact value. `f32::tanh` calls libm per element and was most of a training step's time.
#[inline]
pub fn tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.998_811_7;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_7e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let small = x.abs() < 4e-4;
    let c = x.clamp(-CLAMP, CLAMP);
    let x2 = c * c;
    let p = ((((((A13 * x2 + A11) * x2 + A9) * x2 + A7) * x2 + A5) * x2 + A3) * x2 + A1) * c;
    let q = ((B6 * x2 + B4) * x2 + B2) * x2 + B0;
    if small {
        x
    } else {
        p / q
    }
}

/// Sum of a slice with 16 independent accumulators, so the compiler can vectorise it (a plain
/// `iter().sum()` of f32 is a sequential chain of dependent adds).
#[inline]
pub fn sum(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; 16];
    let chunks = x.chunks_exact(16);
    let tail: f32 = chunks.remainder().iter().sum();
    for c in chunks {
        for (a, v) in acc.iter_mut().zip(c) {
            *a += v;
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `sum_i f(a_i, b_i)` with 16 accumulators (see [`sum`]).
#[inline]
pub fn sum_zip(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, cb) = (a.chunks_exact(16), b.chunks_exact(16));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| f(*x, *y)).sum();
    for (x, y) in ca.zip(cb) {
        for ((s, xi), yi) in acc.iter_mut().zip(x).zip(y) {
            *s += f(*xi, *yi);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `sum_i f(a_i, b_i, c_i)` with 16 accumulators (see [`sum`]).
#[inline]
pub fn sum_zip3(a: &[f32], b: &[f32], c: &[f32], f: impl Fn(f32, f32, f32) -> f32) -> f32 {
    let mut acc = [0.0f32; 16];
    let (ca, cb, cc) = (a.chunks_exact(16), b.chunks_exact(16), c.chunks_exact(16));
    let tail: f32 =
        ca.remainder().iter().zip(cb.remainder()).zip(cc.remainder()).map(|((x, y), z)| f(*x, *y, *z)).sum();
    for ((x, y), z) in ca.zip(cb).zip(cc) {
        for (((s, xi), yi), zi) in acc.iter_mut().zip(x).zip(y).zip(z) {
            *s += f(*xi, *yi, *zi);
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// `y = tanh(x)` elementwise (output first, as [`crate::pool::map2`] takes it).
pub fn tanh_into(y: &mut [f32], x: &[f32]) {
    for (o, i) in y.iter_mut().zip(x) {
        *o = tanh(*i);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocked_sums_equal_plain_sums() {
        let x: Vec<f32> = (0..37).map(|i| i as f32 * 0.5).collect();
        let y: Vec<f32> = (0..37).map(|i| 1.0 - i as f32 * 0.1).collect();
        assert!((sum(&x) - x.iter().sum::<f32>()).abs() < 1e-4);
        let want: f32 = x.iter().zip(&y).map(|(a, b)| a * b).sum();
        assert!((sum_zip(&x, &y, |a, b| a * b) - want).abs() < 1e-3);
        let want: f32 = x.iter().zip(&y).map(|(a, b)| a * b * b).sum();
        assert!((sum_zip3(&x, &y, &y, |a, b, c| a * b * c) - want).abs() < 1e-3);
        assert_eq!(sum(&[]), 0.0);
    }

    #[test]
    fn fast_tanh_matches_exact_tanh() {
        let mut worst = 0.0f64;
        let mut x = -12.0f32;
        while x < 12.0 {
            let exact = (x as f64).tanh();
            let err = (tanh(x) as f64 - exact).abs();
            worst = worst.max(err / exact.abs().max(1e-3));
            x += 1.3e-4;
        }
        assert!(worst < 5e-7, "worst relative error {worst}");
        assert_eq!(tanh(0.0), 0.0);
        assert_eq!(tanh(1e-5), 1e-5);
        assert!((tanh(50.0) - 1.0).abs() < 5e-7 && (tanh(-50.0) + 1.0).abs() < 5e-7);
    }
}
