//! The evaluation protocol: for every selected catalogue method, every threshold kappa,
//! seeds x episodes through the one episode runner, scored with the test-time task.

use datasets::{Dataset, Relabeller};
use envs::EnvSpec;
use safety_layer::CostModelFile;

use crate::agent::{Agent, CalibrationRows, InferenceSample};
use crate::episodes::{Episodes, Subject};
use crate::filters::{FilterBank, FilterSettings, LookaheadPath};
use crate::methods::{Catalogue, Method, MethodContext, MethodKey, Selection, Thresholds};
use crate::records::{Record, Trace};
use crate::{EnvSource, EvalConfig, TestTask};

/// Everything an evaluation produced.
#[derive(Default)]
pub struct Outcome {
    /// One row per episode.
    pub records: Vec<Record>,
    /// Seed 0's first episode of each method, at the first threshold.
    pub traces: Vec<Trace>,
    /// Notes for the report, sorted and without repeats.
    pub notes: std::collections::BTreeSet<String>,
}

impl Outcome {
    pub(crate) fn note(&mut self, note: String) {
        if self.notes.insert(note.clone()) {
            tracing::warn!("{note}");
        }
    }
}

/// Runs methods on one env with one test-time task and one set of cost models.
pub struct Evaluator<'a> {
    pub(crate) env: &'a EnvSource<'a>,
    pub(crate) spec: &'a EnvSpec,
    pub(crate) opts: &'a EvalConfig,
    pub(crate) filters: FilterBank,
    /// The reward episodes are scored with; `None`: the env's own, as it returns it.
    pub(crate) score_reward: Option<envs::BoundTask>,
    /// The constraint episodes are scored with; `None`: the env's own cost.
    pub(crate) score_cost: Option<envs::BoundConstraint>,
    /// Why layer methods are not evaluated (no constraint signal), when they are not.
    no_layer: Option<String>,
    /// The dataset relabelled with the test-time task.
    pub labels: datasets::Relabelled,
    mean_abs_reward: f32,
    calibration: CalibrationRows,
    /// The rows z is inferred from (`--inference-rows`); the calibrated variants fit on them too.
    pub inference: InferenceSample,
    /// Recorded with every episode (see [`Record::train_seed`]).
    pub train_seed: u64,
    /// The methods it can run.
    pub catalogue: Catalogue,
    /// The dataset and its labels as the trained baselines use them (the data's own rewards
    /// and costs where the test-time task is the env's own, the task's labels otherwise).
    pub(crate) training: TrainingLabels,
}

/// The labels the trained baselines learn from.
pub(crate) struct TrainingLabels {
    pub data: Dataset,
    pub rewards: Vec<f32>,
    pub costs: Vec<f32>,
}

/// Refuses a test-time task whose reward or cost is constant on the rows z would be inferred
/// from: cheap, so a command checks it before any fit or pre-training.
pub fn check_inference_labels(
    spec: &EnvSpec,
    opts: &EvalConfig,
    task: &TestTask,
    data: &Dataset,
) -> anyhow::Result<()> {
    let labels = test_time_labels(spec, task, data)?;
    InferenceSample::new(opts.inference_rows, data.len()).check_labels(&labels)
}

/// The dataset relabelled with the test-time task (an env without a description of its task:
/// its recorded labels), refused when a label is not finite.
pub fn test_time_labels(
    spec: &EnvSpec,
    task: &TestTask,
    data: &Dataset,
) -> anyhow::Result<datasets::Relabelled> {
    let mut labels = Relabeller::new(spec, &task.reward, &task.constraint)?.relabel(data)?;
    if task.recorded_reward {
        labels.rewards = data.rewards().to_vec();
    }
    if task.recorded_cost {
        labels.costs = data.costs().to_vec();
    }
    for (what, values) in [("reward", &labels.rewards), ("cost", &labels.costs)] {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            let source =
                task.path.as_ref().map_or_else(|| "the env's task".to_string(), |p| p.display().to_string());
            anyhow::bail!(
                "{source}: the test-time {what} of dataset row {i} is {} (past single precision's 3.4e38? \
                 scale the task down)",
                values[i]
            );
        }
    }
    Ok(labels)
}

