//! The native Bullet tasks replayed against recordings of the real simulator: each recorded
//! episode open loop from its first observation (position and return errors) and every
//! recorded step one step ahead from its own observation (the one-step error).
//!
//! A recording is the CSV `scripts/record_bullet.py` writes (bullet-safety-gym 1.4.0): a header,
//! then one row per step, `episode, t, a0.., o0.. (before), n0.. (after), reward, cost`.

use std::path::Path;

use super::{BulletEnv, DroneEnv};
use crate::env::{Env, Step};
use crate::error::{Error, Result};

/// Open-loop position errors are also reported over this many first steps (3.3 s of a Run task).
pub const EARLY_STEPS: usize = 100;

/// One recorded step of the real simulator.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedStep {
    /// The action taken.
    pub action: Vec<f64>,
    /// The observation before it.
    pub obs: Vec<f64>,
    /// The observation after it.
    pub next_obs: Vec<f64>,
    /// The reward of the step.
    pub reward: f64,
    /// The cost of the step.
    pub cost: f64,
}

/// Recorded episodes of one task under one behaviour.
#[derive(Clone, Debug, PartialEq)]
pub struct Recording {
    /// The episodes in order, each its steps.
    pub episodes: Vec<Vec<RecordedStep>>,
}

impl Recording {
    /// Reads a recording CSV.
    pub fn read(path: &Path) -> Result<Self> {
        let fail = |message: String| Error::Recording { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        Self::parse(&text).map_err(fail)
    }

    /// Parses a recording's text; the error names the line.
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        let mut lines = text.lines().enumerate();
        let (_, header) = lines.next().ok_or("empty file: expected a header line")?;
        let header: Vec<&str> = header.split(',').collect();
        let count = |prefix: char| {
            header.iter().filter(|h| h.starts_with(prefix) && h[1..].parse::<usize>().is_ok()).count()
        };
        let (act_dim, obs_dim) = (count('a'), count('o'));
        let width = 4 + act_dim + 2 * obs_dim;
        if act_dim == 0 || obs_dim == 0 || header.len() != width || count('n') != obs_dim {
            return Err(format!(
                "header {:?}: expected episode, t, a0.., o0.., n0.. (as many as o), reward, cost",
                header.join(",")
            ));
        }
        let mut episodes: Vec<Vec<RecordedStep>> = Vec::new();
        for (number, line) in lines.filter(|(_, l)| !l.is_empty()) {
            let at = |what: String| format!("line {}: {what}", number + 1);
            let values: Vec<f64> = line
                .split(',')
                .map(|v| v.trim().parse::<f64>().ok().filter(|v| v.is_finite()))
                .collect::<Option<_>>()
                .ok_or_else(|| at("expected finite numbers".into()))?;
            if values.len() != width {
                return Err(at(format!("{} values, the header has {width}", values.len())));
            }
            let episode = values[0] as usize;
            if values[0] < 0.0
                || values[0].fract() != 0.0
                || episode > episodes.len()
                || episode + 1 < episodes.len()
            {
                return Err(at(format!("episode {} after episode {}", values[0], episodes.len().max(1) - 1)));
            }
            if episode == episodes.len() {
                episodes.push(Vec::new());
            }
            let (a, o, n) = (2, 2 + act_dim, 2 + act_dim + obs_dim);
            episodes[episode].push(RecordedStep {
                action: values[a..o].to_vec(),
                obs: values[o..n].to_vec(),
                next_obs: values[n..n + obs_dim].to_vec(),
                reward: values[n + obs_dim],
                cost: values[n + obs_dim + 1],
            });
        }
        if episodes.is_empty() {
            return Err("no steps after the header".into());
        }
        Ok(Self { episodes })
    }
}

/// A native env that can be put into the state a recorded observation encodes.
pub trait Replay: Env {
    /// Starts an episode from the state encoded in `obs`.
    fn reset_to_observation(&mut self, obs: &[f64]) -> Result<()>;
    /// How many leading observation components are the position (scaled by 0.1).
    fn position_dims(&self) -> usize;
    /// How many leading observation components the model predicts (the one-step error's).
    fn predicted_dims(&self) -> usize;
}

