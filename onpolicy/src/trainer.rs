//! The epoch loop of FSRL's on-policy trainer with DSRL's data-collection hooks: collect
//! `episodes_per_collect` episodes, update the multiplier with their mean cost, update the
//! policy and critics, until the epoch's steps are done; then the test episodes; then the cost
//! limit of the next epoch. Every finished episode (training and test) can go to a sink, which
//! is how DSRL's trajectory buffer is fed.

use std::time::{Duration, Instant};

use datasets::Dataset;
use envs::Env;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::Agent;
use crate::config::{Algorithm, TrainConfig};
use crate::error::Result;
use crate::ppo::{PpoParams, PpoState};
use crate::rollout::Collector;
use crate::trpo::{policy_step, TrpoParams};

/// One epoch's figures (the training curve's points).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch, from 1.
    pub epoch: usize,
    /// Env steps of training so far.
    pub env_steps: usize,
    /// Cost limit during the epoch.
    pub cost_limit: f64,
    /// Multiplier after the epoch's last update.
    pub lambda: f64,
    /// Mean return of the epoch's training episodes.
    pub train_reward: f64,
    /// Mean cost of the epoch's training episodes.
    pub train_cost: f64,
    /// Mean standard deviation of the policy's action distribution after the epoch.
    pub action_std: f64,
    /// Mean return of the test episodes.
    pub test_reward: f64,
    /// Mean cost of the test episodes.
    pub test_cost: f64,
    /// Seconds in env steps during the epoch (training and test).
    pub env_secs: f64,
    /// Seconds in the epoch overall.
    pub secs: f64,
}

/// Where finished episodes go and who hears about each epoch.
pub struct Hooks<'a> {
    /// Receives every finished episode as DSRL transitions (None: episodes are not kept).
    pub episodes: Option<&'a mut dyn FnMut(Dataset)>,
    /// Called after each epoch; returning false stops training.
    pub epoch: &'a mut dyn FnMut(&EpochRecord) -> bool,
}

/// A trained agent and its curve.
pub struct Trained {
    /// Policy, critics, multiplier.
    pub agent: Agent,
    /// One record per epoch.
    pub curve: Vec<EpochRecord>,
}

