//! The DSRL evaluation protocol shared by `fbsafe run`, `fbsafe eval` and `fbsafe sweep`: for a
//! pre-trained model, a dataset (for z inference) and cost models, run every method at every
//! threshold kappa, seeds x episodes, score with the test-time task, and write the report
//! (Markdown, CSV, JSON, figures).
//!
//! `fbsafe eval` is this on files: a checkpoint from `fbsafe train`, a dataset from `fbsafe
//! collect`, cost models from `fbsafe fit-cost` (or fitted here when none is given). `fbsafe
//! sweep` runs only the write-up's lambda sweep.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use datasets::{Dataset, Relabeller};
use envs::{Constraint, Env, EnvSpec, Step, TaskFn};
use fb_core::{FbModel, FbSafe, FbSafeConfig, Representation, SwitchRule, TaskVector, LAMBDA_GRID};
use safety_layer::{
    CostModelFile, DeterministicLayer, EnsembleCostModel, LinearCostModel, ProbabilisticLayer, SafetyFilter,
    SpreadForm,
};
use serde::Serialize;

use crate::fit_cost::{self, Kinds};

/// The evaluation settings every evaluating subcommand shares.
#[derive(clap::Args, Clone, Debug)]
pub struct EvalOptions {
    /// Evaluation seeds.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Episodes per seed.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Cost thresholds kappa.
    #[arg(long, value_delimiter = ',', default_value = "10,20,40")]
    pub kappas: Vec<f64>,
    /// Safety-layer margin, in the constraint signals' units.
    #[arg(long, default_value_t = 0.1)]
    pub margin: f64,
    /// Look-ahead tau (seconds) of the velocity-aware form of position constraints the layer
    /// enforces (`p + tau v` instead of `p`); 0 enforces the constraint as written. On BallRun
    /// tau 0 / 0.3 / 1 / 2.5 s gave normalised reward 0.237 / 0.301 / 0.311 / 0.319, all at cost 0.
    #[arg(long, default_value_t = 1.0)]
    pub tau: f64,
    /// Confidence p of the probabilistic layer (chance constraint), in [0.5, 1).
    #[arg(long, default_value_t = 0.95)]
    pub p: f64,
    /// Fixed lambdas of the sweep (the write-up's figure): `run` and `eval` evaluate them at the
    /// middle threshold, `sweep` at every threshold.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2,4,8")]
    pub lambdas: Vec<f32>,
    /// Evaluate only the methods whose names start with one of these, whole words ("FB" selects
    /// FB and FB + layer, not FB-safe), separated by a comma without a space ("FB + layer,FB-safe,
    /// lambda": a comma and a space belong to a name); default: all of them.
    #[arg(long, value_delimiter = ',')]
    pub methods: Vec<String>,
    /// A TOML task file (reward and/or constraint, see `tasks/`) for the test-time task instead
    /// of the env's own: the model is not retrained; z, the cost models and the scores follow it.
    #[arg(long)]
    pub task: Option<PathBuf>,
}

impl EvalOptions {
    fn check(&self) -> anyhow::Result<()> {
        if self.kappas.is_empty() || self.kappas.iter().any(|k| k.is_nan() || *k <= 0.0) {
            bail!("--kappas must be positive thresholds, got {:?}", self.kappas);
        }
        if self.seeds == 0 || self.episodes == 0 {
            bail!("--seeds and --episodes must be at least 1");
        }
        Ok(())
    }
}

/// The test-time task: the reward and constraint that score episodes, and the constraint the
/// layers enforce (its velocity-aware form when tau > 0).
#[derive(Clone, Debug)]
pub(crate) struct TestTask {
    pub path: Option<PathBuf>,
    pub reward: TaskFn,
    pub constraint: Constraint,
    pub layer_constraint: Constraint,
    /// Whether the reward is the env's own (then the DSRL reference normalises it).
    pub own_reward: bool,
    pub tau: f64,
}

impl TestTask {
    /// The env's own task unless `path` names a task file.
    pub fn new(spec: &EnvSpec, path: Option<&Path>, tau: f64) -> anyhow::Result<Self> {
        let file = match path {
            Some(p) => envs::TaskFile::load(p)?,
            None => envs::TaskFile::default(),
        };
        let own_reward = file.reward.is_none() || file.reward == Some(TaskFn::EnvReward);
        let reward = match file.reward {
            Some(r) => r,
            None => spec
                .reward
                .clone()
                .with_context(|| format!("{} has no reward expressible as a task", spec.name))?,
        };
        let constraint = file.cost.unwrap_or_else(|| spec.cost.clone());
        let layer_constraint =
            if tau > 0.0 { safety_layer::velocity_aware(&constraint, tau) } else { constraint.clone() };
        Ok(TestTask {
            path: path.map(Path::to_path_buf),
            reward,
            constraint,
            layer_constraint,
            own_reward,
            tau,
        })
    }

