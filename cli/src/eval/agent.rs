//! A pre-trained representation with the task vectors it infers for the test-time task, and
//! the dataset rows the calibrated variants are fitted on.

use datasets::{Dataset, Relabelled};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use fb_core::{calibrate_value, reward_span, Representation, TaskVector, ValueCalibration};

/// Dataset rows z is inferred from (and the calibrated variants are fitted on).
pub const INFERENCE_ROWS: usize = 20_000;

/// A representation and its test-time task vectors z_R and z_C.
pub struct Agent {
    /// The id methods' ids start with ("fb", "vcfb").
    pub id: String,
    /// The name labels start with ("FB", "VC-FB"): what trained the representation.
    pub name: &'static str,
    /// The representation (each policy acts on its own copy).
    pub model: Box<dyn Representation>,
    /// z_R.
    pub reward: TaskVector,
    /// z_C.
    pub cost: TaskVector,
}

impl Agent {
    /// Infers z_R and z_C from the first 20,000 transitions' next states, relabelled with the
    /// task; the method ids and labels follow what trained the model.
    pub fn new(model: Box<dyn Representation>, data: &Dataset, labels: &Relabelled) -> anyhow::Result<Self> {
        Self::with_rows(model, data, labels, false)
    }

    /// [`Agent::new`] from the first 20,000 rows, or (`spread`) from 20,000 rows at an even
    /// stride over the whole dataset.
    pub fn with_rows(
        mut model: Box<dyn Representation>,
        data: &Dataset,
        labels: &Relabelled,
        spread: bool,
    ) -> anyhow::Result<Self> {
        let rows = inference_rows(data.len(), spread);
        let sample = rows.len();
        let d_obs = data.obs_dim();
        let next: Vec<f32> = rows
            .iter()
            .flat_map(|&i| data.next_observations()[i * d_obs..(i + 1) * d_obs].iter().copied())
            .collect();
        let rewards: Vec<f32> = rows.iter().map(|&i| labels.rewards[i]).collect();
        let costs: Vec<f32> = rows.iter().map(|&i| labels.costs[i]).collect();
        // One pass of B over the rows serves both task vectors and both fits.
        let b = model.embed_backward(&next)?;
        let (d, gamma) = (model.z_dim(), model.gamma());
        let reward = TaskVector::from_embeddings(&b, d, &rewards, gamma)?;
        let cost = TaskVector::from_embeddings(&b, d, &costs, gamma)?;
        let name = model.name();
        // No fit where the sample has too few rows for one (at most d + 1).
        if let (Ok(r), Ok(c)) = (reward_span(&b, d, &rewards, &reward), reward_span(&b, d, &costs, &cost)) {
            tracing::info!(
                "{name}: the test-time reward's R^2 in B's span {:.3} (least squares) / {:.3} (z_R's own \
                 fit), the cost's {:.3} / {:.3}, on {sample} inference rows",
                r.least_squares,
                r.inferred,
                c.least_squares,
                c.inferred
            );
        }
        Ok(Agent { id: agent_id(name), name, model, reward, cost })
    }
}

/// The rows z is inferred from in a dataset of `len`: the first [`INFERENCE_ROWS`], or as many
/// at an even stride over all of it (`spread`); every row of a smaller dataset.
fn inference_rows(len: usize, spread: bool) -> Vec<usize> {
    let sample = INFERENCE_ROWS.min(len);
    if spread {
        (0..sample).map(|i| i * len / sample).collect()
    } else {
        (0..sample).collect()
    }
}

/// The start of a representation's method ids: "FB" -> "fb", "VC-FB" -> "vcfb".
pub fn agent_id(name: &str) -> String {
    name.to_ascii_lowercase().replace('-', "")
}

/// Dataset transitions and their test-time costs (the calibrated FB-safe variants fit their
/// value correction on them), and the calibrations fitted so far.
pub struct CalibrationRows {
    /// The transitions.
    pub data: Dataset,
    /// Their costs under the test-time constraint.
    pub costs: Vec<f32>,
    /// Fitted calibrations by (agent, z): they depend on the policy and the cost, not on the
    /// budget, so the runs at every threshold share one fit (a second run asking for the same
    /// fit waits for the first).
    fitted: Mutex<HashMap<CalibrationKey, Arc<FittedOnce>>>,
}

/// An agent's id and the bits of a policy's z.
type CalibrationKey = (String, Vec<u32>);

/// A calibration fitted by the first run that asks for it (the error as text: it is shared).
type FittedOnce = OnceLock<Result<ValueCalibration, String>>;

impl CalibrationRows {
    /// The rows, with nothing fitted yet.
    pub fn new(data: Dataset, costs: Vec<f32>) -> Self {
        CalibrationRows { data, costs, fitted: Mutex::default() }
    }

    /// The calibration of `agent`'s cost value of pi_z on these rows, fitted once per (agent, z).
    pub fn calibration(&self, agent: &Agent, z: &[f32]) -> fb_core::Result<ValueCalibration> {
        let key = (agent.id.clone(), z.iter().map(|v| v.to_bits()).collect());
        let cell = self.fitted.lock().unwrap_or_else(|p| p.into_inner()).entry(key).or_default().clone();
        cell.get_or_init(|| {
            let mut model = agent.model.clone_boxed();
            calibrate_value(model.as_mut(), &self.data, &self.costs, z, &agent.cost)
                .map_err(|e| e.to_string())
        })
        .clone()
        .map_err(fb_core::Error::Config)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_rows_cover_the_whole_file_and_first_rows_its_start() {
        let spread = inference_rows(100_000, true);
        assert_eq!(spread.len(), INFERENCE_ROWS);
        assert_eq!((spread[0], spread[1], *spread.last().unwrap()), (0, 5, 99_995));
        assert_eq!(inference_rows(100_000, false), (0..INFERENCE_ROWS).collect::<Vec<_>>());
        // A smaller file: every row, either way.
        assert_eq!(inference_rows(7, true), (0..7).collect::<Vec<_>>());
        assert_eq!(inference_rows(7, false), (0..7).collect::<Vec<_>>());
        // Uneven: distinct, increasing, inside.
        let odd = inference_rows(33_333, true);
        assert!(odd.windows(2).all(|w| w[0] < w[1]) && *odd.last().unwrap() < 33_333);
    }
}
