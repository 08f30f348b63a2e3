//! N copies of a native environment stepped in one call, the GIL released, with Gymnasium
//! 0.28's autoreset: an episode that ends is reset in the same step, its last observation
//! returned beside the new episode's first.

use std::sync::Mutex;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::value_error;

/// `num_envs` copies of the environment `name`.
#[pyclass(module = "fbsafe._native")]
pub struct NativeVectorEnv {
    envs: Mutex<Vec<Box<dyn envs::Env>>>,
    obs_dim: usize,
    action_dim: usize,
}

/// What one vector step gives, row `i` for copy `i`.
struct Stepped {
    obs: Vec<f64>,
    rewards: Vec<f64>,
    costs: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    /// The last observation of each episode that ended this step (NaN in the other rows).
    final_obs: Vec<f64>,
}

type StepArrays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray2<f64>>,
);

fn rows<'py>(py: Python<'py>, flat: Vec<f64>, n: usize, dim: usize) -> PyResult<Bound<'py, PyArray2<f64>>> {
    PyArray1::from_vec(py, flat).reshape([n, dim]).map_err(value_error)
}

#[pymethods]
impl NativeVectorEnv {
    /// `num_envs` (1 to 4096) copies of the environment registered as `name`.
    #[new]
    fn new(name: &str, num_envs: usize) -> PyResult<Self> {
        if !(1..=4096).contains(&num_envs) {
            return Err(value_error(format!("num_envs must be in 1..=4096, got {num_envs}")));
        }
        let envs =
            (0..num_envs).map(|_| envs::make(name)).collect::<Result<Vec<_>, _>>().map_err(value_error)?;
        let spec = envs[0].spec();
        let (obs_dim, action_dim) = (spec.obs_dim(), spec.action_dim());
        Ok(NativeVectorEnv { envs: Mutex::new(envs), obs_dim, action_dim })
    }

    /// The number of copies.
    #[getter]
    fn num_envs(&mut self) -> usize {
        self.envs.get_mut().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Resets every copy (copy `i` with `seeds[i]` when given); the first observations, one
    /// row per copy.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Option<Vec<u64>>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let obs_dim = self.obs_dim;
        let envs = self.envs.get_mut().unwrap_or_else(|e| e.into_inner());
        let n = envs.len();
        if let Some(s) = &seeds {
            if s.len() != n {
                return Err(value_error(format!("{} seeds for {n} environments", s.len())));
            }
        }
        let flat = py.detach(|| {
            let mut flat = Vec::with_capacity(n * obs_dim);
            for (i, env) in envs.iter_mut().enumerate() {
                flat.extend(env.reset(seeds.as_ref().map(|s| s[i])));
            }
            flat
        });
        rows(py, flat, n, obs_dim)
    }

    /// Steps every copy with its row of `actions` (num_envs x action_dim): (observations,
    /// rewards, costs, terminated, truncated, final observations). A copy whose episode ended
    /// is reset at once: its row of observations is the new episode's first, its row of final
    /// observations the ended one's last (NaN in the rows of copies that go on).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<StepArrays<'py>> {
        let (obs_dim, action_dim) = (self.obs_dim, self.action_dim);
        let envs = self.envs.get_mut().unwrap_or_else(|e| e.into_inner());
        let n = envs.len();
        let shape = actions.shape();
        if shape != [n, action_dim] {
            return Err(value_error(format!("actions of shape {shape:?}; expected [{n}, {action_dim}]")));
        }
        let actions = actions.as_slice().map_err(value_error)?;
        // Refused before any copy steps, so an error leaves every copy where it was.
        if let Some(i) = actions.iter().position(|a| !a.is_finite()) {
            return Err(value_error(format!(
                "action {} of environment {} is {}",
                i % action_dim,
                i / action_dim,
                actions[i]
            )));
        }
        let out = py.detach(|| -> anyhow::Result<Stepped> {
            let mut out = Stepped {
                obs: Vec::with_capacity(n * obs_dim),
                rewards: Vec::with_capacity(n),
                costs: Vec::with_capacity(n),
                terminated: Vec::with_capacity(n),
                truncated: Vec::with_capacity(n),
                final_obs: vec![f64::NAN; n * obs_dim],
            };
            let mut step = envs::Step::default();
            for (i, env) in envs.iter_mut().enumerate() {
                env.step_into(&actions[i * action_dim..(i + 1) * action_dim], &mut step)?;
                if step.terminated || step.truncated {
                    out.final_obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(&step.obs);
                    out.obs.extend(env.reset(None));
                } else {
                    out.obs.extend_from_slice(&step.obs);
                }
                out.rewards.push(step.reward);
                out.costs.push(step.cost);
                out.terminated.push(step.terminated);
                out.truncated.push(step.truncated);
            }
            Ok(out)
        });
        let out = out.map_err(value_error)?;
        Ok((
            rows(py, out.obs, n, obs_dim)?,
            PyArray1::from_vec(py, out.rewards),
            PyArray1::from_vec(py, out.costs),
            PyArray1::from_vec(py, out.terminated),
            PyArray1::from_vec(py, out.truncated),
            rows(py, out.final_obs, n, obs_dim)?,
        ))
    }
}