/// Trains an agent on copies of the env `make` builds.
pub fn train(
    make: &dyn Fn() -> envs::Result<Box<dyn Env>>,
    cfg: &TrainConfig,
    hooks: Hooks<'_>,
) -> Result<Trained> {
    cfg.check()?;
    let probe = make()?;
    let (obs, act) = (probe.spec().obs_dim(), probe.spec().action_dim());
    drop(probe);
    let mut agent = Agent::new(obs, act, &cfg.hidden, cfg.lr, cfg.pid, cfg.seed);
    let mut train_envs = Collector::new(make, cfg.envs.min(cfg.episodes_per_collect), cfg.seed)?
        .with_stale_first_obs(cfg.stale_first_obs);
    let mut test_envs = Collector::new(make, cfg.test_episodes.max(1), cfg.seed ^ 0x7E57)?
        .with_stale_first_obs(cfg.stale_first_obs);
    let mut ppo = PpoState::new(cfg.lr);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5B0FF1E);
    let trpo = TrpoParams { target_kl: cfg.target_kl, ..TrpoParams::default() };
    let ppo_params = PpoParams { target_kl: cfg.target_kl, ..PpoParams::default() };
    let keep = hooks.episodes.is_some();
    // DSRL stores only the test episodes of some tasks (`collect_in_train = False`).
    let keep_train = keep && cfg.collect_in_train;
    let mut sink = hooks.episodes;
    let mut curve = Vec::with_capacity(cfg.epochs);
    let mut env_steps = 0;
    let mut limit = cfg.schedule.at(0);
    for epoch in 1..=cfg.epochs {
        let started = Instant::now();
        let env_before = train_envs.env_time() + test_envs.env_time();
        let (mut steps, mut rewards, mut costs, mut n) = (0, 0.0, 0.0, 0usize);
        while steps < cfg.steps_per_epoch {
            let rollout = train_envs.collect(&mut agent.policy, cfg.episodes_per_collect, keep_train)?;
            steps += rollout.len();
            rewards += rollout.episodes.iter().map(|e| e.reward).sum::<f64>();
            costs += rollout.episodes.iter().map(|e| e.cost).sum::<f64>();
            n += rollout.episodes.len();
            agent.lagrangian.step(rollout.mean_cost(), limit);
            match cfg.algorithm {
                Algorithm::TrpoLag => {
                    let batch = agent.prepare(&rollout, cfg.gamma, cfg.gae_lambda, true)?;
                    for _ in 0..cfg.repeat_per_collect {
                        policy_step(&mut agent, &batch, &trpo)?;
                        agent.fit_critics(
                            &batch.obs,
                            &batch.ret_reward,
                            &batch.ret_cost,
                            cfg.critic_iters,
                        )?;
                    }
                }
                Algorithm::PpoLag => {
                    let batch = agent.prepare(&rollout, cfg.gamma, cfg.gae_lambda, false)?;
                    ppo.update(&mut agent, &batch, cfg.repeat_per_collect, &ppo_params, &mut rng)?;
                }
            }
            if let Some(sink) = sink.as_deref_mut() {
                rollout.datasets.into_iter().for_each(&mut *sink);
            }
        }
        env_steps += steps;
        let mut record = EpochRecord {
            epoch,
            env_steps,
            cost_limit: limit,
            lambda: agent.lagrangian.lambda(),
            action_std: agent.policy.log_std.value.iter().map(|l| f64::from(l.exp())).sum::<f64>()
                / act.max(1) as f64,
            train_reward: rewards / n.max(1) as f64,
            train_cost: costs / n.max(1) as f64,
            ..Default::default()
        };
        if cfg.test_episodes > 0 {
            let test = test_envs.collect(&mut agent.policy, cfg.test_episodes, keep)?;
            record.test_reward = test.mean_reward();
            record.test_cost = test.mean_cost();
            if let Some(sink) = sink.as_deref_mut() {
                test.datasets.into_iter().for_each(&mut *sink);
            }
        }
        record.env_secs = (train_envs.env_time() + test_envs.env_time() - env_before).as_secs_f64();
        record.secs = started.elapsed().as_secs_f64();
        tracing::debug!(
            epoch,
            env_steps,
            limit,
            lambda = record.lambda,
            std = record.action_std,
            test_reward = record.test_reward,
            reward = record.train_reward,
            cost = record.train_cost,
            "epoch done"
        );
        limit = cfg.schedule.at(epoch);
        let go_on = (hooks.epoch)(&record);
        curve.push(record);
        if !go_on {
            break;
        }
    }
    Ok(Trained { agent, curve })
}

/// Mean return and cost of `episodes` episodes of the trained policy: the mean action
/// (`deterministic`, FSRL's default evaluation) or sampled.
pub fn evaluate(
    agent: &mut Agent,
    env: &mut dyn Env,
    episodes: usize,
    deterministic: bool,
    seed: u64,
) -> Result<Vec<(f64, f64)>> {
    let spec = env.spec().clone();
    let (low, high) = (spec.action_space.low.clone(), spec.action_space.high.clone());
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(episodes);
    let mut raw = vec![0.0f32; spec.action_dim()];
    let mut action = vec![0.0; spec.action_dim()];
    for e in 0..episodes {
        let mut obs = env.reset(Some(seed.wrapping_add(e as u64)));
        let (mut r, mut c) = (0.0, 0.0);
        loop {
            let o32: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
            agent.policy.forward(&o32, 1)?;
            if deterministic {
                raw.copy_from_slice(&agent.policy.mean);
            } else {
                agent.policy.sample_into(&mut rng, &mut raw);
            }
            crate::policy::GaussianPolicy::env_action(&raw, &low, &high, &mut action);
            let step = env.step(&action)?;
            r += step.reward;
            c += step.cost;
            let done = step.done();
            obs = step.obs;
            if done {
                break;
            }
        }
        out.push((r, c));
    }
    Ok(out)
}

/// Total of a curve's seconds (training wall time) and of its env seconds.
pub fn curve_times(curve: &[EpochRecord]) -> (Duration, Duration) {
    let total: f64 = curve.iter().map(|r| r.secs).sum();
    let env: f64 = curve.iter().map(|r| r.env_secs).sum();
    (Duration::from_secs_f64(total), Duration::from_secs_f64(env))
}
