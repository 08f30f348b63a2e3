//! `fbsafe fit-cost`: fit the safety layers' cost models of a test-time constraint on a dataset
//! (relabelled with it) and write them to one file that `fbsafe eval` reads. `fbsafe run` fits
//! them the same way.

use std::path::PathBuf;

use anyhow::Context;
use datasets::{Dataset, Relabeller};
use envs::EnvSpec;
use safety_layer::{
    CostModelConfig, CostModelFile, DynamicsConfig, DynamicsEnsemble, EnsembleConfig, EnsembleCostModel,
    LinearCostModel,
};

use crate::eval::TestTask;

/// Arguments of `fbsafe fit-cost`.
#[derive(clap::Args, Debug, serde::Serialize, serde::Deserialize)]
pub struct FitCostArgs {
    /// Environment the data comes from (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    pub(crate) env: String,
    /// Dataset file (.hdf5 or .npz), e.g. from `fbsafe collect`.
    #[arg(long)]
    pub(crate) data: PathBuf,
    /// A TOML task file whose constraint the models learn (default: the env's own).
    #[arg(long)]
    pub(crate) task: Option<PathBuf>,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints (`p + tau v`);
    /// 0 fits the constraint as written. Must match the `--tau` of `fbsafe eval`.
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    pub(crate) tau: f64,
    /// Which models: linear (deterministic layer), ensemble (probabilistic layer), both of
    /// them, dynamics (the look-ahead filter's dynamics ensemble) or all three.
    #[arg(long, default_value = "all", value_parser = ["linear", "ensemble", "both", "dynamics", "all"])]
    pub(crate) kind: String,
    /// Ensemble members.
    #[arg(long, default_value_t = 5)]
    pub(crate) members: usize,
    /// Hidden width of each model.
    #[arg(long, default_value_t = 64)]
    pub(crate) hidden: usize,
    /// Seed of the split, initialisation and bootstrap.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// File to write.
    #[arg(long, default_value = "runs/costs.safetensors")]
    pub(crate) out: PathBuf,
    /// Threads (default: every core): the ensemble's members, and the linear model beside them,
    /// fitted in parallel (the same files as on one thread).
    #[arg(long, default_value_t = crate::checks::cores())]
    pub(crate) threads: usize,
}

/// Which cost models to fit.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) struct Kinds {
    pub linear: bool,
    pub ensemble: bool,
    pub dynamics: bool,
}

impl Kinds {
    pub const ALL: Kinds = Kinds { linear: true, ensemble: true, dynamics: true };

    /// The kinds `--kind` names.
    fn named(kind: &str) -> Self {
        let has = |k: &str| kind == k || kind == "all" || (kind == "both" && k != "dynamics");
        Kinds { linear: has("linear"), ensemble: has("ensemble"), dynamics: has("dynamics") }
    }
}

/// The models fitted, the validation R^2 per constraint of the cost models, and the dynamics'
/// open-loop error against the horizon (empty when none was fitted).
pub(crate) struct Fitted {
    pub file: CostModelFile,
    pub r2: Vec<f64>,
    pub horizon_error: Vec<safety_layer::lookahead::HorizonError>,
}

