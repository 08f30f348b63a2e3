//! Vectorised rollouts: whole episodes from several copies of an environment stepped in lock
//! step, one batched forward of the policy per step. Episode `k` of the run (counted from the
//! first collection) always resets its env with the same seed and samples its actions from its
//! own generator, so what is collected does not depend on how many copies run it (up to the
//! last-bit rounding of a batched forward of another row count), and the same run twice gives
//! the same bits.
//!
//! [`Collector::with_stale_first_obs`] reproduces a quirk of FSRL's `BasicCollector` (the
//! collector of FSRL's agents and of DSRL's data): when an episode ends it resets the env, then
//! overwrites the reset observation with the finished episode's last next observation, so every
//! episode of a collection but the first takes its first action on, and stores as its first
//! observation, the previous episode's final state. Off by default.

use datasets::Dataset;
use envs::{Env, Step};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::policy::GaussianPolicy;

/// Return, cost and length of one finished episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeSummary {
    /// Sum of rewards.
    pub reward: f64,
    /// Sum of costs.
    pub cost: f64,
    /// Steps.
    pub len: usize,
}

/// Transitions of whole episodes, stored back to back, as the learner reads them.
#[derive(Clone, Debug, Default)]
pub struct Rollout {
    /// Observations (`len x obs`).
    pub obs: Vec<f32>,
    /// Next observations.
    pub next_obs: Vec<f32>,
    /// Raw sampled actions (before clipping; what log-probabilities are of).
    pub actions: Vec<f32>,
    /// Rewards.
    pub rewards: Vec<f64>,
    /// Costs.
    pub costs: Vec<f64>,
    /// `s'` is terminal.
    pub terminated: Vec<bool>,
    /// Last step of an episode (terminated or truncated).
    pub end: Vec<bool>,
    /// One summary per episode, in storage order.
    pub episodes: Vec<EpisodeSummary>,
    /// The episodes as DSRL transitions (clipped actions), when asked for.
    pub datasets: Vec<Dataset>,
}

impl Rollout {
    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Mean episode cost (what the multiplier is updated with).
    pub fn mean_cost(&self) -> f64 {
        self.episodes.iter().map(|e| e.cost).sum::<f64>() / self.episodes.len().max(1) as f64
    }

    /// Mean episode reward.
    pub fn mean_reward(&self) -> f64 {
        self.episodes.iter().map(|e| e.reward).sum::<f64>() / self.episodes.len().max(1) as f64
    }
}

/// One env copy's episode in progress.
struct Slot {
    env: Box<dyn Env>,
    obs: Vec<f64>,
    rng: ChaCha8Rng,
    active: bool,
    part: Rollout,
    data: Dataset,
    reward: f64,
    cost: f64,
}

/// Copies of one environment and the episode counter.
pub struct Collector {
    slots: Vec<Slot>,
    seed: u64,
    next_episode: u64,
    low: Vec<f64>,
    high: Vec<f64>,
    obs_dim: usize,
    act_dim: usize,
    env_time: std::time::Duration,
    stale_first_obs: bool,
    /// Final next observations of the last collection's episodes, in the order they finished.
    last_finals: Vec<Vec<f64>>,
}

fn episode_seed(seed: u64, episode: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(episode.wrapping_mul(0xD1B5_4A32_D192_ED03))
        ^ 0x5EED
}

impl Collector {
    /// `copies` environments from `make` (at least one), episodes seeded from `seed`.
    pub fn new(make: &dyn Fn() -> envs::Result<Box<dyn Env>>, copies: usize, seed: u64) -> Result<Self> {
        if copies == 0 {
            return Err(crate::error::param("envs", copies, "at least 1 environment copy"));
        }
        let mut slots = Vec::with_capacity(copies);
        for _ in 0..copies {
            let env = make()?;
            let (o, a) = (env.spec().obs_dim(), env.spec().action_dim());
            slots.push(Slot {
                env,
                obs: Vec::new(),
                rng: ChaCha8Rng::seed_from_u64(0),
                active: false,
                part: Rollout::default(),
                data: Dataset::new(o, a),
                reward: 0.0,
                cost: 0.0,
            });
        }
        let spec = slots[0].env.spec();
        let (low, high) = (spec.action_space.low.clone(), spec.action_space.high.clone());
        let (obs_dim, act_dim) = (spec.obs_dim(), spec.action_dim());
        Ok(Self {
            slots,
            seed,
            next_episode: 0,
            low,
            high,
            obs_dim,
            act_dim,
            env_time: std::time::Duration::ZERO,
            stale_first_obs: false,
            last_finals: Vec::new(),
        })
    }

    /// FSRL's first-observation quirk (module docs): episode `j > 0` of a collection starts from
    /// the final next observation of the episode before it. Copies in lock step start together,
    /// so an episode started with the collection takes the final observation of the previous
    /// collection's episode `j - 1` (none for the first collection), and one started when a copy
    /// frees up takes that copy's episode just finished, as FSRL's single env does.
    pub fn with_stale_first_obs(mut self, on: bool) -> Self {
        self.stale_first_obs = on;
        self
    }

