//! One native environment: reset and step with NumPy arrays, its spaces and episode length.

use std::sync::Mutex;

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::value_error;

/// A native environment by name (`BallRun`, ...): `reset(seed)` gives the first observation,
/// `step(action)` the observation, reward, 0/1 cost, terminated and truncated.
#[pyclass(module = "fbsafe._native")]
pub struct NativeEnv {
    /// Behind a lock only because Python objects must be shareable between threads; every
    /// method takes it exclusively.
    env: Mutex<Box<dyn envs::Env>>,
    step: envs::Step,
}

impl NativeEnv {
    fn env(&mut self) -> &mut Box<dyn envs::Env> {
        self.env.get_mut().unwrap_or_else(|e| e.into_inner())
    }
}

/// (observation, reward, cost, terminated, truncated).
type StepTuple<'py> = (Bound<'py, PyArray1<f64>>, f64, f64, bool, bool);

#[pymethods]
impl NativeEnv {
    /// Makes the environment registered as `name`.
    #[new]
    fn new(name: &str) -> PyResult<Self> {
        let env = envs::make(name).map_err(value_error)?;
        Ok(NativeEnv { env: Mutex::new(env), step: envs::Step::default() })
    }

    /// The environment's name.
    #[getter]
    fn name(&mut self) -> String {
        self.env().spec().name.clone()
    }

    /// (low, high) of the observation space.
    #[getter]
    fn observation_bounds<'py>(
        &mut self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let space = &self.env().spec().observation_space;
        (PyArray1::from_slice(py, &space.low), PyArray1::from_slice(py, &space.high))
    }

    /// (low, high) of the action space.
    #[getter]
    fn action_bounds<'py>(
        &mut self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let space = &self.env().spec().action_space;
        (PyArray1::from_slice(py, &space.low), PyArray1::from_slice(py, &space.high))
    }

    /// Steps after which an episode is truncated.
    #[getter]
    fn max_episode_steps(&mut self) -> usize {
        self.env().spec().max_episode_steps
    }

    /// Simulated seconds per step.
    #[getter]
    fn dt(&mut self) -> f64 {
        self.env().spec().dt
    }

    /// Starts an episode (`seed` reseeds the generator; `None` continues it); the first
    /// observation.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.env().reset(seed))
    }

    /// Applies `action` (clipped into the action space): (observation, reward, cost, terminated,
    /// truncated). A wrong length or a non-finite value is a `ValueError`.
    fn step<'py>(&mut self, py: Python<'py>, action: PyReadonlyArray1<'py, f64>) -> PyResult<StepTuple<'py>> {
        let action = action.as_slice().map_err(value_error)?;
        let NativeEnv { env, step } = self;
        env.get_mut().unwrap_or_else(|e| e.into_inner()).step_into(action, step).map_err(value_error)?;
        Ok((PyArray1::from_slice(py, &step.obs), step.reward, step.cost, step.terminated, step.truncated))
    }

    /// The last step's continuous constraint signals `c_i(s')` (one per constraint of the
    /// env's cost).
    fn constraint_signals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.step.constraints)
    }
}