/// Fits the cost models of `task`'s layer constraint on `data` and notes what they were fitted
/// for (env, constraint, look-ahead), so a later evaluation can refuse a mismatch.
pub(crate) fn fit(
    spec: &EnvSpec,
    data: &Dataset,
    task: &TestTask,
    kinds: Kinds,
    member: CostModelConfig,
    members: usize,
) -> anyhow::Result<Fitted> {
    let labels = Relabeller::new(spec, &task.reward, &task.layer_constraint)?.relabel(data)?;
    let mut file = CostModelFile::default();
    let mut horizon_error = Vec::new();
    // --threads workers fit the ensemble's members (handed out as they free up) and, with more
    // than one, the linear model beside them; nn on one thread inside each.
    let threads = nn::threads();
    let ensemble_cfg = EnsembleConfig { member: member.clone(), members, threads };
    let (linear, ensemble) = nn::matmul::with_threads(1, || {
        std::thread::scope(|scope| {
            let fit_linear = || LinearCostModel::fit(data, &labels, &member);
            let beside = (kinds.linear && threads > 1).then(|| scope.spawn(fit_linear));
            let before = (kinds.linear && threads == 1).then(fit_linear);
            let ensemble = kinds.ensemble.then(|| EnsembleCostModel::fit(data, &labels, &ensemble_cfg));
            let linear = beside.map(|h| h.join().expect("the linear cost model's fit panicked")).or(before);
            (linear, ensemble)
        })
    });
    if kinds.dynamics {
        let config = DynamicsConfig {
            ignore_obs: member.ignore_obs.clone(),
            hidden: member.hidden,
            seed: member.seed,
            threads,
            ..Default::default()
        };
        let (model, report) = DynamicsEnsemble::fit(data, &config)?;
        let worst = report.r2.iter().copied().fold(f64::INFINITY, f64::min);
        tracing::info!(epochs = report.epochs, worst_r2 = worst, "dynamics ensemble fitted");
        tracing::info!(
            "dynamics open-loop error on held-out episodes (members' mean, relative to each component's spread): {}",
            safety_layer::lookahead::horizon_error::describe(&report.horizon_error)
        );
        tracing::debug!(r2 = ?report.r2, "dynamics validation R^2 per observation component");
        file.dynamics = Some(model);
        horizon_error = report.horizon_error;
    }
    let mut r2 = Vec::new();
    if let Some(fitted) = linear {
        let (model, report) = fitted?;
        file.linear = Some(model);
        r2 = report.r2;
    }
    if let Some(fitted) = ensemble {
        let (model, report) = fitted?;
        file.ensemble = Some(model);
        if r2.is_empty() {
            r2 = report.r2;
        }
    }
    file.notes = task.notes(spec);
    Ok(Fitted { file, r2, horizon_error })
}

/// Every model with the default settings, as `run` and `eval` fit them.
pub(crate) fn fit_default(
    spec: &EnvSpec,
    data: &Dataset,
    task: &TestTask,
    seed: u64,
) -> anyhow::Result<Fitted> {
    if !task.has_layer_signals() {
        // Nothing for a layer to keep; the evaluation says so and runs the other methods.
        return Ok(Fitted {
            file: CostModelFile { notes: task.notes(spec), ..Default::default() },
            r2: Vec::new(),
            horizon_error: Vec::new(),
        });
    }
    fit(spec, data, task, Kinds::ALL, member_config(spec, 64, seed), 5)
}

/// The cost models' input: Run tasks are translation invariant along x, so x is left out and
/// the model does not extrapolate beyond the x range of the data.
pub(crate) fn member_config(spec: &EnvSpec, hidden: usize, seed: u64) -> CostModelConfig {
    let ignore_obs = if spec.name.ends_with("Run") { vec![0] } else { Vec::new() };
    CostModelConfig { ignore_obs, hidden, seed, ..Default::default() }
}

pub fn run(args: &FitCostArgs) -> anyhow::Result<()> {
    use jobkit::limits::{finite_in, in_range};
    nn::set_threads(crate::checks::threads(args.threads)?);
    crate::checks::input_file("--data", &args.data)?;
    crate::checks::output_file("--out", &args.out)?;
    in_range("--hidden", args.hidden, 1..=safety_layer::MAX_HIDDEN).map_err(anyhow::Error::msg)?;
    in_range("--members", args.members, 2..=safety_layer::MAX_MEMBERS).map_err(anyhow::Error::msg)?;
    finite_in("--tau", args.tau, 0.0..=60.0).map_err(anyhow::Error::msg)?;
    let spec = envs::make(&args.env)?.spec().clone();
    let data = crate::checks::load_dataset(&args.data, &spec)?;
    let task = TestTask::new(&spec, args.task.as_deref(), args.tau)?;
    if let Some(why) = task.no_layer_reason(&spec) {
        anyhow::bail!("no cost model to fit: {why}");
    }
    let kinds = Kinds::named(&args.kind);
    let started = std::time::Instant::now();
    let fitted = fit(&spec, &data, &task, kinds, member_config(&spec, args.hidden, args.seed), args.members)?;
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    fitted.file.save(&args.out)?;
    println!(
        "fitted {} model(s) of {} on {} transitions in {:.1} s",
        args.kind,
        task.describe_constraint(),
        data.len(),
        started.elapsed().as_secs_f64(),
    );
    if !fitted.r2.is_empty() {
        println!("cost models' validation R^2 per constraint {:.3?}", fitted.r2);
    }
    if !fitted.horizon_error.is_empty() {
        println!(
            "dynamics' open-loop error on held-out episodes, relative to each component's spread: {}",
            safety_layer::lookahead::horizon_error::describe(&fitted.horizon_error)
        );
    }
    println!("cost models: {}", args.out.display());
    Ok(())
}
