//! A grid's jobs: each a plain `fbsafe` command line with its own output directory under the
//! grid's root, named by a hash of the command (and so of its dependencies' outputs), so a
//! rerun skips what is done and shared steps (a task's dataset, a pre-trained checkpoint) are
//! made once for every job that reads them. Paths in the commands are relative to the root,
//! where the jobs run.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use super::marker::is_job_id;
pub use super::marker::{is_done, marker_path, Marker};
use super::spec::GridSpec;

/// The kinds of job, in dependency order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    /// `fbsafe collect`: a task's dataset.
    Data,
    /// `fbsafe fit-cost`: the layers' cost models, per training seed.
    FitCost,
    /// `fbsafe train`: FB or VC-FB, per training seed.
    Pretrain,
    /// `fbsafe baselines`: one baseline at one threshold and seed.
    Baselines,
    /// `fbsafe eval`: the zero-shot methods of one checkpoint.
    Eval,
    /// `fbsafe report`: every record merged.
    Report,
}

impl Stage {
    /// Every stage, in order.
    pub const ALL: [Stage; 6] =
        [Stage::Data, Stage::FitCost, Stage::Pretrain, Stage::Baselines, Stage::Eval, Stage::Report];

    /// The directory and Slurm name.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Data => "data",
            Stage::FitCost => "fit-cost",
            Stage::Pretrain => "pretrain",
            Stage::Baselines => "baselines",
            Stage::Eval => "eval",
            Stage::Report => "report",
        }
    }

    /// The stages whose jobs this stage's jobs may read.
    pub fn after(self) -> &'static [Stage] {
        match self {
            Stage::Data => &[],
            Stage::FitCost | Stage::Pretrain | Stage::Baselines => &[Stage::Data],
            Stage::Eval => &[Stage::FitCost, Stage::Pretrain],
            Stage::Report => &[Stage::Baselines, Stage::Eval],
        }
    }
}

/// One job.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Job {
    /// `STAGE/LABEL-HASH`, also its directory under the root.
    pub id: String,
    /// Its stage.
    pub stage: Stage,
    /// What it is about (`BallRun-cpq-kappa20-seed1`).
    pub label: String,
    /// The `fbsafe` arguments (the binary's name left out), paths relative to the root.
    pub args: Vec<String>,
    /// The jobs whose outputs it reads.
    pub deps: Vec<String>,
}

impl Job {
    /// Its directory, relative to the root.
    pub fn dir(&self) -> PathBuf {
        PathBuf::from(&self.id)
    }

    /// The command line, for people.
    pub fn command_line(&self) -> String {
        let quote = |a: &String| {
            if a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./:,=+*".contains(c)) {
                a.clone()
            } else {
                format!("'{}'", a.replace('\'', "'\\''"))
            }
        };
        std::iter::once("fbsafe".to_string()).chain(self.args.iter().map(quote)).collect::<Vec<_>>().join(" ")
    }
}

/// Every job of a grid, dependencies first.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Plan {
    /// The grid's name.
    pub name: String,
    /// The grid's settings.
    pub spec: GridSpec,
    /// The jobs.
    pub jobs: Vec<Job>,
}

