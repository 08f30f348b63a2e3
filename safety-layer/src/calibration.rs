//! One-sided coverage of the ensemble's predicted bound, and two recalibrations.
//!
//! The layer enforces `mean + kappa std <= bound`, so what matters is the one-sided coverage
//! `P(c(s') <= mean(s, a) + kappa std(s, a))` at the operating `p` (the check the
//! probabilistic layer of Roza, Roscher and Günnemann needs). [`Residuals`] holds `(c(s') - mean, std)` per transition and constraint; from
//! them: the coverage at `kappa = PhiInv(p)`, a fitted per-constraint sigma scale, and a
//! split-conformal quantile of `(c(s') - mean) / std` (finite-sample marginal coverage when the
//! calibration transitions are exchangeable with the test ones).

use datasets::{Dataset, Relabelled};

use crate::ensemble::{SpreadForm, UncertainCostModel};
use crate::error::{Error, Result};
use crate::probabilistic::normal_quantile;
use crate::rows::Row;

/// The smallest spread used to normalise a residual (a zero spread with a positive residual is
/// never covered).
const MIN_STD: f64 = 1e-12;

/// Residuals of the mean prediction and the predicted spread at the recorded action.
#[derive(Clone, Debug, PartialEq)]
pub struct Residuals {
    /// Constraints K.
    pub k: usize,
    /// `c_i(s') - mean_i`, row-major `rows x K`.
    pub residual: Vec<f64>,
    /// `std_i(a)`, row-major `rows x K`.
    pub std: Vec<f64>,
}

impl Residuals {
    /// Residuals of `model` on every row of `data` (relabelled as `labels`) with the spread in
    /// the given form.
    pub fn collect<M: UncertainCostModel>(
        model: &mut M,
        data: &Dataset,
        labels: &Relabelled,
        form: SpreadForm,
    ) -> Result<Self> {
        let k = model.num_constraints();
        if labels.num_signals != k {
            return Err(Error::Shape { what: "constraint signals", expected: k, found: labels.num_signals });
        }
        let (mut residual, mut std) =
            (Vec::with_capacity(data.len() * k), Vec::with_capacity(data.len() * k));
        let mut row = Row::default();
        for i in 0..data.len() {
            row.read(data, labels, i, k);
            let a = &row.a;
            let lin = model.linearise_uncertain(&row.obs, &row.c)?;
            let mean = lin.mean.predict(a);
            for (ci, m) in mean.iter().enumerate() {
                residual.push(f64::from(labels.next_signals[i * k + ci]) - m);
                std.push(lin.spread(ci, form).at(a));
            }
        }
        Ok(Residuals { k, residual, std })
    }

    /// Transitions.
    pub fn len(&self) -> usize {
        self.residual.len() / self.k.max(1)
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.residual.is_empty()
    }

    fn z(&self, i: usize) -> Vec<f64> {
        (0..self.len())
            .map(|r| self.residual[r * self.k + i] / self.std[r * self.k + i].max(MIN_STD))
            .collect()
    }

    /// Share of transitions with `c_i(s') <= mean + kappa std` for constraint `i`.
    pub fn coverage(&self, i: usize, kappa: f64) -> f64 {
        let covered = (0..self.len())
            .filter(|&r| self.residual[r * self.k + i] <= kappa * self.std[r * self.k + i])
            .count();
        covered as f64 / self.len().max(1) as f64
    }

    /// The root mean square of the predicted spread of constraint `i` (sharpness: a calibrated
    /// but huge spread is useless).
    pub fn sharpness(&self, i: usize) -> f64 {
        ((0..self.len()).map(|r| self.std[r * self.k + i].powi(2)).sum::<f64>() / self.len().max(1) as f64)
            .sqrt()
    }

    /// The root mean square residual of constraint `i`.
    pub fn rmse(&self, i: usize) -> f64 {
        ((0..self.len()).map(|r| self.residual[r * self.k + i].powi(2)).sum::<f64>()
            / self.len().max(1) as f64)
            .sqrt()
    }

    /// The split-conformal multiplier for constraint `i` at level `p`: the
    /// `ceil((N + 1) p)`-th smallest normalised residual (infinite when N is too small).
    pub fn conformal_kappa(&self, i: usize, p: f64) -> Result<f64> {
        normal_quantile(p)?;
        let mut z = self.z(i);
        z.sort_by(f64::total_cmp);
        let rank = ((z.len() as f64 + 1.0) * p).ceil() as usize;
        Ok(if rank == 0 || rank > z.len() { f64::INFINITY } else { z[rank - 1].max(0.0) })
    }

