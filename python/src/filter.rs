//! A safety filter in front of any policy: the deterministic or probabilistic layer, or the
//! look-ahead filter, built from a cost-model file of `fbsafe fit-cost` as the evaluation builds
//! it.

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::{PyArray1, PyReadonlyArray1};
use protocol::{EvalConfig, FilterKind, TestTask};
use pyo3::prelude::*;
use safety_layer::{CostModelFile, SafetyFilter};

use crate::value_error;

/// `filter(obs, action)` gives the action to apply and whether the filter changed it.
#[pyclass(module = "fbsafe._native")]
pub struct NativeFilter {
    filter: Mutex<Box<dyn SafetyFilter + Send>>,
}

fn build(
    cost_models: &PathBuf,
    env: &str,
    kind: &str,
    task: Option<&PathBuf>,
    config: &EvalConfig,
) -> anyhow::Result<Box<dyn SafetyFilter + Send>> {
    let kind = FilterKind::parse(kind)?;
    config.check()?;
    let spec = envs::make(env)?.spec().clone();
    let task = TestTask::new(&spec, task.map(PathBuf::as_path), config.tau)?;
    if let Some(why) = task.no_layer_reason(&spec) {
        anyhow::bail!("no filter for this task: {why}");
    }
    let costs = CostModelFile::load(cost_models)?;
    task.check(&spec, &costs, cost_models)?;
    let bank = protocol::evaluator::filter_bank(&spec, config, &task, costs)?;
    if let Some(missing) = bank.missing(kind) {
        anyhow::bail!("{}: {missing}", cost_models.display());
    }
    bank.build(kind)
}

#[pymethods]
impl NativeFilter {
    /// The filter `kind` (`layer`, `prob-layer`, `lookahead` or `layer+lookahead`) of the
    /// constraint of `task` (a TOML task file; default: the env's own) on the env `env`, with
    /// the models of `cost_models` (fitted for that env, constraint and `tau`).
    #[new]
    #[pyo3(signature = (cost_models, env, kind="layer", task=None, margin=0.1, tau=1.0, p=0.95, horizon=15))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        cost_models: PathBuf,
        env: &str,
        kind: &str,
        task: Option<PathBuf>,
        margin: f64,
        tau: f64,
        p: f64,
        horizon: usize,
    ) -> PyResult<Self> {
        let config = EvalConfig {
            margin,
            tau,
            p,
            horizon,
            plan_horizon: horizon,
            rank_steps: horizon,
            ..Default::default()
        };
        let filter = build(&cost_models, env, kind, task.as_ref(), &config).map_err(value_error)?;
        Ok(NativeFilter { filter: Mutex::new(filter) })
    }

    /// (safe action, intervened, feasible) for `action` proposed at `obs`; `feasible` is false
    /// where no action met every modelled constraint and the least-violating one is returned.
    fn filter<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray1<'py, f64>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray1<f64>>, bool, bool)> {
        let (obs, action) = (obs.as_slice().map_err(value_error)?, action.as_slice().map_err(value_error)?);
        let filter = self.filter.get_mut().unwrap_or_else(|e| e.into_inner());
        let out = filter.filter(obs, action).map_err(value_error)?;
        Ok((PyArray1::from_vec(py, out.action), out.intervened, out.feasible))
    }

    /// Forgets what the filter carried from step to step (call at each episode's start).
    fn reset(&mut self) {
        self.filter.get_mut().unwrap_or_else(|e| e.into_inner()).reset();
    }

    /// (calls, interventions) so far.
    fn stats(&mut self) -> (u64, u64) {
        let s = self.filter.get_mut().unwrap_or_else(|e| e.into_inner()).stats();
        (s.calls, s.interventions)
    }
}
