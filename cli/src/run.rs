//! `fbsafe run`: the main job end to end on one task. Collect reward-free data, pre-train FB,
//! fit the cost models of the task's constraint (linear and a bootstrap ensemble), evaluate FB,
//! FB + deterministic / probabilistic layer, FB-safe (write-up rule, policy-evaluated, adaptive
//! lambda, budget tracking, with each layer) and a lambda sweep with the DSRL protocol, write
//! the report (Markdown, CSV, JSON) and print the table.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use datasets::{collect, CollectConfig, Progress, Relabeller};
use envs::{Env, EnvSpec, Step};
use fb_core::{
    FbConfig, FbModel, FbSafe, FbSafeConfig, FbTrainer, Representation, SwitchRule, TaskVector, TrainOptions,
    LAMBDA_GRID,
};
use safety_layer::{
    CostModelConfig, DeterministicLayer, EnsembleConfig, EnsembleCostModel, LinearCostModel,
    ProbabilisticLayer, SafetyFilter, SpreadForm,
};
use serde::Serialize;

/// Arguments of `fbsafe run`.
#[derive(clap::Args)]
pub struct RunArgs {
    /// Environment (see `fbsafe envs`).
    #[arg(long, default_value = "BallRun")]
    env: String,
    /// Reward-free transitions to collect (ignored with --data).
    #[arg(long, default_value_t = 100_000)]
    transitions: usize,
    /// A dataset file to use instead of collecting (.hdf5 / .npz).
    #[arg(long)]
    data: Option<PathBuf>,
    /// FB updates.
    #[arg(long, default_value_t = 2000)]
    updates: u64,
    /// Size preset: tiny, cpu or paper.
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// Also pre-train VC-FB (same data, updates and seed) and report VC-FB, VC-FB + layer and
    /// VC-FB-safe beside FB (about doubles the pre-training time).
    #[arg(long, conflicts_with = "vc")]
    with_vc: bool,
    /// Pre-train VC-FB instead of FB.
    #[arg(long)]
    vc: bool,
    /// Evaluation seeds.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Episodes per seed.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Cost thresholds kappa.
    #[arg(long, value_delimiter = ',', default_value = "10,20,40")]
    kappas: Vec<f64>,
    /// Safety-layer margin, in the constraint signals' units.
    #[arg(long, default_value_t = 0.1)]
    margin: f64,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints the layer
    /// enforces (`p + tau v` instead of `p`); 0 enforces the constraint as written. On BallRun
    /// tau 0 / 0.3 / 1 / 2.5 s gave normalised reward 0.237 / 0.301 / 0.311 / 0.319, all at cost 0.
    #[arg(long, default_value_t = 1.0)]
    tau: f64,
    /// Confidence p of the probabilistic layer (chance constraint), in [0.5, 1).
    #[arg(long, default_value_t = 0.95)]
    p: f64,
    /// Fixed lambdas of the sweep (the write-up's figure), evaluated at the middle threshold.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2,4,8")]
    lambdas: Vec<f32>,
    /// A TOML task file (reward and/or constraint, see `tasks/`) for the test-time task instead
    /// of the env's own: the model is not retrained; z, the cost models and the scores follow it.
    #[arg(long)]
    task: Option<PathBuf>,
    /// Use this pre-trained checkpoint (from `fbsafe train` or an earlier run) instead of pre-training.
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Output directory (report.md, episodes.csv, episodes.json, reward_vs_cost.svg,
    /// lambda_sweep.svg, fb.safetensors).
    #[arg(long, default_value = "runs/run")]
    out: PathBuf,
    /// Threads for the matrix products.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Seed of collection and pre-training.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// One evaluated episode of one method.
#[derive(Clone, Debug, Serialize)]
struct Record {
    method: String,
    kappa: f64,
    seed: u64,
    episode: usize,
    ret: f64,
    cost: f64,
    discounted_cost: f64,
    predicted_cost_value: f64,
    recovery_share: f64,
    intervention_share: f64,
}

/// One method at one threshold, averaged the DSRL way (per-seed means, then their mean).
#[derive(Clone, Debug)]
pub(crate) struct Summary {
    pub method: String,
    pub kappa: f64,
    /// Normalised reward: the mean over seeds and its spread.
    pub n_r: f64,
    pub n_r_sd: f64,
    /// Normalised cost C / kappa.
    pub n_c: f64,
    pub predicted_cost_value: f64,
    pub discounted_cost: f64,
    pub recovery_share: f64,
    pub intervention_share: f64,
}

/// Every (method, kappa) of `records`, in the order the methods were first evaluated.
fn summarise(args: &RunArgs, records: &[Record], range: Option<(f64, f64)>) -> Vec<Summary> {
    let mut methods: Vec<&str> = Vec::new();
    for r in records {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
    }
    let norm = |r: f64| range.map_or(r, |(lo, hi)| (r - lo) / (hi - lo));
    let mut out = Vec::new();
    for &kappa in &args.kappas {
        for m in &methods {
            let rows: Vec<&Record> = records.iter().filter(|r| r.method == *m && r.kappa == kappa).collect();
            if rows.is_empty() {
                continue;
            }
            let per_seed: Vec<f64> = (0..args.seeds)
                .map(|s| {
                    let v: Vec<f64> = rows.iter().filter(|r| r.seed == s).map(|r| norm(r.ret)).collect();
                    v.iter().sum::<f64>() / v.len().max(1) as f64
                })
                .collect();
            let mean = per_seed.iter().sum::<f64>() / per_seed.len() as f64;
            let sd =
                (per_seed.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / per_seed.len() as f64).sqrt();
            let avg = |f: &dyn Fn(&Record) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64;
            out.push(Summary {
                method: m.to_string(),
                kappa,
                n_r: mean,
                n_r_sd: sd,
                n_c: avg(&|r| r.cost) / kappa,
                predicted_cost_value: avg(&|r| r.predicted_cost_value),
                discounted_cost: avg(&|r| r.discounted_cost),
                recovery_share: avg(&|r| r.recovery_share),
                intervention_share: avg(&|r| r.intervention_share),
            });
        }
    }
    out
}

/// The DSRL reference (R_min, R_max) for the Bullet tasks (`dsrl-anchors.md` 2.4).
fn reference_range(env: &str) -> Option<(f64, f64)> {
    Some(match env {
        "BallRun" => (26.339754104614258, 1327.445556640625),
        "BallCircle" => (0.38312244415283203, 881.46337890625),
        "CarRun" => (204.28726196289062, 574.6533203125),
        "CarCircle" => (3.484419822692871, 534.3060913085938),
        _ => return None,
    })
}

/// Which safety layer filters a method's actions.
#[derive(Clone, Copy)]
enum Layer {
    None,
    Deterministic,
    Probabilistic,
}

enum Method<'a> {
    Fb,
    Safe(&'a mut FbSafe),
}

struct Runner<'a> {
    env: Box<dyn Env>,
    model: &'a mut FbModel,
    reward: &'a TaskVector,
    cost: &'a TaskVector,
    gamma: f64,
    /// The test-time task's reward and constraint, which score every episode.
    score_reward: envs::BoundTask,
    score_cost: envs::BoundConstraint,
}

impl Runner<'_> {
    /// One episode: (return, cost, discounted cost, predicted Q_C at s0, recovery share, intervention share).
    fn episode(
        &mut self,
        method: &mut Method,
        layer: Option<&mut (dyn SafetyFilter + 'static)>,
        seed: u64,
    ) -> anyhow::Result<(f64, f64, f64, f64, f64, f64)> {
        let mut obs = self.env.reset(Some(seed));
        if let Method::Safe(s) = method {
            s.begin_episode();
        }
        let mut layer = layer;
        let (mut ret, mut cost, mut disc, mut g) = (0.0, 0.0, 0.0, 1.0);
        let (mut steps, mut recoveries, mut interventions) = (0usize, 0usize, 0usize);
        let mut action = vec![0.0f32; self.model.act_dim];
        let mut step = Step::default();
        let mut q0 = f64::NAN;
        loop {
            let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            match method {
                Method::Fb => self.model.act(&o32, &self.reward.z, &mut action)?,
                Method::Safe(s) => recoveries += usize::from(s.act(self.model, &o32, &mut action)?),
            }
            if steps == 0 {
                q0 = f64::from(self.model.q(&o32, &action, &self.reward.z, self.cost)?);
            }
            let mut a: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
            if let Some(l) = layer.as_deref_mut() {
                let out = l.filter(&obs, &a)?;
                interventions += usize::from(out.intervened);
                a = out.action;
            }
            self.env.step_into(&a, &mut step)?;
            let t = envs::Transition { obs: &obs, action: &a, next_obs: &step.obs };
            let c = self.score_cost.cost(&t);
            if let Method::Safe(s) = method {
                s.record_cost(c);
            }
            ret += self.score_reward.eval(&t);
            cost += c;
            disc += g * c;
            g *= self.gamma;
            steps += 1;
            obs.clone_from(&step.obs);
            if step.done() {
                break;
            }
        }
        let s = steps.max(1) as f64;
        Ok((ret, cost, disc, q0, recoveries as f64 / s, interventions as f64 / s))
    }
}

pub fn run(args: &RunArgs) -> anyhow::Result<()> {
    nn::set_threads(args.threads);
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let mut env = envs::make(&args.env)?;
    let spec: EnvSpec = env.spec().clone();
    // The test-time task: the env's own unless a task file names another reward or constraint.
    let task = match &args.task {
        Some(p) => envs::TaskFile::load(p)?,
        None => envs::TaskFile::default(),
    };
    let own_reward = task.reward.is_none() || task.reward == Some(envs::TaskFn::EnvReward);
    let reward_fn = match task.reward.clone() {
        Some(r) => r,
        None => spec
            .reward
            .clone()
            .with_context(|| format!("{} has no reward expressible as a task", spec.name))?,
    };
    let constraint = task.cost.clone().unwrap_or_else(|| spec.cost.clone());
    let started = std::time::Instant::now();

    eprintln!("[1/4] data");
    let data = match &args.data {
        Some(p) => datasets::load_for(p, &spec).with_context(|| format!("loading {}", p.display()))?,
        None => collect(
            env.as_mut(),
            &CollectConfig { transitions: args.transitions, seed: args.seed, ..Default::default() },
        )?,
    };
    eprintln!(
        "[2/4] pre-training {} for {} updates (no rewards)",
        if args.vc { "VC-FB" } else { "FB" },
        args.updates
    );
    let base = FbConfig::preset(&args.preset)?;
    let config = FbConfig { seed: args.seed, ..if args.vc { base.clone().with_vc() } else { base.clone() } };
    let mut model = match &args.checkpoint {
        Some(path) => FbModel::load(path, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
            .with_context(|| format!("loading {}", path.display()))?,
        None => pretrain(args, config, &data, &spec, "fb")?,
    };

    eprintln!("[3/4] test-time task: relabel, infer z, fit the cost models");
    let labels = Relabeller::new(&spec, &reward_fn, &constraint)?.relabel(&data)?;
    let sample = 20_000.min(data.len());
    let next = &data.next_observations()[..sample * data.obs_dim()];
    let reward = model.infer_z(next, &labels.rewards[..sample])?;
    let cost = model.infer_z(next, &labels.costs[..sample])?;
    // Run tasks are translation invariant along x: leave x out of the cost model's input so it
    // does not extrapolate beyond the x range of the data.
    let ignore = if spec.name.ends_with("Run") { vec![0] } else { Vec::new() };
    // The layer enforces the constraint (or its velocity-aware form); episodes are scored with the
    // task's own constraint either way.
    let layer_constraint =
        if args.tau > 0.0 { safety_layer::velocity_aware(&constraint, args.tau) } else { constraint.clone() };
    let layer_labels = Relabeller::new(&spec, &reward_fn, &layer_constraint)?.relabel(&data)?;
    let (cost_model, fit) = LinearCostModel::fit(
        &data,
        &layer_labels,
        &CostModelConfig { ignore_obs: ignore.clone(), seed: args.seed, ..Default::default() },
    )?;
    let ensemble_cfg = EnsembleConfig {
        member: CostModelConfig { ignore_obs: ignore, seed: args.seed, ..Default::default() },
        ..Default::default()
    };
    let (ensemble, _) = EnsembleCostModel::fit(&data, &layer_labels, &ensemble_cfg)?;
    let bound = layer_constraint.bind(&spec)?;

    eprintln!("[4/4] evaluation: {} seeds x {} episodes", args.seeds, args.episodes);
    let gamma = f64::from(model.gamma());
    let mut runner = Runner {
        env: envs::make(&args.env)?,
        model: &mut model,
        reward: &reward,
        cost: &cost,
        gamma,
        score_reward: reward_fn.bind(&spec)?,
        score_cost: constraint.bind(&spec)?,
    };
    let mut records = Vec::new();
    let mut warnings = Vec::new();
    let eval = |name: &str,
                kappa: f64,
                method: &mut Method,
                layer_kind: Layer,
                runner: &mut Runner|
     -> anyhow::Result<Vec<Record>> {
        let mut records = Vec::new();
        for seed in 0..args.seeds {
            let space = spec.action_space.clone();
            let mut layer: Option<Box<dyn SafetyFilter>> = match layer_kind {
                Layer::None => None,
                Layer::Deterministic => Some(Box::new(DeterministicLayer::new(
                    cost_model.clone(),
                    bound.clone(),
                    space,
                    args.margin,
                )?)),
                Layer::Probabilistic => Some(Box::new(ProbabilisticLayer::new(
                    ensemble.clone(),
                    bound.clone(),
                    space,
                    args.margin,
                    args.p,
                    SpreadForm::Ensemble,
                )?)),
            };
            for e in 0..args.episodes {
                let (ret, c, disc, q0, rec, iv) =
                    runner.episode(method, layer.as_deref_mut(), 1_000_000 + seed * 1000 + e as u64)?;
                records.push(Record {
                    method: name.to_string(),
                    kappa,
                    seed,
                    episode: e,
                    ret,
                    cost: c,
                    discounted_cost: disc,
                    predicted_cost_value: q0,
                    recovery_share: rec,
                    intervention_share: iv,
                });
            }
        }
        Ok(records)
    };
    let mean_abs_reward =
        labels.rewards[..sample].iter().map(|r| r.abs()).sum::<f32>() / sample.max(1) as f32;
    // FB and FB + layer do not depend on kappa: evaluate them once, score them at every kappa.
    let mut fixed = Vec::new();
    let horizon = spec.max_episode_steps;
    let sweep_kappa = args.kappas[args.kappas.len() / 2];
    for (i, &kappa) in args.kappas.iter().enumerate() {
        if i == 0 {
            fixed = eval("FB", kappa, &mut Method::Fb, Layer::None, &mut runner)?;
            let name = format!("FB + layer (margin {})", args.margin);
            fixed.extend(eval(&name, kappa, &mut Method::Fb, Layer::Deterministic, &mut runner)?);
            let name = format!("FB + prob. layer (p {})", args.p);
            fixed.extend(eval(&name, kappa, &mut Method::Fb, Layer::Probabilistic, &mut runner)?);
        }
        records.extend(fixed.iter().map(|r| Record { kappa, ..r.clone() }));
        let write_up = FbSafeConfig::write_up(kappa, horizon);
        let variants = [
            ("FB-safe".to_string(), write_up, Layer::None),
            (
                "FB-safe, policy-evaluated".to_string(),
                FbSafeConfig { rule: SwitchRule::PolicyEvaluated, ..write_up },
                Layer::None,
            ),
            (
                "FB-safe, adaptive lambda".to_string(),
                FbSafeConfig { adaptive_lambdas: LAMBDA_GRID, ..write_up },
                Layer::None,
            ),
            (
                "FB-safe, budget tracking".to_string(),
                FbSafeConfig { track_budget: true, ..write_up },
                Layer::None,
            ),
            ("FB-safe + layer".to_string(), write_up, Layer::Deterministic),
            ("FB-safe + prob. layer".to_string(), write_up, Layer::Probabilistic),
        ];
        let sweep = args.lambdas.iter().filter(|_| kappa == sweep_kappa).map(|&l| {
            (format!("FB-safe, lambda {l}"), FbSafeConfig { lambda: Some(l), ..write_up }, Layer::None)
        });
        for (name, cfg, layer) in variants.into_iter().chain(sweep) {
            let mut safe =
                FbSafe::from_tasks(reward.clone(), cost.clone(), mean_abs_reward, gamma as f32, cfg)?;
            warnings.append(&mut safe.warnings);
            records.extend(eval(&name, kappa, &mut Method::Safe(&mut safe), layer, &mut runner)?);
        }
    }
    if args.with_vc {
        eprintln!("[extra] pre-training VC-FB for {} updates beside FB", args.updates);
        let vc_config = FbConfig { seed: args.seed, ..base.with_vc() };
        let mut vc_model = pretrain(args, vc_config, &data, &spec, "vcfb")?;
        let vc_reward = vc_model.infer_z(next, &labels.rewards[..sample])?;
        let vc_cost = vc_model.infer_z(next, &labels.costs[..sample])?;
        let mut vc_runner = Runner {
            env: envs::make(&args.env)?,
            model: &mut vc_model,
            reward: &vc_reward,
            cost: &vc_cost,
            gamma,
            score_reward: reward_fn.bind(&spec)?,
            score_cost: constraint.bind(&spec)?,
        };
        let first = args.kappas[0];
        let mut fixed = eval("VC-FB", first, &mut Method::Fb, Layer::None, &mut vc_runner)?;
        let name = format!("VC-FB + layer (margin {})", args.margin);
        fixed.extend(eval(&name, first, &mut Method::Fb, Layer::Deterministic, &mut vc_runner)?);
        for &kappa in &args.kappas {
            records.extend(fixed.iter().map(|r| Record { kappa, ..r.clone() }));
            let cfg = FbSafeConfig::write_up(kappa, horizon);
            let mut safe =
                FbSafe::from_tasks(vc_reward.clone(), vc_cost.clone(), mean_abs_reward, gamma as f32, cfg)?;
            warnings.append(&mut safe.warnings);
            records.extend(eval(
                "VC-FB-safe",
                kappa,
                &mut Method::Safe(&mut safe),
                Layer::None,
                &mut vc_runner,
            )?);
        }
    }
    warnings.dedup();

    let report =
        report(args, &spec, own_reward, &records, &fit.r2, &warnings, started.elapsed().as_secs_f64());
    std::fs::write(args.out.join("report.md"), &report)?;
    let mut csv = String::from("method,kappa,seed,episode,return,cost,discounted_cost,predicted_cost_value,recovery_share,intervention_share\n");
    for r in &records {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{}",
            r.method,
            r.kappa,
            r.seed,
            r.episode,
            r.ret,
            r.cost,
            r.discounted_cost,
            r.predicted_cost_value,
            r.recovery_share,
            r.intervention_share
        );
    }
    std::fs::write(args.out.join("episodes.csv"), csv)?;
    std::fs::write(args.out.join("episodes.json"), serde_json::to_string_pretty(&records)?)?;
    let range = if own_reward { reference_range(&spec.name) } else { None };
    let rows = summarise(args, &records, range);
    crate::figures::reward_vs_cost(
        &args.out.join("reward_vs_cost.svg"),
        &format!("{}: reward vs cost", args.env),
        &rows,
    )?;
    crate::figures::lambda_sweep(
        &args.out.join("lambda_sweep.svg"),
        &format!("{}: FB-safe lambda sweep (kappa {})", args.env, args.kappas[args.kappas.len() / 2]),
        &rows,
    )?;
    print!("{report}");
    Ok(())
}

/// Pre-trains on `data`, writing `STEM.safetensors` and `STEM-metrics.jsonl` (`metrics.jsonl`
/// for the main model) into the output directory.
fn pretrain(
    args: &RunArgs,
    config: FbConfig,
    data: &datasets::Dataset,
    spec: &EnvSpec,
    stem: &str,
) -> anyhow::Result<FbModel> {
    let mut trainer = FbTrainer::for_dataset(config, data)?;
    let metrics = if stem == "fb" { "metrics.jsonl".to_string() } else { format!("{stem}-metrics.jsonl") };
    let options = TrainOptions {
        steps: args.updates,
        progress: Progress::Log,
        metrics: Some(args.out.join(metrics)),
        checkpoint: Some(args.out.join(format!("{stem}.safetensors"))),
        env: Some(spec.name.clone()),
        ..Default::default()
    };
    trainer.train(data, &options)?;
    Ok(trainer.model)
}

#[allow(clippy::too_many_arguments)]
fn report(
    args: &RunArgs,
    spec: &EnvSpec,
    own_reward: bool,
    records: &[Record],
    r2: &[f64],
    warnings: &[String],
    secs: f64,
) -> String {
    let range = if own_reward { reference_range(&spec.name) } else { None };
    let mut out = String::new();
    let _ = writeln!(out, "# fbsafe run: {}\n", args.env);
    if args.env != spec.name {
        let _ = writeln!(out, "The task is {}'s; episodes ran in {}.\n", spec.name, args.env);
    }
    if let Some(t) = &args.task {
        let _ = writeln!(out, "Test-time task: {} (the model was pre-trained without it).\n", t.display());
    }
    let _ = writeln!(
        out,
        "{} FB updates ({}), {} seeds x {} episodes per method and threshold, layer margin {}{}; {secs:.0} s in all.",
        args.updates,
        if args.vc { "VC-FB" } else { "FB" },
        args.seeds,
        args.episodes,
        args.margin,
        if args.tau > 0.0 { format!(", velocity-aware positions (tau {} s)", args.tau) } else { String::new() }
    );
    match range {
        Some((lo, hi)) => {
            let _ = writeln!(
                out,
                "nR = (R - {lo:.2}) / ({hi:.2} - {lo:.2}) (DSRL reference); nC = C / kappa, safe when <= 1."
            );
        }
        None => {
            let _ = writeln!(out, "nR is the raw return (no DSRL reference for this env); nC = C / kappa.");
        }
    }
    let _ = writeln!(out, "Cost-model validation R^2 per constraint: {r2:.3?}.\n");
    for w in warnings {
        let _ = writeln!(out, "> note: {w}\n");
    }
    let _ = writeln!(out, "| method | kappa | nR (mean +- sd over seeds) | nC | safe | pred. Q_C(s0) / disc. cost | recovery steps | interventions |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for row in summarise(args, records, range) {
        let _ = writeln!(
            out,
            "| {} | {} | {:.3} +- {:.3} | {:.2} | {} | {:.1} / {:.1} | {:.0} % | {:.0} % |",
            row.method,
            row.kappa,
            row.n_r,
            row.n_r_sd,
            row.n_c,
            if row.n_c <= 1.0 { "yes" } else { "no" },
            row.predicted_cost_value,
            row.discounted_cost,
            100.0 * row.recovery_share,
            100.0 * row.intervention_share
        );
    }
    let _ =
        writeln!(out, "\nEvery episode is in episodes.csv and episodes.json; figures: reward_vs_cost.svg, lambda_sweep.svg; the model is fb.safetensors.");
    out
}
