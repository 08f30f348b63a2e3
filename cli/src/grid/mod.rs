//! `fbsafe grid`: a whole benchmark as a grid of jobs. A grid file ([`spec`]) names tasks,
//! the data recipe, seeds, methods by catalogue id, thresholds and one job's resources;
//! [`plan`] turns it into jobs, each a plain `fbsafe` command line in a directory named by a
//! hash of its command, so reruns skip what is done and shared steps are made once. The jobs
//! run here ([`local`], N workers) or on a Slurm cluster as job arrays ([`slurm`]), both
//! through the same one-job runner ([`job`]); the last job merges every record into one report
//! (`fbsafe report`).

mod build;
mod estimate;
mod job;
mod local;
mod marker;
mod plan;
mod results;
mod sections;
mod slurm;
mod spec;
mod task;

use std::path::{Path, PathBuf};

use anyhow::{bail, Context};

pub use plan::{Plan, Stage};
pub use spec::GridSpec;

/// `fbsafe grid` subcommands.
#[derive(clap::Subcommand)]
pub enum GridCommand {
    /// Print a grid file's jobs (each a plain fbsafe command line) and which are done.
    Plan(GridArgs),
    /// Run a grid's jobs on this machine, --workers at a time, dependencies first; finished jobs
    /// are skipped, so a rerun resumes.
    Run(RunArgs),
    /// Write Slurm job arrays (one per stage, afterok dependencies) and submit.sh for a grid.
    Slurm(GridArgs),
    /// Run one job of a written plan (what the Slurm scripts call).
    Job(JobArgs),
}

/// A grid file and its root.
#[derive(clap::Args)]
pub struct GridArgs {
    /// The grid file (TOML; see experiments/grid-*.toml).
    file: PathBuf,
    /// Where the jobs' directories go (default runs/grid/NAME).
    #[arg(long)]
    root: Option<PathBuf>,
}

/// Arguments of `fbsafe grid run`.
#[derive(clap::Args)]
pub struct RunArgs {
    #[command(flatten)]
    grid: GridArgs,
    /// Jobs at a time (each uses the grid file's resources.cpus threads).
    #[arg(long, default_value_t = 2)]
    workers: u64,
    /// Run only the evaluations of these catalogue ids (the grid's `methods`) and the jobs they
    /// read; the merged report waits for a run without --only. A grid too long for one sitting
    /// can so be run a part at a time, its cheap methods first.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Run only the evaluations and baselines of these training seeds (of 0..train_seeds) and
    /// the jobs they read; with --only, both apply. The merged report waits for a full run.
    #[arg(long, value_delimiter = ',')]
    only_seeds: Vec<u64>,
}

/// Arguments of `fbsafe grid job`.
#[derive(clap::Args)]
pub struct JobArgs {
    /// A plan written by `fbsafe grid run`, `plan` or `slurm` (ROOT/plan.json).
    #[arg(long)]
    plan: PathBuf,
    /// The job's stage (data, fit-cost, pretrain, baselines, eval, report).
    #[arg(long)]
    stage: String,
    /// The job's index among its stage's jobs (Slurm's array task id).
    #[arg(long)]
    index: usize,
}

impl GridArgs {
    /// The checked grid, its plan (also written to ROOT/plan.json) and its root.
    fn plan(&self) -> anyhow::Result<(Plan, PathBuf)> {
        crate::checks::input_file("grid file", &self.file)?;
        let spec = GridSpec::load(&self.file)?;
        let root = self.root.clone().unwrap_or_else(|| Path::new("runs/grid").join(&spec.name));
        crate::checks::output_dir("--root", &root)?;
        let results = match &spec.results {
            Some(r) => {
                crate::checks::output_dir("results", r)?;
                Some(results::relative(&root, r)?)
            }
            None => None,
        };
        let plan =
            Plan::new(&spec, results.as_deref()).with_context(|| format!("{}", self.file.display()))?;
        plan.save(&root)?;
        Ok((plan, root))
    }
}

/// Which of the plan's jobs are done here or published in its results directory.
fn done(plan: &Plan, root: &Path) -> Vec<bool> {
    results::done(plan, root, plan.spec.results.as_deref())
}

fn exe() -> anyhow::Result<PathBuf> {
    std::env::current_exe().context("finding the fbsafe binary the jobs run")
}

