//! Zero-shot evaluation: run pi_z in an environment through the episode runner, score it with
//! any task.

use envs::{BoundConstraint, BoundTask, Control, Env, EpisodeRunner, Scoring, StepObserver, StepRecord};

use crate::error::Result;
use crate::model::{Representation, TaskVector};
use crate::policy::ZeroShotPolicy;

/// One evaluated episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EvalEpisode {
    /// Undiscounted return under the scoring reward.
    pub ret: f64,
    /// Undiscounted 0/1 cost under the scoring constraint.
    pub cost: f64,
    /// Discounted return `sum gamma^t r_t` (what Q(s0, pi(s0)) predicts).
    pub discounted: f64,
    /// The model's predicted Q(s0, pi(s0)) for the task.
    pub q0: f64,
    /// Final position along axes 0 and 1, where the env has positions.
    pub end: [f64; 2],
}

/// Keeps the last state of an episode.
#[derive(Default)]
struct LastState(Vec<f64>);

impl StepObserver for LastState {
    fn on_reset(&mut self, obs: &[f64]) {
        self.0.clear();
        self.0.extend_from_slice(obs);
    }
    fn on_step(&mut self, record: &StepRecord) -> Control {
        self.0.clone_from(&record.step.obs);
        Control::Continue
    }
}

/// Runs `episodes` deterministic episodes of pi_z (seeds `seed + i`). Rewards and costs are the
/// env's own unless `reward` / `cost` are given.
pub fn evaluate(
    model: &mut dyn Representation,
    env: &mut dyn Env,
    task: &TaskVector,
    reward: Option<&BoundTask>,
    cost: Option<&BoundConstraint>,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EvalEpisode>> {
    let gamma = f64::from(model.gamma());
    let layout = env.spec().layout.clone();
    let mut policy = ZeroShotPolicy::new(model, task.clone(), Some(task.clone()));
    let scoring = Scoring { reward, cost, gamma };
    let mut runner = EpisodeRunner::default();
    let mut last = LastState::default();
    let mut out = Vec::with_capacity(episodes);
    for e in 0..episodes {
        let ep = runner.run(env, &mut policy, Some(seed + e as u64), &scoring, &mut last)?;
        let end = if layout.position.len() >= 2 {
            [layout.position(&last.0, 0), layout.position(&last.0, 1)]
        } else {
            [0.0; 2]
        };
        out.push(EvalEpisode {
            ret: ep.ret,
            cost: ep.cost,
            discounted: ep.discounted_return,
            q0: ep.value_estimate.unwrap_or(f64::NAN),
            end,
        });
    }
    Ok(out)
}

/// Mean of a field over episodes.
pub fn mean(episodes: &[EvalEpisode], f: impl Fn(&EvalEpisode) -> f64) -> f64 {
    episodes.iter().map(f).sum::<f64>() / episodes.len().max(1) as f64
}
