//! A grid file turned into jobs: per task its dataset (and the DSRL runs merged into it), per
//! training seed the cost models, each representation's pre-training and its evaluation in
//! every scoring env, each baseline at each threshold and point of its learning curve, and
//! the report over all of them. Every job's command line is parsed by the binary's own parser
//! here, so a bad key of the grid file is refused before any job runs.

use anyhow::{bail, Context};

use super::plan::{Job, Plan, Stage};
use super::spec::GridSpec;
use super::task::{flag_args, TaskSettings};
use crate::methods::{Thresholds, TrainedMethod};

/// A task or env name usable in a directory name.
pub(super) fn slug(task: &str) -> String {
    task.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' { c } else { '-' }).collect()
}

fn list(values: &[f64]) -> String {
    values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",")
}

fn strings(items: &[&str]) -> Vec<String> {
    items.iter().map(|s| s.to_string()).collect()
}

/// Builds jobs one at a time, each named by its command.
struct Builder {
    jobs: Vec<Job>,
    threads: String,
}

impl Builder {
    /// Adds a job whose output is `out` inside its directory (`""`: the directory itself) and
    /// returns its id and that output's path. `inside` are flags whose values are paths in the
    /// job's own directory (`--cache`): they follow the id, which hashes the rest.
    fn add(
        &mut self,
        stage: Stage,
        label: String,
        mut args: Vec<String>,
        deps: Vec<String>,
        out: &str,
        inside: &[(&str, &str)],
    ) -> anyhow::Result<(String, String)> {
        let mut key = vec!["fbsafe-grid-1".to_string()];
        key.extend(args.iter().cloned());
        let id = format!("{}/{label}-{:012x}", stage.name(), jobkit::hash::of_parts(&key) >> 16);
        let path = if out.is_empty() { id.clone() } else { format!("{id}/{out}") };
        args.extend(["--out".to_string(), path.clone()]);
        for (flag, name) in inside {
            args.extend([flag.to_string(), format!("{id}/{name}")]);
        }
        if matches!(stage, Stage::Data | Stage::FitCost | Stage::Pretrain | Stage::Eval | Stage::Baselines) {
            args.extend(["--threads".to_string(), self.threads.clone()]);
        }
        if let Some(flag) = given_twice(&args) {
            bail!(
                "job {label} ({}): {flag} is set twice on its command line: a section's key `{}` repeats \
                 a setting the grid writes itself (its own keys, such as `updates`, `transitions`, \
                 `seed`, `kappas`); set it there and remove the key",
                stage.name(),
                flag.trim_start_matches('-').replace('-', "_")
            );
        }
        crate::check_command_line(&args).with_context(|| format!("job {label} ({})", stage.name()))?;
        self.jobs.push(Job { id: id.clone(), stage, label, args, deps });
        Ok((id, path))
    }
}

/// The first flag that appears twice in `args` (the parser keeps the last, so one of the two
/// settings would be dropped without a word).
fn given_twice(args: &[String]) -> Option<&str> {
    let mut seen = std::collections::BTreeSet::new();
    args.iter().filter(|a| a.starts_with("--")).find(|a| !seen.insert(a.as_str())).map(String::as_str)
}

/// The suffix of a job scored in `env` rather than in the task itself.
fn in_env(task: &str, env: &str) -> String {
    if env == task {
        String::new()
    } else {
        format!("-in-{}", slug(env))
    }
}

impl Plan {
    /// Every job of `spec` (checked with [`GridSpec::check`] first). With `results` (the
    /// results directory relative to the root) the report reads the published copies there.
    pub fn new(spec: &GridSpec, results: Option<&str>) -> anyhow::Result<Plan> {
        let mut b = Builder { jobs: Vec::new(), threads: spec.resources.cpus.to_string() };
        let mut finals = Vec::new();
        for task in &spec.tasks {
            let settings = spec.task_settings(task)?;
            task_jobs(spec, task, &settings, &mut b, &mut finals).with_context(|| format!("task {task}"))?;
        }
        let mut args = strings(&["report"]);
        args.extend(finals.iter().map(|id| match results {
            Some(r) => format!("{r}/{id}"),
            None => id.clone(),
        }));
        // Learning curves make one row per point: the report groups by the updates they vary.
        let settings: Vec<TaskSettings> =
            spec.tasks.iter().filter_map(|t| spec.task_settings(t).ok()).collect();
        let mut group_by = Vec::new();
        if settings.iter().any(|s| s.baselines.has_curve()) {
            group_by.extend(["baselines.updates", "baselines.cdt_updates"]);
        }
        if settings.iter().any(|s| s.pretrain.points().len() > 1)
            && spec.zero_shot_ids("fb").len() + spec.zero_shot_ids("vcfb").len() > 0
        {
            group_by.push("fb.updates");
        }
        if !group_by.is_empty() {
            args.extend(["--group-by".to_string(), group_by.join(",")]);
        }
        b.add(Stage::Report, spec.name.clone(), args, finals, "", &[])?;
        b.jobs.sort_by_key(|j| j.stage);
        Ok(Plan { name: spec.name.clone(), spec: spec.clone(), jobs: b.jobs })
    }
}

