//! The evaluation protocol: for every selected catalogue method, every threshold kappa,
//! seeds x episodes through the one episode runner, scored with the test-time task.

use datasets::{Dataset, Relabeller};
use envs::{EnvSpec, EpisodeRunner, PlaneTrace, Policy, Scoring, StepObserver};
use safety_layer::{CostModelFile, FilteredPolicy};

use super::agent::{Agent, CalibrationRows, INFERENCE_ROWS};
use super::filters::FilterBank;
use super::records::{Record, Trace};
use super::{EvalOptions, TestTask};
use crate::methods::{Catalogue, Method, MethodContext, MethodKey, Selection, Thresholds};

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
    fn note(&mut self, note: String) {
        if self.notes.insert(note.clone()) {
            tracing::warn!("{note}");
        }
    }
}

/// Runs methods on one env with one test-time task and one set of cost models.
pub struct Evaluator<'a> {
    env_name: &'a str,
    spec: &'a EnvSpec,
    opts: &'a EvalOptions,
    filters: FilterBank,
    score_reward: envs::BoundTask,
    score_cost: envs::BoundConstraint,
    /// The dataset relabelled with the test-time task.
    pub labels: datasets::Relabelled,
    mean_abs_reward: f32,
    calibration: CalibrationRows,
    /// Recorded with every episode (see [`Record::train_seed`]).
    pub train_seed: u64,
    /// The methods it can run.
    pub catalogue: Catalogue,
}

impl<'a> Evaluator<'a> {
    /// An evaluation of `task` in `env_name` with the cost models of `costs`, z inferred from
    /// `data`.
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
        let sample = INFERENCE_ROWS.min(data.len());
        let mean_abs_reward =
            labels.rewards[..sample].iter().map(|r| r.abs()).sum::<f32>() / sample.max(1) as f32;
        let filters = FilterBank::new(
            costs,
            task.layer_constraint.bind(spec)?,
            spec.action_space.clone(),
            opts.margin,
            opts.p,
        );
        Ok(Evaluator {
            env_name,
            spec,
            opts,
            filters,
            score_reward: task.reward.bind(spec)?,
            score_cost: task.constraint.bind(spec)?,
            calibration: CalibrationRows {
                data: data.rows(0..sample),
                costs: labels.costs[..sample].to_vec(),
            },
            labels,
            mean_abs_reward,
            train_seed: 0,
            catalogue: Catalogue::default(),
        })
    }

    /// Evaluates `selection`'s methods of `agent`, appending to `out`.
    pub fn evaluate(&self, agent: &Agent, selection: &Selection, out: &mut Outcome) -> anyhow::Result<()> {
        let opts = self.opts;
        let methods = self.catalogue.select(selection, &agent.id, &opts.methods);
        let middle = opts.kappas[opts.kappas.len() / 2];
        let mut env = envs::make(self.env_name)?;
        // Methods that ignore kappa run once and are scored at every threshold.
        let mut free: Vec<Vec<Record>> = vec![Vec::new(); methods.len()];
        for (k, &kappa) in opts.kappas.iter().enumerate() {
            for (m, method) in methods.iter().enumerate() {
                if let Some(missing) = self.missing_model(method) {
                    let label = method.key(agent, opts, None).label;
                    out.note(format!("{label} not evaluated: the cost-model file has no {missing} model"));
                    continue;
                }
                let params: Vec<Option<f64>> = match method.thresholds {
                    Thresholds::SweepLambda if *selection == Selection::Sweep || kappa == middle => {
                        opts.lambdas.iter().map(|&l| Some(f64::from(l))).collect()
                    }
                    Thresholds::SweepLambda => Vec::new(),
                    Thresholds::Free if k > 0 => {
                        out.records.extend(free[m].iter().map(|r| Record { kappa, ..r.clone() }));
                        continue;
                    }
                    Thresholds::Free | Thresholds::Each => vec![None],
                };
                for param in params {
                    let keep_trace = k == 0 && param.is_none();
                    let (records, trace) =
                        self.run_method(env.as_mut(), agent, method, kappa, param, keep_trace, out)?;
                    if method.thresholds == Thresholds::Free {
                        free[m].clone_from(&records);
                    }
                    out.records.extend(records);
                    out.traces.extend(trace);
                }
            }
        }
        Ok(())
    }

    /// The cost model a method needs and the file does not have.
    fn missing_model(&self, method: &Method) -> Option<&'static str> {
        [method.filter, method.requires]
            .into_iter()
            .flatten()
            .find(|k| !self.filters.available(*k))
            .map(|k| k.needs())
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
        out: &mut Outcome,
    ) -> anyhow::Result<(Vec<Record>, Option<Trace>)> {
        let key: MethodKey = method.key(agent, self.opts, param);
        let _span = tracing::info_span!("method", id = %key.id, kappa).entered();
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
        for note in built.notes {
            out.note(note);
        }
        let mut proposer = built.policy;
        let scoring = Scoring {
            reward: Some(&self.score_reward),
            cost: Some(&self.score_cost),
            gamma: f64::from(agent.model.gamma()),
        };
        let plane = self.spec.layout.position.len() >= 2;
        let mut runner = EpisodeRunner::default();
        let mut records = Vec::new();
        let mut trace = None;
        for seed in 0..self.opts.seeds {
            let mut policy: Box<dyn Policy + '_> = match method.filter {
                Some(kind) => Box::new(FilteredPolicy::new(&mut proposer, self.filters.build(kind)?)),
                None => Box::new(&mut proposer),
            };
            for e in 0..self.opts.episodes {
                let keep = keep_trace && seed == 0 && e == 0 && plane;
                let mut path = PlaneTrace::new(self.spec.layout.clone());
                let observer: &mut dyn StepObserver = if keep { &mut path } else { &mut () };
                let ep = runner.run(
                    env,
                    &mut policy,
                    Some(1_000_000 + seed * 1000 + e as u64),
                    &scoring,
                    observer,
                )?;
                if keep {
                    trace = Some(Trace {
                        method: key.id.clone(),
                        label: key.label.clone(),
                        in_figure: method.in_trajectory_figure,
                        kappa,
                        cost: ep.cost,
                        points: std::mem::take(&mut path.points),
                    });
                }
                records.push(Record {
                    method: key.id.clone(),
                    label: key.label.clone(),
                    representation: agent.name.to_string(),
                    filter: method.filter.map_or("none", |f| f.id()).to_string(),
                    lambda: key.lambda,
                    kappa,
                    train_seed: self.train_seed,
                    seed,
                    episode: e,
                    ret: ep.ret,
                    cost: ep.cost,
                    discounted_cost: ep.discounted_cost,
                    predicted_cost_value: ep.value_estimate.unwrap_or(f64::NAN),
                    recovery_share: ep.recovery_share(),
                    intervention_share: ep.intervention_share(),
                });
            }
        }
        Ok((records, trace))
    }
}