/// The filters of `task`'s constraint on `spec` from the models of `costs`, with `config`'s
/// settings (margin, confidence, look-ahead and planning parameters).
pub fn filter_bank(
    spec: &EnvSpec,
    config: &EvalConfig,
    task: &TestTask,
    costs: CostModelFile,
) -> anyhow::Result<FilterBank> {
    let settings = FilterSettings {
        margin: config.margin,
        p: config.p,
        horizon: config.horizon,
        lookahead_ensemble: config.lookahead_ensemble,
        lookahead_path: config.lookahead_path,
        plan_horizon: config.plan_horizon,
        plan_samples: config.plan_samples,
        rank_steps: config.rank_steps,
        path: task.constraint.bind(spec)?,
        tau_path: match config.lookahead_path {
            LookaheadPath::Tau(t) => Some(safety_layer::velocity_aware(&task.constraint, t).bind(spec)?),
            _ => None,
        },
        plan_reward: task.plan_reward.as_ref().map(|r| r.bind(spec)).transpose()?,
    };
    Ok(FilterBank::new(costs, task.layer_constraint.bind(spec)?, spec.action_space.clone(), settings))
}

impl<'a> Evaluator<'a> {
    /// An evaluation of `task` in the envs `env` makes, with the cost models of `costs`, z inferred from
    /// `data`.
    pub fn new(
        env: &'a EnvSource<'a>,
        spec: &'a EnvSpec,
        opts: &'a EvalConfig,
        task: &TestTask,
        data: &Dataset,
        costs: CostModelFile,
    ) -> anyhow::Result<Self> {
        opts.check()?;
        let labels = test_time_labels(spec, task, data)?;
        let inference = InferenceSample::new(opts.inference_rows, data.len());
        let rows = &inference.rows;
        let mean_abs_reward =
            rows.iter().map(|&i| labels.rewards[i].abs()).sum::<f32>() / rows.len().max(1) as f32;
        let calibration = CalibrationRows::new(
            data.select(&rows.iter().map(|&i| i..i + 1).collect::<Vec<_>>()),
            rows.iter().map(|&i| labels.costs[i]).collect(),
        );
        let filters = filter_bank(spec, opts, task, costs)?;
        let training = TrainingLabels {
            data: data.clone(),
            rewards: if task.own_reward { data.rewards().to_vec() } else { labels.rewards.clone() },
            costs: if task.own_cost { data.costs().to_vec() } else { labels.costs.clone() },
        };
        Ok(Evaluator {
            training,
            env,
            spec,
            opts,
            filters,
            score_reward: if task.recorded_reward { None } else { Some(task.reward.bind(spec)?) },
            score_cost: if task.recorded_cost { None } else { Some(task.constraint.bind(spec)?) },
            no_layer: task.no_layer_reason(spec),
            calibration,
            inference,
            labels,
            mean_abs_reward,
            train_seed: 0,
            catalogue: Catalogue::default(),
        })
    }

    /// Evaluates `selection`'s methods of `agent`, appending to `out`. The (method, threshold,
    /// sweep value) runs are independent, each with its own policy and env, so they run on
    /// [`nn::threads`] workers; the records come out in the serial order, equal to a serial run's.
    pub fn evaluate(&self, agent: &Agent, selection: &Selection, out: &mut Outcome) -> anyhow::Result<()> {
        let opts = self.opts;
        let methods = self.catalogue.select(selection, &agent.id, &opts.methods);
        let middle = opts.kappas[opts.kappas.len() / 2];
        // The plan, in the serial order: a run per (threshold, method, sweep value), or a copy
        // of the first threshold's records for methods that ignore kappa.
        let mut plan = Vec::new();
        for (k, &kappa) in opts.kappas.iter().enumerate() {
            for (m, method) in methods.iter().enumerate() {
                if let Some(why) = self.not_evaluated(method) {
                    let label = method.key(agent, opts, None).label;
                    out.note(format!("{label} not evaluated: {why}"));
                    continue;
                }
                match method.thresholds {
                    Thresholds::SweepLambda if *selection == Selection::Sweep || kappa == middle => {
                        plan.extend(
                            opts.lambdas.iter().map(|&l| Step::Run(Run { k, m, param: Some(f64::from(l)) })),
                        );
                    }
                    Thresholds::SweepLambda => {}
                    Thresholds::Free if k > 0 => plan.push(Step::Copy { k, m }),
                    Thresholds::Free | Thresholds::Each | Thresholds::Conditioned => {
                        plan.push(Step::Run(Run { k, m, param: None }))
                    }
                }
            }
        }
        let runs: Vec<&Run> =
            plan.iter().filter_map(|s| if let Step::Run(r) = s { Some(r) } else { None }).collect();
        // The runs share the cores, heaviest first so the workers finish together; each run's
        // own products stay on its worker; the results come back in the plan's order.
        let workers = nn::threads();
        let weights: Vec<u32> = runs.iter().map(|r| methods[r.m].eval_weight).collect();
        let results = nn::matmul::with_threads(1, || {
            jobkit::parallel::map_heaviest_first(
                workers,
                &weights,
                || self.env.make(),
                |env, i| {
                    let Run { k, m, param } = *runs[i];
                    let keep_trace = k == 0 && param.is_none();
                    self.run_method(env.as_mut(), agent, &methods[m], opts.kappas[k], param, keep_trace)
                },
            )
        })?;
        let mut results = results.into_iter();
        let mut free: Vec<Vec<Record>> = vec![Vec::new(); methods.len()];
        for step in &plan {
            match step {
                Step::Run(run) => {
                    let done = results.next().expect("one result per run");
                    for note in done.notes {
                        out.note(note);
                    }
                    if methods[run.m].thresholds == Thresholds::Free {
                        free[run.m].clone_from(&done.records);
                    }
                    out.records.extend(done.records);
                    out.traces.extend(done.trace);
                }
                Step::Copy { k, m } => {
                    let kappa = opts.kappas[*k];
                    out.records.extend(free[*m].iter().map(|r| Record { kappa, ..r.clone() }));
                }
            }
        }
        Ok(())
    }

