//! Per-task settings of a grid file: `[task.NAME]` tables that override the file's `[data]`,
//! `[pretrain]`, `[baselines]` and `[eval]` for one task, and name the environments its
//! episodes are scored in. A section's keys beyond the typed ones are flags of the job's
//! subcommand (`plan_horizon = 30` is `--plan-horizon 30`); every job's command line is parsed
//! by the binary's own parser when the grid is planned, so a misspelt key is refused then.

use std::collections::BTreeMap;

use anyhow::{bail, Context};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::spec::{BaselineTraining, DataRecipe, GridSpec, Pretrain};

/// Flags of a subcommand as TOML keys: `plan_horizon = 30` is `--plan-horizon 30`, a list is
/// comma-joined, `true` is the bare flag (and `false` leaves it out).
pub type Flags = BTreeMap<String, toml::Value>;

/// The flags the grid itself sets on evaluation jobs (from the file's top-level keys or its
/// plan): `[eval]` may not set them.
const GRID_FLAGS: &[&str] = &[
    "env",
    "checkpoint",
    "data",
    "cost_models",
    "kappas",
    "seeds",
    "episodes",
    "methods",
    "out",
    "threads",
    "seed",
];

/// `[task.NAME]`: one task's overrides.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    /// Environments the episodes are scored in, each its own evaluation (`gym:SafetyCarRun-v0`
    /// for the real simulator, `CarRun` for the native env); default: the task itself. The
    /// baselines are trained once, in the first, and their checkpoints scored in the others.
    pub score: Option<Vec<String>>,
    /// Keys of `[data]` replaced for this task.
    pub data: Option<toml::Table>,
    /// Keys of `[pretrain]` replaced for this task.
    pub pretrain: Option<toml::Table>,
    /// Keys of `[baselines]` replaced for this task.
    pub baselines: Option<toml::Table>,
    /// Flags of the zero-shot evaluation added (or replaced) for this task.
    pub eval: Option<Flags>,
}

/// One task's settings, the file's with the task's overrides applied.
#[derive(Clone, Debug)]
pub struct TaskSettings {
    /// Where the data is collected, FB pre-trained and the cost models fitted.
    pub env: String,
    /// Where the episodes are scored (the first also trains the baselines).
    pub score: Vec<String>,
    pub data: DataRecipe,
    pub pretrain: Pretrain,
    pub baselines: BaselineTraining,
    /// Flags of the zero-shot evaluation jobs.
    pub eval: Flags,
}

/// `base` with the keys of `over` replaced, read back as a `T` (its own checks apply).
fn merged<T: Serialize + DeserializeOwned>(
    base: &T,
    over: Option<&toml::Table>,
    what: &str,
) -> anyhow::Result<T> {
    let Some(over) = over else { return Ok(toml::Value::try_from(base)?.try_into()?) };
    let mut table = toml::Table::try_from(base).with_context(|| format!("{what}: not a table"))?;
    for (k, v) in over {
        table.insert(k.clone(), v.clone());
    }
    toml::Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| anyhow::anyhow!("{what}: {}", e.message()))
}

/// The command-line form of `flags`, checked: keys are letters, digits and `_`; values are
/// numbers, strings, booleans or lists of them.
pub fn flag_args(flags: &Flags, what: &str) -> anyhow::Result<Vec<String>> {
    let mut args = Vec::new();
    for (key, value) in flags {
        if key.is_empty() || !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') {
            bail!("{what}: key {key:?} is not a flag name (letters, digits, '_')");
        }
        let flag = format!("--{}", key.replace('_', "-"));
        let scalar = |v: &toml::Value| -> anyhow::Result<String> {
            Ok(match v {
                toml::Value::String(s) => s.clone(),
                toml::Value::Integer(i) => i.to_string(),
                toml::Value::Float(f) => f.to_string(),
                toml::Value::Boolean(b) => b.to_string(),
                other => bail!("{what}: {key} = {other}: expected a number, a string or a list of them"),
            })
        };
        match value {
            toml::Value::Boolean(true) => args.push(flag),
            toml::Value::Boolean(false) => {}
            toml::Value::Array(items) if items.is_empty() => {
                bail!("{what}: {key} = []: name at least one value")
            }
            toml::Value::Array(items) => {
                let items: Vec<String> = items.iter().map(scalar).collect::<anyhow::Result<_>>()?;
                args.extend([flag, items.join(",")]);
            }
            v => args.extend([flag, scalar(v)?]),
        }
    }
    Ok(args)
}