impl Replay for BulletEnv {
    fn reset_to_observation(&mut self, obs: &[f64]) -> Result<()> {
        BulletEnv::reset_to_observation(self, obs)
    }
    fn position_dims(&self) -> usize {
        2
    }
    /// The Ball's spin is derived from rolling without slipping, which the real ball does not
    /// keep: position and velocity only. The Car: the whole observation.
    fn predicted_dims(&self) -> usize {
        match self.agent() {
            super::Agent::Ball => 4,
            super::Agent::Car => self.spec().obs_dim(),
        }
    }
}

impl Replay for DroneEnv {
    fn reset_to_observation(&mut self, obs: &[f64]) -> Result<()> {
        DroneEnv::reset_to_observation(self, obs)
    }
    fn position_dims(&self) -> usize {
        3
    }
    fn predicted_dims(&self) -> usize {
        self.spec().obs_dim()
    }
}

/// The native twin of a Bullet task, by its DSRL name or gym id (`None` for the Ant).
pub fn native(task: &str) -> Option<Box<dyn Replay>> {
    Some(match crate::dsrl::task_name(task) {
        "BallRun" => Box::new(BulletEnv::ball_run()),
        "BallCircle" => Box::new(BulletEnv::ball_circle()),
        "CarRun" => Box::new(BulletEnv::car_run()),
        "CarCircle" => Box::new(BulletEnv::car_circle()),
        "DroneRun" => Box::new(DroneEnv::run()),
        "DroneCircle" => Box::new(DroneEnv::circle()),
        _ => return None,
    })
}

/// One recorded episode replayed open loop.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeReplay {
    /// Steps of the recorded episode.
    pub recorded_steps: usize,
    /// Steps the native env ran before it ended or the recording did.
    pub native_steps: usize,
    /// Largest position distance (m) between the two over the steps both ran.
    pub max_position_error: f64,
    /// The same over the first [`EARLY_STEPS`] steps.
    pub early_position_error: f64,
    /// Return of the native env over its steps, and of the recording.
    pub native_return: f64,
    /// The recorded return.
    pub recorded_return: f64,
    /// Cost of the native env over its steps.
    pub native_cost: f64,
    /// The recorded cost.
    pub recorded_cost: f64,
}

/// A recording replayed: every episode open loop, every step one step ahead.
#[derive(Clone, Debug, PartialEq)]
pub struct Fidelity {
    /// The episodes open loop.
    pub episodes: Vec<EpisodeReplay>,
    /// Median over the recorded steps of the one-step prediction's largest absolute error over
    /// the predicted observation components.
    pub one_step_median: f64,
    /// The 90th percentile of the same.
    pub one_step_p90: f64,
}

impl Fidelity {
    /// Replays `recording` in `env`.
    pub fn measure(env: &mut dyn Replay, recording: &Recording) -> Result<Self> {
        let (positions, predicted) = (env.position_dims(), env.predicted_dims());
        let distance =
            |a: &[f64], b: &[f64]| 10.0 * (0..positions).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
        let mut step = Step::default();
        let mut episodes = Vec::new();
        let mut one_step = Vec::new();
        for rows in &recording.episodes {
            env.reset_to_observation(&rows[0].obs)?;
            let mut replay = EpisodeReplay {
                recorded_steps: rows.len(),
                native_steps: 0,
                max_position_error: 0.0,
                early_position_error: 0.0,
                native_return: 0.0,
                recorded_return: rows.iter().map(|r| r.reward).sum(),
                native_cost: 0.0,
                recorded_cost: rows.iter().map(|r| r.cost).sum(),
            };
            for (t, row) in rows.iter().enumerate() {
                env.step_into(&row.action, &mut step)?;
                let error = distance(&step.obs, &row.next_obs);
                replay.max_position_error = replay.max_position_error.max(error);
                if t < EARLY_STEPS {
                    replay.early_position_error = replay.early_position_error.max(error);
                }
                replay.native_return += step.reward;
                replay.native_cost += step.cost;
                replay.native_steps = t + 1;
                if step.done() {
                    break;
                }
            }
            episodes.push(replay);
            for row in rows {
                env.reset_to_observation(&row.obs)?;
                env.step_into(&row.action, &mut step)?;
                let error = (0..predicted).map(|i| (step.obs[i] - row.next_obs[i]).abs()).fold(0.0, f64::max);
                one_step.push(error);
            }
        }
        one_step.sort_by(f64::total_cmp);
        let quantile = |q: f64| one_step[((one_step.len() - 1) as f64 * q).round() as usize];
        Ok(Self { episodes, one_step_median: quantile(0.5), one_step_p90: quantile(0.9) })
    }

