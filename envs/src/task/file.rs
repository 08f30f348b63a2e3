//! TOML task files.

use serde::{Deserialize, Serialize};

use super::constraint::Constraint;
use super::func::TaskFn;
use crate::error::{Error, Result};

/// A test-time task as written in a TOML file: an optional reward, an optional constraint, and
/// an optional reward for safe planning alone.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// The environment the task is written for (`fbsafe suite` runs it there; other commands
    /// take `--env` and ignore it).
    pub env: Option<String>,
    /// The reward to maximise.
    pub reward: Option<TaskFn>,
    /// The constraint to satisfy.
    pub cost: Option<Constraint>,
    /// The reward safe planning scores predicted states with, where it cannot be `reward`: an
    /// env whose own reward the observation does not give (the Drone's ground-contact
    /// penalties) plans on a function of the observation close to it, while episodes are still
    /// scored, and FB's policy and value still inferred, with `reward`. Default: `reward`.
    pub plan_reward: Option<TaskFn>,
}

/// Kinds without fields: serde's `deny_unknown_fields` does not reach their tables, so keys
/// under them are refused here.
const KINDS_WITHOUT_FIELDS: &[&str] = &["env_reward", "env_cost", "speed", "heading", "action_norm"];

impl TaskFile {
    /// Reads and parses a TOML task file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Self> {
        let path = path.as_ref();
        let bad = |message: String| Error::TaskFile { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
        Self::parse(&text).map_err(bad)
    }

    /// Parses the text of a task file; the error says what is wrong and where.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let value: toml::Value = toml::from_str(text).map_err(|e| e.to_string())?;
        check_kinds_without_fields(&value, "")?;
        value.try_into().map_err(|e: toml::de::Error| e.to_string())
    }
}

/// Refuses any key beside `kind` in a table whose kind has no fields.
fn check_kinds_without_fields(value: &toml::Value, at: &str) -> std::result::Result<(), String> {
    match value {
        toml::Value::Table(t) => {
            if let Some(kind) = t.get("kind").and_then(toml::Value::as_str) {
                if KINDS_WITHOUT_FIELDS.contains(&kind) {
                    if let Some(extra) = t.keys().find(|k| *k != "kind") {
                        return Err(format!("{at}: kind = {kind:?} takes no fields, found {extra:?}"));
                    }
                }
            }
            t.iter().try_for_each(|(k, v)| check_kinds_without_fields(v, &format!("{at}.{k}")))
        }
        toml::Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, v)| check_kinds_without_fields(v, &format!("{at}[{i}]"))),
        _ => Ok(()),
    }
}