impl GridSpec {
    /// The settings of `task` (one of the file's `tasks`).
    pub fn task_settings(&self, task: &str) -> anyhow::Result<TaskSettings> {
        let section = self.task.get(task).cloned().unwrap_or_default();
        let what = |s: &str| format!("[task.{task:?}.{s}]");
        let data: DataRecipe = merged(&self.data, section.data.as_ref(), &what("data"))?;
        let pretrain: Pretrain = merged(&self.pretrain, section.pretrain.as_ref(), &what("pretrain"))?;
        let baselines: BaselineTraining =
            merged(&self.baselines, section.baselines.as_ref(), &what("baselines"))?;
        let mut eval = self.eval.clone();
        eval.extend(section.eval.unwrap_or_default());
        if let Some(key) = eval.keys().find(|k| GRID_FLAGS.contains(&k.replace('-', "_").as_str())) {
            bail!(
                "[eval] (or [task.{task:?}.eval]): {key} is set by the grid itself (its top-level keys and plan: {})",
                GRID_FLAGS.join(", ")
            );
        }
        let score = section.score.unwrap_or_else(|| vec![task.to_string()]);
        if score.is_empty() {
            bail!("[task.{task:?}] score = []: name at least one environment the episodes are scored in");
        }
        let mut seen = std::collections::BTreeSet::new();
        for env in &score {
            if !seen.insert(env) {
                bail!("[task.{task:?}] score: {env} is listed twice");
            }
            super::spec::check_env(&format!("[task.{task:?}] score"), env)?;
            if !same_benchmark_task(task, env) {
                bail!(
                    "[task.{task:?}] score: {env} is another task than {task} (its episodes would be scored with \
                     another reward and cost)"
                );
            }
        }
        Ok(TaskSettings { env: task.to_string(), score, data, pretrain, baselines, eval })
    }

    /// Checks that each `[task.*]` table names a task of `tasks` (the caller resolves each
    /// task's settings, which checks them).
    pub(super) fn check_tasks(&self) -> anyhow::Result<()> {
        if let Some(name) = self.task.keys().find(|t| !self.tasks.contains(t)) {
            bail!("[task.{name:?}]: {name} is not one of tasks ({})", self.tasks.join(", "));
        }
        Ok(())
    }
}

/// Whether the environment `env` scores the same benchmark task as `task`: the same name, or
/// the same DSRL task (`CarRun` and `gym:SafetyCarRun-v0`).
pub fn same_benchmark_task(task: &str, env: &str) -> bool {
    let dsrl = crate::eval::published::dsrl_task;
    task == env || (dsrl(task) == dsrl(env) && crate::eval::published::reference_range(task).is_some())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_are_written_as_the_subcommand_takes_them() {
        let flags: Flags =
            toml::from_str("plan_horizon = 30\nmargin = 0.5\nvc = true\nx = false\nk = [1, 2.5]").unwrap();
        let args = flag_args(&flags, "t").unwrap();
        assert_eq!(args, ["--k", "1,2.5", "--margin", "0.5", "--plan-horizon", "30", "--vc"]);
        let bad: Flags = toml::from_str("t = { a = 1 }").unwrap();
        assert!(flag_args(&bad, "t").unwrap_err().to_string().contains("expected a number"));
        let empty: Flags = toml::from_str("k = []").unwrap();
        assert!(flag_args(&empty, "t").is_err());
    }

    #[test]
    fn the_real_simulator_scores_the_native_task() {
        assert!(same_benchmark_task("CarRun", "gym:SafetyCarRun-v0"));
        assert!(same_benchmark_task("CarRun", "CarRun"));
        assert!(!same_benchmark_task("CarRun", "gym:SafetyCarCircle-v0"));
        assert!(!same_benchmark_task("CarRun", "BallRun"));
    }
}