impl Plan {
    /// Reads `plan.json`.
    pub fn load(path: &Path) -> anyhow::Result<Plan> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let plan: Plan =
            serde_json::from_str(&text).with_context(|| format!("{}: not a grid plan", path.display()))?;
        // A job's id is its directory under the root: it must stay inside it.
        if let Some(job) = plan.jobs.iter().find(|j| !is_job_id(&j.id)) {
            anyhow::bail!(
                "{}: job id {:?} is not STAGE/LABEL (letters, digits, '-', '_', '.' and one '/', no '..')",
                path.display(),
                job.id
            );
        }
        Ok(plan)
    }

    /// Writes `ROOT/plan.json` atomically.
    pub fn save(&self, root: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(root).with_context(|| format!("creating {}", root.display()))?;
        let text = serde_json::to_string_pretty(self)?;
        Ok(jobkit::atomic::write_bytes(&root.join("plan.json"), text.as_bytes())?)
    }

    /// The part of the plan that evaluates the method ids `only` (which must be the grid's):
    /// their evaluation jobs and every job those read, the report left out.
    pub fn only(&self, only: &[String]) -> anyhow::Result<Plan> {
        if let Some(bad) = only.iter().find(|o| {
            !self
                .spec
                .methods
                .iter()
                .any(|m| crate::methods::id_matches(o, m) || crate::methods::id_matches(m, o))
        }) {
            anyhow::bail!("--only {bad}: not one of the grid's methods ({})", self.spec.methods.join(", "));
        }
        let evaluates = |j: &Job| {
            let methods = j.args.iter().position(|a| a == "--methods").and_then(|i| j.args.get(i + 1));
            methods.is_some_and(|m| {
                m.split(',').any(|id| only.iter().any(|o| crate::methods::id_matches(o, id)))
            })
        };
        Ok(self.keep(evaluates))
    }

    /// The evaluations and baselines of these training seeds and the jobs they read
    /// (`grid run --only-seeds`).
    pub fn only_seeds(&self, seeds: &[u64]) -> anyhow::Result<Plan> {
        if let Some(bad) = seeds.iter().find(|&&s| s >= self.spec.train_seeds) {
            anyhow::bail!(
                "--only-seeds {bad}: the grid's training seeds are 0..={}",
                self.spec.train_seeds - 1
            );
        }
        // A job's label names its training seed: `TASK-METHOD[-kappaK]-seedN[-uU][-in-ENV]`.
        let of_seed = |j: &Job| {
            j.label.split('-').any(|part| {
                part.strip_prefix("seed")
                    .and_then(|n| n.parse::<u64>().ok())
                    .is_some_and(|n| seeds.contains(&n))
            })
        };
        Ok(self.keep(of_seed))
    }

    /// The evaluations and baselines `wanted` keeps, and every job they read.
    fn keep(&self, wanted: impl Fn(&Job) -> bool) -> Plan {
        let mut wanted: Vec<bool> = self
            .jobs
            .iter()
            .map(|j| matches!(j.stage, Stage::Eval | Stage::Baselines) && wanted(j))
            .collect();
        // Dependencies come first in the plan: one pass from the end adds them all.
        for i in (0..self.jobs.len()).rev() {
            if wanted[i] {
                for d in &self.jobs[i].deps {
                    if let Some(k) = self.jobs.iter().position(|j| &j.id == d) {
                        wanted[k] = true;
                    }
                }
            }
        }
        let jobs = self.jobs.iter().zip(&wanted).filter(|(_, w)| **w).map(|(j, _)| j.clone()).collect();
        Plan { name: self.name.clone(), spec: self.spec.clone(), jobs }
    }

    /// The jobs of one stage, in plan order.
    pub fn stage(&self, stage: Stage) -> Vec<&Job> {
        self.jobs.iter().filter(|j| j.stage == stage).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> GridSpec {
        toml::from_str(
            r#"name = "t"
tasks = ["BallRun", "BallCircle"]
train_seeds = 2
methods = ["fb", "fb+layer", "bc-all", "cpq"]
kappas = [10, 20]"#,
        )
        .unwrap()
    }

    #[test]
    fn jobs_are_shared_named_by_their_command_and_ordered_by_dependency() {
        let plan = Plan::new(&spec(), None).unwrap();
        let count = |s: Stage| plan.stage(s).len();
        assert_eq!(count(Stage::Data), 2, "one dataset per task");
        assert_eq!(count(Stage::FitCost), 4);
        assert_eq!(count(Stage::Pretrain), 4);
        assert_eq!(count(Stage::Eval), 4);
        // bc-all once per seed (it has no threshold), cpq per threshold and seed.
        assert_eq!(count(Stage::Baselines), 2 * 2 * (1 + 2));
        assert_eq!(count(Stage::Report), 1);
        assert_eq!(plan.jobs.len() as u64, spec().job_count(), "the spec's count is the plan's");
        assert!(plan.jobs.iter().all(|j| is_job_id(&j.id)), "every id the builder makes is one");
        for bad in ["../escape/data", "data", "data/../../x", "/abs/x", "data/a/b", "data/.."] {
            assert!(!is_job_id(bad), "{bad}");
        }
        let index = |id: &str| plan.jobs.iter().position(|j| j.id == id).unwrap();
        for (i, j) in plan.jobs.iter().enumerate() {
            assert!(j.deps.iter().all(|d| index(d) < i), "{} runs before a dependency", j.id);
        }
        let eval = plan.stage(Stage::Eval)[0];
        assert!(eval.command_line().contains("--methods fb,fb+layer"), "{}", eval.command_line());
        // The same grid plans the same ids; another setting changes the ids it touches.
        let again = Plan::new(&spec(), None).unwrap();
        assert!(plan.jobs.iter().zip(&again.jobs).all(|(a, b)| a.id == b.id));
        let mut other = spec();
        other.pretrain.updates = 10;
        let changed = Plan::new(&other, None).unwrap();
        let ids = |p: &Plan, s: Stage| p.stage(s).iter().map(|j| j.id.clone()).collect::<Vec<_>>();
        assert_eq!(ids(&plan, Stage::Data), ids(&changed, Stage::Data));
        assert_ne!(ids(&plan, Stage::Pretrain), ids(&changed, Stage::Pretrain));
        assert_ne!(ids(&plan, Stage::Eval), ids(&changed, Stage::Eval), "eval reads the new checkpoints");
        assert_eq!(ids(&plan, Stage::Baselines), ids(&changed, Stage::Baselines));
    }

    #[test]
    fn only_seeds_keeps_the_jobs_of_those_training_seeds_and_what_they_read() {
        let plan = Plan::new(&spec(), None).unwrap();
        let part = plan.only_seeds(&[1]).unwrap();
        let finals: Vec<&Job> =
            part.jobs.iter().filter(|j| matches!(j.stage, Stage::Eval | Stage::Baselines)).collect();
        assert!(!finals.is_empty() && finals.iter().all(|j| j.label.contains("-seed1")), "{finals:?}");
        assert_eq!(part.stage(Stage::Data).len(), 2, "the data both read");
        assert!(part.stage(Stage::Pretrain).iter().all(|j| j.label.contains("seed1")));
        assert!(part.stage(Stage::Report).is_empty(), "the report waits for a full run");
        let both = plan.only(&["bc-all".to_string()]).unwrap().only_seeds(&[0]).unwrap();
        assert!(both.stage(Stage::Baselines).iter().all(|j| j.label.contains("bc-all-seed0")));
        let refused = format!("{:#}", plan.only_seeds(&[2]).unwrap_err());
        assert!(refused.contains("--only-seeds 2") && refused.contains("0..=1"), "{refused}");
    }
}
