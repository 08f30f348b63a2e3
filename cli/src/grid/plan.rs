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
use crate::methods::Thresholds;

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

/// FNV-1a, 64 bits, finalised: stable across builds and platforms, which `std`'s hashers are not.
fn fnv1a(parts: &[String]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in parts.iter().flat_map(|p| p.bytes().chain(std::iter::once(0))) {
        h ^= u64::from(byte);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    // splitmix64's finaliser, so commands that differ in one late byte get unlike names.
    h = (h ^ (h >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    h ^ (h >> 31)
}

/// A task name usable in a directory name.
fn slug(task: &str) -> String {
    task.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '-' }).collect()
}

fn list(values: &[f64]) -> String {
    values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
}

/// Builds jobs one at a time, each named by its command.
struct Builder {
    jobs: Vec<Job>,
    threads: String,
}

impl Builder {
    /// Adds a job whose output is `out` inside its directory (`""`: the directory itself) and
    /// returns its id and that output's path.
    fn add(
        &mut self,
        stage: Stage,
        label: String,
        mut args: Vec<String>,
        deps: Vec<String>,
        out: &str,
    ) -> (String, String) {
        let mut key = vec!["fbsafe-grid-1".to_string()];
        key.extend(args.iter().cloned());
        let id = format!("{}/{label}-{:012x}", stage.name(), fnv1a(&key) >> 16);
        let path = if out.is_empty() { id.clone() } else { format!("{id}/{out}") };
        args.extend(["--out".to_string(), path.clone()]);
        if matches!(stage, Stage::Pretrain | Stage::Eval | Stage::Baselines) {
            args.extend(["--threads".to_string(), self.threads.clone()]);
        }
        self.jobs.push(Job { id: id.clone(), stage, label, args, deps });
        (id, path)
    }
}

fn strings(items: &[&str]) -> Vec<String> {
    items.iter().map(|s| s.to_string()).collect()
}

impl Plan {
    /// Every job of `spec`.
    pub fn new(spec: &GridSpec) -> Plan {
        let mut b = Builder { jobs: Vec::new(), threads: spec.resources.cpus.to_string() };
        let protocol = |kappas: &str| {
            strings(&[
                "--kappas",
                kappas,
                "--seeds",
                &spec.seeds.to_string(),
                "--episodes",
                &spec.episodes.to_string(),
            ])
        };
        let all_kappas = list(&spec.kappas);
        let agents: Vec<&str> =
            ["fb", "vcfb"].into_iter().filter(|a| !spec.zero_shot_ids(a).is_empty()).collect();
        let baselines = spec.baseline_methods();
        let mut finals = Vec::new();
        for task in &spec.tasks {
            let t = slug(task);
            let d = &spec.data;
            let (data_id, data) = b.add(
                Stage::Data,
                t.clone(),
                strings(&[
                    "collect",
                    "--env",
                    task,
                    "--transitions",
                    &d.transitions.to_string(),
                    "--behaviour",
                    &d.behaviour,
                    "--seed",
                    &d.seed.to_string(),
                ]),
                vec![],
                "data.hdf5",
            );
            for seed in 0..spec.train_seeds {
                let s = seed.to_string();
                let costs = (!agents.is_empty()).then(|| {
                    b.add(
                        Stage::FitCost,
                        format!("{t}-seed{s}"),
                        strings(&["fit-cost", "--env", task, "--data", &data, "--seed", &s]),
                        vec![data_id.clone()],
                        "costs.safetensors",
                    )
                });
                for agent in &agents {
                    let objective = if *agent == "vcfb" { "vc-fb" } else { "fb" };
                    let (train_id, checkpoint) = b.add(
                        Stage::Pretrain,
                        format!("{t}-{agent}-seed{s}"),
                        strings(&[
                            "train",
                            "--env",
                            task,
                            "--data",
                            &data,
                            "--steps",
                            &spec.pretrain.updates.to_string(),
                            "--preset",
                            &spec.pretrain.preset,
                            "--objective",
                            objective,
                            "--seed",
                            &s,
                        ]),
                        vec![data_id.clone()],
                        "fb.safetensors",
                    );
                    let (costs_id, costs_path) =
                        costs.clone().expect("cost models are fitted for every agent");
                    let mut args = strings(&[
                        "eval",
                        "--env",
                        task,
                        "--checkpoint",
                        &checkpoint,
                        "--data",
                        &data,
                        "--cost-models",
                        &costs_path,
                        "--methods",
                        &spec.zero_shot_ids(agent).join(","),
                    ]);
                    args.extend(protocol(&all_kappas));
                    let (eval_id, _) = b.add(
                        Stage::Eval,
                        format!("{t}-{agent}-seed{s}"),
                        args,
                        vec![train_id, costs_id],
                        "",
                    );
                    finals.push(eval_id);
                }
                for m in &baselines {
                    let kappas: Vec<Option<f64>> = match m.thresholds {
                        Thresholds::Free | Thresholds::Conditioned => vec![None],
                        _ => spec.kappas.iter().map(|&k| Some(k)).collect(),
                    };
                    for kappa in kappas {
                        let (label, k) = match kappa {
                            Some(k) => (format!("{t}-{}-kappa{k}-seed{s}", m.id), k.to_string()),
                            None => (format!("{t}-{}-seed{s}", m.id), all_kappas.clone()),
                        };
                        let mut args =
                            strings(&["baselines", "--env", task, "--data", &data, "--methods", m.id]);
                        args.extend(strings(&[
                            "--seed",
                            &s,
                            "--train-seeds",
                            "1",
                            "--baseline-updates",
                            &spec.baselines.updates.to_string(),
                            "--baseline-batch",
                            &spec.baselines.batch.to_string(),
                            "--cdt-updates",
                            &spec.baselines.cdt_updates.to_string(),
                            "--cdt-batch",
                            &spec.baselines.cdt_batch.to_string(),
                        ]));
                        args.extend(protocol(&k));
                        let (id, _) = b.add(Stage::Baselines, label, args, vec![data_id.clone()], "");
                        finals.push(id);
                    }
                }
            }
        }
        let mut args = strings(&["report"]);
        args.extend(finals.iter().cloned());
        b.add(Stage::Report, spec.name.clone(), args, finals, "");
        b.jobs.sort_by_key(|j| j.stage);
        Plan { name: spec.name.clone(), spec: spec.clone(), jobs: b.jobs }
    }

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
        let plan = Plan::new(&spec());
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
        let again = Plan::new(&spec());
        assert!(plan.jobs.iter().zip(&again.jobs).all(|(a, b)| a.id == b.id));
        let mut other = spec();
        other.pretrain.updates = 10;
        let changed = Plan::new(&other);
        let ids = |p: &Plan, s: Stage| p.stage(s).iter().map(|j| j.id.clone()).collect::<Vec<_>>();
        assert_eq!(ids(&plan, Stage::Data), ids(&changed, Stage::Data));
        assert_ne!(ids(&plan, Stage::Pretrain), ids(&changed, Stage::Pretrain));
        assert_ne!(ids(&plan, Stage::Eval), ids(&changed, Stage::Eval), "eval reads the new checkpoints");
        assert_eq!(ids(&plan, Stage::Baselines), ids(&changed, Stage::Baselines));
    }
}
