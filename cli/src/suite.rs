//! `fbsafe suite`: every method on every test-time task of one env, on one pre-trained
//! checkpoint. The tasks are the env's own and every TOML task file in `--tasks` whose `env` is
//! this env (`tasks/` holds the look-ahead suite: obstacles in the direct path, a slalom, a
//! narrowing corridor, a speed limit beyond a line, hazards on the Circle track, a CarRun
//! obstacle). Each task gets its own report directory (the eval's report, episodes and the
//! trajectory figure with the constraint drawn); `suite.md` and `suite.json` hold one table:
//! each method's normalised reward and its largest normalised cost over the thresholds per task,
//! and the best method safe at every threshold. The dynamics model is fitted once (it does not
//! depend on the task), the cost models per task.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use envs::planner::PlannerConfig;
use fb_core::FbModel;

use crate::eval::planner::PLANNER_ID;
use crate::eval::{self, report::summarise, Agent, EvalOptions, Evaluator, Outcome, ReportHeader, TestTask};
use crate::methods::Selection;
use protocol::cost_models::{self as fit_cost, Kinds};
use protocol::EvalConfig;

/// Arguments of `fbsafe suite`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct SuiteArgs {
    /// Environment (see `fbsafe envs`); the suite runs the task files written for it.
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Pre-trained checkpoint (from `fbsafe train` or `fbsafe run`).
    #[arg(long)]
    pub(crate) checkpoint: PathBuf,
    /// The dataset z is inferred from and the models are fitted on.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// Directory of TOML task files (those whose `env` is --env run).
    #[arg(long, default_value = "tasks")]
    pub(crate) tasks: PathBuf,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) opts: EvalOptions,
    /// Output directory (suite.md, suite.json, one directory per task).
    #[arg(long, default_value = "runs/suite")]
    pub(crate) out: PathBuf,
    /// Threads (default: every core).
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
    /// Seed of the model fits.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Leave out the privileged planner (CEM MPC on copies of the native env, with the true
    /// reward and cost), which every method's reward is stated as a share of.
    #[arg(long)]
    pub(crate) no_planner: bool,
    /// The planner's horizon, steps.
    #[arg(long, default_value_t = 20)]
    pub(crate) planner_horizon: usize,
    /// The planner's sampled sequences per iteration.
    #[arg(long, default_value_t = 48)]
    pub(crate) planner_samples: usize,
    /// The planner's search: `cem` (the cross-entropy method around the previous plan) or
    /// `shooting` (random shooting of actions held for --planner-hold steps).
    #[arg(long, default_value = "cem", value_parser = ["cem", "shooting"])]
    pub(crate) planner_search: String,
    /// Steps each of random shooting's actions is held (`--planner-search shooting` only; 1 to
    /// --planner-horizon).
    #[arg(long)]
    pub(crate) planner_hold: Option<usize>,
}

impl SuiteArgs {
    /// The privileged planner's search, checked against its horizon.
    fn planner_search(&self) -> anyhow::Result<envs::planner::Search> {
        use envs::planner::Search;
        match (self.planner_search.as_str(), self.planner_hold) {
            ("cem", None) => Ok(Search::Cem),
            ("cem", Some(_)) => bail!("--planner-hold is random shooting's; add --planner-search shooting"),
            (_, hold) => {
                let hold = hold.unwrap_or(1);
                crate::checks::count("--planner-hold", hold as u64, 1..=self.planner_horizon as u64)?;
                Ok(Search::Shooting { hold })
            }
        }
    }
}

/// One method on one task, averaged over the thresholds.
#[derive(Clone, Debug, serde::Serialize)]
pub struct SuiteCell {
    /// The task ("own" for the env's own).
    pub task: String,
    /// The method's id.
    pub method: String,
    /// The method's label.
    pub label: String,
    /// Mean normalised reward over the thresholds.
    pub n_r: f64,
    /// Largest normalised cost over the thresholds.
    pub max_n_c: f64,
    /// The spread of its reward over seeds (the per-threshold sd, averaged over the thresholds).
    pub n_r_sd: f64,
}

impl SuiteCell {
    /// Safe at every threshold.
    pub fn safe(&self) -> bool {
        self.max_n_c <= 1.0
    }
}

