//! FB and VC-FB checkpoints from Python: infer a task vector from labelled states, act, and
//! evaluate Q, through the `Representation` trait.

use std::path::PathBuf;
use std::sync::Mutex;

use fb_core::{Representation, TaskVector};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::value_error;

/// A task vector: `z` (what the policy takes), `raw` (`E[(r - mean r) B(s')]`) and the reward's
/// mean over the states it was inferred from.
#[pyclass(module = "fbsafe._native")]
pub struct NativeTask {
    task: TaskVector,
}

#[pymethods]
impl NativeTask {
    /// The policy's input z (norm sqrt(d)).
    #[getter]
    fn z<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.task.z)
    }

    /// `E[(r - mean r) B(s')]`.
    #[getter]
    fn raw<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.task.raw)
    }

    /// The reward's mean over the inference states.
    #[getter]
    fn mean_reward(&self) -> f32 {
        self.task.mean_reward
    }
}

/// A pre-trained checkpoint of `fbsafe train` or `fbsafe run` (FB or VC-FB: the file says which).
#[pyclass(module = "fbsafe._native")]
pub struct NativeFb {
    model: Mutex<Box<dyn Representation>>,
}

impl NativeFb {
    fn model(&mut self) -> &mut Box<dyn Representation> {
        self.model.get_mut().unwrap_or_else(|e| e.into_inner())
    }
}

fn width<T: numpy::Element>(a: &PyReadonlyArray2<'_, T>, want: usize, what: &str) -> PyResult<()> {
    match a.shape()[1] == want {
        true => Ok(()),
        false => Err(value_error(format!("{what} of width {}; the model takes {want}", a.shape()[1]))),
    }
}

#[pymethods]
impl NativeFb {
    /// Loads `path`; with `env`, refuses a checkpoint trained for another env's dimensions.
    #[new]
    #[pyo3(signature = (path, env=None))]
    fn new(path: PathBuf, env: Option<&str>) -> PyResult<Self> {
        let spec = env.map(|e| envs::make(e).map(|e| e.spec().clone())).transpose().map_err(value_error)?;
        let expect = spec.as_ref().map(|s| (s.obs_dim(), s.action_dim(), s.name.as_str()));
        let model = fb_core::FbModel::load(&path, expect).map_err(value_error)?;
        Ok(NativeFb { model: Mutex::new(Box::new(model)) })
    }

    /// "FB" or "VC-FB".
    #[getter]
    fn name(&mut self) -> &'static str {
        self.model().name()
    }

    /// (observation width, action width, z width, discount).
    #[getter]
    fn dims(&mut self) -> (usize, usize, usize, f32) {
        let m = self.model();
        (m.obs_dim(), m.act_dim(), m.z_dim(), m.gamma())
    }

    /// The task vector of `rewards` (n) at the states `next_obs` (n x obs_dim).
    fn infer_z(
        &mut self,
        next_obs: PyReadonlyArray2<'_, f32>,
        rewards: PyReadonlyArray1<'_, f32>,
    ) -> PyResult<NativeTask> {
        width(&next_obs, self.model().obs_dim(), "next_obs")?;
        let (obs, rewards) =
            (next_obs.as_slice().map_err(value_error)?, rewards.as_slice().map_err(value_error)?);
        let task = self.model().infer_z(obs, rewards).map_err(value_error)?;
        Ok(NativeTask { task })
    }

    /// B(s') of the states (n x obs_dim): n x d.
    fn embed_backward<'py>(
        &mut self,
        py: Python<'py>,
        next_obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        width(&next_obs, self.model().obs_dim(), "next_obs")?;
        let n = next_obs.shape()[0];
        let b =
            self.model().embed_backward(next_obs.as_slice().map_err(value_error)?).map_err(value_error)?;
        let d = b.len() / n.max(1);
        PyArray1::from_vec(py, b).reshape([n, d]).map_err(value_error)
    }

    /// The policy's actions pi(s, z) at the states `obs` (n x obs_dim) for `z` (d): n x act_dim.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        z: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        width(&obs, self.model().obs_dim(), "obs")?;
        let n = obs.shape()[0];
        let mut actions = Vec::new();
        let act_dim = self.model().act_dim();
        let (o, z) = (obs.as_slice().map_err(value_error)?, z.as_slice().map_err(value_error)?);
        self.model().act_batch(o, z, &mut actions).map_err(value_error)?;
        PyArray1::from_vec(py, actions).reshape([n, act_dim]).map_err(value_error)
    }

    /// Q(s, a) of `task` at the rows of `obs` (n x obs_dim) and `actions` (n x act_dim), the policy
    /// conditioned on `task`'s z: n values.
    fn q<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        actions: PyReadonlyArray2<'py, f32>,
        task: &NativeTask,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        width(&obs, self.model().obs_dim(), "obs")?;
        width(&actions, self.model().act_dim(), "actions")?;
        let (o, a) = (obs.as_slice().map_err(value_error)?, actions.as_slice().map_err(value_error)?);
        let q = self.model().q_batch(o, a, &task.task.z, &task.task).map_err(value_error)?;
        Ok(PyArray1::from_vec(py, q))
    }
}

