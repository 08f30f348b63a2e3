//! The safety layers' cost models of a test-time constraint, fitted on a dataset relabelled with
//! it: the deterministic layer's linear model, the probabilistic layer's ensemble and the
//! look-ahead filter's dynamics ensemble, in one [`CostModelFile`].

use datasets::{Dataset, Relabeller};
use envs::EnvSpec;
use safety_layer::{
    CostModelConfig, CostModelFile, DynamicsConfig, DynamicsEnsemble, EnsembleConfig, EnsembleCostModel,
    LinearCostModel,
};

use crate::TestTask;

/// Which cost models to fit.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Kinds {
    /// The deterministic layer's linear cost model.
    pub linear: bool,
    /// The probabilistic layer's ensemble of cost models.
    pub ensemble: bool,
    /// The look-ahead filter's dynamics ensemble.
    pub dynamics: bool,
}

impl Kinds {
    /// Every model.
    pub const ALL: Kinds = Kinds { linear: true, ensemble: true, dynamics: true };

    /// The kinds `--kind` names.
    pub fn named(kind: &str) -> Self {
        let has = |k: &str| kind == k || kind == "all" || (kind == "both" && k != "dynamics");
        Kinds { linear: has("linear"), ensemble: has("ensemble"), dynamics: has("dynamics") }
    }
}

/// The models fitted, the validation R^2 per constraint of the cost models, and the dynamics'
/// open-loop error against the horizon (empty when none was fitted).
pub struct Fitted {
    /// The models, with notes of what they were fitted for.
    pub file: CostModelFile,
    /// The cost models' validation R^2 per constraint.
    pub r2: Vec<f64>,
    /// The dynamics' open-loop error against the horizon.
    pub horizon_error: Vec<safety_layer::lookahead::HorizonError>,
}

/// Fits the cost models of `task`'s layer constraint on `data` and notes what they were fitted
/// for (env, constraint, look-ahead), so a later evaluation can refuse a mismatch.
pub fn fit(
    spec: &EnvSpec,
    data: &Dataset,
    task: &TestTask,
    kinds: Kinds,
    member: CostModelConfig,
    members: usize,
) -> anyhow::Result<Fitted> {
    let labels = Relabeller::new(spec, &task.reward, &task.layer_constraint)?.relabel(data)?;
    let mut file = CostModelFile::default();
    let mut horizon_error = Vec::new();
    // --threads workers fit the ensemble's members (handed out as they free up) and, with more
    // than one, the linear model beside them; nn on one thread inside each.
    let threads = nn::threads();
    let ensemble_cfg = EnsembleConfig { member: member.clone(), members, threads };
    let (linear, ensemble) = nn::matmul::with_threads(1, || {
        std::thread::scope(|scope| {
            let fit_linear = || LinearCostModel::fit(data, &labels, &member);
            let beside = (kinds.linear && threads > 1).then(|| scope.spawn(fit_linear));
            let before = (kinds.linear && threads == 1).then(fit_linear);
            let ensemble = kinds.ensemble.then(|| EnsembleCostModel::fit(data, &labels, &ensemble_cfg));
            let linear = beside.map(|h| h.join().expect("the linear cost model's fit panicked")).or(before);
            (linear, ensemble)
        })
    });
    if kinds.dynamics {
        // The dynamics do not change along the invariant axes whatever the constraint reads.
        let config = DynamicsConfig {
            ignore_obs: spec.invariant_obs(),
            hidden: member.hidden,
            seed: member.seed,
            threads,
            ..Default::default()
        };
        let (model, report) = DynamicsEnsemble::fit(data, &config)?;
        let worst = report.r2.iter().copied().fold(f64::INFINITY, f64::min);
        tracing::info!(epochs = report.epochs, worst_r2 = worst, "dynamics ensemble fitted");
        tracing::info!(
            "dynamics open-loop error on held-out episodes (members' mean, relative to each component's spread): {}",
            safety_layer::lookahead::horizon_error::describe(&report.horizon_error)
        );
        tracing::debug!(r2 = ?report.r2, "dynamics validation R^2 per observation component");
        file.dynamics = Some(model);
        horizon_error = report.horizon_error;
    }
    let mut r2 = Vec::new();
    if let Some(fitted) = linear {
        let (model, report) = fitted?;
        file.linear = Some(model);
        r2 = report.r2;
    }
    if let Some(fitted) = ensemble {
        let (model, report) = fitted?;
        file.ensemble = Some(model);
        if r2.is_empty() {
            r2 = report.r2;
        }
    }
    file.notes = task.notes(spec);
    Ok(Fitted { file, r2, horizon_error })
}

/// Every model with the default settings, as `run` and `eval` fit them.
pub fn fit_default(spec: &EnvSpec, data: &Dataset, task: &TestTask, seed: u64) -> anyhow::Result<Fitted> {
    if !task.has_layer_signals() {
        // Nothing for a layer to keep; the evaluation says so and runs the other methods.
        return Ok(Fitted {
            file: CostModelFile { notes: task.notes(spec), ..Default::default() },
            r2: Vec::new(),
            horizon_error: Vec::new(),
        });
    }
    fit(spec, data, task, Kinds::ALL, member_config(spec, task, 64, seed), 5)
}

/// The cost models' input for `task`'s layer constraint: the coordinates along which the env
/// does not change ([`EnvSpec::invariant_positions`], a Run task's x) are left out, so the model
/// does not extrapolate beyond the range of the data, unless the constraint reads them (an
/// obstacle at some x).
pub fn member_config(spec: &EnvSpec, task: &TestTask, hidden: usize, seed: u64) -> CostModelConfig {
    let ignore_obs = spec
        .invariant_positions
        .iter()
        .filter(|&&axis| !task.layer_constraint.reads_position(axis))
        .filter_map(|&axis| spec.layout.position.get(axis).map(|p| p.index))
        .collect();
    CostModelConfig { ignore_obs, hidden, seed, ..Default::default() }
}
