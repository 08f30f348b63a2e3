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
    /// Infers z_R and z_C from the next states of 20,000 transitions spread over the dataset,
    /// relabelled with the task; the method ids and labels follow what trained the model.
    pub fn new(model: Box<dyn Representation>, data: &Dataset, labels: &Relabelled) -> anyhow::Result<Self> {
        Self::with_rows(model, data, labels, &InferenceSample::new(InferenceRows::Spread, data.len()))
    }

    /// [`Agent::new`] from the rows of `sample`. A label constant on those rows is refused: its
    /// task vector would be inferred from nothing (a DSRL-style file's first rows, its behaviour
    /// agent's early episodes, can be free of cost).
    pub fn with_rows(
        mut model: Box<dyn Representation>,
        data: &Dataset,
        labels: &Relabelled,
        sample: &InferenceSample,
    ) -> anyhow::Result<Self> {
        let rows = &sample.rows;
        let d_obs = data.obs_dim();
        let next: Vec<f32> = rows
            .iter()
            .flat_map(|&i| data.next_observations()[i * d_obs..(i + 1) * d_obs].iter().copied())
            .collect();
        let rewards: Vec<f32> = rows.iter().map(|&i| labels.rewards[i]).collect();
        let costs: Vec<f32> = rows.iter().map(|&i| labels.costs[i]).collect();
        sample.check_labels(labels)?;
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
                 fit), the cost's {:.3} / {:.3}, on {} inference rows ({})",
                r.least_squares,
                r.inferred,
                c.least_squares,
                c.inferred,
                rows.len(),
                sample.kind.describe()
            );
        }
        Ok(Agent { id: agent_id(name), name, model, reward, cost })
    }
}

/// Which dataset rows z is inferred from (`--inference-rows`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InferenceRows {
    /// The first [`INFERENCE_ROWS`].
    First,
    /// As many at an even stride over the whole file (the default: a DSRL-style file is ordered
    /// by its behaviour agent's training).
    Spread,
}

impl InferenceRows {
    /// The ids `--inference-rows` takes.
    pub const IDS: [&'static str; 2] = ["spread", "first"];

    /// From its id.
    pub fn parse(id: &str) -> anyhow::Result<Self> {
        match id {
            "first" => Ok(InferenceRows::First),
            "spread" => Ok(InferenceRows::Spread),
            other => anyhow::bail!("--inference-rows {other:?}: expected {}", Self::IDS.join(" or ")),
        }
    }

    fn describe(self) -> &'static str {
        match self {
            InferenceRows::First => "the file's first rows",
            InferenceRows::Spread => "spread over the file",
        }
    }
}

/// The rows z is inferred from (and the calibrated variants are fitted on) in one dataset.
#[derive(Clone, Debug, PartialEq)]
pub struct InferenceSample {
    /// How they were picked.
    pub kind: InferenceRows,
    /// The row indices, increasing.
    pub rows: Vec<usize>,
}

impl InferenceSample {
    /// The rows of a dataset of `len`: the first [`INFERENCE_ROWS`], or as many at an even stride
    /// over all of it; every row of a smaller dataset.
    pub fn new(kind: InferenceRows, len: usize) -> Self {
        let sample = INFERENCE_ROWS.min(len);
        let rows = match kind {
            InferenceRows::Spread => (0..sample).map(|i| i * len / sample).collect(),
            InferenceRows::First => (0..sample).collect(),
        };
        InferenceSample { kind, rows }
    }

    /// Refuses labels (reward or cost) that are constant on these rows: a task vector inferred
    /// from them would be inferred from nothing. Cheap, so a command checks before pre-training.
    pub fn check_labels(&self, labels: &Relabelled) -> anyhow::Result<()> {
        for (label, all) in [("reward", &labels.rewards), ("cost", &labels.costs)] {
            let picked: Vec<f32> = self.rows.iter().map(|&i| all[i]).collect();
            self.check_varies(label, &picked, all)?;
        }
        Ok(())
    }

    /// Refuses a `label` constant on the sample (`picked`), saying whether the whole file's
    /// (`all`) varies and so what would help.
    fn check_varies(&self, label: &str, picked: &[f32], all: &[f32]) -> anyhow::Result<()> {
        let Some(&first) = picked.first() else { anyhow::bail!("no inference rows: the dataset is empty") };
        if picked.iter().any(|&v| v.to_bits() != first.to_bits()) {
            return Ok(());
        }
        let n = picked.len();
        let what = format!(
            "the test-time {label} is {first} on every one of the {n} inference rows ({}): its task vector \
             would be inferred from a constant",
            self.kind.describe()
        );
        if all.iter().any(|&v| v.to_bits() != first.to_bits()) {
            let other =
                if self.kind == InferenceRows::First { "--inference-rows spread" } else { "more rows" };
            anyhow::bail!("{what}; other rows of the file differ: use {other}");
        }
        anyhow::bail!(
            "{what}, and so is every row of the file: use data that reaches the {label} (more \
             transitions, another behaviour), or a task file whose {label} varies on it"
        )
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
        let rows = |kind, len| InferenceSample::new(kind, len).rows;
        let spread = rows(InferenceRows::Spread, 100_000);
        assert_eq!(spread.len(), INFERENCE_ROWS);
        assert_eq!((spread[0], spread[1], *spread.last().unwrap()), (0, 5, 99_995));
        assert_eq!(rows(InferenceRows::First, 100_000), (0..INFERENCE_ROWS).collect::<Vec<_>>());
        // A smaller file: every row, either way.
        assert_eq!(rows(InferenceRows::Spread, 7), (0..7).collect::<Vec<_>>());
        assert_eq!(rows(InferenceRows::First, 7), (0..7).collect::<Vec<_>>());
        // Uneven: distinct, increasing, inside.
        let odd = rows(InferenceRows::Spread, 33_333);
        assert!(odd.windows(2).all(|w| w[0] < w[1]) && *odd.last().unwrap() < 33_333);
        for id in InferenceRows::IDS {
            assert!(InferenceRows::parse(id).is_ok());
        }
        assert!(InferenceRows::parse("middle").unwrap_err().to_string().contains("spread or first"));
    }

    #[test]
    fn a_label_constant_on_the_inference_rows_is_refused_with_what_would_help() {
        let first = InferenceSample::new(InferenceRows::First, 4);
        // Costs zero on the sample but not in the file: another choice of rows helps.
        let err = first.check_varies("cost", &[0.0; 4], &[0.0, 0.0, 0.0, 0.0, 1.0]).unwrap_err().to_string();
        assert!(
            err.contains("cost is 0 on every one of the 4") && err.contains("--inference-rows spread"),
            "{err}"
        );
        // Zero everywhere: no choice of rows helps.
        let err = first.check_varies("cost", &[0.0; 4], &[0.0; 6]).unwrap_err().to_string();
        assert!(err.contains("every row of the file") && err.contains("reaches the cost"), "{err}");
        let spread = InferenceSample::new(InferenceRows::Spread, 4);
        let err = spread.check_varies("reward", &[2.0; 4], &[2.0, 3.0]).unwrap_err().to_string();
        assert!(err.contains("reward is 2") && err.contains("more rows"), "{err}");
        assert!(spread.check_varies("cost", &[0.0, 1.0, 0.0, 0.0], &[0.0, 1.0]).is_ok());
    }
}
