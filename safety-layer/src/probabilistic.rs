//! The probabilistic safety layer (Roza et al.): the chance constraint
//! `c_i + h_i + mu_i^T x + kappa_i std_i(x) <= C_i - margin`, projected exactly.

use envs::{BoundConstraint, BoxSpace, Transition};
use statrs::distribution::{ContinuousCDF, Normal};

use crate::chance::{project_chance, ChanceConstraint};
use crate::ensemble::{SpreadForm, UncertainCostModel};
use crate::error::{Error, Result};
use crate::filter::{check_input, check_setup, count, FilterOutcome, FilterStats, SafetyFilter};

/// `PhiInv(p)`, the standard normal quantile, for `p` in `[0.5, 1)` (the chance set is convex
/// only for `p >= 0.5`); an error otherwise.
pub fn normal_quantile(p: f64) -> Result<f64> {
    if !(0.5..1.0).contains(&p) {
        return Err(Error::Config(format!(
            "confidence p = {p}: expected a value in [0.5, 1) (below 0.5 the chance set is not convex)"
        )));
    }
    let normal = Normal::new(0.0, 1.0).map_err(|e| Error::Config(e.to_string()))?;
    Ok(normal.inverse_cdf(p))
}

/// Enforces `P(c_i(s') <= C_i - margin) >= p` under the ensemble's Gaussian predictive model:
/// the mean prediction plus `kappa_i` standard deviations of the spread ([`SpreadForm`]) must
/// stay below the bound, with `kappa_i = PhiInv(p)` unless recalibrated
/// ([`ProbabilisticLayer::with_kappa`], see [`crate::calibration`]).
#[derive(Clone, Debug)]
pub struct ProbabilisticLayer<M> {
    model: M,
    constraint: BoundConstraint,
    bounds: Vec<f64>,
    margin: f64,
    space: BoxSpace,
    form: SpreadForm,
    p: f64,
    kappa: Vec<f64>,
    stats: FilterStats,
    signals: Vec<f64>,
}

impl<M: UncertainCostModel> ProbabilisticLayer<M> {
    /// A layer at confidence `p` in `[0.5, 1)` with the given spread form.
    pub fn new(
        model: M,
        constraint: BoundConstraint,
        space: BoxSpace,
        margin: f64,
        p: f64,
        form: SpreadForm,
    ) -> Result<Self> {
        let bounds = check_setup(&model, &constraint, &space, margin)?;
        let kappa = vec![normal_quantile(p)?; bounds.len()];
        let k = bounds.len();
        Ok(ProbabilisticLayer {
            model,
            constraint,
            bounds,
            margin,
            space,
            form,
            p,
            kappa,
            stats: FilterStats::default(),
            signals: vec![0.0; k],
        })
    }

    /// Replaces the per-constraint quantile multipliers (a recalibration); each must be >= 0.
    pub fn with_kappa(mut self, kappa: Vec<f64>) -> Result<Self> {
        if kappa.len() != self.bounds.len() {
            return Err(Error::Shape {
                what: "quantile multipliers",
                expected: self.bounds.len(),
                found: kappa.len(),
            });
        }
        if let Some(k) = kappa.iter().find(|k| !(k.is_finite() && **k >= 0.0)) {
            return Err(Error::Config(format!("quantile multiplier {k} must be finite and >= 0")));
        }
        self.kappa = kappa;
        Ok(self)
    }

    /// The confidence level.
    pub fn p(&self) -> f64 {
        self.p
    }

    /// The quantile multipliers in use.
    pub fn kappa(&self) -> &[f64] {
        &self.kappa
    }

    /// The cost model.
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }
}

impl<M: UncertainCostModel> SafetyFilter for ProbabilisticLayer<M> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> Result<FilterOutcome> {
        check_input(&self.space, &self.constraint, obs, action)?;
        self.constraint.signals_into(&Transition { obs, action, next_obs: obs }, &mut self.signals);
        let lin = self.model.linearise_uncertain(obs, &self.signals)?;
        let n = self.space.dim();
        let cons: Vec<ChanceConstraint> = (0..self.bounds.len())
            .map(|i| ChanceConstraint {
                mu: lin.mean.g[i * n..(i + 1) * n].to_vec(),
                b: self.bounds[i] - self.margin - lin.mean.c[i] - lin.mean.h[i],
                kappa: self.kappa[i],
                spread: lin.spread(i, self.form),
            })
            .collect();
        let proj = project_chance(action, &cons, &self.space.low, &self.space.high);
        let intervened = proj.x.iter().zip(action).any(|(a, b)| (a - b).abs() > 1e-12);
        count(&mut self.stats, intervened, proj.feasible);
        let offset = |i: usize| lin.mean.c[i] + lin.mean.h[i];
        let bound = |x: &[f64]| -> Vec<f64> {
            cons.iter().enumerate().map(|(i, c)| offset(i) + c.value(x)).collect()
        };
        Ok(FilterOutcome {
            predicted_before: lin.mean.predict(action),
            predicted_after: lin.mean.predict(&proj.x),
            bound_before: bound(action),
            bound_after: bound(&proj.x),
            action: proj.x,
            intervened,
            feasible: proj.feasible,
        })
    }

    fn stats(&self) -> FilterStats {
        self.stats
    }
}
