//! The experiment grid file (`experiments/grid-*.toml`): tasks, the data recipe, pre-training
//! seeds, methods by catalogue id, thresholds, evaluation seeds and one job's resources. Every
//! value is checked here, before any job is planned.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

use crate::checks::count;
use crate::methods::Catalogue;

use super::sections::check_curve;
pub use super::sections::{BaselineTraining, DataRecipe, Pretrain};
use super::task::{Flags, TaskSection};

/// A whole grid.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridSpec {
    /// A name for the grid (Slurm job names, the merged report's title).
    pub name: String,
    /// Environments (built-in names or `gym:ID`).
    pub tasks: Vec<String>,
    /// Pre-training (and baseline training) seeds 0..train_seeds.
    #[serde(default = "three")]
    pub train_seeds: u64,
    /// Catalogue ids: zero-shot methods (`fb`, `fb+layer`, `fbsafe`, `vcfb+layer`, ...) and
    /// baselines (`bc-all`, `bc-safe`, `cpq`, `coptidice`, `cdt`).
    pub methods: Vec<String>,
    /// Cost thresholds.
    #[serde(default = "dsrl_kappas")]
    pub kappas: Vec<f64>,
    /// Evaluation seeds per trained model.
    #[serde(default = "three")]
    pub seeds: u64,
    /// Episodes per evaluation seed.
    #[serde(default = "twenty")]
    pub episodes: u64,
    /// How each task's dataset is made.
    #[serde(default)]
    pub data: DataRecipe,
    /// FB / VC-FB pre-training.
    #[serde(default)]
    pub pretrain: Pretrain,
    /// The baselines' training.
    #[serde(default)]
    pub baselines: BaselineTraining,
    /// Flags of every zero-shot evaluation job (`plan_horizon = 30`, `margin = 0`).
    #[serde(default)]
    pub eval: Flags,
    /// What one job needs.
    #[serde(default)]
    pub resources: Resources,
    /// Per-task overrides and scoring environments (`[task.CarRun]`).
    #[serde(default)]
    pub task: BTreeMap<String, TaskSection>,
    /// Where each finished evaluation's small outputs are copied (records, report, command,
    /// the data's content hash), relative to the directory `fbsafe grid` runs in: a directory
    /// to commit, which `fbsafe report` reads alone. None: they stay in the root only.
    #[serde(default)]
    pub results: Option<PathBuf>,
}

fn three() -> u64 {
    3
}
fn twenty() -> u64 {
    20
}
fn dsrl_kappas() -> Vec<f64> {
    vec![10.0, 20.0, 40.0]
}

/// One job's resources (Slurm's request; locally, the time is each job's timeout).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Resources {
    /// Cores (the job's `--threads`).
    pub cpus: u64,
    /// Memory in GiB.
    pub mem_gb: u64,
    /// Wall-clock limit in minutes.
    pub time_minutes: u64,
    /// Slurm partition (empty: the cluster's default).
    pub partition: String,
    /// Slurm account (empty: none).
    pub account: String,
}

impl Default for Resources {
    fn default() -> Self {
        Resources { cpus: 1, mem_gb: 4, time_minutes: 240, partition: String::new(), account: String::new() }
    }
}

/// Checks that `env` names a built-in environment or a `gym:ID` (not made: that would start
/// its bridge).
pub(crate) fn check_env(what: &str, env: &str) -> anyhow::Result<()> {
    if let Some(id) = env.strip_prefix("gym:") {
        if id.is_empty() || !id.chars().all(|c| c.is_ascii_alphanumeric() || "-_.:/".contains(c)) {
            bail!("{what}: {env:?} is not gym:ID with a Gymnasium id (letters, digits, '-', '_', '.', ':', '/')");
        }
    } else if envs::make(env).is_err() {
        bail!("{what}: unknown environment {env:?}; the built-in ones are {}", envs::names().join(", "));
    }
    Ok(())
}

/// The most jobs one grid may have (a plan of more is refused before it is written).
pub(crate) const MAX_JOBS: u64 = 20_000;

/// Which representations a method id needs.
pub(crate) fn agent_of(id: &str) -> Option<&'static str> {
    if id.starts_with("vcfb") {
        Some("vcfb")
    } else if id.starts_with("fb") {
        Some("fb")
    } else {
        None
    }
}

