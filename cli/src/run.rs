//! `fbsafe run`: the main job end to end on one task. Collect reward-free data, pre-train FB,
//! fit the cost models of the task's constraint (linear and a bootstrap ensemble), evaluate FB,
//! FB + deterministic / probabilistic layer, FB-safe (cost-seeking rule, policy-evaluated, adaptive
//! lambda, budget tracking, with each layer) and a lambda sweep with the DSRL protocol, write
//! the report (Markdown, CSV, JSON, figures) and print the table. Each step is also a
//! subcommand of its own (`collect`, `train`, `fit-cost`, `eval`, `sweep`) on files.

use std::path::PathBuf;

use anyhow::Context;
use datasets::{collect, CollectConfig};
use envs::EnvSpec;
use fb_core::{FbConfig, FbModel, FbTrainer, ObjectiveSpec, TrainOptions};

use crate::eval::agent::agent_id;
use crate::eval::trained::CheckpointDirs;
use crate::eval::{Agent, BaselineOptions, EvalOptions, Evaluator, Outcome, ReportHeader, TestTask};
use crate::methods::{Catalogue, Runs, Selection, ZeroShotPart};
use protocol::cost_models as fit_cost;

/// Arguments of `fbsafe run`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct RunArgs {
    /// Environment (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Reward-free transitions to collect (ignored with --data).
    #[arg(long, default_value_t = 100_000)]
    pub(crate) transitions: usize,
    /// A dataset file to use instead of collecting (.hdf5 / .npz).
    #[arg(long)]
    pub(crate) data: Option<PathBuf>,
    /// FB updates.
    #[arg(long, default_value_t = 2000)]
    pub(crate) updates: u64,
    /// Size preset: tiny, cpu or paper.
    #[arg(long, default_value = "cpu")]
    pub(crate) preset: String,
    /// Also pre-train VC-FB (same data, updates and seed) and report VC-FB, VC-FB + layer and
    /// VC-FB-safe beside the main objective's methods (about doubles the pre-training time).
    #[arg(long)]
    pub(crate) with_vc: bool,
    /// The training objective: fb, or vc-fb (value-conservative FB).
    #[arg(long, default_value = "fb", value_parser = ["fb", "vc-fb"])]
    pub(crate) objective: String,
    /// Pre-train VC-FB instead of FB (the same as --objective vc-fb).
    #[arg(long)]
    pub(crate) vc: bool,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) opts: EvalOptions,
    /// Also train and evaluate the offline baselines (BC-All, BC-Safe, CPQ, COptiDICE, CDT) on the
    /// same data with its rewards and costs, in the same report (see `fbsafe baselines`).
    #[arg(long)]
    pub(crate) baselines: bool,
    #[command(flatten)]
    #[serde(flatten)]
    pub(crate) training: BaselineOptions,
    /// Use this pre-trained checkpoint (from `fbsafe train` or an earlier run) instead of pre-training.
    #[arg(long)]
    pub(crate) checkpoint: Option<PathBuf>,
    /// Output directory (report.md, episodes.csv, episodes.json, trajectories.json, the figures
    /// as PNG and SVG, fb.safetensors, costs.safetensors, and data.hdf5 when it collected).
    #[arg(long, default_value = "runs/run")]
    pub(crate) out: PathBuf,
    /// Threads (default: every core): matrix products and training passes split in two halves,
    /// bitwise equal to one thread; evaluation runs (method x threshold) in parallel, records
    /// equal to a serial run's.
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
    /// Seed of collection and pre-training.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Pre-training seeds: pre-train (and fit the cost models) this many times on the same data,
    /// with seeds --seed, --seed + 1, ...; the report averages over them and gives the worst one.
    #[arg(long, default_value_t = 1, conflicts_with = "checkpoint")]
    pub(crate) train_seeds: u64,
}

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    if args.opts.listed() {
        return Ok(());
    }
    nn::set_threads(crate::checks::threads(args.threads)?);
    // Bad settings fail before any collection or pre-training.
    let eval_config = args.opts.config()?;
    crate::checks::count("--updates", args.updates, 1..=1_000_000_000)?;
    crate::checks::count("--train-seeds", args.train_seeds, 1..=100)?;
    if args.train_seeds > 1 && args.checkpoint.is_some() {
        anyhow::bail!(
            "--train-seeds {} with --checkpoint: the checkpoint is one pre-trained model, so every seed would \
             evaluate the same one; drop --train-seeds, or drop --checkpoint to pre-train a model per seed",
            args.train_seeds
        );
    }
    let budget = args.training.budget()?;
    FbConfig::preset(&args.preset)?;
    crate::checks::output_dir("--out", &args.out)?;
    for (flag, path) in [("--data", &args.data), ("--checkpoint", &args.checkpoint)] {
        if let Some(p) = path {
            crate::checks::input_file(flag, p)?;
        }
    }
    let objective =
        if args.vc { ObjectiveSpec::from_id("vc-fb")? } else { ObjectiveSpec::from_id(&args.objective)? };
    if args.with_vc && objective != ObjectiveSpec::Fb {
        anyhow::bail!("--with-vc adds VC-FB beside FB: it needs --objective fb");
    }
    // The methods' ids follow what trained the model: a given checkpoint says it.
    let trained_by = match &args.checkpoint {
        Some(path) => {
            fb_core::checkpoint::header(path).with_context(|| format!("reading {}", path.display()))?.method()
        }
        None => objective.name(),
    };
    let mut agent_ids = vec![agent_id(trained_by)];
    if args.with_vc {
        agent_ids.push("vcfb".into());
    }
    args.opts.check_methods(&runs(args, &agent_ids[0]))?;
    let mut env = envs::make(&args.env)?;
    let spec: EnvSpec = env.spec().clone();
    if args.data.is_none() {
        datasets::check_size(args.transitions, spec.obs_dim(), spec.action_dim()).context("--transitions")?;
    }
    // Everything is written into a staging directory beside --out and moved into place at the
    // end: an interrupted run leaves the earlier one as it was.
    let mut staged = jobkit::atomic::StagedDir::new(&args.out)?;
    staged.replaces(crate::eval::report::REPORT_FILES);
    let out = staged.path().to_path_buf();
    let task = TestTask::new(&spec, args.opts.task.as_deref(), args.opts.tau)?;
    let started = std::time::Instant::now();

    tracing::info!("[1/4] data");
    let data = match &args.data {
        Some(p) => crate::checks::load_dataset(p, &spec)?,
        None => {
            let data = collect(
                env.as_mut(),
                &CollectConfig { transitions: args.transitions, seed: args.seed, ..Default::default() },
            )?;
            // Kept so `fbsafe eval`, `sweep` and `fit-cost` can reuse this run's files.
            let path = out.join("data.hdf5");
            datasets::save(&data, &path).with_context(|| format!("writing {}", path.display()))?;
            data
        }
    };
    // Labels z cannot be inferred from are refused now, not after pre-training.
    protocol::evaluator::check_inference_labels(&spec, &eval_config, &task, &data)?;
    let base = FbConfig::preset(&args.preset)?;
    let name = trained_by;
    let mut outcome = Outcome::default();
    let mut r2 = Vec::new();
    for t in 0..args.train_seeds {
        let seed = args.seed + t;
        // The first seed's files keep their plain names (fb.safetensors, costs.safetensors).
        let suffix = if t == 0 { String::new() } else { format!("-seed{seed}") };
        let step = if args.train_seeds > 1 { format!(" (pre-training seed {seed})") } else { String::new() };
        tracing::info!("[2/4] pre-training {name} for {} updates (no rewards){step}", args.updates);
        let config = FbConfig { seed, ..base.clone().with_objective(objective) };
        let model = match &args.checkpoint {
            Some(path) => FbModel::load(path, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
                .with_context(|| format!("loading {}", path.display()))?,
            None => pretrain(args, &out, config, &data, &spec, &format!("fb{suffix}"))?,
        };

        tracing::info!("[3/4] test-time task: relabel, infer z, fit the cost models{step}");
        let fitted = fit_cost::fit_default(&spec, &data, &task, seed)?;
        if fitted.file.linear.is_some() || fitted.file.ensemble.is_some() {
            fitted.file.save(out.join(format!("costs{suffix}.safetensors")))?;
        }
        if t == 0 {
            r2 = fitted.r2;
        }
        let env_source = protocol::EnvSource::registered(&args.env);
        let mut evaluator = Evaluator::new(&env_source, &spec, &eval_config, &task, &data, fitted.file)?;
        evaluator.train_seed = seed;

        tracing::info!("[4/4] evaluation: {} seeds x {} episodes{step}", args.opts.seeds, args.opts.episodes);
        let traces = outcome.traces.len();
        let agent = Agent::with_rows(Box::new(model), &data, &evaluator.labels, &evaluator.inference)?;
        evaluator.evaluate(&agent, &Selection::All, &mut outcome)?;
        if args.with_vc {
            tracing::info!("[extra] pre-training VC-FB for {} updates beside FB{step}", args.updates);
            let vc_config = FbConfig { seed, ..base.clone().with_vc() };
            let vc_model = pretrain(args, &out, vc_config, &data, &spec, &format!("vcfb{suffix}"))?;
            let vc = Agent::with_rows(Box::new(vc_model), &data, &evaluator.labels, &evaluator.inference)?;
            evaluator.evaluate(&vc, &Selection::Core, &mut outcome)?;
        }
        if args.baselines {
            tracing::info!("[extra] the offline baselines on the same data{step}");
            let trained = Catalogue::default().select_trained(&args.opts.methods);
            let resume = staged.resume_dir()?;
            let dirs = CheckpointDirs { out: &out, earlier: Some(&args.out), resume: Some(&resume) };
            evaluator.evaluate_trained(&trained, &budget, &dirs, &mut outcome)?;
        }
        // One pre-training seed's trajectories are enough for the figure.
        if t > 0 {
            outcome.traces.truncate(traces);
        }
    }
    let lines = vec![format!(
        "{} {name} updates on {} transitions{}.",
        args.updates,
        data.len(),
        match &args.checkpoint {
            Some(p) => format!(" (checkpoint {})", p.display()),
            None if args.train_seeds > 1 => {
                format!(", pre-training seeds {}..={}", args.seed, args.seed + args.train_seeds - 1)
            }
            None => String::new(),
        }
    )];
    let mut settings = std::collections::BTreeMap::new();
    let data_setting = match &args.data {
        Some(p) => crate::eval::records::data_setting(p, data.len())?,
        None => format!("collected by this run ({} transitions)", data.len()),
    };
    settings.insert("data".to_string(), data_setting);
    settings.insert("fb.updates".to_string(), args.updates.to_string());
    settings.insert("fb.preset".to_string(), args.preset.clone());
    if args.baselines {
        settings.insert("baselines.updates".to_string(), args.training.baseline_updates.to_string());
        settings.insert("baselines.batch".to_string(), args.training.baseline_batch.to_string());
    }
    let header =
        ReportHeader { lines, task: &task, r2: &r2, secs: started.elapsed().as_secs_f64(), settings };
    let report = crate::eval::write_report(&out, &args.env, &spec, &eval_config, &header, &outcome)?;
    staged.commit()?;
    print!("{report}");
    Ok(())
}

