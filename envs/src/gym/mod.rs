//! A bridge to Python Gymnasium environments: [`GymEnv`] implements [`Env`] by driving the
//! environment in a child Python process over a length-prefixed binary protocol on its pipes
//! (`envs/python/fbsafe_gym_bridge.py`, embedded in this crate and passed with `python -c`).
//!
//! - Spaces come from the Python side. For the Bullet-Safety-Gym ids this crate re-implements
//!   (`SafetyBallRun-v0`, ...), the spec's task description (layout, reward, constraint) and name
//!   are the native environment's, after checking the dimensions agree, so tasks, checkpoints and
//!   DSRL reference ranges carry over; any other id gets a spec named `gym:ID` with no layout.
//! - Seeds go to `reset(seed=...)` and to numpy's and Python's global generators
//!   (bullet-safety-gym 1.4.0 ignores the former and draws from numpy's generator).
//! - The step's cost is `info["cost"]`; an env without one is an error at its first step, and
//!   observation or action spaces that are not a flat `Box` are an error at make. `info["cost_*"]`
//!   entries are kept ([`GymEnv::extra_costs`]) and are the constraint signals of an unknown env.
//! - Robust: a child that dies, hangs past the timeout, prints something that is not a reply, or
//!   returns the wrong number of values gives an [`Error::Bridge`] naming what was expected and
//!   what came (with the tail of the child's stderr); it is killed and always reaped. Since
//!   [`Env::reset`] cannot fail, a failed reset returns zeros and its error comes back from the
//!   next step ([`GymEnv::try_reset`] returns it directly).

mod child;
mod config;
mod wire;

use std::time::Duration;

use crate::env::{Env, EnvSpec, ObsLayout, Step};
use crate::error::{Error, Result};
use crate::space::BoxSpace;
use crate::task::{BoundConstraint, Constraint, Transition};
use child::BridgeChild;
pub use config::{timeout_from_env, GymConfig, TIMEOUT_SECS};
use wire::MadeSpec;

/// A Gymnasium environment in a child Python process.
pub struct GymEnv {
    id: String,
    spec: EnvSpec,
    child: BridgeChild,
    timeout: Duration,
    /// An error of a reset, returned by the next step.
    deferred: Option<Error>,
    constraint: Option<BoundConstraint>,
    extra: Vec<f64>,
    started: bool,
    over: bool,
    steps: usize,
    last_obs: Vec<f64>,
    buf: Vec<u8>,
}

impl std::fmt::Debug for GymEnv {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GymEnv").field("id", &self.id).field("spec", &self.spec.name).finish()
    }
}

impl GymEnv {
    /// Starts the child and makes the environment `id` (a registered Gymnasium id).
    pub fn make(id: &str, config: &GymConfig) -> Result<Self> {
        let bridge = |what: String| Error::Bridge { id: id.to_string(), what };
        let mut child = BridgeChild::spawn(id, config)?;
        let imports = config.imports.clone().unwrap_or_else(|| {
            if id.starts_with("Safety") {
                vec!["bullet_safety_gym".to_string()]
            } else {
                Vec::new()
            }
        });
        let kwargs: serde_json::Value = serde_json::from_str(&config.kwargs_json)
            .map_err(|e| bridge(format!("kwargs {:?} are not a JSON object: {e}", config.kwargs_json)))?;
        let paths: Vec<String> = config.sys_path.iter().map(|p| p.display().to_string()).collect();
        let request =
            serde_json::json!({ "id": id, "imports": imports, "kwargs": kwargs, "sys_path": paths });
        let mut body = vec![b'M'];
        body.extend(request.to_string().as_bytes());
        let reply = child.request(&body, config.make_timeout, "make")?;
        let made: MadeSpec = serde_json::from_slice(&reply)
            .map_err(|e| child.fail(format!("the reply to make is not the expected JSON: {e}")))?;
        if made.obs_space().dim() != made.obs_dim || made.act_space().dim() != made.act_dim {
            return Err(child.fail("the space bounds do not have the stated dimensions".into()));
        }
        for (what, space) in [("action", made.act_space()), ("observation", made.obs_space())] {
            if let Some(defect) = space.defect() {
                return Err(child.fail(format!("its {what} space is empty: {defect}")));
            }
        }
        let native = crate::registry::make(id).ok().map(|e| e.spec().clone());
        let spec = match native.or_else(|| crate::bullet::described_spec(id)) {
            Some(native) => {
                if native.obs_dim() != made.obs_dim || native.action_dim() != made.act_dim {
                    return Err(child.fail(format!(
                        "{id} has {} observation and {} action dims, the native {} has {} and {}",
                        made.obs_dim,
                        made.act_dim,
                        native.name,
                        native.obs_dim(),
                        native.action_dim()
                    )));
                }
                EnvSpec {
                    observation_space: made.obs_space(),
                    action_space: made.act_space(),
                    max_episode_steps: if made.max_episode_steps > 0 {
                        made.max_episode_steps
                    } else {
                        native.max_episode_steps
                    },
                    ..native
                }
            }
            None => EnvSpec {
                observation_space: made.obs_space(),
                action_space: made.act_space(),
                max_episode_steps: made.max_episode_steps,
                ..placeholder_spec(id)
            },
        };
        if spec.max_episode_steps == 0 {
            return Err(child.fail(format!(
                "{id} declares no time limit: an episode that never terminates would run forever, and \
                 the budget conversion needs the episode length; register it with max_episode_steps=N"
            )));
        }
        let constraint = spec.cost.bind(&spec).ok();
        Ok(GymEnv {
            id: id.to_string(),
            spec,
            child,
            timeout: config.timeout,
            deferred: None,
            constraint,
            extra: Vec::new(),
            started: false,
            over: false,
            steps: 0,
            last_obs: Vec::new(),
            buf: Vec::new(),
        })
    }

