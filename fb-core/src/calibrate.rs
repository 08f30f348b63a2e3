//! Value calibration from the dataset: an affine correction `alpha Q + beta` of FB's cost value
//! of one policy, fitted on the policy's Bellman equation over dataset transitions, with no
//! environment interaction.
//!
//! For a policy pi and a cost c, the true value satisfies `Q(s, a) = c + gamma Q(s', pi(s'))` on
//! every transition `(s, a, c, s')` (0 after a terminal). FB's prediction `Q_FB` does not (the
//! prototype saw the near cost-free policies' values predicted 4-35 against a true <= 0.3). The
//! calibrated value `alpha Q_FB + beta` satisfies it in least squares when
//!
//! ```text
//! c ~ alpha (Q_FB(s, a) - gamma' Q_FB(s', pi(s'))) + beta (1 - gamma'),   gamma' = gamma (1 - terminal)
//! ```
//!
//! an ordinary regression of the dataset costs on the one-step costs FB's values imply (slope
//! alpha, intercept fitted with the factor `1 - gamma'`). alpha is kept in `[0, 1e3]`: 0 means the
//! implied costs carry no information and the calibrated value is the constant `beta`, the
//! discounted value of the mean cost.

use datasets::Dataset;

use crate::error::{Error, Result};
use crate::model::{Representation, TaskVector};

/// `alpha Q + beta`, and how well the Bellman equation holds before and after.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValueCalibration {
    /// Slope.
    pub alpha: f32,
    /// Offset, in the cost value's units.
    pub beta: f32,
    /// Root-mean-square Bellman residual of the uncalibrated value (cost units per step).
    pub residual_before: f32,
    /// The same of the calibrated value.
    pub residual_after: f32,
}

impl ValueCalibration {
    /// No correction.
    pub const IDENTITY: ValueCalibration =
        ValueCalibration { alpha: 1.0, beta: 0.0, residual_before: f32::NAN, residual_after: f32::NAN };

    /// The calibrated value of `q`.
    pub fn apply(&self, q: f32) -> f32 {
        self.alpha * q + self.beta
    }
}

