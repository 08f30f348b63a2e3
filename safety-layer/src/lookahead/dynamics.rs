//! Dynamics models for the look-ahead filter: the [`Dynamics`] trait (a batch of states and
//! actions to next states, per ensemble member) and the learned [`DynamicsEnsemble`] fitted on
//! the reward-free dataset.

use datasets::Dataset;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::member::{dynamics_net, Member};
use crate::error::{Error, Result};
use crate::rows::split_episodes;

/// A model of `s' = f(s, a)`, possibly an ensemble of members that disagree where the data is
/// thin.
pub trait Dynamics: Send {
    /// Observation width.
    fn obs_dim(&self) -> usize;
    /// Action width.
    fn act_dim(&self) -> usize;
    /// Members (1 for a single model).
    fn members(&self) -> usize;
    /// Member `member`'s next states of `rows` (state, action) pairs: `obs` is `rows x
    /// obs_dim`, `actions` `rows x act_dim`, `next` receives `rows x obs_dim`.
    fn step(
        &mut self,
        member: usize,
        obs: &[f64],
        actions: &[f64],
        rows: usize,
        next: &mut [f64],
    ) -> Result<()>;

    /// [`Dynamics::step`] as the look-ahead filter calls it, a few rows at a time: a model may
    /// answer from a copy made for that, equal up to rounding (the learned ensemble's
    /// [`nn::FrozenMlp`]s); by default the same as `step`.
    fn step_few(
        &mut self,
        member: usize,
        obs: &[f64],
        actions: &[f64],
        rows: usize,
        next: &mut [f64],
    ) -> Result<()> {
        self.step(member, obs, actions, rows, next)
    }
}

/// Settings of [`DynamicsEnsemble::fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsConfig {
    /// Members M, each on its own bootstrap resample (at least 1).
    pub members: usize,
    /// Hidden width of each member's two ReLU layers.
    pub hidden: usize,
    /// Observation indices left out of the input (the x position of Run tasks: translation
    /// invariance); they are still predicted.
    pub ignore_obs: Vec<usize>,
    /// Adam learning rate.
    pub lr: f32,
    /// Mini-batch size.
    pub batch: usize,
    /// Most passes over the training split.
    pub max_epochs: usize,
    /// Epochs without validation improvement before stopping.
    pub patience: usize,
    /// Share of episodes held out for validation.
    pub val_fraction: f64,
    /// Seed.
    pub seed: u64,
    /// Threads for the members (0: every core).
    pub threads: usize,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        DynamicsConfig {
            members: 3,
            hidden: 64,
            ignore_obs: Vec::new(),
            lr: 1e-3,
            batch: 256,
            max_epochs: 30,
            patience: 4,
            val_fraction: 0.1,
            seed: 0,
            threads: 0,
        }
    }
}

impl DynamicsConfig {
    /// Checks every setting against its allowed range.
    pub fn validate(&self, obs_dim: usize) -> Result<()> {
        use jobkit::limits::{finite_in, in_range};
        in_range("dynamics members", self.members, 1..=crate::MAX_MEMBERS).map_err(Error::Config)?;
        in_range("dynamics hidden width", self.hidden, 1..=crate::MAX_HIDDEN).map_err(Error::Config)?;
        in_range("dynamics batch", self.batch, 1..=1 << 20).map_err(Error::Config)?;
        in_range("dynamics epochs", self.max_epochs, 0..=100_000).map_err(Error::Config)?;
        finite_in("dynamics validation share", self.val_fraction, 0.0..=0.9).map_err(Error::Config)?;
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(Error::Config(format!(
                "dynamics learning rate must be finite and > 0, got {}",
                self.lr
            )));
        }
        if let Some(i) = self.ignore_obs.iter().find(|&&i| i >= obs_dim) {
            return Err(Error::Config(format!(
                "ignored observation index {i} is not below the width {obs_dim}"
            )));
        }
        Ok(())
    }
}

/// What [`DynamicsEnsemble::fit`] measured on the held-out episodes.
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsReport {
    /// Largest epoch count of a member.
    pub epochs: usize,
    /// Validation R^2 of the members' mean prediction of `s' - s`, per observation component.
    pub r2: Vec<f64>,
    /// The members' mean open loop on the held-out episodes, at each of
    /// [`HORIZONS`](super::horizon_error::HORIZONS) an episode is long enough for.
    pub horizon_error: Vec<super::HorizonError>,
}

/// `M` MLP dynamics models, each on its own bootstrap resample of the training episodes' rows
/// (the probabilistic ensembles of Chua et al. 2018 without the variance head): their spread
/// is the filter's measure of what the data does not say.
#[derive(Clone, Debug)]
pub struct DynamicsEnsemble {
    pub(crate) members: Vec<Member>,
}