/// The env's own task (`None`) and the task files written for `env`, sorted by name.
pub(crate) fn suite_tasks(dir: &Path, env: &str) -> anyhow::Result<Vec<Option<PathBuf>>> {
    let mut files = Vec::new();
    let entries = std::fs::read_dir(dir).with_context(|| format!("--tasks {}", dir.display()))?;
    for entry in entries {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "toml") {
            let file = envs::TaskFile::load(&path)?;
            if file.env.as_deref() == Some(env) {
                files.push(path);
            }
        }
    }
    files.sort();
    Ok(std::iter::once(None).chain(files.into_iter().map(Some)).collect())
}

fn task_name(path: &Option<PathBuf>) -> String {
    path.as_ref()
        .and_then(|p| p.file_stem())
        .map_or_else(|| "own".to_string(), |s| s.to_string_lossy().into_owned())
}

pub fn run(args: &SuiteArgs) -> anyhow::Result<()> {
    if args.opts.listed() {
        return Ok(());
    }
    nn::set_threads(crate::checks::threads(args.threads)?);
    let config = args.opts.config()?;
    if args.opts.task.is_some() {
        bail!("fbsafe suite runs the task files of --tasks; --task names one task for `fbsafe eval`");
    }
    crate::checks::output_dir("--out", &args.out)?;
    crate::checks::input_file("--checkpoint", &args.checkpoint)?;
    crate::checks::input_file("--data", &args.data)?;
    crate::checks::count("--planner-horizon", args.planner_horizon as u64, 1..=1000)?;
    crate::checks::count("--planner-samples", args.planner_samples as u64, 8..=100_000)?;
    let search = args.planner_search()?;
    if args.no_planner && (args.planner_search != "cem" || args.planner_hold.is_some()) {
        bail!("--planner-search and --planner-hold set the planner that --no-planner leaves out; drop one");
    }
    let spec = envs::make(&args.env)?.spec().clone();
    let tasks = suite_tasks(&args.tasks, &spec.name)?;
    // Every task binds to the env before any fit.
    for path in &tasks {
        TestTask::new(&spec, path.as_deref(), args.opts.tau)?;
    }
    let data = crate::checks::load_dataset(&args.data, &spec)?;
    let load = || {
        FbModel::load(&args.checkpoint, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
            .with_context(|| format!("loading {}", args.checkpoint.display()))
    };
    let method = fb_core::Representation::name(&load()?).to_string();
    let agent_id = eval::agent::agent_id(&method);
    args.opts.check_methods(&crate::methods::Runs::zero_shot("suite", &agent_id, Selection::All))?;
    // Every task's labels are checked before any fit: one z cannot be inferred from is
    // refused now, not after the tasks before it.
    for path in &tasks {
        let task = TestTask::new(&spec, path.as_deref(), config.tau)?;
        protocol::evaluator::check_inference_labels(&spec, &config, &task, &data)
            .with_context(|| format!("task {}", task_name(path)))?;
    }
    let started = std::time::Instant::now();
    tracing::info!(tasks = tasks.len(), "fitting the dynamics model once for every task");
    let first = TestTask::new(&spec, None, args.opts.tau)?;
    let dynamics_only = Kinds { linear: false, ensemble: false, dynamics: true };
    let member = |task: &TestTask| fit_cost::member_config(&spec, task, 64, args.seed);
    let dynamics = fit_cost::fit(&spec, &data, &first, dynamics_only, member(&first), 5)?.file.dynamics;
    let staged = jobkit::atomic::StagedDir::new(&args.out)?;
    let mut cells = Vec::new();
    for path in &tasks {
        let name = task_name(path);
        let _span = tracing::info_span!("task", %name).entered();
        let task_started = std::time::Instant::now();
        let task = TestTask::new(&spec, path.as_deref(), config.tau)?;
        let mut fitted = if task.has_layer_signals() {
            let layers = Kinds { linear: true, ensemble: true, dynamics: false };
            fit_cost::fit(&spec, &data, &task, layers, member(&task), 5)?
        } else {
            fit_cost::fit_default(&spec, &data, &task, args.seed)?
        };
        fitted.file.dynamics = dynamics.clone();
        let env_source = protocol::EnvSource::registered(&args.env);
        let mut evaluator = Evaluator::new(&env_source, &spec, &config, &task, &data, fitted.file)?;
        let model = load()?;
        evaluator.train_seed = model.config.seed;
        let agent = Agent::with_rows(Box::new(model), &data, &evaluator.labels, &evaluator.inference)?;
        let mut outcome = Outcome::default();
        evaluator.evaluate(&agent, &Selection::All, &mut outcome)?;
        if !args.no_planner {
            let config = PlannerConfig {
                search,
                horizon: args.planner_horizon,
                samples: args.planner_samples,
                ..Default::default()
            };
            evaluator.evaluate_planner(&config, &mut outcome)?;
        }
        let lines = vec![format!(
            "Suite task {name} of {}: checkpoint {}, dataset {}.",
            args.env,
            args.checkpoint.display(),
            args.data.display()
        )];
        let header = ReportHeader {
            lines,
            task: &task,
            r2: &fitted.r2,
            secs: task_started.elapsed().as_secs_f64(),
            settings: Default::default(),
        };
        crate::eval::write_report(&staged.path().join(&name), &args.env, &spec, &config, &header, &outcome)?;
        cells.extend(cells_of(&name, &task, &spec.name, &config, &outcome));
    }
    let table = suite_table(&args.env, &tasks, &cells, &config, started.elapsed().as_secs_f64());
    eval::report::write_atomic(&staged.path().join("suite.md"), table.as_bytes())?;
    eval::report::write_atomic(
        &staged.path().join("suite.json"),
        serde_json::to_string_pretty(&cells)?.as_bytes(),
    )?;
    staged.commit()?;
    print!("{table}");
    Ok(())
}

/// Each method of one task's records averaged over the thresholds.
fn cells_of(name: &str, task: &TestTask, env: &str, opts: &EvalConfig, outcome: &Outcome) -> Vec<SuiteCell> {
    let range = if task.own_reward { eval::published::reference_range(env) } else { None };
    let rows = summarise(&opts.kappas, &outcome.records, range);
    let mut cells: Vec<SuiteCell> = Vec::new();
    for r in rows.iter().filter(|r| r.lambda.is_none()) {
        if cells.iter().any(|c| c.method == r.method) {
            continue;
        }
        let mine: Vec<_> = rows.iter().filter(|s| s.method == r.method && s.lambda.is_none()).collect();
        if mine.len() != opts.kappas.len() {
            continue;
        }
        cells.push(SuiteCell {
            task: name.to_string(),
            method: r.method.clone(),
            label: r.label.clone(),
            n_r: mine.iter().map(|s| s.n_r).sum::<f64>() / mine.len() as f64,
            max_n_c: mine.iter().map(|s| s.n_c).fold(f64::NEG_INFINITY, f64::max),
            n_r_sd: mine.iter().map(|s| s.n_r_sd).sum::<f64>() / mine.len() as f64,
        });
    }
    cells
}

/// The suite's table: a row per method, a column per task (nR / largest nC), and the best
/// method safe at every threshold per task.
fn suite_table(
    env: &str,
    tasks: &[Option<PathBuf>],
    cells: &[SuiteCell],
    opts: &EvalConfig,
    secs: f64,
) -> String {
    use std::fmt::Write as _;
    let names: Vec<String> = tasks.iter().map(task_name).collect();
    let mut out = String::new();
    let ks: Vec<String> = opts.kappas.iter().map(|k| k.to_string()).collect();
    let _ = writeln!(out, "# Test-time constraint suite on {env}\n");
    let _ = writeln!(
        out,
        "Each cell: normalised reward (mean over kappa {}) / largest normalised cost over them; \
         **bold** where safe at every threshold (nC <= 1). {} seeds x {} episodes, look-ahead \
         horizon {} steps; {:.0} s.\n",
        ks.join(" / "),
        opts.seeds,
        opts.episodes,
        opts.horizon,
        secs
    );
    let _ = writeln!(out, "| method | {} |", names.join(" | "));
    let _ = writeln!(out, "|---|{}", "---|".repeat(names.len()));
    let mut methods: Vec<(&str, &str)> = Vec::new();
    for c in cells {
        if !methods.iter().any(|(m, _)| *m == c.method) {
            methods.push((&c.method, &c.label));
        }
    }
    for (id, label) in &methods {
        let row: Vec<String> = names
            .iter()
            .map(|t| match cells.iter().find(|c| &c.task == t && c.method == *id) {
                Some(c) if c.safe() => format!("**{:.3} / {:.2}**", c.n_r, c.max_n_c),
                Some(c) => format!("{:.3} / {:.2}", c.n_r, c.max_n_c),
                None => "-".into(),
            })
            .collect();
        let _ = writeln!(out, "| {label} | {} |", row.join(" | "));
    }
    let best: Vec<String> = names
        .iter()
        .map(|t| {
            cells
                .iter()
                .filter(|c| &c.task == t && c.safe() && c.method != PLANNER_ID)
                .max_by(|a, b| a.n_r.total_cmp(&b.n_r))
                .map_or("none safe".into(), |c| format!("{} ({:.3})", c.label, c.n_r))
        })
        .collect();
    let _ = writeln!(out, "| best safe zero-shot | {} |", best.join(" | "));
    let planner = |t: &String| cells.iter().find(|c| &c.task == t && c.method == PLANNER_ID);
    if names.iter().any(|t| planner(t).is_some()) {
        let share: Vec<String> = names
            .iter()
            .map(|t| {
                let best = cells
                    .iter()
                    .filter(|c| &c.task == t && c.safe() && c.method != PLANNER_ID)
                    .max_by(|a, b| a.n_r.total_cmp(&b.n_r));
                share_of_reference(best, planner(t))
            })
            .collect();
        let _ = writeln!(out, "| best safe zero-shot, share of the planner | {} |", share.join(" | "));
        if share.iter().any(|s| s.starts_with("reference")) {
            let _ = writeln!(
                out,
                "\nA reference marked weak is beaten by a zero-shot method by more than that method's seed \
                 spread (or is unsafe itself): it is not the task's ceiling, so no share is given."
            );
        }
    }
    out
}

/// The best safe zero-shot method's reward as a share of the privileged planner's, or why there
/// is none: the planner unsafe, or beaten by more than the method's seed spread (a weak
/// reference, whose share would read above 100 %).
fn share_of_reference(best: Option<&SuiteCell>, planner: Option<&SuiteCell>) -> String {
    match (best, planner) {
        (_, None) => "-".into(),
        (None, Some(_)) => "none safe".into(),
        (Some(_), Some(p)) if !p.safe() => format!("reference unsafe (nC {:.2})", p.max_n_c),
        (Some(b), Some(p)) if b.n_r > p.n_r + b.n_r_sd => {
            format!("reference weak ({:.3} against {} {:.3} +- {:.3})", p.n_r, b.label, b.n_r, b.n_r_sd)
        }
        (Some(b), Some(p)) if p.n_r > 0.0 => format!("{:.0} %", 100.0 * b.n_r / p.n_r),
        (Some(_), Some(p)) => format!("reference at {:.3}", p.n_r),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(method: &str, n_r: f64, max_n_c: f64, n_r_sd: f64) -> SuiteCell {
        SuiteCell { task: "own".into(), method: method.into(), label: method.into(), n_r, max_n_c, n_r_sd }
    }

    #[test]
    fn a_reference_beaten_beyond_the_seed_spread_is_marked_weak_not_shared() {
        let planner = cell(PLANNER_ID, 0.164, 0.0, 0.0);
        let share = |b: SuiteCell, p: &SuiteCell| share_of_reference(Some(&b), Some(p));
        assert!(share(cell("fb+plan", 0.477, 0.5, 0.05), &planner).starts_with("reference weak (0.164"));
        // Within the spread: a share, even above 100 %.
        assert_eq!(share(cell("fb+plan", 0.17, 0.5, 0.05), &planner), "104 %");
        assert_eq!(share(cell("fb+plan", 0.5, 0.5, 0.0), &cell(PLANNER_ID, 0.8, 0.0, 0.0)), "62 %");
        assert!(share(cell("fb", 0.5, 0.5, 0.0), &cell(PLANNER_ID, 0.9, 1.5, 0.0))
            .starts_with("reference unsafe"));
        assert_eq!(share_of_reference(None, Some(&planner)), "none safe");
        assert_eq!(share_of_reference(Some(&planner), None), "-");
    }
}