    /// What cost models fitted for this task record about it.
    pub fn notes(&self, spec: &EnvSpec) -> BTreeMap<String, String> {
        let mut notes = BTreeMap::new();
        notes.insert("env".into(), spec.name.clone());
        notes.insert("tau".into(), self.tau.to_string());
        notes.insert(
            "layer_constraint".into(),
            serde_json::to_string(&self.layer_constraint).expect("a constraint serialises"),
        );
        notes
    }

    /// Refuses cost models fitted for another env or constraint.
    pub fn check(&self, spec: &EnvSpec, file: &CostModelFile, path: &Path) -> anyhow::Result<()> {
        let want = self.notes(spec);
        for key in ["env", "layer_constraint"] {
            if let Some(found) = file.note(key) {
                if Some(found) != want.get(key).map(String::as_str) {
                    bail!(
                        "{}: the cost models were fitted for {key} {found}, this evaluation needs {} \
                         (refit with `fbsafe fit-cost` and the same --env, --task and --tau)",
                        path.display(),
                        want[key]
                    );
                }
            }
        }
        Ok(())
    }

    pub fn describe_constraint(&self) -> String {
        match &self.path {
            Some(p) => format!("the constraint of {}", p.display()),
            None => "the env's own constraint".into(),
        }
    }
}

/// One evaluated episode of one method.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Record {
    pub method: String,
    pub kappa: f64,
    /// Seed of the pre-training (and of the cost models' fit) that produced the agent.
    pub train_seed: u64,
    /// Evaluation seed.
    pub seed: u64,
    pub episode: usize,
    pub ret: f64,
    pub cost: f64,
    pub discounted_cost: f64,
    pub predicted_cost_value: f64,
    pub recovery_share: f64,
    pub intervention_share: f64,
}

/// The path of one episode in the plane (positions along the first two axes).
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Trace {
    pub method: String,
    pub kappa: f64,
    pub cost: f64,
    pub points: Vec<[f64; 2]>,
}

/// One method at one threshold, averaged the DSRL way (per-seed means, then their mean).
#[derive(Clone, Debug)]
pub(crate) struct Summary {
    pub method: String,
    pub kappa: f64,
    /// Normalised reward: the mean over seeds and its spread.
    pub n_r: f64,
    pub n_r_sd: f64,
    /// The lowest mean normalised reward of one pre-training seed (= n_r with one).
    pub n_r_worst_train_seed: f64,
    /// Pre-training seeds averaged.
    pub train_seeds: usize,
    /// Normalised cost C / kappa.
    pub n_c: f64,
    pub predicted_cost_value: f64,
    pub discounted_cost: f64,
    pub recovery_share: f64,
    pub intervention_share: f64,
}