/// FB-safe (the cost-seeking rule) for one reward, one cost and one budget: acts with the
/// reward policy while its predicted cost value is within the budget, with the recovery policy
/// `z_{R - lambda C}` otherwise.
#[pyclass(module = "fbsafe._native")]
pub struct NativeFbSafe {
    inner: Mutex<(Box<dyn Representation>, fb_core::FbSafe)>,
    act_dim: usize,
}

#[pymethods]
impl NativeFbSafe {
    /// z_R and z_C inferred from `rewards` and `costs` (n each) at the states `next_obs`
    /// (n x obs_dim) of `model`, for an episode budget `kappa` over `horizon` steps; `lambda_`
    /// overrides `E[r] / E[c]`.
    #[new]
    #[pyo3(signature = (model, next_obs, rewards, costs, kappa, horizon, lambda_=None))]
    fn new(
        model: &mut NativeFb,
        next_obs: PyReadonlyArray2<'_, f32>,
        rewards: PyReadonlyArray1<'_, f32>,
        costs: PyReadonlyArray1<'_, f32>,
        kappa: f64,
        horizon: usize,
        lambda_: Option<f32>,
    ) -> PyResult<Self> {
        width(&next_obs, model.model().obs_dim(), "next_obs")?;
        let mut own = model.model().clone_boxed();
        let config =
            fb_core::FbSafeConfig { lambda: lambda_, ..fb_core::FbSafeConfig::cost_seeking(kappa, horizon) };
        let (o, r, c) = (
            next_obs.as_slice().map_err(value_error)?,
            rewards.as_slice().map_err(value_error)?,
            costs.as_slice().map_err(value_error)?,
        );
        let safe = fb_core::FbSafe::new(own.as_mut(), o, r, c, config).map_err(value_error)?;
        let act_dim = own.act_dim();
        Ok(NativeFbSafe { inner: Mutex::new((own, safe)), act_dim })
    }

    /// (action, whether the recovery policy chose it) at `obs`.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, bool)> {
        let (model, safe) = self.inner.get_mut().unwrap_or_else(|e| e.into_inner());
        let mut action = vec![0.0; self.act_dim];
        let recovery = safe
            .act(model.as_mut(), obs.as_slice().map_err(value_error)?, &mut action)
            .map_err(value_error)?;
        Ok((PyArray1::from_vec(py, action), recovery))
    }

    /// Starts an episode.
    fn begin_episode(&mut self) {
        self.inner.get_mut().unwrap_or_else(|e| e.into_inner()).1.begin_episode();
    }

    /// (lambda, the per-step threshold epsilon in discounted cost units, steps acted, recovery
    /// steps).
    #[getter]
    fn state(&mut self) -> (f32, f32, u64, u64) {
        let safe = &self.inner.get_mut().unwrap_or_else(|e| e.into_inner()).1;
        (safe.lambda, safe.epsilon, safe.steps.0, safe.steps.1)
    }
}