impl DynamicsEnsemble {
    /// Fits the members on `data`'s transitions with an episode-level validation split.
    pub fn fit(data: &Dataset, config: &DynamicsConfig) -> Result<(Self, DynamicsReport)> {
        let _span =
            tracing::info_span!("fit_dynamics", rows = data.len(), members = config.members).entered();
        let (d, n) = (data.obs_dim(), data.act_dim());
        config.validate(d)?;
        if data.len() < 2 {
            return Err(Error::Config(format!(
                "a dynamics model needs at least 2 transitions, got {}",
                data.len()
            )));
        }
        let keep: Vec<usize> = (0..d).filter(|i| !config.ignore_obs.contains(i)).collect();
        let stats = data.obs_stats();
        let mean: Vec<f32> = keep.iter().map(|&i| stats.mean[i]).collect();
        let std: Vec<f32> =
            keep.iter().map(|&i| if stats.std[i] > 1e-6 { stats.std[i] } else { 1.0 }).collect();
        let scale: Vec<f32> = (0..d)
            .map(|c| {
                let sq: f64 = (0..data.len())
                    .map(|i| f64::from(data.next_obs(i)[c] - data.obs(i)[c]).powi(2))
                    .sum::<f64>()
                    / data.len() as f64;
                (sq.sqrt() as f32).max(1e-6)
            })
            .collect();
        let (train, val) = split_episodes(data, config.val_fraction, config.seed);
        let seeds: Vec<u64> =
            (0..config.members as u64).map(|m| config.seed.wrapping_add(7919 * (m + 1))).collect();
        let threads = crate::ensemble::member_threads(config.threads, config.members);
        let fit_member = |seed: u64| -> Result<(Member, usize)> {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let boot: Vec<usize> =
                (0..train.len()).map(|_| train[rng.random_range(0..train.len())]).collect();
            let net = dynamics_net(keep.len() + n, config.hidden, d, seed);
            let mut m =
                Member::new(keep.clone(), mean.clone(), std.clone(), scale.clone(), config.hidden, n, net);
            let epochs = m.train(data, &boot, &val, &DynamicsConfig { seed, ..config.clone() })?;
            Ok((m, epochs))
        };
        let results = nn::matmul::with_threads(1, || {
            jobkit::parallel::map_ordered(threads, seeds.len(), || Ok(()), |_, i| fit_member(seeds[i]))
        })?;
        let epochs = results.iter().map(|r| r.1).max().unwrap_or(0);
        let mut model = DynamicsEnsemble { members: results.into_iter().map(|r| r.0).collect() };
        let r2 = model.validation_r2(data, &val)?;
        let held_out: std::collections::HashSet<usize> = val.iter().copied().collect();
        let episodes: Vec<_> = data.episodes().into_iter().filter(|e| held_out.contains(&e.start)).collect();
        let horizon_error = super::horizon_error::horizon_errors(
            &mut model,
            data,
            &episodes,
            &super::horizon_error::HORIZONS,
            super::horizon_error::STRIDE,
        )?;
        Ok((model, DynamicsReport { epochs, r2, horizon_error }))
    }

    /// R^2 of the members' mean prediction of `s' - s` per component on `rows`.
    fn validation_r2(&mut self, data: &Dataset, rows: &[usize]) -> Result<Vec<f64>> {
        let (d, n, m) = (self.obs_dim(), self.act_dim(), self.members.len());
        let (mut obs, mut act) = (Vec::with_capacity(rows.len() * d), Vec::with_capacity(rows.len() * n));
        for &i in rows {
            obs.extend(data.obs(i).iter().map(|&v| f64::from(v)));
            act.extend(data.action(i).iter().map(|&v| f64::from(v)));
        }
        let mut mean = vec![0.0; rows.len() * d];
        let mut next = vec![0.0; rows.len() * d];
        for j in 0..m {
            self.step(j, &obs, &act, rows.len(), &mut next)?;
            mean.iter_mut().zip(&next).for_each(|(a, b)| *a += b / m as f64);
        }
        Ok((0..d)
            .map(|c| {
                let (mut sse, mut sum, mut sq) = (0.0, 0.0, 0.0);
                for (r, &i) in rows.iter().enumerate() {
                    let y = f64::from(data.next_obs(i)[c]) - obs[r * d + c];
                    sse += (mean[r * d + c] - obs[r * d + c] - y).powi(2);
                    sum += y;
                    sq += y * y;
                }
                let count = rows.len().max(1) as f64;
                1.0 - sse / (sq - sum * sum / count).max(1e-12)
            })
            .collect())
    }
}

impl Dynamics for DynamicsEnsemble {
    fn obs_dim(&self) -> usize {
        self.members[0].obs_dim
    }
    fn act_dim(&self) -> usize {
        self.members[0].act_dim
    }
    fn members(&self) -> usize {
        self.members.len()
    }
    fn step(
        &mut self,
        member: usize,
        obs: &[f64],
        actions: &[f64],
        rows: usize,
        next: &mut [f64],
    ) -> Result<()> {
        self.member_for(member, obs, actions, rows, next)?.predict(obs, actions, rows, next, false)
    }

    fn step_few(
        &mut self,
        member: usize,
        obs: &[f64],
        actions: &[f64],
        rows: usize,
        next: &mut [f64],
    ) -> Result<()> {
        self.member_for(member, obs, actions, rows, next)?.predict(obs, actions, rows, next, true)
    }
}

impl DynamicsEnsemble {
    /// Member `member`, after checking the batch's lengths.
    fn member_for(
        &mut self,
        member: usize,
        obs: &[f64],
        actions: &[f64],
        rows: usize,
        next: &[f64],
    ) -> Result<&mut Member> {
        let (d, n) = (self.obs_dim(), self.act_dim());
        if obs.len() < rows * d || actions.len() < rows * n || next.len() < rows * d {
            return Err(Error::Shape {
                what: "dynamics batch",
                expected: rows * d,
                found: obs.len().min(next.len()),
            });
        }
        let count = self.members.len();
        self.members.get_mut(member).ok_or(Error::Shape {
            what: "dynamics member",
            expected: count,
            found: member,
        })
    }
}
