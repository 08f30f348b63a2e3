//! Zero-shot evaluation: run pi_z in an environment, score it with any task.

use envs::{BoundConstraint, BoundTask, Env, Step, Transition};

use crate::error::Result;
use crate::model::Representation;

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

/// Runs `episodes` deterministic episodes of pi_z (seeds `seed + i`). Rewards and costs are the
/// env's own unless `reward` / `cost` are given.
pub fn evaluate(
    model: &mut dyn Representation,
    env: &mut dyn Env,
    task: &crate::model::TaskVector,
    reward: Option<&BoundTask>,
    cost: Option<&BoundConstraint>,
    episodes: usize,
    seed: u64,
) -> Result<Vec<EvalEpisode>> {
    let gamma = f64::from(model.gamma());
    let spec = env.spec().clone();
    let mut out = Vec::with_capacity(episodes);
    let mut step = Step::default();
    let mut action = vec![0.0f32; spec.action_dim()];
    for e in 0..episodes {
        let mut obs = env.reset(Some(seed + e as u64));
        let obs32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        model.act(&obs32, &task.z, &mut action)?;
        let q0 = f64::from(model.q(&obs32, &action, &task.z, task)?);
        let (mut ret, mut c, mut disc, mut g) = (0.0, 0.0, 0.0, 1.0);
        loop {
            let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            model.act(&o32, &task.z, &mut action)?;
            let a64: Vec<f64> = action.iter().map(|&v| f64::from(v)).collect();
            env.step_into(&a64, &mut step)?;
            let t = Transition { obs: &obs, action: &a64, next_obs: &step.obs };
            let r = reward.map_or(step.reward, |f| f.eval(&t));
            ret += r;
            disc += g * r;
            g *= gamma;
            c += cost.map_or(step.cost, |k| k.cost(&t));
            let done = step.done();
            obs.clone_from(&step.obs);
            if done {
                break;
            }
        }
        let end = if spec.layout.position.len() >= 2 {
            [spec.layout.position(&obs, 0), spec.layout.position(&obs, 1)]
        } else {
            [0.0; 2]
        };
        out.push(EvalEpisode { ret, cost: c, discounted: disc, q0, end });
    }
    Ok(out)
}

/// Mean of a field over episodes.
pub fn mean(episodes: &[EvalEpisode], f: impl Fn(&EvalEpisode) -> f64) -> f64 {
    episodes.iter().map(f).sum::<f64>() / episodes.len().max(1) as f64
}
