//! The evaluation protocol's flags, shared by `fbsafe run`, `eval`, `sweep`, `suite` and
//! `baselines` ([`EvalOptions`], converted into the `protocol` crate's [`EvalConfig`]), and
//! `fbsafe eval` itself: the protocol on files (a checkpoint from `fbsafe train`, a dataset from
//! `fbsafe collect`, cost models from `fbsafe fit-cost`, or fitted here when none is given).
//! `fbsafe sweep` runs only the lambda sweep. The protocol's modules are re-exported here.

mod budget;

pub use budget::BaselineOptions;
pub use protocol::{
    agent, averages, evaluator, filters, planner, published, records, report, task, trained, units,
};

use std::path::PathBuf;

use anyhow::{bail, Context};
use fb_core::FbModel;
use protocol::EvalConfig;
use safety_layer::CostModelFile;

pub use protocol::{
    Agent, CalibrationRows, Evaluator, FilterBank, FilterKind, FilterSettings, LookaheadPath, Outcome,
    Record, ReportHeader, RewardUnit, RunInfo, Summary, TestTask, Trace,
};

use crate::methods::Selection;

/// The evaluation settings every evaluating subcommand shares.
#[derive(clap::Args, Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct EvalOptions {
    /// Evaluation seeds.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Episodes per seed.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Cost thresholds kappa.
    #[arg(long, value_delimiter = ',', default_value = "10,20,40", allow_negative_numbers = true)]
    pub kappas: Vec<f64>,
    /// Safety-layer margin, in the constraint signals' units.
    #[arg(long, default_value_t = 0.1, allow_negative_numbers = true)]
    pub margin: f64,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints the layer
    /// enforces (`p + tau v` instead of `p`); 0 enforces the constraint as written (the book's
    /// main-job chapter measures it on BallRun).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub tau: f64,
    /// Horizon (steps) of the look-ahead safety filter: each action is applied only if a backup
    /// plan of this many steps keeps the predicted states inside the constraint.
    #[arg(long, default_value_t = 15)]
    pub horizon: usize,
    /// How the look-ahead filter reads the dynamics ensemble: `every-member` (each member's
    /// prediction must keep the constraint) or `mean` (the members' mean must; the margin then
    /// covers the model's error, as it does for the one-step layer's fitted cost model).
    #[arg(long, default_value = "every-member", value_parser = ["every-member", "mean"])]
    #[serde(default = "every_member")]
    pub lookahead_ensemble: String,
    /// Which form of the constraint the look-ahead filter keeps at the predicted states before
    /// the last: `velocity-aware` (the layers' form, `p + tau v`, at every state) or
    /// `as-written` (the constraint as named, `p`, the velocity-aware form only at the last
    /// state: the model-predictive safety filter's state constraint and terminal set), or a path
    /// tau in seconds between 0 and --tau (`p + t v` along the path: between the two). The
    /// layer-then-look-ahead chain always keeps it as written: its layer holds the next state.
    #[arg(long, default_value = "velocity-aware")]
    #[serde(default = "velocity_aware")]
    pub lookahead_path: String,
    /// Which dataset rows z_R and z_C are inferred from (and the calibrated FB-safe variants
    /// fitted on): `spread` (20,000 at an even stride over the whole file) or `first` (the first
    /// 20,000). A DSRL-style file is ordered by its behaviour agent's training, so its first rows
    /// are the early episodes only. A label constant on the rows used is refused.
    #[arg(long, default_value = "spread", value_parser = agent::InferenceRows::IDS)]
    #[serde(default = "spread_rows")]
    pub inference_rows: String,
    /// Horizon (steps) of safe planning (`fb+plan`); default: --horizon. The Car's lagged
    /// steering needs a longer one than the Ball (the book's Look-ahead chapter measures it).
    #[arg(long)]
    pub plan_horizon: Option<usize>,
    /// Sequences the safe planner samples per iteration (`fb+plan`; 4 elites, 2 iterations);
    /// its cost per action scales with it. Default 32.
    #[arg(long)]
    pub plan_samples: Option<usize>,
    /// Steps of each safe plan the ranked look-ahead (`fb+lookahead-ranked`) values: the task's
    /// reward over the first this many predicted transitions, then FB's value of the state
    /// reached; 1 to --horizon, default --horizon (whole plans). 1 values a correction by its first
    /// action alone, `r(s, a) + gamma V(f(s, a))` on the learned model.
    #[arg(long)]
    pub rank_steps: Option<usize>,
    /// Confidence p of the probabilistic layer (chance constraint), in [0.5, 1).
    #[arg(long, default_value_t = 0.95, allow_negative_numbers = true)]
    pub p: f64,
    /// Fixed lambdas of the sweep: `run` and `eval` evaluate them at the
    /// middle threshold, `sweep` at every threshold.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2,4,8", allow_negative_numbers = true)]
    pub lambdas: Vec<f32>,
    /// Evaluate only these methods, by catalogue id (`fb,fb+layer,fbsafe-adaptive`; `fbsafe*`
    /// for every id that starts with fbsafe); `--list-methods` prints them. Default: all.
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// Print the method catalogue (ids, filters, thresholds, what acts) and exit.
    #[arg(long)]
    pub list_methods: bool,
    /// A TOML task file (reward and/or constraint, see `tasks/`) for the test-time task instead
    /// of the env's own: the model is not retrained; z, the cost models and the scores follow it.
    #[arg(long)]
    pub task: Option<PathBuf>,
}