impl GridSpec {
    /// Reads and checks a grid file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let spec: GridSpec =
            toml::from_str(&text).with_context(|| format!("{}: not a grid file", path.display()))?;
        spec.check().with_context(|| format!("{}", path.display()))?;
        Ok(spec)
    }

    /// Checks every value: known tasks and method ids, counts in range, names Slurm accepts.
    pub fn check(&self) -> anyhow::Result<()> {
        if self.name.is_empty() || !self.name.chars().all(|c| c.is_ascii_alphanumeric() || "-_".contains(c)) {
            bail!("name {:?}: expected letters, digits, - and _ only", self.name);
        }
        if self.tasks.is_empty() {
            bail!("tasks: name at least one environment (see `fbsafe envs`)");
        }
        for t in &self.tasks {
            check_env("tasks", t)?;
        }
        if self.methods.is_empty() {
            bail!("methods: name at least one catalogue id (see `fbsafe eval --list-methods`)");
        }
        let catalogue = Catalogue::default();
        catalogue
            .check_wanted(&self.methods, &["fb", "vcfb"])
            .map_err(|e| anyhow::anyhow!("methods: {}", e.to_string().trim_start_matches("--methods: ")))?;
        count("train_seeds", self.train_seeds, 1..=100)?;
        count("seeds", self.seeds, 1..=1000)?;
        count("episodes", self.episodes, 1..=100_000)?;
        crate::eval::records::check_kappas("kappas", &self.kappas).map_err(anyhow::Error::msg)?;
        self.check_tasks()?;
        for t in &self.tasks {
            let s = self.task_settings(t)?;
            let at = |section: &str| {
                if self.task.contains_key(t) {
                    format!("[task.{t:?}] {section} (with the file's [{section}])")
                } else {
                    section.to_string()
                }
            };
            s.data.check(&at("data"))?;
            count(&format!("{}.updates", at("pretrain")), s.pretrain.updates, 1..=10_000_000)?;
            check_curve(&format!("{}.curve", at("pretrain")), &s.pretrain.curve, s.pretrain.updates)?;
            if !["tiny", "cpu", "paper"].contains(&s.pretrain.preset.as_str()) {
                bail!("{}.preset {:?}: expected tiny, cpu or paper", at("pretrain"), s.pretrain.preset);
            }
            s.baselines.check(&at("baselines"))?;
        }
        for (what, values) in [
            ("tasks", self.tasks.clone()),
            ("methods", self.methods.clone()),
            ("kappas", self.kappas.iter().map(|k| k.to_string()).collect()),
        ] {
            let mut seen = std::collections::BTreeSet::new();
            if let Some(twice) = values.iter().find(|v| !seen.insert(v.as_str())) {
                bail!("{what}: {twice} is listed twice (its jobs would share one directory)");
            }
        }
        let jobs = self.job_count();
        if jobs > MAX_JOBS {
            bail!("the grid has {jobs} jobs, more than {MAX_JOBS}: split it into several grid files");
        }
        count("resources.cpus", self.resources.cpus, 1..=1024)?;
        count("resources.mem_gb", self.resources.mem_gb, 1..=4096)?;
        count("resources.time_minutes", self.resources.time_minutes, 1..=43_200)?;
        for (what, v) in [("partition", &self.resources.partition), ("account", &self.resources.account)] {
            if !v.chars().all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c)) {
                bail!("resources.{what} {v:?}: expected letters, digits, '-', '_' and '.' only");
            }
        }
        Ok(())
    }

    /// How many jobs the plan of this grid has (worked out without making it; a task whose
    /// settings do not resolve counts as none, and is refused by [`GridSpec::check`]).
    pub(crate) fn job_count(&self) -> u64 {
        let agents = ["fb", "vcfb"].iter().filter(|a| !self.zero_shot_ids(a).is_empty()).count() as u64;
        let per_task = |t: &String| -> u64 {
            let Ok(s) = self.task_settings(t) else { return 0 };
            let scores = s.score.len() as u64;
            let baseline_jobs: u64 = self
                .baseline_methods()
                .iter()
                .map(|m| {
                    let variants = match m.thresholds {
                        crate::methods::Thresholds::Free | crate::methods::Thresholds::Conditioned => 1,
                        _ => self.kappas.len() as u64,
                    };
                    variants * s.baselines.points(m.id).len() as u64 * scores
                })
                .sum();
            let points = s.pretrain.points().len() as u64;
            let per_seed = u64::from(agents > 0) + agents * points * (1 + scores) + baseline_jobs;
            (1 + s.data.merge.len() as u64).saturating_add(self.train_seeds.saturating_mul(per_seed))
        };
        self.tasks.iter().map(per_task).fold(0u64, u64::saturating_add).saturating_add(1)
    }

    /// The zero-shot method ids of representation `agent` ("fb" or "vcfb"), expanded from the
    /// file's entries (a trailing `*` matches by prefix).
    pub(crate) fn zero_shot_ids(&self, agent: &str) -> Vec<String> {
        let catalogue = Catalogue::default();
        let ids: Vec<String> = catalogue.methods.iter().map(|m| m.id(agent)).collect();
        ids.into_iter()
            .filter(|id| agent_of(id) == Some(agent))
            .filter(|id| self.methods.iter().any(|w| crate::methods::id_matches(w, id)))
            .collect()
    }

    /// The baselines the file names, in catalogue order.
    pub(crate) fn baseline_methods(&self) -> Vec<crate::methods::TrainedMethod> {
        Catalogue::default().select_trained(&self.methods)
    }
}