    /// Time spent inside the environments' steps so far.
    pub fn env_time(&self) -> std::time::Duration {
        self.env_time
    }

    /// Episodes started so far.
    pub fn episodes_started(&self) -> u64 {
        self.next_episode
    }

    /// Sets the episode counter (a resumed run).
    pub fn set_episodes_started(&mut self, n: u64) {
        self.next_episode = n;
    }

    /// Resets copy `s` for the next episode; `stale` replaces the reset observation (FSRL's quirk).
    fn start(&mut self, s: usize, stale: Option<Vec<f64>>) {
        let k = self.next_episode;
        self.next_episode += 1;
        let seed = episode_seed(self.seed, k);
        let slot = &mut self.slots[s];
        slot.obs = slot.env.reset(Some(seed));
        if let Some(stale) = stale {
            slot.obs = stale;
        }
        slot.rng = ChaCha8Rng::seed_from_u64(seed ^ 0xA5A5);
        slot.active = true;
        slot.part = Rollout::default();
        slot.data = Dataset::new(self.obs_dim, self.act_dim);
        slot.reward = 0.0;
        slot.cost = 0.0;
    }

    /// Runs `episodes` whole episodes with actions sampled from `policy`; `keep` also returns them
    /// as datasets. Episodes are stored in the order they finish.
    pub fn collect(&mut self, policy: &mut GaussianPolicy, episodes: usize, keep: bool) -> Result<Rollout> {
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut out = Rollout::default();
        let mut to_start = episodes;
        let previous = std::mem::take(&mut self.last_finals);
        for s in 0..self.slots.len() {
            if to_start == 0 {
                break;
            }
            let stale = if self.stale_first_obs && s > 0 { previous.get(s - 1).cloned() } else { None };
            self.start(s, stale);
            to_start -= 1;
        }
        let mut finals = Vec::with_capacity(episodes);
        let mut obs_batch: Vec<f32> = Vec::new();
        let mut raw = vec![0.0f32; ad];
        let mut env_action = vec![0.0f64; ad];
        let mut step = Step::default();
        let mut finished = 0;
        while finished < episodes {
            let active: Vec<usize> = (0..self.slots.len()).filter(|&s| self.slots[s].active).collect();
            obs_batch.clear();
            for &s in &active {
                obs_batch.extend(self.slots[s].obs.iter().map(|&v| v as f32));
            }
            policy.forward(&obs_batch, active.len())?;
            for (row, &s) in active.iter().enumerate() {
                let slot = &mut self.slots[s];
                let mean = &policy.mean[row * ad..(row + 1) * ad];
                for d in 0..ad {
                    let std = policy.log_std.value[d].exp();
                    let eps: f64 = rand::Rng::sample(&mut slot.rng, rand_distr::StandardNormal);
                    raw[d] = mean[d] + std * eps as f32;
                }
                GaussianPolicy::env_action(&raw, &self.low, &self.high, &mut env_action);
                let t0 = std::time::Instant::now();
                slot.env.step_into(&env_action, &mut step)?;
                self.env_time += t0.elapsed();
                if !step.reward.is_finite() || step.obs.iter().any(|v| !v.is_finite()) {
                    return Err(Error::NonFinite("an environment step"));
                }
                let p = &mut slot.part;
                p.obs.extend(slot.obs.iter().map(|&v| v as f32));
                p.next_obs.extend(step.obs.iter().map(|&v| v as f32));
                p.actions.extend_from_slice(&raw);
                p.rewards.push(step.reward);
                p.costs.push(step.cost);
                p.terminated.push(step.terminated);
                p.end.push(step.done());
                if keep {
                    slot.data.push(
                        &slot.obs,
                        &env_action,
                        &step.obs,
                        step.reward,
                        step.cost,
                        step.terminated,
                        step.truncated,
                    );
                }
                slot.reward += step.reward;
                slot.cost += step.cost;
                slot.obs.clone_from(&step.obs);
                if step.done() {
                    let part = std::mem::take(&mut slot.part);
                    out.episodes.push(EpisodeSummary {
                        reward: slot.reward,
                        cost: slot.cost,
                        len: part.len(),
                    });
                    append(&mut out, part);
                    if keep {
                        out.datasets.push(std::mem::replace(&mut slot.data, Dataset::new(od, ad)));
                    }
                    slot.active = false;
                    finished += 1;
                    if self.stale_first_obs {
                        finals.push(step.obs.clone());
                    }
                    if to_start > 0 {
                        to_start -= 1;
                        self.start(s, finals.last().cloned());
                    }
                }
            }
        }
        self.last_finals = finals;
        Ok(out)
    }
}

/// Appends one finished episode's transitions.
fn append(out: &mut Rollout, part: Rollout) {
    out.obs.extend(part.obs);
    out.next_obs.extend(part.next_obs);
    out.actions.extend(part.actions);
    out.rewards.extend(part.rewards);
    out.costs.extend(part.costs);
    out.terminated.extend(part.terminated);
    out.end.extend(part.end);
}