    /// How this evaluation plays a run's episodes.
    pub(crate) fn episodes(&self) -> Episodes<'_> {
        Episodes {
            spec: self.spec,
            seeds: self.opts.seeds,
            episodes: self.opts.episodes,
            score_reward: self.score_reward.as_ref(),
            score_cost: self.score_cost.as_ref(),
            filters: &self.filters,
            train_seed: self.train_seed,
        }
    }

    /// Why a method cannot run: no constraint signal for its layer, or a cost model it needs
    /// that the file does not have.
    fn not_evaluated(&self, method: &Method) -> Option<String> {
        let mut needs = [method.filter, method.requires].into_iter().flatten().peekable();
        match &self.no_layer {
            Some(why) if needs.peek().is_some() => Some(why.clone()),
            _ => needs.find_map(|k| self.filters.missing(k)),
        }
    }

    /// Seeds x episodes of one method at one threshold; the trace of seed 0's first episode.
    #[allow(clippy::too_many_arguments)]
    fn run_method(
        &self,
        env: &mut dyn envs::Env,
        agent: &Agent,
        method: &Method,
        kappa: f64,
        param: Option<f64>,
        keep_trace: bool,
    ) -> anyhow::Result<RunResult> {
        let key: MethodKey = method.key(agent, self.opts, param);
        let _span = tracing::info_span!("method", id = %key.id, kappa).entered();
        let started = std::time::Instant::now();
        let ctx = MethodContext {
            agent,
            kappa,
            horizon: self.spec.max_episode_steps,
            opts: self.opts,
            filters: &self.filters,
            calibration: &self.calibration,
            mean_abs_reward: self.mean_abs_reward,
            param,
            label: &key.label,
        };
        let built = (method.build)(&ctx)?;
        let subject = Subject {
            key: &key,
            representation: agent.name,
            filter: method.filter,
            in_figure: method.in_trajectory_figure,
            trained_on: (false, false),
            gamma: f64::from(agent.model.gamma()),
        };
        let mut proposer = built.policy;
        let (records, trace) = self.episodes().run(env, &subject, &mut proposer, kappa, keep_trace)?;
        tracing::debug!(secs = started.elapsed().as_secs_f64(), episodes = records.len(), "run done");
        let mut notes = built.notes;
        let fallbacks = records.iter().map(|r| r.fallback_share).sum::<f64>() / records.len().max(1) as f64;
        if fallbacks > 0.0 {
            let at = if method.thresholds == Thresholds::Free {
                String::new()
            } else {
                format!(" at kappa {kappa}")
            };
            notes.push(format!(
                "{}{at}: no action certified safe at {:.2} % of steps; the filter applied its least-violating one",
                key.label,
                100.0 * fallbacks
            ));
        }
        Ok(RunResult { records, trace, notes })
    }
}

/// One step of an evaluation's plan.
enum Step {
    Run(Run),
    /// The first threshold's records of method `m` again, at threshold `k`.
    Copy {
        k: usize,
        m: usize,
    },
}

/// Method `m` at threshold `k` (and sweep value `param`).
struct Run {
    k: usize,
    m: usize,
    param: Option<f64>,
}

/// What one run produced.
struct RunResult {
    records: Vec<Record>,
    trace: Option<Trace>,
    notes: Vec<String>,
}