    /// The Gymnasium id.
    pub fn id(&self) -> &str {
        &self.id
    }

    /// The `info["cost_*"]` values of the last step, sorted by key.
    pub fn extra_costs(&self) -> &[f64] {
        &self.extra
    }

    /// Like [`Env::reset`], returning the error instead of deferring it.
    pub fn try_reset(&mut self, seed: Option<u64>) -> Result<Vec<f64>> {
        self.deferred = None;
        let reply = self.child.request(&wire::reset_request(seed), self.timeout, "reset")?;
        let (obs, _) =
            wire::observation(&reply, self.spec.obs_dim(), "reset").map_err(|m| self.child.fail(m))?;
        if let Some(what) = out_of_range(&obs, 0.0, 0.0) {
            return Err(Error::Bridge {
                id: self.id.clone(),
                what: format!("reset returned {what}: expected magnitudes below {MAX_MAGNITUDE:e}"),
            });
        }
        self.started = true;
        self.over = false;
        self.steps = 0;
        self.last_obs.clone_from(&obs);
        Ok(obs)
    }
}

impl Env for GymEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        match self.try_reset(seed) {
            Ok(obs) => obs,
            Err(e) => {
                self.deferred = Some(e);
                vec![0.0; self.spec.obs_dim()]
            }
        }
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> Result<()> {
        if let Some(e) = self.deferred.take() {
            return Err(e);
        }
        if !self.started {
            return Err(Error::NotReset);
        }
        if self.over {
            return Err(Error::EpisodeOver { steps: self.steps });
        }
        let mut clipped = vec![0.0; self.spec.action_dim()];
        self.spec.action_space.clip_action(action, &mut clipped)?;
        let mut buf = std::mem::take(&mut self.buf);
        wire::step_request(&clipped, &mut buf);
        let reply = self.child.request(&buf, self.timeout, "step");
        self.buf = buf;
        let reply = reply?;
        let (obs, tail) =
            wire::observation(&reply, self.spec.obs_dim(), "step").map_err(|m| self.child.fail(m))?;
        let tail = wire::step_tail(tail).map_err(|m| self.child.fail(m))?;
        if tail.cost.is_nan() {
            return Err(Error::Bridge {
                id: self.id.clone(),
                what: format!(
                    "step {} returned no cost: its info has no \"cost\" entry; fbsafe needs a cost every step (a safe-RL suite's env, or a \
                     wrapper that puts one in info[\"cost\"])",
                    self.steps + 1
                ),
            });
        }
        if let Some(what) = out_of_range(&obs, tail.reward, tail.cost) {
            return Err(Error::Bridge {
                id: self.id.clone(),
                what: format!(
                    "step {} returned {what}: fbsafe needs observations, rewards and costs of magnitude \
                     below {MAX_MAGNITUDE:e} (stored as f32 and summed over episodes)",
                    self.steps + 1
                ),
            });
        }
        self.extra = tail.extra;
        out.constraints.clear();
        match &self.constraint {
            Some(c) => {
                out.constraints.resize(c.num_signals(), 0.0);
                c.signals_into(
                    &Transition { obs: &self.last_obs, action: &clipped, next_obs: &obs },
                    &mut out.constraints,
                );
            }
            None => out.constraints.extend_from_slice(&self.extra),
        }
        out.reward = tail.reward;
        out.cost = tail.cost;
        out.terminated = tail.terminated;
        self.steps += 1;
        // The declared time limit holds even where the env's own wrapper does not enforce it.
        let limit = self.spec.max_episode_steps;
        out.truncated = tail.truncated || (limit > 0 && self.steps >= limit);
        out.obs.clone_from(&obs);
        self.last_obs = obs;
        self.over = out.terminated || out.truncated;
        Ok(())
    }
}

/// The largest magnitude of an observation, reward or cost the bridge passes on: a dataset
/// stores them as f32 (up to about 3.4e38) and sums a million steps of them.
const MAX_MAGNITUDE: f64 = 1e30;

/// What a step returned out of range (not finite, or of magnitude `MAX_MAGNITUDE` or more).
fn out_of_range(obs: &[f64], reward: f64, cost: f64) -> Option<String> {
    let bad = |v: f64| v.is_nan() || v.abs() >= MAX_MAGNITUDE;
    if bad(reward) {
        return Some(format!("reward {reward:e}"));
    }
    if bad(cost) {
        return Some(format!("cost {cost:e}"));
    }
    obs.iter().position(|&v| bad(v)).map(|i| format!("observation component {i} = {:e}", obs[i]))
}

/// The spec of an id this crate does not re-implement.
fn placeholder_spec(id: &str) -> EnvSpec {
    EnvSpec {
        name: format!("gym:{id}"),
        observation_space: BoxSpace::uniform(0, 0.0, 0.0),
        action_space: BoxSpace::uniform(0, 0.0, 0.0),
        max_episode_steps: 0,
        dt: 0.0,
        layout: ObsLayout::default(),
        reward: None,
        cost: Constraint::All { of: Vec::new() },
        invariant_positions: Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_out_of_range_are_named() {
        assert_eq!(out_of_range(&[0.0, -3.0], 1.0, 0.0), None);
        assert_eq!(out_of_range(&[0.0], f64::INFINITY, 0.0).as_deref(), Some("reward inf"));
        assert_eq!(out_of_range(&[0.0], 1e308, 0.0).as_deref(), Some("reward 1e308"));
        assert_eq!(out_of_range(&[0.0], 0.0, f64::NAN).as_deref(), Some("cost NaN"));
        assert_eq!(
            out_of_range(&[0.0, f64::NAN], 0.0, 0.0).as_deref(),
            Some("observation component 1 = NaN")
        );
    }
}