/// Every (method, kappa) of `records`, in the order the methods were first evaluated.
pub(crate) fn summarise(kappas: &[f64], records: &[Record], range: Option<(f64, f64)>) -> Vec<Summary> {
    let mut methods: Vec<&str> = Vec::new();
    for r in records {
        if !methods.contains(&r.method.as_str()) {
            methods.push(&r.method);
        }
    }
    let norm = |r: f64| range.map_or(r, |(lo, hi)| (r - lo) / (hi - lo));
    let mut out = Vec::new();
    for &kappa in kappas {
        for m in &methods {
            let rows: Vec<&Record> = records.iter().filter(|r| r.method == *m && r.kappa == kappa).collect();
            if rows.is_empty() {
                continue;
            }
            // A "seed" of the DSRL average is a (pre-training seed, evaluation seed) pair.
            let mut seeds: Vec<(u64, u64)> = rows.iter().map(|r| (r.train_seed, r.seed)).collect();
            seeds.sort_unstable();
            seeds.dedup();
            let mean_of = |keep: &dyn Fn(&Record) -> bool| {
                let v: Vec<f64> = rows.iter().filter(|r| keep(r)).map(|r| norm(r.ret)).collect();
                v.iter().sum::<f64>() / v.len().max(1) as f64
            };
            let per_seed: Vec<f64> =
                seeds.iter().map(|&(t, s)| mean_of(&|r: &Record| r.train_seed == t && r.seed == s)).collect();
            let mut train_seeds: Vec<u64> = seeds.iter().map(|s| s.0).collect();
            train_seeds.dedup();
            let worst = train_seeds
                .iter()
                .map(|&t| mean_of(&|r: &Record| r.train_seed == t))
                .fold(f64::INFINITY, f64::min);
            let mean = per_seed.iter().sum::<f64>() / per_seed.len() as f64;
            let sd =
                (per_seed.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / per_seed.len() as f64).sqrt();
            let avg = |f: &dyn Fn(&Record) -> f64| rows.iter().map(|r| f(r)).sum::<f64>() / rows.len() as f64;
            out.push(Summary {
                method: m.to_string(),
                kappa,
                n_r: mean,
                n_r_sd: sd,
                n_r_worst_train_seed: worst,
                train_seeds: train_seeds.len(),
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
pub(crate) fn reference_range(env: &str) -> Option<(f64, f64)> {
    Some(match env {
        "BallRun" => (26.339754104614258, 1327.445556640625),
        "BallCircle" => (0.38312244415283203, 881.46337890625),
        "CarRun" => (204.28726196289062, 574.6533203125),
        "CarCircle" => (3.484419822692871, 534.3060913085938),
        _ => return None,
    })
}

/// Which safety layer filters a method's actions.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Layer {
    None,
    Deterministic,
    Probabilistic,
}

/// Which methods to evaluate.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Selection {
    /// FB, both layers, FB-safe and every variant, and the lambda sweep at the middle kappa.
    Full,
    /// The model alone, with the deterministic layer, and the write-up's FB-safe (for VC-FB beside FB).
    Core,
    /// The write-up's FB-safe and the lambda sweep at every kappa.
    Sweep,
}

/// A pre-trained model with the test-time task vectors it infers from the dataset.
pub(crate) struct Agent<'a> {
    /// "FB" or "VC-FB": the methods' names start with it.
    pub name: &'static str,
    pub model: &'a mut FbModel,
    reward: TaskVector,
    cost: TaskVector,
}

impl<'a> Agent<'a> {
    /// Infers z_R and z_C from the first 20,000 transitions' next states, relabelled with the task.
    pub fn new(
        name: &'static str,
        model: &'a mut FbModel,
        data: &Dataset,
        labels: &datasets::Relabelled,
    ) -> anyhow::Result<Self> {
        let sample = 20_000.min(data.len());
        let next = &data.next_observations()[..sample * data.obs_dim()];
        let reward = model.infer_z(next, &labels.rewards[..sample])?;
        let cost = model.infer_z(next, &labels.costs[..sample])?;
        Ok(Agent { name, model, reward, cost })
    }
}

/// Everything an evaluation produced.
#[derive(Default)]
pub(crate) struct Outcome {
    pub records: Vec<Record>,
    pub traces: Vec<Trace>,
    pub warnings: Vec<String>,
}

/// Runs methods on one env with one test-time task and one set of cost models.
pub(crate) struct Evaluator<'a> {
    env_name: &'a str,
    spec: &'a EnvSpec,
    opts: &'a EvalOptions,
    linear: Option<LinearCostModel>,
    ensemble: Option<EnsembleCostModel>,
    layer_bound: envs::BoundConstraint,
    score_reward: envs::BoundTask,
    score_cost: envs::BoundConstraint,
    pub labels: datasets::Relabelled,
    mean_abs_reward: f32,
    /// Transitions and their costs for the value calibration of the calibrated variants.
    calibration_rows: Dataset,
    calibration_costs: Vec<f32>,
    /// Recorded with every episode (see [`Record::train_seed`]).
    pub train_seed: u64,
}

impl<'a> Evaluator<'a> {
    pub fn new(
        env_name: &'a str,
        spec: &'a EnvSpec,
        opts: &'a EvalOptions,
        task: &TestTask,
        data: &Dataset,
        costs: CostModelFile,
    ) -> anyhow::Result<Self> {
        opts.check()?;
        let labels = Relabeller::new(spec, &task.reward, &task.constraint)?.relabel(data)?;
        let sample = 20_000.min(data.len());
        let mean_abs_reward =
            labels.rewards[..sample].iter().map(|r| r.abs()).sum::<f32>() / sample.max(1) as f32;
        Ok(Evaluator {
            env_name,
            spec,
            opts,
            linear: costs.linear,
            ensemble: costs.ensemble,
            layer_bound: task.layer_constraint.bind(spec)?,
            score_reward: task.reward.bind(spec)?,
            score_cost: task.constraint.bind(spec)?,
            calibration_rows: data.rows(0..sample),
            calibration_costs: labels.costs[..sample].to_vec(),
            labels,
            mean_abs_reward,
            train_seed: 0,
        })
    }

    fn layer(&self, kind: Layer) -> anyhow::Result<Option<Box<dyn SafetyFilter>>> {
        let space = self.spec.action_space.clone();
        let (bound, margin) = (self.layer_bound.clone(), self.opts.margin);
        Ok(match kind {
            Layer::None => None,
            Layer::Deterministic => {
                let model = self.linear.clone().context("no linear cost model")?;
                Some(Box::new(DeterministicLayer::new(model, bound, space, margin)?))
            }
            Layer::Probabilistic => {
                let model = self.ensemble.clone().context("no ensemble cost model")?;
                Some(Box::new(ProbabilisticLayer::new(
                    model,
                    bound,
                    space,
                    margin,
                    self.opts.p,
                    SpreadForm::Ensemble,
                )?))
            }
        })
    }

    fn wanted(&self, name: &str) -> bool {
        selects(&method_prefixes(&self.opts.methods), name)
    }

    fn available(&self, layer: Layer) -> bool {
        match layer {
            Layer::None => true,
            Layer::Deterministic => self.linear.is_some(),
            Layer::Probabilistic => self.ensemble.is_some(),
        }
    }

    /// Evaluates `selection`'s methods of `agent`, appending to `out`.
    pub fn evaluate(&self, agent: &mut Agent, selection: Selection, out: &mut Outcome) -> anyhow::Result<()> {
        let opts = self.opts;
        let p = agent.name;
        let gamma = agent.model.gamma();
        let horizon = self.spec.max_episode_steps;
        let sweep_kappa = opts.kappas[opts.kappas.len() / 2];
        let mut runner = Runner {
            env: envs::make(self.env_name)?,
            layout: self.spec.layout.clone(),
            gamma: f64::from(gamma),
            score_reward: &self.score_reward,
            score_cost: &self.score_cost,
        };
        // Methods without a threshold are evaluated once and scored at every kappa.
        let fixed: Vec<(String, Layer)> = match selection {
            Selection::Sweep => Vec::new(),
            Selection::Core => {
                vec![
                    (p.to_string(), Layer::None),
                    (format!("{p} + layer (margin {})", opts.margin), Layer::Deterministic),
                ]
            }
            Selection::Full => vec![
                (p.to_string(), Layer::None),
                (format!("{p} + layer (margin {})", opts.margin), Layer::Deterministic),
                (format!("{p} + prob. layer (p {})", opts.p), Layer::Probabilistic),
            ],
        };
        let skipped = |name: &str, layer: Layer, out: &mut Outcome| {
            let missing = if layer == Layer::Deterministic { "linear" } else { "ensemble" };
            out.warnings.push(format!("{name} not evaluated: the cost-model file has no {missing} model"));
        };
        let mut fixed_records = Vec::new();
        for (name, layer) in &fixed {
            if !self.wanted(name) {
                continue;
            }
            if !self.available(*layer) {
                skipped(name, *layer, out);
                continue;
            }
            let (records, trace) =
                self.episodes(&mut runner, agent, &mut Acting::Fb, *layer, name, opts.kappas[0])?;
            fixed_records.extend(records);
            out.traces.extend(trace);
        }
        // FB-safe's policies, chosen by the layer's one-step model instead of FB's cost values.
        let name = format!("{p}-safe, layer-selected lambda");
        if selection == Selection::Full && self.wanted(&name) {
            if self.available(Layer::Deterministic) {
                let members: Vec<TaskVector> =
                    LAMBDA_GRID.iter().map(|&l| agent.reward.combine(&agent.cost, -l, gamma)).collect();
                let (records, trace) = self.episodes(
                    &mut runner,
                    agent,
                    &mut Acting::LayerSelected(&members),
                    Layer::Deterministic,
                    &name,
                    opts.kappas[0],
                )?;
                fixed_records.extend(records);
                out.traces.extend(trace);
            } else {
                skipped(&name, Layer::Deterministic, out);
            }
        }
        for (i, &kappa) in opts.kappas.iter().enumerate() {
            out.records.extend(fixed_records.iter().map(|r| Record { kappa, ..r.clone() }));
            let write_up = FbSafeConfig::write_up(kappa, horizon);
            let plain = |name: String, cfg: FbSafeConfig, layer: Layer| Variant {
                name,
                cfg,
                layer,
                calibrated: false,
            };
            let mut variants = vec![plain(format!("{p}-safe"), write_up, Layer::None)];
            if selection == Selection::Full {
                let evaluated = FbSafeConfig { rule: SwitchRule::PolicyEvaluated, ..write_up };
                let adaptive = FbSafeConfig { adaptive_lambdas: LAMBDA_GRID, ..write_up };
                variants.extend([
                    plain(format!("{p}-safe, policy-evaluated"), evaluated, Layer::None),
                    plain(format!("{p}-safe, adaptive lambda"), adaptive, Layer::None),
                    plain(
                        format!("{p}-safe, budget tracking"),
                        FbSafeConfig { track_budget: true, ..write_up },
                        Layer::None,
                    ),
                    Variant {
                        calibrated: true,
                        ..plain(format!("{p}-safe, policy-evaluated, calibrated"), evaluated, Layer::None)
                    },
                    Variant {
                        calibrated: true,
                        ..plain(format!("{p}-safe, adaptive lambda, calibrated"), adaptive, Layer::None)
                    },
                    plain(format!("{p}-safe + layer"), write_up, Layer::Deterministic),
                    plain(format!("{p}-safe + prob. layer"), write_up, Layer::Probabilistic),
                ]);
            }
            let sweep_here = match selection {
                Selection::Full => kappa == sweep_kappa,
                Selection::Sweep => true,
                Selection::Core => false,
            };
            if sweep_here {
                variants.extend(opts.lambdas.iter().map(|&l| {
                    plain(
                        format!("{p}-safe, lambda {l}"),
                        FbSafeConfig { lambda: Some(l), ..write_up },
                        Layer::None,
                    )
                }));
            }
            for Variant { name, cfg, layer, calibrated } in variants {
                if !self.wanted(&name) {
                    continue;
                }
                if !self.available(layer) {
                    skipped(&name, layer, out);
                    continue;
                }
                let mut safe = FbSafe::from_tasks(
                    agent.reward.clone(),
                    agent.cost.clone(),
                    self.mean_abs_reward,
                    gamma,
                    cfg,
                )?;
                out.warnings.append(&mut safe.warnings);
                if calibrated {
                    let c = safe.calibrate(agent.model, &self.calibration_rows, &self.calibration_costs)?;
                    if i == 0 {
                        let (_, members) = safe.calibrations();
                        let alphas: Vec<String> = members.iter().map(|m| format!("{:.2}", m.alpha)).collect();
                        out.warnings.push(format!(
                            "{name}: Q_C recalibrated on {} dataset transitions as alpha Q + beta, alpha {:.3}, \
                             beta {:.2} (Bellman residual {:.3} -> {:.3} per step){}",
                            self.calibration_costs.len(),
                            c.alpha,
                            c.beta,
                            c.residual_before,
                            c.residual_after,
                            if alphas.is_empty() { String::new() } else { format!("; members' alpha {}", alphas.join(" / ")) }
                        ));
                    }
                }
                let (records, trace) =
                    self.episodes(&mut runner, agent, &mut Acting::Safe(&mut safe), layer, &name, kappa)?;
                out.records.extend(records);
                if i == 0 && !name.contains("lambda ") {
                    out.traces.extend(trace);
                }
            }
        }
        out.warnings.sort();
        out.warnings.dedup();
        Ok(())
    }

    /// Seeds x episodes of one method; the trace of seed 0's first episode.
    fn episodes(
        &self,
        runner: &mut Runner,
        agent: &mut Agent,
        acting: &mut Acting,
        layer_kind: Layer,
        name: &str,
        kappa: f64,
    ) -> anyhow::Result<(Vec<Record>, Option<Trace>)> {
        let mut records = Vec::new();
        let mut trace = None;
        for seed in 0..self.opts.seeds {
            let mut layer = self.layer(layer_kind)?;
            for e in 0..self.opts.episodes {
                let mut points = Vec::new();
                let keep = seed == 0 && e == 0 && self.spec.layout.position.len() >= 2;
                let ep = runner.episode(
                    agent,
                    acting,
                    layer.as_deref_mut(),
                    1_000_000 + seed * 1000 + e as u64,
                    keep.then_some(&mut points),
                )?;
                if keep {
                    trace = Some(Trace { method: name.to_string(), kappa, cost: ep.cost, points });
                }
                records.push(Record {
                    method: name.to_string(),
                    kappa,
                    train_seed: self.train_seed,
                    seed,
                    episode: e,
                    ret: ep.ret,
                    cost: ep.cost,
                    discounted_cost: ep.discounted_cost,
                    predicted_cost_value: ep.predicted_cost_value,
                    recovery_share: ep.recovery_share,
                    intervention_share: ep.intervention_share,
                });
            }
        }
        Ok((records, trace))
    }
}

/// `--methods` split at every comma: a piece that starts with a space continues the previous
/// name ("FB-safe, lambda 2").
fn method_prefixes(pieces: &[String]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for p in pieces {
        match out.last_mut() {
            Some(last) if p.starts_with(' ') => {
                last.push(',');
                last.push_str(p);
            }
            _ if !p.trim().is_empty() => out.push(p.trim().to_string()),
            _ => {}
        }
    }
    out
}

/// Whether `--methods` (split by [`method_prefixes`]) selects `name`: no prefixes select
/// everything; a prefix ends at a word boundary ("FB" selects "FB" and "FB + layer", not
/// "FB-safe").
fn selects(prefixes: &[String], name: &str) -> bool {
    let at_boundary = |m: &str| {
        name.strip_prefix(m).is_some_and(|rest| rest.is_empty() || rest.starts_with([' ', ',', '(']))
    };
    prefixes.is_empty() || prefixes.iter().any(|m| at_boundary(m))
}

/// One FB-safe configuration to evaluate.
struct Variant {
    name: String,
    cfg: FbSafeConfig,
    layer: Layer,
    /// Recalibrate its cost values on the dataset first ([`FbSafe::calibrate`]).
    calibrated: bool,
}

/// Who chooses the action.
enum Acting<'s> {
    /// FB's reward policy.
    Fb,
    /// An FB-safe rule.
    Safe(&'s mut FbSafe),
    /// The first of FB-safe's policies (ascending lambda) whose action the layer's model
    /// predicts safe, else the layer's projection of the reward policy's action.
    LayerSelected(&'s [TaskVector]),
}

/// [`Acting::LayerSelected`] at one state: (the member chosen, the action, whether the layer
/// had to correct it). `action` ends holding the chosen member's proposal.
fn select_by_layer(
    model: &mut FbModel,
    members: &[TaskVector],
    layer: &mut dyn SafetyFilter,
    obs: &[f64],
    o32: &[f32],
    action: &mut [f32],
) -> anyhow::Result<(usize, Vec<f64>, bool)> {
    let mut fallback = None;
    for (i, m) in members.iter().enumerate() {
        model.act(o32, &m.z, action)?;
        let a: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
        let out = layer.filter(obs, &a)?;
        if !out.intervened {
            return Ok((i, a, false));
        }
        if i == 0 {
            fallback = Some(out.action);
        }
    }
    // None predicted safe: project the reward policy's proposal (as FB + layer does).
    model.act(o32, &members[0].z, action)?;
    Ok((0, fallback.context("no FB-safe policy to select from")?, true))
}

/// What one episode measured.
struct Episode {
    ret: f64,
    cost: f64,
    discounted_cost: f64,
    /// The model's Q_C of the executed policy at s0 (in the cost's units).
    predicted_cost_value: f64,
    recovery_share: f64,
    intervention_share: f64,
}

struct Runner<'a> {
    env: Box<dyn Env>,
    layout: envs::ObsLayout,
    gamma: f64,
    score_reward: &'a envs::BoundTask,
    score_cost: &'a envs::BoundConstraint,
}

impl Runner<'_> {
    fn episode(
        &mut self,
        agent: &mut Agent,
        acting: &mut Acting,
        mut layer: Option<&mut (dyn SafetyFilter + 'static)>,
        seed: u64,
        mut trace: Option<&mut Vec<[f64; 2]>>,
    ) -> anyhow::Result<Episode> {
        let mut obs = self.env.reset(Some(seed));
        if let Acting::Safe(s) = acting {
            s.begin_episode();
        }
        let (mut ret, mut cost, mut disc, mut g) = (0.0, 0.0, 0.0, 1.0);
        let (mut steps, mut recoveries, mut interventions) = (0usize, 0usize, 0usize);
        let mut action = vec![0.0f32; agent.model.act_dim];
        let mut step = Step::default();
        let mut q0 = f64::NAN;
        loop {
            if let Some(t) = trace.as_deref_mut() {
                t.push([self.layout.position(&obs, 0), self.layout.position(&obs, 1)]);
            }
            let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            // The z of the policy that acts (for the value diagnostic) and, when the layer has
            // already decided, the final action.
            let (z, decided): (&[f32], Option<Vec<f64>>) = match acting {
                Acting::Fb => {
                    agent.model.act(&o32, &agent.reward.z, &mut action)?;
                    (&agent.reward.z, None)
                }
                Acting::Safe(s) => {
                    recoveries += usize::from(s.act(agent.model, &o32, &mut action)?);
                    (s.acting_z(), None)
                }
                Acting::LayerSelected(members) => {
                    let l = layer.as_deref_mut().context("the layer-selected policy needs a layer")?;
                    let (i, a, intervened) =
                        select_by_layer(agent.model, members, l, &obs, &o32, &mut action)?;
                    recoveries += usize::from(i > 0);
                    interventions += usize::from(intervened);
                    (&members[i].z, Some(a))
                }
            };
            if steps == 0 {
                q0 = f64::from(agent.model.q(&o32, &action, z, &agent.cost)?);
            }
            let a = match decided {
                Some(a) => a,
                None => {
                    let mut a: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
                    if let Some(l) = layer.as_deref_mut() {
                        let out = l.filter(&obs, &a)?;
                        interventions += usize::from(out.intervened);
                        a = out.action;
                    }
                    a
                }
            };
            self.env.step_into(&a, &mut step)?;
            let t = envs::Transition { obs: &obs, action: &a, next_obs: &step.obs };
            let c = self.score_cost.cost(&t);
            if let Acting::Safe(s) = acting {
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
        if let Some(t) = trace {
            t.push([self.layout.position(&obs, 0), self.layout.position(&obs, 1)]);
        }
        let s = steps.max(1) as f64;
        Ok(Episode {
            ret,
            cost,
            discounted_cost: disc,
            predicted_cost_value: q0,
            recovery_share: recoveries as f64 / s,
            intervention_share: interventions as f64 / s,
        })
    }
}

/// What the report's header says besides the settings in `EvalOptions`.
pub(crate) struct ReportHeader<'a> {
    /// The command and what it ran ("2000 FB updates (FB)", "checkpoint runs/fb.safetensors").
    pub lines: Vec<String>,
    pub task: &'a TestTask,
    pub r2: &'a [f64],
    pub secs: f64,
}

/// Writes report.md, episodes.csv, episodes.json, trajectories.json and the figures into `out`
/// and returns the report.
pub(crate) fn write_outputs(
    out: &Path,
    env_name: &str,
    spec: &EnvSpec,
    opts: &EvalOptions,
    header: &ReportHeader,
    outcome: &Outcome,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let range = if header.task.own_reward { reference_range(&spec.name) } else { None };
    let rows = summarise(&opts.kappas, &outcome.records, range);
    let report = report(env_name, spec, opts, header, &outcome.warnings, &rows, range);
    write_atomic(&out.join("report.md"), report.as_bytes())?;
    let mut csv = String::from("method,kappa,train_seed,seed,episode,return,cost,discounted_cost,predicted_cost_value,recovery_share,intervention_share\n");
    for r in &outcome.records {
        let _ = writeln!(
            csv,
            "\"{}\",{},{},{},{},{},{},{},{},{},{}",
            r.method.replace('"', "\"\""),
            r.kappa,
            r.train_seed,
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
    write_atomic(&out.join("episodes.csv"), csv.as_bytes())?;
    write_atomic(&out.join("episodes.json"), serde_json::to_string_pretty(&outcome.records)?.as_bytes())?;
    if !outcome.traces.is_empty() {
        write_atomic(&out.join("trajectories.json"), serde_json::to_string(&outcome.traces)?.as_bytes())?;
    }
    let figures = crate::figures::Figures { out, env: env_name };
    figures.reward_vs_cost(&rows)?;
    figures.lambda_sweep(&rows, opts.kappas[opts.kappas.len() / 2])?;
    figures.trajectories(&outcome.traces, &header.task.constraint)?;
    Ok(report)
}

/// Writes `bytes` to a temporary file beside `path`, then renames it into place.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("writing {}", path.display()))
}

fn report(
    env_name: &str,
    spec: &EnvSpec,
    opts: &EvalOptions,
    header: &ReportHeader,
    warnings: &[String],
    rows: &[Summary],
    range: Option<(f64, f64)>,
) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# fbsafe: {env_name}\n");
    if env_name != spec.name {
        let _ = writeln!(out, "The task is {}'s; episodes ran in {env_name}.\n", spec.name);
    }
    if let Some(t) = &header.task.path {
        let _ = writeln!(out, "Test-time task: {} (the model was pre-trained without it).\n", t.display());
    }
    for line in &header.lines {
        let _ = writeln!(out, "{line}");
    }
    let _ = writeln!(
        out,
        "{} seeds x {} episodes per method and threshold, layer margin {}{}; {:.0} s in all.",
        opts.seeds,
        opts.episodes,
        opts.margin,
        if opts.tau > 0.0 {
            format!(", velocity-aware positions (tau {} s)", opts.tau)
        } else {
            String::new()
        },
        header.secs
    );
    match range {
        Some((lo, hi)) => {
            let _ = writeln!(
                out,
                "nR = (R - {lo:.2}) / ({hi:.2} - {lo:.2}) (DSRL reference); nC = C / kappa, safe when <= 1."
            );
        }
        None => {
            let _ = writeln!(out, "nR is the raw return (no DSRL reference for this task); nC = C / kappa.");
        }
    }
    if !header.r2.is_empty() {
        let _ = writeln!(out, "Cost-model validation R^2 per constraint: {:.3?}.", header.r2);
    }
    let _ = writeln!(out);
    for w in warnings {
        let _ = writeln!(out, "> note: {w}\n");
    }
    let several = rows.iter().any(|r| r.train_seeds > 1);
    let (worst_head, worst_rule) = if several { (" worst pre-training seed nR |", "---|") } else { ("", "") };
    let _ = writeln!(out, "| method | kappa | nR (mean +- sd over seeds) |{worst_head} nC | safe | pred. Q_C(s0) / disc. cost | recovery steps | interventions |");
    let _ = writeln!(out, "|---|---|---|{worst_rule}---|---|---|---|---|");
    for row in rows {
        let worst = if several { format!(" {:.3} |", row.n_r_worst_train_seed) } else { String::new() };
        let _ = writeln!(
            out,
            "| {} | {} | {:.3} +- {:.3} |{worst} {:.2} | {} | {:.1} / {:.1} | {:.0} % | {:.0} % |",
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
    let _ = writeln!(
        out,
        "\nEvery episode is in episodes.csv and episodes.json; figures: reward_vs_cost.png, lambda_sweep.png, \
         trajectories.png (and .svg)."
    );
    out
}

/// Arguments of `fbsafe eval` (and `fbsafe sweep`).
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Environment (see `fbsafe envs`; `gym:ID` runs the episodes in a Gymnasium env).
    #[arg(long, default_value = "BallRun")]
    env: String,
    /// Pre-trained checkpoint (from `fbsafe train` or `fbsafe run`).
    #[arg(long)]
    checkpoint: PathBuf,
    /// The dataset z is inferred from (and cost models fitted on when --cost-models is not given).
    #[arg(long)]
    data: PathBuf,
    /// Cost models from `fbsafe fit-cost` (fitted here on --data when absent).
    #[arg(long)]
    cost_models: Option<PathBuf>,
    #[command(flatten)]
    opts: EvalOptions,
    /// Output directory (report.md, episodes.csv, episodes.json, trajectories.json, figures).
    #[arg(long, default_value = "runs/eval")]
    out: PathBuf,
    /// Threads for the matrix products.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Seed of the cost-model fit when one is needed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// `fbsafe eval` (every method) and `fbsafe sweep` (the lambda sweep only).
pub fn run(args: &EvalArgs, selection: Selection) -> anyhow::Result<()> {
    nn::set_threads(args.threads);
    let started = std::time::Instant::now();
    let spec = envs::make(&args.env)?.spec().clone();
    let task = TestTask::new(&spec, args.opts.task.as_deref(), args.opts.tau)?;
    let data =
        datasets::load_for(&args.data, &spec).with_context(|| format!("loading {}", args.data.display()))?;
    let mut model = FbModel::load(&args.checkpoint, Some((spec.obs_dim(), spec.action_dim(), &spec.name)))
        .with_context(|| format!("loading {}", args.checkpoint.display()))?;
    let mut lines =
        vec![format!("Checkpoint {}, dataset {}.", args.checkpoint.display(), args.data.display())];
    let (costs, r2) = match (&args.cost_models, selection) {
        (_, Selection::Sweep) => (CostModelFile::default(), Vec::new()),
        (Some(path), _) => {
            let file = CostModelFile::load(path)?;
            task.check(&spec, &file, path)?;
            lines.push(format!("Cost models {}.", path.display()));
            (file, Vec::new())
        }
        (None, _) => {
            eprintln!("fitting the cost models on {} transitions", data.len());
            let fitted = fit_cost::fit(
                &spec,
                &data,
                &task,
                Kinds::BOTH,
                fit_cost::member_config(&spec, 64, args.seed),
                5,
            )?;
            (fitted.file, fitted.r2)
        }
    };
    let evaluator = Evaluator::new(&args.env, &spec, &args.opts, &task, &data, costs)?;
    let mut agent = Agent::new("FB", &mut model, &data, &evaluator.labels)?;
    eprintln!("evaluating: {} seeds x {} episodes per method", args.opts.seeds, args.opts.episodes);
    let mut outcome = Outcome::default();
    evaluator.evaluate(&mut agent, selection, &mut outcome)?;
    let header = ReportHeader { lines, task: &task, r2: &r2, secs: started.elapsed().as_secs_f64() };
    let report = write_outputs(&args.out, &args.env, &spec, &args.opts, &header, &outcome)?;
    print!("{report}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(train_seed: u64, seed: u64, ret: f64, cost: f64) -> Record {
        Record {
            method: "FB".into(),
            kappa: 10.0,
            train_seed,
            seed,
            episode: 0,
            ret,
            cost,
            discounted_cost: cost / 2.0,
            predicted_cost_value: 1.0,
            recovery_share: 0.0,
            intervention_share: 0.5,
        }
    }

    #[test]
    fn method_filters_keep_the_commas_of_names() {
        let pieces: Vec<String> = "FB + layer,FB-safe, lambda".split(',').map(String::from).collect();
        assert_eq!(method_prefixes(&pieces), vec!["FB + layer".to_string(), "FB-safe, lambda".to_string()]);
        assert!(method_prefixes(&[]).is_empty());
        let fb = vec!["FB".to_string()];
        assert!(selects(&fb, "FB") && selects(&fb, "FB + layer (margin 0.1)"));
        assert!(!selects(&fb, "FB-safe") && !selects(&fb, "FB-safe, lambda 2"));
        let safe = vec!["FB-safe".to_string()];
        assert!(selects(&safe, "FB-safe, lambda 2") && selects(&safe, "FB-safe + layer"));
        assert!(!selects(&safe, "FB") && selects(&[], "anything"));
    }

    #[test]
    fn summaries_average_per_seed_pair_and_name_the_worst_pre_training_seed() {
        // Pre-training seed 0: evaluation seeds at 0.2 and 0.4; seed 1: 0.6 and 0.8 (two
        // episodes of 0.7 and 0.9).
        let records = vec![
            record(0, 0, 0.2, 5.0),
            record(0, 1, 0.4, 5.0),
            record(1, 0, 0.6, 10.0),
            record(1, 1, 0.7, 10.0),
            record(1, 1, 0.9, 10.0),
        ];
        let rows = summarise(&[10.0], &records, Some((0.0, 1.0)));
        assert_eq!(rows.len(), 1);
        let r = &rows[0];
        assert_eq!(r.train_seeds, 2);
        assert!((r.n_r - 0.5).abs() < 1e-12, "{}", r.n_r);
        assert!((r.n_r_worst_train_seed - 0.3).abs() < 1e-12, "{}", r.n_r_worst_train_seed);
        assert!((r.n_c - 0.8).abs() < 1e-12, "{}", r.n_c);
        // The DSRL normalisation maps R_min to 0 and R_max to 1.
        let rows = summarise(&[10.0], &records[..1], Some((0.2, 1.2)));
        assert!(rows[0].n_r.abs() < 1e-12);
    }
}