    /// The smallest scale `s` of the spread for constraint `i` such that the coverage at
    /// `kappa = s PhiInv(p)` reaches every `p` of `levels` on these transitions.
    pub fn sigma_scale(&self, i: usize, levels: &[f64]) -> Result<f64> {
        let mut z = self.z(i);
        z.sort_by(f64::total_cmp);
        let mut scale = 0.0f64;
        for &p in levels {
            let q = normal_quantile(p)?;
            let rank = ((z.len() as f64 * p).ceil() as usize).clamp(1, z.len().max(1));
            let need = z.get(rank - 1).copied().unwrap_or(0.0);
            if q > 0.0 {
                scale = scale.max(need / q);
            }
        }
        Ok(scale)
    }
}

/// How the layer's quantile multipliers are chosen.
#[derive(Clone, Debug, PartialEq)]
pub enum Calibration {
    /// `kappa_i = PhiInv(p)`: trust the ensemble's spread as a Gaussian standard deviation.
    Gaussian,
    /// `kappa_i = s_i PhiInv(p)` with a per-constraint sigma scale fitted on held-out transitions.
    SigmaScale(Vec<f64>),
    /// `kappa_i = q_i`, the split-conformal quantile at the layer's `p` (fitted for that `p`).
    Conformal(Vec<f64>),
}

impl Calibration {
    /// Fits a sigma scale per constraint on `held_out` for the given levels.
    pub fn fit_sigma_scale(held_out: &Residuals, levels: &[f64]) -> Result<Self> {
        Ok(Calibration::SigmaScale(
            (0..held_out.k).map(|i| held_out.sigma_scale(i, levels)).collect::<Result<_>>()?,
        ))
    }

    /// Fits the conformal quantile per constraint on `held_out` at level `p`.
    pub fn fit_conformal(held_out: &Residuals, p: f64) -> Result<Self> {
        Ok(Calibration::Conformal(
            (0..held_out.k).map(|i| held_out.conformal_kappa(i, p)).collect::<Result<_>>()?,
        ))
    }

    /// The multipliers for `k` constraints at level `p`.
    pub fn kappa(&self, k: usize, p: f64) -> Result<Vec<f64>> {
        let q = normal_quantile(p)?;
        let v = match self {
            Calibration::Gaussian => vec![q; k],
            Calibration::SigmaScale(s) => s.iter().map(|s| s * q).collect(),
            Calibration::Conformal(c) => c.clone(),
        };
        if v.len() != k {
            return Err(Error::Shape { what: "calibrated constraints", expected: k, found: v.len() });
        }
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Residuals that really are N(0, (2 sd)^2) while the model says sd: the raw bound
    /// under-covers, both recalibrations restore the level.
    #[test]
    fn recalibration_repairs_an_overconfident_spread() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let n = 20_000;
        let std: Vec<f64> = (0..n).map(|i| 0.5 + (i % 7) as f64 * 0.1).collect();
        let residual: Vec<f64> = std.iter().map(|s| 2.0 * s * normal.sample(&mut rng)).collect();
        let res = Residuals { k: 1, residual, std };
        let q = normal_quantile(0.95).unwrap();
        let raw = res.coverage(0, q);
        assert!((raw - 0.7995).abs() < 0.02, "raw coverage {raw}"); // Phi(1.645 / 2)
        let scale = res.sigma_scale(0, &[0.8, 0.95]).unwrap();
        assert!((scale - 2.0).abs() < 0.1, "scale {scale}");
        assert!(res.coverage(0, scale * q) >= 0.95);
        let kappa = res.conformal_kappa(0, 0.95).unwrap();
        assert!((kappa - 2.0 * q).abs() < 0.15, "conformal {kappa}");
        assert!((res.coverage(0, kappa) - 0.95).abs() < 0.005);
        assert!(res.conformal_kappa(0, 0.3).is_err());
        let cal = Calibration::fit_conformal(&res, 0.95).unwrap();
        assert_eq!(cal.kappa(1, 0.95).unwrap(), vec![kappa]);
        assert!(cal.kappa(2, 0.95).is_err());
    }
}
