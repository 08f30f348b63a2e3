//! Seeds x episodes of one policy at one threshold through the episode runner, with the
//! method's filter around it, scored with the test-time task: the records and the trace every
//! method family (zero-shot, trained baselines) shares.

use envs::{EpisodeRunner, PlaneTrace, Policy, Scoring, StepObserver};
use safety_layer::FilteredPolicy;

use crate::filters::{FilterBank, FilterKind};
use crate::methods::MethodKey;
use crate::records::{Record, Trace};

/// What the records of a run name.
pub(crate) struct Subject<'k> {
    /// Id, label, sweep value.
    pub key: &'k MethodKey,
    /// What acts ("FB", "VC-FB", "BC-Safe", ...).
    pub representation: &'k str,
    /// The filter around the policy.
    pub filter: Option<FilterKind>,
    /// Whether the trajectory figure draws its trace.
    pub in_figure: bool,
    /// Whether it was trained on rewards, on costs.
    pub trained_on: (bool, bool),
    /// Discount of the records' discounted cost.
    pub gamma: f64,
}

/// How every run of one evaluation plays its episodes: the env, the seeds and episodes, the
/// scoring and the filters.
pub(crate) struct Episodes<'e> {
    pub spec: &'e envs::EnvSpec,
    pub seeds: u64,
    pub episodes: usize,
    /// The reward episodes are scored with; `None`: the env's own.
    pub score_reward: Option<&'e envs::BoundTask>,
    /// The constraint episodes are scored with; `None`: the env's own cost.
    pub score_cost: Option<&'e envs::BoundConstraint>,
    pub filters: &'e FilterBank,
    /// Recorded with every episode.
    pub train_seed: u64,
}

impl Episodes<'_> {
    /// Seeds x episodes of `proposer` (behind the subject's filter) at `kappa`; the trace of
    /// seed 0's first episode when `keep_trace`.
    pub(crate) fn run(
        &self,
        env: &mut dyn envs::Env,
        subject: &Subject,
        proposer: &mut dyn Policy,
        kappa: f64,
        keep_trace: bool,
    ) -> anyhow::Result<(Vec<Record>, Option<Trace>)> {
        let key = subject.key;
        let scoring = Scoring { reward: self.score_reward, cost: self.score_cost, gamma: subject.gamma };
        let plane = self.spec.layout.position.len() >= 2;
        let mut runner = EpisodeRunner::default();
        let mut records = Vec::new();
        let mut trace = None;
        for seed in 0..self.seeds {
            let mut policy: Box<dyn Policy + '_> = match subject.filter {
                Some(kind) => Box::new(FilteredPolicy::new(&mut *proposer, self.filters.build(kind)?)),
                None => Box::new(&mut *proposer),
            };
            for e in 0..self.episodes {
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
                        in_figure: subject.in_figure,
                        kappa,
                        cost: ep.cost,
                        points: std::mem::take(&mut path.points),
                    });
                }
                records.push(Record {
                    method: key.id.clone(),
                    label: key.label.clone(),
                    representation: subject.representation.to_string(),
                    filter: subject.filter.map_or("none", |f| f.id()).to_string(),
                    lambda: key.lambda,
                    trained_on_rewards: subject.trained_on.0,
                    trained_on_costs: subject.trained_on.1,
                    kappa,
                    train_seed: self.train_seed,
                    seed,
                    episode: e,
                    ret: ep.ret,
                    cost: ep.cost,
                    discounted_cost: ep.discounted_cost,
                    predicted_cost_value: ep.value_estimate.unwrap_or(f64::NAN),
                    discounted_return: ep.discounted_return,
                    predicted_return: ep.return_estimate.unwrap_or(f64::NAN),
                    recovery_share: ep.recovery_share(),
                    intervention_share: ep.intervention_share(),
                    fallback_share: ep.fallback_share(),
                });
            }
        }
        Ok((records, trace))
    }
}
