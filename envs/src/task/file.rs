//! TOML task files.

use serde::{Deserialize, Serialize};

use super::constraint::Constraint;
use super::func::TaskFn;
use crate::error::{Error, Result};

/// A test-time task as written in a TOML file: an optional reward and an optional constraint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// The reward to maximise.
    pub reward: Option<TaskFn>,
    /// The constraint to satisfy.
    pub cost: Option<Constraint>,
}

impl TaskFile {
    /// Reads and parses a TOML task file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .map_err(|e| Error::TaskFile { path: path.display().to_string(), message: e.to_string() })?;
        toml::from_str(&text)
            .map_err(|e| Error::TaskFile { path: path.display().to_string(), message: e.to_string() })
    }
}