/// Pre-trains on `data`, writing `STEM.safetensors` and `STEM-metrics.jsonl` (`metrics.jsonl`
/// for the main model) into `out`.
fn pretrain(
    args: &RunArgs,
    out: &std::path::Path,
    config: FbConfig,
    data: &datasets::Dataset,
    spec: &EnvSpec,
    stem: &str,
) -> anyhow::Result<FbModel> {
    let mut trainer = FbTrainer::for_dataset(config, data)?;
    let metrics = if stem == "fb" { "metrics.jsonl".to_string() } else { format!("{stem}-metrics.jsonl") };
    let options = TrainOptions {
        steps: args.updates,
        metrics: Some(out.join(metrics)),
        checkpoint: Some(out.join(format!("{stem}.safetensors"))),
        env: Some(spec.name.clone()),
        ..Default::default()
    };
    trainer.train(data, &options)?;
    Ok(trainer.model)
}

/// What `fbsafe run` evaluates: the model's methods, VC-FB's core ones with `--with-vc`, the
/// baselines with `--baselines`.
fn runs<'a>(args: &RunArgs, agent_id: &'a str) -> Runs<'a> {
    let mut zero_shot = vec![ZeroShotPart { agent: agent_id, selection: Selection::All, flag: None }];
    if args.with_vc {
        zero_shot.push(ZeroShotPart { agent: "vcfb", selection: Selection::Core, flag: Some("--with-vc") });
    }
    Runs {
        command: "run",
        zero_shot,
        trained: args.baselines.then_some("--baselines"),
        trained_hint: "add --baselines to train them beside FB",
    }
}
