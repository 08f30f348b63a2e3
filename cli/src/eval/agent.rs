//! A pre-trained representation with the task vectors it infers for the test-time task, and
//! the dataset rows the calibrated variants are fitted on.

use datasets::{Dataset, Relabelled};
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use fb_core::{calibrate_value, Representation, TaskVector, ValueCalibration};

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
    pub fn new(
        mut model: Box<dyn Representation>,
        data: &Dataset,
        labels: &Relabelled,
    ) -> anyhow::Result<Self> {
        let sample = INFERENCE_ROWS.min(data.len());
        let next = &data.next_observations()[..sample * data.obs_dim()];
        let reward = model.infer_z(next, &labels.rewards[..sample])?;
        let cost = model.infer_z(next, &labels.costs[..sample])?;
        let name = model.name();
        Ok(Agent { id: agent_id(name), name, model, reward, cost })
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
