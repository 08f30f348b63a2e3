//! # fbsafe-python: the native module of the `fbsafe` Python package
//!
//! Conversion only, no logic of its own: the workspace's native environments (`env`, one env;
//! `vector`, N copies stepped in one call without the GIL) and its safety filters
//! (`filter`), FB checkpoints (`fb`) and DSRL datasets (`data`), with NumPy arrays in and out. The Python side (`python/fbsafe/`) wraps them as
//! Gymnasium environments, a Gymnasium vector environment and an action wrapper.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod data;
mod env;
mod fb;
mod filter;
mod replay;
mod vector;

/// A workspace error as Python's `ValueError`, in its own words.
pub(crate) fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The names of the native environments (`BallRun`, `CarCircle`, ...).
#[pyfunction]
fn env_names() -> Vec<&'static str> {
    envs::names()
}

/// The module `fbsafe._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::NativeEnv>()?;
    m.add_class::<vector::NativeVectorEnv>()?;
    m.add_class::<filter::NativeFilter>()?;
    m.add_class::<fb::NativeFb>()?;
    m.add_class::<fb::NativeTask>()?;
    m.add_class::<fb::NativeFbSafe>()?;
    m.add_function(wrap_pyfunction!(data::load_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(data::save_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(data::relabel, m)?)?;
    m.add_function(wrap_pyfunction!(replay::replay, m)?)?;
    m.add_function(wrap_pyfunction!(env_names, m)?)?;
    Ok(())
}
