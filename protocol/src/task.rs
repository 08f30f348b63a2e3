//! The test-time task: the reward and constraint that score episodes, and the constraint the
//! layers enforce.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use envs::{Constraint, EnvSpec, TaskFn};
use safety_layer::CostModelFile;

/// The test-time task: the reward and constraint that score episodes, and the constraint the
/// layers enforce (its velocity-aware form when tau > 0).
#[derive(Clone, Debug)]
pub struct TestTask {
    /// The task file, when one was given.
    pub path: Option<PathBuf>,
    /// The reward that scores episodes (and z_R is inferred from).
    pub reward: TaskFn,
    /// The constraint that scores episodes (and z_C is inferred from).
    pub constraint: Constraint,
    /// The constraint the layers enforce (velocity-aware when tau > 0).
    pub layer_constraint: Constraint,
    /// Whether the reward is the env's own (then the DSRL reference normalises it).
    pub own_reward: bool,
    /// Whether the constraint is the env's own (then trained baselines use the data's costs).
    pub own_cost: bool,
    /// The env's own reward has no description as a function of the observation (an id the
    /// bridge drives but this workspace does not re-implement): the labels are the rewards the
    /// env recorded in the dataset, episodes are scored with the reward the env returns, and
    /// `reward` is an unused constant.
    pub recorded_reward: bool,
    /// The same for the cost: the labels are the dataset's recorded 0/1 costs, episodes are
    /// scored with the env's own cost, and there is no constraint signal for a layer to keep.
    pub recorded_cost: bool,
    /// The reward safe planning scores predicted states with: the task file's `plan_reward`,
    /// else `reward` where it is a function of the observation; `None` when neither is.
    pub plan_reward: Option<TaskFn>,
    /// The look-ahead of the velocity-aware form, seconds.
    pub tau: f64,
}

impl TestTask {
    /// The env's own task unless `path` names a task file.
    pub fn new(spec: &EnvSpec, path: Option<&Path>, tau: f64) -> anyhow::Result<Self> {
        let file = match path {
            Some(p) => envs::TaskFile::load(p)?,
            None => envs::TaskFile::default(),
        };
        let own_reward = file.reward.is_none() || file.reward == Some(TaskFn::EnvReward);
        let own_cost = file.cost.is_none();
        let recorded_reward = own_reward && spec.reward.is_none();
        let recorded_cost = own_cost && spec.cost.bounds().is_empty();
        let reward = match file.reward {
            _ if recorded_reward => TaskFn::Constant { value: 0.0 },
            Some(r) => r,
            None => spec.reward.clone().unwrap_or(TaskFn::EnvReward),
        };
        let constraint = match file.cost {
            // Never violated, never used: the recorded costs score and label.
            _ if recorded_cost => Constraint::Bound { signal: TaskFn::Constant { value: 0.0 }, bound: 1.0 },
            Some(c) => c,
            None => spec.cost.clone(),
        };
        // Signals the env's observation cannot give are refused here, before any collection.
        let named = |p: Option<&Path>| p.map_or(String::new(), |p| format!(" of {}", p.display()));
        reward.bind(spec).with_context(|| format!("the reward{} in {}", named(path), spec.name))?;
        constraint.bind(spec).with_context(|| format!("the constraint{} in {}", named(path), spec.name))?;
        let plan_reward = file.plan_reward.or_else(|| (!recorded_reward).then(|| reward.clone()));
        if let Some(r) = &plan_reward {
            r.bind(spec).with_context(|| format!("the plan_reward{} in {}", named(path), spec.name))?;
        }
        let layer_constraint =
            if tau > 0.0 { safety_layer::velocity_aware(&constraint, tau) } else { constraint.clone() };
        Ok(TestTask {
            path: path.map(Path::to_path_buf),
            reward,
            constraint,
            layer_constraint,
            own_reward,
            own_cost,
            recorded_reward,
            recorded_cost,
            plan_reward,
            tau,
        })
    }

    /// What cost models fitted for this task record about it.
    pub fn notes(&self, spec: &EnvSpec) -> BTreeMap<String, String> {
        let mut notes = BTreeMap::new();
        notes.insert("env".into(), spec.name.clone());
        notes.insert("tau".into(), self.tau.to_string());
        notes.insert(
            "layer_constraint".into(),
            serde_json::to_string(&self.layer_constraint).expect("a constraint serialises"),
        );
        notes
    }

    /// Refuses cost models fitted for another env or constraint.
    pub fn check(&self, spec: &EnvSpec, file: &CostModelFile, path: &Path) -> anyhow::Result<()> {
        let want = self.notes(spec);
        for key in ["env", "layer_constraint"] {
            if let Some(found) = file.note(key) {
                if Some(found) != want.get(key).map(String::as_str) {
                    bail!(
                        "{}: the cost models were fitted for {key} {found}, this evaluation needs {} \
                         (refit with `fbsafe fit-cost` and the same --env, --task and --tau)",
                        path.display(),
                        want[key]
                    );
                }
            }
        }
        Ok(())
    }

    /// "the env's own constraint" or "the constraint of FILE".
    pub fn describe_constraint(&self) -> String {
        match &self.path {
            Some(p) if !self.own_cost => format!("the constraint of {}", p.display()),
            _ if self.recorded_cost => "the env's own cost as it records it (0/1)".into(),
            _ => "the env's own constraint".into(),
        }
    }

    /// Whether a safety layer has a constraint signal to keep.
    pub fn has_layer_signals(&self) -> bool {
        !self.recorded_cost && !self.layer_constraint.bounds().is_empty()
    }

    /// Why layer methods are not evaluated, when they are not.
    pub fn no_layer_reason(&self, spec: &EnvSpec) -> Option<String> {
        (!self.has_layer_signals()).then(|| {
            format!(
                "{} has no constraint signal computable from the observation, which a layer needs \
                 (the data holds only the cost the env recorded; a task file whose constraint is a \
                 function of the observation gives one)",
                spec.name
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::TestTask;
    use std::path::Path;

    fn spec(name: &str) -> envs::EnvSpec {
        envs::make(name).unwrap().spec().clone()
    }

    #[test]
    fn safe_planning_gets_the_task_file_s_planning_reward_or_the_reward() {
        let ball = TestTask::new(&spec("BallRun"), None, 1.0).unwrap();
        assert_eq!(ball.plan_reward.as_ref(), Some(&ball.reward));
        let drone = TestTask::new(&spec("DroneRun"), None, 1.0).unwrap();
        assert!(drone.recorded_reward && drone.plan_reward.is_none());
        let file = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../tasks/dronerun-plan.toml"));
        let planned = TestTask::new(&spec("DroneRun"), Some(file), 1.0).unwrap();
        assert!(planned.recorded_reward && planned.own_reward && planned.own_cost);
        assert!(matches!(planned.plan_reward, Some(envs::TaskFn::Scale { .. })));
    }

    #[test]
    fn a_planning_reward_the_observation_cannot_give_is_refused_before_any_work() {
        let dir = std::env::temp_dir().join(format!("fbsafe-plan-reward-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("bad.toml");
        std::fs::write(&file, "[plan_reward]\nkind = \"position\"\naxis = 5\n").unwrap();
        let err = TestTask::new(&spec("DroneRun"), Some(&file), 1.0).unwrap_err();
        assert!(format!("{err:#}").contains("the plan_reward of"), "{err:#}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
