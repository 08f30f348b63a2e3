//! The experiment grid file (`experiments/grid-*.toml`): tasks, the data recipe, pre-training
//! seeds, methods by catalogue id, thresholds, evaluation seeds and one job's resources. Every
//! value is checked here, before any job is planned.

use std::path::Path;

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};

use crate::checks::count;
use crate::methods::Catalogue;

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
    /// What one job needs.
    #[serde(default)]
    pub resources: Resources,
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

/// `fbsafe collect`'s settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataRecipe {
    /// Transitions per task.
    pub transitions: u64,
    /// Behaviour policy (`mixture`, `uniform`, `ou`, `held`, `setpoint`).
    pub behaviour: String,
    /// Collection seed.
    pub seed: u64,
}

impl Default for DataRecipe {
    fn default() -> Self {
        DataRecipe { transitions: 100_000, behaviour: "mixture".into(), seed: 0 }
    }
}

/// `fbsafe train`'s settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Pretrain {
    /// Updates.
    pub updates: u64,
    /// Size preset (`tiny`, `cpu`, `paper`).
    pub preset: String,
}

impl Default for Pretrain {
    fn default() -> Self {
        Pretrain { updates: 2000, preset: "cpu".into() }
    }
}

/// `fbsafe baselines`' training settings.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselineTraining {
    /// Updates of each baseline.
    pub updates: u64,
    /// Rows per batch.
    pub batch: u64,
    /// Updates of CDT.
    pub cdt_updates: u64,
    /// Windows per CDT batch.
    pub cdt_batch: u64,
}

impl Default for BaselineTraining {
    fn default() -> Self {
        BaselineTraining { updates: 10_000, batch: 512, cdt_updates: 1_000, cdt_batch: 2048 }
    }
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
            if !t.starts_with("gym:") && envs::make(t).is_err() {
                bail!("tasks: unknown environment {t:?}; the built-in ones are {}", envs::names().join(", "));
            }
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
        count("data.transitions", self.data.transitions, 1..=1_000_000_000)?;
        count("pretrain.updates", self.pretrain.updates, 1..=10_000_000)?;
        if !["tiny", "cpu", "paper"].contains(&self.pretrain.preset.as_str()) {
            bail!("pretrain.preset {:?}: expected tiny, cpu or paper", self.pretrain.preset);
        }
        count("baselines.updates", self.baselines.updates, 1..=10_000_000)?;
        count("baselines.batch", self.baselines.batch, 1..=16_384)?;
        count("baselines.cdt_updates", self.baselines.cdt_updates, 1..=10_000_000)?;
        count("baselines.cdt_batch", self.baselines.cdt_batch, 1..=65_536)?;
        self.data
            .behaviour
            .parse::<crate::collect::CollectBehaviour>()
            .map_err(|e| anyhow::anyhow!("data.behaviour {:?}: {e}", self.data.behaviour))?;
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

    /// How many jobs the plan of this grid has (worked out without making it).
    pub(crate) fn job_count(&self) -> u64 {
        let agents = ["fb", "vcfb"].iter().filter(|a| !self.zero_shot_ids(a).is_empty()).count() as u64;
        let baseline_jobs: u64 = self
            .baseline_methods()
            .iter()
            .map(|m| match m.thresholds {
                crate::methods::Thresholds::Free | crate::methods::Thresholds::Conditioned => 1,
                _ => self.kappas.len() as u64,
            })
            .sum();
        let per_seed = u64::from(agents > 0) + 2 * agents + baseline_jobs;
        let per_task = 1u64.saturating_add(self.train_seeds.saturating_mul(per_seed));
        (self.tasks.len() as u64).saturating_mul(per_task).saturating_add(1)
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