/// Runs a `fbsafe grid` subcommand.
pub fn run(cmd: &GridCommand) -> anyhow::Result<()> {
    match cmd {
        GridCommand::Plan(args) => {
            let (plan, root) = args.plan()?;
            let done = done(&plan, &root);
            let is_todo =
                |j: &plan::Job| plan.jobs.iter().position(|x| x.id == j.id).is_some_and(|i| !done[i]);
            let n_done = done.iter().filter(|d| **d).count();
            println!("grid {}: {} jobs, {n_done} done, root {}", plan.name, plan.jobs.len(), root.display());
            let (core, wall) = estimate::estimate(&plan, 2, is_todo);
            println!(
                "estimate of what is left: {} of one core, about {} with --workers 2 (per-update and per-step \
                 times of the reference 2-core machine)",
                estimate::human(core),
                estimate::human(wall)
            );
            let stages: Vec<String> = Stage::ALL
                .into_iter()
                .map(|st| {
                    let secs: f64 = plan
                        .stage(st)
                        .iter()
                        .filter(|j| is_todo(j))
                        .map(|j| estimate::job_secs(&plan, j))
                        .sum();
                    format!("{} {}", st.name(), estimate::human(secs))
                })
                .collect();
            println!("by stage: {}", stages.join(", "));
            for (j, d) in plan.jobs.iter().zip(&done) {
                let state = if *d { "done" } else { "todo" };
                println!("{state}  {}  {}", j.id, j.command_line());
            }
            Ok(())
        }
        GridCommand::Run(args) => {
            crate::checks::count("--workers", args.workers, 1..=1024)?;
            let (plan, root) = args.grid.plan()?;
            // One `grid run` per root: a second one would run every job again beside it.
            let _lock = jobkit::lock::OutputLock::acquire(&root)?;
            crate::checks::threads(plan.spec.resources.cpus as usize)
                .map_err(|e| anyhow::anyhow!("resources.cpus: {e} (each job's --threads here)"))?;
            if let Some(results) = &plan.spec.results {
                let stale = results::stale(&plan, results);
                if !stale.is_empty() {
                    tracing::warn!(
                        "{} result directories under {} are not jobs of this grid (an older version of it?); \
                         `fbsafe report {}` would merge them too: {}",
                        stale.len(),
                        results.display(),
                        results.display(),
                        stale.iter().take(5).map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
                    );
                }
            }
            let plan = if args.only.is_empty() { plan } else { plan.only(&args.only)? };
            let plan = if args.only_seeds.is_empty() { plan } else { plan.only_seeds(&args.only_seeds)? };
            let done = done(&plan, &root);
            let is_todo =
                |j: &plan::Job| plan.jobs.iter().position(|x| x.id == j.id).is_some_and(|i| !done[i]);
            let (_, wall) = estimate::estimate(&plan, args.workers as usize, is_todo);
            if wall > 0.0 {
                tracing::info!("estimated time: {} with {} workers", estimate::human(wall), args.workers);
            }
            let summary = local::run(&plan, &root, &exe()?, args.workers as usize, &done)?;
            let report = plan.stage(Stage::Report).first().map(|j| root.join(j.dir()).join("report.md"));
            if summary.ran == 0 && summary.failed.is_empty() && summary.blocked == 0 {
                println!(
                    "nothing to do: all {} jobs of grid {} are done ({})",
                    plan.jobs.len(),
                    plan.name,
                    root.display()
                );
            } else {
                println!(
                    "grid {}: {} jobs run, {} done before, {} failed, {} not started (a dependency failed)",
                    plan.name,
                    summary.ran,
                    summary.already,
                    summary.failed.len(),
                    summary.blocked
                );
            }
            for (id, why) in &summary.failed {
                println!("failed: {id}: {why}");
            }
            if !summary.failed.is_empty() {
                bail!(
                    "{} of the grid's jobs failed (above); a rerun retries them and skips the rest",
                    summary.failed.len()
                );
            }
            if let Some(r) = report.filter(|r| r.exists()) {
                println!("merged report: {}", r.display());
            }
            Ok(())
        }
        GridCommand::Slurm(args) => {
            let (plan, root) = args.plan()?;
            for path in slurm::write(&plan, &root, &exe()?)? {
                println!("wrote {}", path.display());
            }
            println!("submit with: bash {}", root.join("slurm/submit.sh").display());
            Ok(())
        }
        GridCommand::Job(args) => run_one(args),
    }
}

/// `fbsafe grid job`: one job of a plan, skipped when done, refused while a dependency is not.
fn run_one(args: &JobArgs) -> anyhow::Result<()> {
    crate::checks::input_file("--plan", &args.plan)?;
    let plan = Plan::load(&args.plan)?;
    let root = args.plan.parent().unwrap_or(Path::new(".")).to_path_buf();
    let Some(stage) = Stage::ALL.into_iter().find(|s| s.name() == args.stage) else {
        bail!("--stage {:?}: expected one of {}", args.stage, Stage::ALL.map(Stage::name).join(", "));
    };
    let jobs = plan.stage(stage);
    let Some(job) = jobs.get(args.index) else {
        bail!(
            "--index {}: stage {} has {} jobs (0..={})",
            args.index,
            stage.name(),
            jobs.len(),
            jobs.len().saturating_sub(1)
        );
    };
    let done = done(&plan, &root);
    let done_at = |id: &str| plan.jobs.iter().position(|j| j.id == id).map(|i| done[i]);
    if done_at(&job.id) == Some(true) {
        println!("{} is done already", job.id);
        return Ok(());
    }
    for dep in &job.deps {
        match done_at(dep) {
            None => bail!("{}: unknown dependency {dep}", job.id),
            Some(false) => bail!("{} needs {dep}, which is not done", job.id),
            Some(true) => {}
        }
    }
    let index = plan.jobs.iter().position(|j| j.id == job.id).unwrap_or(0);
    let limit = std::time::Duration::from_secs(60 * plan.spec.resources.time_minutes);
    match job::spawn(&exe()?, &root, job, index, limit)?.wait(&root, job) {
        job::Ended::Done(secs) => {
            if let Some(results) = &plan.spec.results {
                results::publish(&root, results, job).with_context(|| {
                    format!("{} is done, but publishing it to {}", job.id, results.display())
                })?;
            }
            println!("{} done in {secs:.0} s", job.id);
            Ok(())
        }
        job::Ended::Failed(why) => bail!("{} failed: {why}", job.id),
    }
}