/// Fits the calibration of the cost value of pi_{z_policy} for `cost` on `data`'s transitions,
/// whose costs are `costs` (one per row, the labels `cost` was inferred from).
pub fn calibrate_value(
    model: &mut dyn Representation,
    data: &Dataset,
    costs: &[f32],
    z_policy: &[f32],
    cost: &TaskVector,
) -> Result<ValueCalibration> {
    let n = data.len();
    if costs.len() != n {
        return Err(Error::Shape { what: "calibration costs", expected: n, found: costs.len() });
    }
    if n < 2 {
        return Err(Error::Config(format!("value calibration needs at least 2 transitions, got {n}")));
    }
    let gamma = f64::from(model.gamma());
    let q = model.q_batch(data.observations(), data.actions(), z_policy, cost)?;
    let mut next_actions = Vec::new();
    model.act_batch(data.next_observations(), z_policy, &mut next_actions)?;
    let q_next = model.q_batch(data.next_observations(), &next_actions, z_policy, cost)?;
    if let Some(i) = costs.iter().position(|c| !c.is_finite()) {
        return Err(Error::Config(format!("calibration cost {i} is {}, expected a finite number", costs[i])));
    }
    if q.iter().chain(&q_next).any(|v| !v.is_finite()) {
        return Err(Error::Config("the model's cost values are not finite; cannot calibrate them".into()));
    }
    // x: the one-step cost FB implies; w: the intercept's factor 1 - gamma'; y: the cost.
    let rows: Vec<(f64, f64, f64)> = (0..n)
        .map(|i| {
            let g = if data.terminals()[i] { 0.0 } else { gamma };
            (f64::from(q[i]) - g * f64::from(q_next[i]), 1.0 - g, f64::from(costs[i]))
        })
        .collect();
    // Least squares in (alpha, beta) for y ~ alpha x + beta w: the 2 x 2 normal equations.
    let (mut sxx, mut sxw, mut sww, mut sxy, mut swy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for &(x, w, y) in &rows {
        sxx += x * x;
        sxw += x * w;
        sww += w * w;
        sxy += x * y;
        swy += w * y;
    }
    let det = sxx * sww - sxw * sxw;
    let slope = if det.abs() > 1e-12 * (sxx * sww).max(1e-300) { (sxy * sww - swy * sxw) / det } else { 0.0 };
    let alpha = if slope.is_finite() { slope.clamp(0.0, 1e3) } else { 0.0 };
    // The intercept given alpha (the exact least-squares one when alpha was not clamped).
    let beta = if sww > 0.0 { (swy - alpha * sxw) / sww } else { 0.0 };
    let rms = |a: f64, b: f64| {
        (rows.iter().map(|&(x, w, y)| (a * x + b * w - y).powi(2)).sum::<f64>() / n as f64).sqrt() as f32
    };
    Ok(ValueCalibration {
        alpha: alpha as f32,
        beta: beta as f32,
        residual_before: rms(1.0, 0.0),
        residual_after: rms(alpha, beta),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in whose value of every policy is `(f(s) - 5) / 2` for a known `f`: the true value
    /// of the costs `f(s) - gamma f(s')`, so the calibration must find alpha 2 and beta 5.
    #[derive(Clone)]
    struct Scaled;

    fn f(s: f32) -> f32 {
        10.0 * (3.0 * s).sin() + s
    }

    impl Representation for Scaled {
        fn name(&self) -> &'static str {
            "scaled"
        }
        fn clone_boxed(&self) -> Box<dyn Representation> {
            Box::new(self.clone())
        }
        fn obs_dim(&self) -> usize {
            1
        }
        fn act_dim(&self) -> usize {
            1
        }
        fn z_dim(&self) -> usize {
            2
        }
        fn gamma(&self) -> f32 {
            0.9
        }
        fn infer_z(&mut self, _: &[f32], _: &[f32]) -> Result<TaskVector> {
            Ok(TaskVector::from_raw(vec![1.0, 0.0], 0.0, 0.9))
        }
        fn embed_backward(&mut self, next_obs: &[f32]) -> Result<Vec<f32>> {
            Ok(next_obs.iter().flat_map(|&s| [s, 0.0]).collect())
        }
        fn act_batch(&mut self, obs: &[f32], _: &[f32], actions: &mut Vec<f32>) -> Result<()> {
            actions.clear();
            actions.resize(obs.len(), 0.0);
            Ok(())
        }
        fn q_batch(&mut self, obs: &[f32], _: &[f32], _: &[f32], _: &TaskVector) -> Result<Vec<f32>> {
            Ok(obs.iter().map(|&s| (f(s) - 5.0) / 2.0).collect())
        }
    }

    #[test]
    fn an_affinely_wrong_value_is_recovered_and_terminals_cut_the_bootstrap() {
        let mut data = Dataset::new(1, 1);
        let mut costs = Vec::new();
        for i in 0..200 {
            let (s, s2) = (i as f64 * 0.05, i as f64 * 0.05 + 0.05);
            let terminal = i % 50 == 49;
            let next = if terminal { 0.0 } else { 0.9 * f64::from(f(s2 as f32)) };
            costs.push((f64::from(f(s as f32)) - next) as f32);
            data.push(&[s], &[0.0], &[s2], 0.0, 0.0, terminal, false);
        }
        let task = TaskVector::from_raw(vec![1.0, 0.0], 0.0, 0.9);
        let c = calibrate_value(&mut Scaled, &data, &costs, &[1.0, 0.0], &task).unwrap();
        assert!((c.alpha - 2.0).abs() < 1e-3 && (c.beta - 5.0).abs() < 1e-2, "{c:?}");
        assert!(c.residual_after < 1e-3 && c.residual_before > 1.0, "{c:?}");
        assert!((c.apply(1.0) - 7.0).abs() < 1e-2);
        // Costs unrelated to the value: the slope is clamped at 0 or small, and the wrong-length
        // and too-short inputs are errors.
        let flat = vec![0.3f32; 200];
        let c = calibrate_value(&mut Scaled, &data, &flat, &[1.0, 0.0], &task).unwrap();
        assert!(c.alpha.abs() < 0.05 && c.residual_after <= c.residual_before, "{c:?}");
        assert!(calibrate_value(&mut Scaled, &data, &flat[..10], &[1.0, 0.0], &task).is_err());
        assert!(calibrate_value(&mut Scaled, &data.rows(0..1), &flat[..1], &[1.0, 0.0], &task).is_err());
        let mut nan = flat.clone();
        nan[3] = f32::NAN;
        let err = calibrate_value(&mut Scaled, &data, &nan, &[1.0, 0.0], &task).unwrap_err();
        assert!(err.to_string().contains("calibration cost 3"), "{err}");
    }
}
