//! A pre-trained representation with the task vectors it infers for the test-time task, and
//! the dataset rows the calibrated variants are fitted on.

use datasets::{Dataset, Relabelled};
use fb_core::{Representation, TaskVector};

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
/// value correction on them).
pub struct CalibrationRows {
    /// The transitions.
    pub data: Dataset,
    /// Their costs under the test-time constraint.
    pub costs: Vec<f32>,
}
