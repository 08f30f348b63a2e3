//! DSRL datasets (HDF5 or NPZ) read into and written from NumPy arrays, in DSRL's layout, and
//! relabelled with a task file.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::value_error;

fn rows<'py>(py: Python<'py>, flat: &[f32], width: usize) -> PyResult<Bound<'py, PyArray2<f32>>> {
    PyArray1::from_slice(py, flat).reshape([flat.len() / width.max(1), width]).map_err(value_error)
}

fn columns_dict<'py>(py: Python<'py>, cols: &datasets::Columns) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("observations", rows(py, &cols.observations, cols.obs_dim)?)?;
    d.set_item("next_observations", rows(py, &cols.next_observations, cols.obs_dim)?)?;
    d.set_item("actions", rows(py, &cols.actions, cols.act_dim)?)?;
    d.set_item("rewards", PyArray1::from_slice(py, &cols.rewards))?;
    d.set_item("costs", PyArray1::from_slice(py, &cols.costs))?;
    d.set_item("terminals", PyArray1::from_slice(py, &cols.terminals))?;
    d.set_item("timeouts", PyArray1::from_slice(py, &cols.timeouts))?;
    Ok(d)
}

/// The dataset at `path` (`.hdf5` or `.npz`, DSRL's keys) as a dict of arrays: observations,
/// next_observations, actions (float32, one row per transition), rewards, costs (float32),
/// terminals, timeouts (bool).
#[pyfunction]
pub fn load_dataset(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let data = py.detach(|| datasets::load(&path)).map_err(value_error)?;
    columns_dict(py, data.columns())
}

/// Writes the arrays as a DSRL file at `path` (`.hdf5` or `.npz`), after the same checks a
/// loaded file gets (equal row counts, finite values, at least one row).
#[pyfunction]
#[allow(clippy::too_many_arguments)]
pub fn save_dataset(
    py: Python<'_>,
    path: PathBuf,
    observations: PyReadonlyArray2<'_, f32>,
    next_observations: PyReadonlyArray2<'_, f32>,
    actions: PyReadonlyArray2<'_, f32>,
    rewards: PyReadonlyArray1<'_, f32>,
    costs: PyReadonlyArray1<'_, f32>,
    terminals: PyReadonlyArray1<'_, bool>,
    timeouts: PyReadonlyArray1<'_, bool>,
) -> PyResult<()> {
    let flat = |a: &PyReadonlyArray2<'_, f32>| a.as_slice().map(<[f32]>::to_vec).map_err(value_error);
    let cols = datasets::Columns {
        obs_dim: observations.shape()[1],
        act_dim: actions.shape()[1],
        observations: flat(&observations)?,
        next_observations: flat(&next_observations)?,
        actions: flat(&actions)?,
        rewards: rewards.as_slice().map_err(value_error)?.to_vec(),
        costs: costs.as_slice().map_err(value_error)?.to_vec(),
        terminals: terminals.as_slice().map_err(value_error)?.to_vec(),
        timeouts: timeouts.as_slice().map_err(value_error)?.to_vec(),
    };
    if next_observations.shape()[1] != cols.obs_dim {
        return Err(value_error("next_observations and observations differ in width"));
    }
    let data = datasets::Dataset::from_columns(cols, &path.display().to_string()).map_err(value_error)?;
    py.detach(|| datasets::save(&data, &path)).map_err(value_error)
}

/// Rewards and costs, one per row.
type Labels<'py> = (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>);

/// (rewards, costs) of `task` (a TOML task file; `None`: the env's own task) on the dataset at
/// `path`, recorded in the env `env`: the test-time labels z is inferred from.
#[pyfunction]
#[pyo3(signature = (path, env, task=None))]
pub fn relabel<'py>(
    py: Python<'py>,
    path: PathBuf,
    env: &str,
    task: Option<PathBuf>,
) -> PyResult<Labels<'py>> {
    let labels = py
        .detach(|| -> anyhow::Result<datasets::Relabelled> {
            let spec = envs::make(env)?.spec().clone();
            let data = datasets::load_for(&path, &spec)?;
            let task = protocol::TestTask::new(&spec, task.as_deref(), 0.0)?;
            protocol::evaluator::test_time_labels(&spec, &task, &data)
        })
        .map_err(value_error)?;
    Ok((PyArray1::from_vec(py, labels.rewards), PyArray1::from_vec(py, labels.costs)))
}