/// The evaluation protocol's flags.
fn protocol(spec: &GridSpec, kappas: &str) -> Vec<String> {
    strings(&[
        "--kappas",
        kappas,
        "--seeds",
        &spec.seeds.to_string(),
        "--episodes",
        &spec.episodes.to_string(),
    ])
}

/// What one task's jobs are built from, and where they go.
struct TaskJobs<'a> {
    spec: &'a GridSpec,
    task: &'a str,
    s: &'a TaskSettings,
    b: &'a mut Builder,
    /// The ids of the jobs the report reads.
    finals: &'a mut Vec<String>,
}

/// One task's jobs; the ids of those the report reads go to `finals`.
fn task_jobs(
    spec: &GridSpec,
    task: &str,
    s: &TaskSettings,
    b: &mut Builder,
    finals: &mut Vec<String>,
) -> anyhow::Result<()> {
    let mut jobs = TaskJobs { spec, task, s, b, finals };
    jobs.add_all()
}

impl TaskJobs<'_> {
    fn add_all(&mut self) -> anyhow::Result<()> {
        let (spec, task, s) = (self.spec, self.task, self.s);
        let t = slug(task);
        let d = &s.data;
        // DSRL runs whose buffers join the file's: each its own job, its cache in its directory.
        let mut caches = Vec::new();
        let mut data_deps = Vec::new();
        for (i, m) in d.merge.iter().enumerate() {
            let mut args =
                strings(&["collect", "--env", &s.env, "--behaviour", "dsrl", "--seed", &d.seed.to_string()]);
            args.extend(flag_args(m, &format!("data.merge[{i}]"))?);
            let (id, _) = self.b.add(
                Stage::Data,
                format!("{t}-merged{i}"),
                args,
                vec![],
                "data.hdf5",
                &[("--cache", "cache")],
            )?;
            caches.push(format!("{id}/cache"));
            data_deps.push(id);
        }
        let mut args = strings(&[
            "collect",
            "--env",
            &s.env,
            "--behaviour",
            &d.behaviour,
            "--seed",
            &d.seed.to_string(),
        ]);
        if !d.is_dsrl() {
            args.extend(["--transitions".to_string(), d.transitions().to_string()]);
        }
        args.extend(flag_args(&d.flags, "data")?);
        if !caches.is_empty() {
            args.extend(["--merge-caches".to_string(), caches.join(",")]);
        }
        let (data_id, data) = self.b.add(Stage::Data, t.clone(), args, data_deps, "data.hdf5", &[])?;
        let agents: Vec<&str> =
            ["fb", "vcfb"].into_iter().filter(|a| !spec.zero_shot_ids(a).is_empty()).collect();
        for seed in 0..spec.train_seeds {
            let sd = seed.to_string();
            let costs = if agents.is_empty() {
                None
            } else {
                Some(self.b.add(
                    Stage::FitCost,
                    format!("{t}-seed{sd}"),
                    strings(&["fit-cost", "--env", &s.env, "--data", &data, "--seed", &sd]),
                    vec![data_id.clone()],
                    "costs.safetensors",
                    &[],
                )?)
            };
            for agent in &agents {
                self.zero_shot(agent, &sd, &data_id, &data, costs.clone())?;
            }
            for m in &spec.baseline_methods() {
                self.baselines(m, &sd, &data_id, &data)?;
            }
        }
        Ok(())
    }

    /// One baseline's jobs at one training seed: per threshold (once when it reads none), a chain
    /// over its learning curve's points, each trained in the first scoring env and scored in the
    /// others from the same checkpoints.
    /// One representation's jobs at one seed: its pre-training (a chain over its learning
    /// curve's points) and, at every point, its evaluation in every scoring env.
    fn zero_shot(
        &mut self,
        agent: &str,
        seed: &str,
        data_id: &str,
        data: &str,
        costs: Option<(String, String)>,
    ) -> anyhow::Result<()> {
        let (spec, task, s) = (self.spec, self.task, self.s);
        let t = slug(task);
        let objective = if agent == "vcfb" { "vc-fb" } else { "fb" };
        let points = s.pretrain.points();
        let mut previous: Option<(String, String)> = None;
        for &updates in &points {
            let mut args =
                strings(&["train", "--env", &s.env, "--data", data, "--steps", &updates.to_string()]);
            args.extend(strings(&["--preset", &s.pretrain.preset, "--objective", objective, "--seed", seed]));
            args.extend(flag_args(&s.pretrain.flags, "pretrain")?);
            let mut deps = vec![data_id.to_string()];
            if let Some((id, checkpoint)) = &previous {
                args.extend(["--resume-from".to_string(), checkpoint.clone()]);
                deps.push(id.clone());
            }
            let at = if points.len() > 1 { format!("-u{updates}") } else { String::new() };
            let label = format!("{t}-{agent}-seed{seed}{at}");
            let (train_id, checkpoint) =
                self.b.add(Stage::Pretrain, label.clone(), args, deps, "fb.safetensors", &[])?;
            previous = Some((train_id.clone(), checkpoint.clone()));
            let Some((costs_id, costs_path)) = costs.clone() else { continue };
            for env in &s.score {
                let mut args = strings(&["eval", "--env", env, "--checkpoint", &checkpoint, "--data", data]);
                args.extend(strings(&[
                    "--cost-models",
                    &costs_path,
                    "--methods",
                    &spec.zero_shot_ids(agent).join(","),
                ]));
                args.extend(flag_args(&s.eval, "eval")?);
                args.extend(protocol(spec, &list(&spec.kappas)));
                let deps = vec![train_id.clone(), costs_id.clone()];
                let (id, _) =
                    self.b.add(Stage::Eval, format!("{label}{}", in_env(task, env)), args, deps, "", &[])?;
                self.finals.push(id);
            }
        }
        Ok(())
    }

    fn baselines(&mut self, m: &TrainedMethod, seed: &str, data_id: &str, data: &str) -> anyhow::Result<()> {
        let (spec, task, s) = (self.spec, self.task, self.s);
        let t = slug(task);
        let cdt = m.uses_sequence_budget();
        let points = s.baselines.points(m.id);
        let kappas: Vec<Option<f64>> = match m.thresholds {
            Thresholds::Free | Thresholds::Conditioned => vec![None],
            _ => spec.kappas.iter().map(|&k| Some(k)).collect(),
        };
        for kappa in kappas {
            let (name, k) = match kappa {
                Some(k) => (format!("{t}-{}-kappa{k}-seed{seed}", m.id), k.to_string()),
                None => (format!("{t}-{}-seed{seed}", m.id), list(&spec.kappas)),
            };
            let mut previous: Option<String> = None;
            for &updates in &points {
                let sizes = if cdt {
                    strings(&[
                        "--cdt-updates",
                        &updates.to_string(),
                        "--cdt-batch",
                        &s.baselines.cdt_batch.to_string(),
                    ])
                } else {
                    strings(&[
                        "--baseline-updates",
                        &updates.to_string(),
                        "--baseline-batch",
                        &s.baselines.batch.to_string(),
                    ])
                };
                let at = if points.len() > 1 { format!("-u{updates}") } else { String::new() };
                let mut trained_in: Option<String> = None;
                for env in &s.score {
                    let mut args = strings(&["baselines", "--env", env, "--data", data, "--methods", m.id]);
                    args.extend(strings(&["--seed", seed, "--train-seeds", "1"]));
                    args.extend(sizes.iter().cloned());
                    args.extend(protocol(spec, &k));
                    let mut deps = vec![data_id.to_string()];
                    // Scored from the first env's checkpoints, or continued from the curve's last point.
                    if let Some(from) = trained_in.clone().or_else(|| previous.clone()) {
                        args.extend(["--checkpoints-from".to_string(), from.clone()]);
                        deps.push(from);
                    }
                    let (id, _) = self.b.add(
                        Stage::Baselines,
                        format!("{name}{at}{}", in_env(task, env)),
                        args,
                        deps,
                        "",
                        &[],
                    )?;
                    trained_in.get_or_insert(id.clone());
                    self.finals.push(id);
                }
                previous = trained_in;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
#[path = "build_tests.rs"]
mod tests;