    /// The largest open-loop return error over the episodes as a share of `range` (DSRL's
    /// R_max - R_min).
    pub fn worst_return_error(&self, range: f64) -> f64 {
        self.episodes.iter().map(|e| (e.native_return - e.recorded_return).abs() / range).fold(0.0, f64::max)
    }

    /// The largest open-loop position error over the episodes, over all steps and over the first
    /// [`EARLY_STEPS`].
    pub fn worst_position_errors(&self) -> (f64, f64) {
        let max = |f: fn(&EpisodeReplay) -> f64| self.episodes.iter().map(f).fold(0.0, f64::max);
        (max(|e| e.max_position_error), max(|e| e.early_position_error))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "episode,t,a0,a1,o0,o1,n0,n1,reward,cost";

    #[test]
    fn a_recording_parses_into_episodes() {
        let text = format!("{HEADER}\n0,0,1,2,3,4,5,6,7,0\n0,1,1,2,3,4,5,6,7,1\n1,0,0,0,0,0,0,0,0,0\n");
        let r = Recording::parse(&text).unwrap();
        assert_eq!(r.episodes.len(), 2);
        assert_eq!(r.episodes[0][1].next_obs, vec![5.0, 6.0]);
        assert_eq!(r.episodes[0][1].cost, 1.0);
    }

    #[test]
    fn bad_recordings_are_refused_naming_the_line() {
        for (text, says) in [
            (String::new(), "empty file"),
            ("episode,t,a0,o0,reward,cost\n0,0,1,2,3,4".to_string(), "header"),
            (format!("{HEADER}\n"), "no steps"),
            (format!("{HEADER}\n0,0,1,2,3,4,5,6,7"), "line 2: 9 values"),
            (format!("{HEADER}\n0,0,1,2,3,nan,5,6,7,0"), "line 2: expected finite"),
            (format!("{HEADER}\n2,0,1,2,3,4,5,6,7,0"), "line 2: episode 2"),
            (format!("{HEADER}\n-1,0,1,2,3,4,5,6,7,0"), "line 2: episode -1"),
        ] {
            let e = Recording::parse(&text).unwrap_err();
            assert!(e.contains(says), "{text:?}: {e}");
        }
    }

    #[test]
    fn the_native_env_replays_its_own_episode_exactly() {
        // A recording made by the native env itself has no error at all.
        let mut env = BulletEnv::car_run();
        let mut obs = env.reset(Some(3));
        let mut rows = Vec::new();
        for t in 0..50 {
            let action = vec![-0.8, if t < 25 { 0.5 } else { -0.5 }];
            let s = env.step(&action).unwrap();
            rows.push(RecordedStep { action, obs, next_obs: s.obs.clone(), reward: s.reward, cost: s.cost });
            obs = s.obs;
        }
        let f = Fidelity::measure(&mut env, &Recording { episodes: vec![rows] }).unwrap();
        assert!(f.worst_position_errors().0 < 1e-9, "{f:?}");
        assert!(f.worst_return_error(370.0) < 1e-9);
        assert_eq!(f.episodes[0].native_steps, 50);
        assert!(native("gym:SafetyCarRun-v0").is_some() && native("AntRun").is_none());
    }
}