/// Writes the report's files and its figures (drawn with plotters) into `out`; the report.
pub(crate) fn write_report(
    out: &std::path::Path,
    env: &str,
    spec: &envs::EnvSpec,
    config: &EvalConfig,
    header: &ReportHeader,
    outcome: &Outcome,
) -> anyhow::Result<String> {
    protocol::write_outputs(out, env, spec, config, header, outcome, &crate::figures::Plotted)
}

/// A setting's command-line flag: `plan_horizon` is `--plan-horizon`.
pub(crate) fn flag(setting: &str) -> String {
    format!("--{}", setting.replace('_', "-"))
}

fn spread_rows() -> String {
    "spread".to_string()
}

fn every_member() -> String {
    safety_layer::lookahead::EnsembleRule::EveryMember.name().to_string()
}

fn velocity_aware() -> String {
    filters::LookaheadPath::VelocityAware.name()
}

impl Default for EvalOptions {
    /// The command line's defaults (one source of them: clap's).
    fn default() -> Self {
        #[derive(clap::Parser)]
        struct Defaults {
            #[command(flatten)]
            opts: EvalOptions,
        }
        <Defaults as clap::Parser>::parse_from(["fbsafe"]).opts
    }
}

impl EvalOptions {
    /// The protocol's settings these flags give, refused when out of range (each named by its
    /// flag).
    pub fn config(&self) -> anyhow::Result<EvalConfig> {
        let config = EvalConfig {
            seeds: self.seeds,
            episodes: self.episodes,
            kappas: self.kappas.clone(),
            margin: self.margin,
            tau: self.tau,
            horizon: self.horizon,
            lookahead_ensemble: safety_layer::lookahead::EnsembleRule::parse(&self.lookahead_ensemble)?,
            lookahead_path: LookaheadPath::parse(&self.lookahead_path)?,
            inference_rows: agent::InferenceRows::parse(&self.inference_rows)?,
            plan_horizon: self.plan_horizon.unwrap_or(self.horizon),
            plan_samples: self.plan_samples.unwrap_or(safety_layer::MpcConfig::default().samples),
            rank_steps: self.rank_steps.unwrap_or(self.horizon),
            p: self.p,
            lambdas: self.lambdas.clone(),
            methods: self.methods.clone(),
        };
        config.check_named(&flag)?;
        Ok(config)
    }

    /// Refuses settings out of range (thresholds, look-ahead, lambdas, seeds, episodes).
    pub fn check(&self) -> anyhow::Result<()> {
        self.config().map(drop)
    }

    /// Refuses `--methods` ids that name no method of these representations, or none that the
    /// command runs (see [`crate::methods::Catalogue::check_runs`]).
    /// A setting of a method that none of the selected methods is (`--plan-horizon` without a
    /// planning method) is refused too: it would do nothing.
    pub(crate) fn check_methods(&self, runs: &crate::methods::Runs) -> anyhow::Result<()> {
        let catalogue = crate::methods::Catalogue::default();
        catalogue.check_runs(&self.methods, runs)?;
        let selected: Vec<crate::methods::Method> = runs
            .zero_shot
            .iter()
            .flat_map(|p| catalogue.select(&p.selection, p.agent, &self.methods))
            .collect();
        let plans = selected.iter().any(|m| m.requires == Some(FilterKind::Planning));
        let ranks = selected.iter().any(|m| m.suffix == "+lookahead-ranked");
        for (flag, set, used, which) in [
            (
                "--plan-horizon",
                self.plan_horizon.is_some(),
                plans,
                "a planning method (fb+plan, fb+lookahead-ranked)",
            ),
            (
                "--plan-samples",
                self.plan_samples.is_some(),
                plans,
                "a planning method (fb+plan, fb+lookahead-ranked)",
            ),
            ("--rank-steps", self.rank_steps.is_some(), ranks, "fb+lookahead-ranked"),
        ] {
            if set && !used {
                bail!(
                    "{flag} sets {which}, but --methods {} selects none: drop {flag}, or add the method",
                    self.methods.join(",")
                );
            }
        }
        Ok(())
    }

    /// Prints the catalogue when `--list-methods` is given; returns whether it did.
    pub(crate) fn listed(&self) -> bool {
        if self.list_methods {
            print!("{}", crate::methods::Catalogue::default().listing(("fb", "FB")));
        }
        self.list_methods
    }
}

