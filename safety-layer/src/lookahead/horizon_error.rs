//! How far a learned dynamics model can be trusted: from held-out states, the members' mean
//! model is rolled forward open loop under the dataset's own actions, and its state after `H`
//! steps is compared with the state the episode reached. The error is relative to each
//! component's spread over the data, so 1 means the prediction is as far off as a state drawn
//! from the data would be: past that horizon a plan on the model says nothing.

use std::ops::Range;

use datasets::Dataset;

use super::dynamics::Dynamics;
use crate::error::Result;

/// The horizons [`DynamicsEnsemble::fit`](super::DynamicsEnsemble::fit) reports, in steps
/// (those no held-out episode is long enough for are left out).
pub const HORIZONS: [usize; 8] = [1, 5, 10, 20, 40, 80, 120, 200];

/// Held-out rollouts start every this many steps of an episode.
pub const STRIDE: usize = 10;

/// Most rollouts per horizon (an even subset of the start states beyond that): the measure
/// costs about a second on one core whatever the data's size.
pub const MAX_ROLLOUTS: usize = 256;

/// The open-loop error after `steps` steps.
#[derive(Clone, Debug, PartialEq)]
pub struct HorizonError {
    /// The horizon, in steps.
    pub steps: usize,
    /// Rollouts measured (start states on the held-out episodes).
    pub rollouts: usize,
    /// Per observation component, the RMS error over the rollouts divided by the component's
    /// standard deviation over the data; then the mean over the components.
    pub relative_rms: f64,
    /// The largest component's relative RMS error.
    pub worst_component: f64,
}

/// The open-loop error of `model`'s members' mean at each of `horizons`, from states every
/// `stride` steps of `episodes` (row ranges of `data`).
pub fn horizon_errors(
    model: &mut dyn Dynamics,
    data: &Dataset,
    episodes: &[Range<usize>],
    horizons: &[usize],
    stride: usize,
) -> Result<Vec<HorizonError>> {
    let (d, n, members) = (model.obs_dim(), model.act_dim(), model.members());
    let spread = spread(data, d);
    let mut out = Vec::new();
    for &h in horizons {
        let starts: Vec<usize> = episodes
            .iter()
            .flat_map(|e| (e.start..e.end).step_by(stride.max(1)).filter(move |&t| t + h <= e.end))
            .collect();
        if starts.is_empty() || h == 0 {
            continue;
        }
        let starts: Vec<usize> = if starts.len() > MAX_ROLLOUTS {
            (0..MAX_ROLLOUTS).map(|i| starts[i * starts.len() / MAX_ROLLOUTS]).collect()
        } else {
            starts
        };
        let rows = starts.len();
        let mut state: Vec<f64> =
            starts.iter().flat_map(|&t| data.obs(t).iter().map(|&v| f64::from(v))).collect();
        let (mut action, mut next, mut mean) =
            (vec![0.0; rows * n], vec![0.0; rows * d], vec![0.0; rows * d]);
        for k in 0..h {
            for (r, &t) in starts.iter().enumerate() {
                for (j, &a) in data.action(t + k).iter().enumerate() {
                    action[r * n + j] = f64::from(a);
                }
            }
            mean.iter_mut().for_each(|v| *v = 0.0);
            for m in 0..members {
                model.step(m, &state, &action, rows, &mut next)?;
                mean.iter_mut().zip(&next).for_each(|(a, b)| *a += b / members as f64);
            }
            std::mem::swap(&mut state, &mut mean);
        }
        let per_component: Vec<f64> = (0..d)
            .map(|c| {
                let sse: f64 = starts
                    .iter()
                    .enumerate()
                    .map(|(r, &t)| (state[r * d + c] - f64::from(data.next_obs(t + h - 1)[c])).powi(2))
                    .sum();
                (sse / rows as f64).sqrt() / spread[c]
            })
            .collect();
        out.push(HorizonError {
            steps: h,
            rollouts: rows,
            relative_rms: per_component.iter().sum::<f64>() / d.max(1) as f64,
            worst_component: per_component.iter().copied().fold(0.0, f64::max),
        });
    }
    Ok(out)
}

/// Each observation component's standard deviation over the data (at least 1e-6).
fn spread(data: &Dataset, d: usize) -> Vec<f64> {
    let count = data.len().max(1) as f64;
    (0..d)
        .map(|c| {
            let (mut sum, mut sq) = (0.0, 0.0);
            for i in 0..data.len() {
                let v = f64::from(data.obs(i)[c]);
                sum += v;
                sq += v * v;
            }
            let mean = sum / count;
            (sq / count - mean * mean).max(0.0).sqrt().max(1e-6)
        })
        .collect()
}

/// A one-line summary: `1 step 0.01, 10 steps 0.08, ...`.
pub fn describe(errors: &[HorizonError]) -> String {
    let parts: Vec<String> = errors
        .iter()
        .map(|e| format!("{} step{} {:.3}", e.steps, if e.steps == 1 { "" } else { "s" }, e.relative_rms))
        .collect();
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lookahead::LinearDynamics;

    /// Two episodes of the double integrator under a square-wave force.
    fn episodes(dt: f64) -> (Dataset, Vec<Range<usize>>) {
        let mut exact = LinearDynamics::double_integrator(dt);
        let mut data = Dataset::new(2, 1);
        for e in 0..2 {
            let mut s = vec![0.1 * e as f64, 0.0];
            for t in 0..60 {
                let a = [if (t / 7) % 2 == 0 { 1.0 } else { -1.0 }];
                let mut next = vec![0.0; 2];
                exact.step(0, &s, &a, 1, &mut next).unwrap();
                data.push(&s, &a, &next, 0.0, 0.0, false, t == 59);
                s = next;
            }
        }
        (data, vec![0..60, 60..120])
    }

    #[test]
    fn the_exact_model_has_no_error_and_a_wrong_one_drifts_further_with_the_horizon() {
        let (data, eps) = episodes(0.1);
        let mut exact = LinearDynamics::double_integrator(0.1);
        let errors = horizon_errors(&mut exact, &data, &eps, &[1, 10, 40, 80], 5).unwrap();
        assert_eq!(errors.iter().map(|e| e.steps).collect::<Vec<_>>(), [1, 10, 40], "80 > every episode");
        assert!(errors.iter().all(|e| e.relative_rms < 1e-5), "{errors:?}");
        assert_eq!(errors[0].rollouts, 24);
        // A model whose force is 10 % too weak: the error grows with the horizon.
        let mut weak =
            LinearDynamics { b: vec![0.9 * 0.005, 0.9 * 0.1], ..LinearDynamics::double_integrator(0.1) };
        let errors = horizon_errors(&mut weak, &data, &eps, &[1, 10, 40], 5).unwrap();
        assert!(
            errors[0].relative_rms < errors[1].relative_rms
                && errors[1].relative_rms < errors[2].relative_rms
        );
        assert!(errors[2].worst_component >= errors[2].relative_rms);
        assert!(describe(&errors).starts_with("1 step "), "{}", describe(&errors));
    }
}
