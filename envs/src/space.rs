//! Box spaces, as in Gymnasium's `spaces.Box`.

use crate::error::{Error, Result};

/// An axis-aligned box `low <= x <= high` (bounds may be infinite).
#[derive(Clone, Debug, PartialEq)]
pub struct BoxSpace {
    /// Lower bound per dimension.
    pub low: Vec<f64>,
    /// Upper bound per dimension.
    pub high: Vec<f64>,
}

impl BoxSpace {
    /// A box with the same bounds in every one of `dim` dimensions.
    pub fn uniform(dim: usize, low: f64, high: f64) -> Self {
        Self { low: vec![low; dim], high: vec![high; dim] }
    }

    /// Why the box is empty or malformed, when it is: a NaN bound, or `low > high` on a
    /// dimension (Gymnasium accepts both; sampling and clipping need a box with points in it).
    pub fn defect(&self) -> Option<String> {
        if self.low.len() != self.high.len() {
            return Some(format!("{} lower bounds but {} upper ones", self.low.len(), self.high.len()));
        }
        let (i, (lo, hi)) = self
            .low
            .iter()
            .zip(&self.high)
            .enumerate()
            .find(|(_, (lo, hi))| lo.is_nan() || hi.is_nan() || lo > hi)?;
        Some(format!("dimension {i} has low {lo} and high {hi}: expected low <= high, neither NaN"))
    }

    /// Number of dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` lies inside the box (and has the right length).
    pub fn contains(&self, x: &[f64]) -> bool {
        x.len() == self.dim()
            && x.iter().zip(self.low.iter().zip(&self.high)).all(|(v, (lo, hi))| *v >= *lo && *v <= *hi)
    }

    /// Checks length and finiteness of an action, then clips it into the box, as the
    /// original environments do.
    pub fn clip_action(&self, action: &[f64], out: &mut [f64]) -> Result<()> {
        if action.len() != self.dim() {
            return Err(Error::ActionDim { expected: self.dim(), found: action.len() });
        }
        for (i, (&a, o)) in action.iter().zip(out.iter_mut()).enumerate() {
            if !a.is_finite() {
                return Err(Error::NonFiniteAction { index: i, value: a });
            }
            *o = a.clamp(self.low[i], self.high[i]);
        }
        Ok(())
    }

    /// Draws a uniform sample (the box must be bounded).
    pub fn sample(&self, rng: &mut impl rand::Rng, out: &mut [f64]) {
        for (o, (lo, hi)) in out.iter_mut().zip(self.low.iter().zip(&self.high)) {
            *o = lo + (hi - lo) * rng.random::<f64>();
        }
    }

    /// Whether every bound is finite.
    pub fn is_bounded(&self) -> bool {
        self.low.iter().chain(&self.high).all(|v| v.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_checks_length_and_nan() {
        let b = BoxSpace::uniform(2, -1.0, 1.0);
        let mut out = [0.0; 2];
        b.clip_action(&[3.0, -0.5], &mut out).unwrap();
        assert_eq!(out, [1.0, -0.5]);
        assert_eq!(b.clip_action(&[1.0], &mut out), Err(Error::ActionDim { expected: 2, found: 1 }));
        assert!(matches!(
            b.clip_action(&[0.0, f64::NAN], &mut out),
            Err(Error::NonFiniteAction { index: 1, .. })
        ));
    }

    #[test]
    fn contains_and_sample() {
        let b = BoxSpace::uniform(3, -2.0, 1.0);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let mut x = [0.0; 3];
        for _ in 0..100 {
            b.sample(&mut rng, &mut x);
            assert!(b.contains(&x));
        }
        assert!(!b.contains(&[0.0, 0.0]));
        assert!(!b.contains(&[0.0, 0.0, 1.5]));
    }
    use rand::SeedableRng;

    #[test]
    fn an_empty_or_malformed_box_says_which_dimension() {
        assert_eq!(BoxSpace::uniform(2, -1.0, 1.0).defect(), None);
        assert_eq!(BoxSpace::uniform(1, f64::NEG_INFINITY, f64::INFINITY).defect(), None);
        let inverted = BoxSpace { low: vec![-1.0, 2.0], high: vec![1.0, 1.0] };
        assert!(inverted.defect().unwrap().contains("dimension 1 has low 2 and high 1"));
        let nan = BoxSpace { low: vec![f64::NAN], high: vec![1.0] };
        assert!(nan.defect().unwrap().contains("dimension 0"));
        let ragged = BoxSpace { low: vec![0.0], high: vec![1.0, 1.0] };
        assert!(ragged.defect().unwrap().contains("1 lower bounds but 2"));
    }
}