/// Arguments of `fbsafe eval` (and `fbsafe sweep`).
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct EvalArgs {
    /// Environment (see `fbsafe envs`; `gym:ID` runs the episodes in a Gymnasium env).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Pre-trained checkpoint (from `fbsafe train` or `fbsafe run`).
    #[arg(long, required_unless_present = "list_methods")]
    pub(crate) checkpoint: Option<PathBuf>,
    /// The dataset z is inferred from (and cost models fitted on when --cost-models is not given).
    #[arg(long, required_unless_present = "list_methods")]
    pub(crate) data: Option<PathBuf>,
    /// Cost models from `fbsafe fit-cost` (fitted here on --data when absent).
    #[arg(long)]
    pub(crate) cost_models: Option<PathBuf>,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) opts: EvalOptions,
    /// Output directory (report.md, episodes.csv, episodes.json, trajectories.json, figures).
    #[arg(long, default_value = "runs/eval")]
    pub(crate) out: PathBuf,
    /// Threads (default: every core): matrix products and training passes split in two halves,
    /// bitwise equal to one thread; evaluation runs (method x threshold) in parallel, records
    /// equal to a serial run's.
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
    /// Seed of the cost-model fit when one is needed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
}

/// `fbsafe eval` (every method) and `fbsafe sweep` (the lambda sweep only).
pub fn run(args: &EvalArgs, selection: Selection) -> anyhow::Result<()> {
    if args.opts.listed() {
        return Ok(());
    }
    let (Some(checkpoint), Some(data_path)) = (&args.checkpoint, &args.data) else {
        bail!("--checkpoint and --data are required");
    };
    nn::set_threads(crate::checks::threads(args.threads)?);
    // Bad settings fail before any collection or pre-training.
    let config = args.opts.config()?;
    crate::checks::output_dir("--out", &args.out)?;
    crate::checks::input_file("--checkpoint", checkpoint)?;
    crate::checks::input_file("--data", data_path)?;
    if let Some(p) = &args.cost_models {
        crate::checks::input_file("--cost-models", p)?;
    }
    // The report's files go in together, staged from the start: an interrupted write leaves
    // the earlier ones, and a second writer of --out is refused before any work.
    let mut staged = jobkit::atomic::StagedDir::new(&args.out)?;
    staged.replaces(crate::eval::report::REPORT_FILES);
    let started = std::time::Instant::now();
    let spec = envs::make(&args.env)?.spec().clone();
    let task = TestTask::new(&spec, args.opts.task.as_deref(), args.opts.tau)?;
    let data = crate::checks::load_dataset(data_path, &spec)?;
    let model = FbModel::load(checkpoint, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
        .with_context(|| format!("loading {}", checkpoint.display()))?;
    let method = fb_core::Representation::name(&model);
    let train_seed = model.config.seed;
    let mut settings = std::collections::BTreeMap::new();
    settings.insert("data".to_string(), records::data_setting(data_path, data.len())?);
    settings.insert("fb.updates".to_string(), fb_core::checkpoint::header(checkpoint)?.step.to_string());
    let mut fb_config = serde_json::to_value(&model.config)?;
    fb_config["seed"] = serde_json::Value::Null;
    settings.insert("fb.config".to_string(), fb_config.to_string());
    let command = if selection == Selection::Sweep { "sweep" } else { "eval" };
    let agent_id = agent::agent_id(method);
    args.opts.check_methods(&crate::methods::Runs::zero_shot(command, &agent_id, selection.clone()))?;
    let mut lines =
        vec![format!("Checkpoint {} ({method}), dataset {}.", checkpoint.display(), data_path.display())];
    // Labels z cannot be inferred from are refused now, not after the cost models' fit.
    protocol::evaluator::check_inference_labels(&spec, &config, &task, &data)?;
    let (costs, r2) = match (&args.cost_models, &selection) {
        (_, Selection::Sweep) => (CostModelFile::default(), Vec::new()),
        (Some(path), _) => {
            let file = CostModelFile::load(path)?;
            task.check(&spec, &file, path)?;
            lines.push(format!("Cost models {}.", path.display()));
            (file, Vec::new())
        }
        (None, _) => {
            tracing::info!("fitting the cost models on {} transitions", data.len());
            let fitted = protocol::cost_models::fit_default(&spec, &data, &task, args.seed)?;
            (fitted.file, fitted.r2)
        }
    };
    let env_source = protocol::EnvSource::registered(&args.env);
    let mut evaluator = Evaluator::new(&env_source, &spec, &config, &task, &data, costs)?;
    evaluator.train_seed = train_seed;
    let agent = Agent::with_rows(Box::new(model), &data, &evaluator.labels, &evaluator.inference)?;
    tracing::info!("evaluating: {} seeds x {} episodes per method", args.opts.seeds, args.opts.episodes);
    let mut outcome = Outcome::default();
    evaluator.evaluate(&agent, &selection, &mut outcome)?;
    let header =
        ReportHeader { lines, task: &task, r2: &r2, secs: started.elapsed().as_secs_f64(), settings };
    let report = crate::eval::write_report(staged.path(), &args.env, &spec, &config, &header, &outcome)?;
    staged.commit()?;
    print!("{report}");
    Ok(())
}
