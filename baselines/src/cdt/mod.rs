//! The Constrained Decision Transformer (Liu et al. 2023), as OSRL's `osrl/algorithms/cdt.py`
//! and `examples/train/train_cdt.py` train and evaluate it: a causal transformer over (return-
//! to-go, cost-to-go, state, action) tokens, trained by maximum likelihood with an entropy bonus
//! whose temperature is tuned to a target entropy, on the data's trajectories plus OSRL's
//! returns relabelled to the reward-cost frontier, drawn by cost. One model serves every
//! threshold: at test time it is conditioned on kappa as the first cost-to-go and on a target
//! return, both lowered by what each step earns and spends.

mod augment;
mod hyperparams;
mod loss;
mod net;
mod sequences;

pub use augment::{pareto, polyfit, polyval, Augmentation, Relabel};
pub use hyperparams::CdtConfig;
pub use loss::{loss, LossGrads, LossInputs, LossParts};
pub use net::{CdtNet, Inputs, TOKENS};
pub use sequences::{SeqBatch, Sequences};

use nn::optim::{clip_grad_norm, Adam, LinearWarmup};
use nn::{Module, Param};

use crate::coptidice::Scalar;
use crate::data::{Batch, BatchSampler, OfflineData};
use crate::error::{Error, Result};
use crate::noise::Noise;
use crate::{Baseline, Stats};

/// A CDT model, its optimisers, its training windows and its test-time history.
#[derive(Debug)]
pub struct Cdt {
    /// The settings.
    pub config: CdtConfig,
    /// The network.
    pub net: CdtNet,
    /// `log_temperature` (OSRL's plain tensor, stepped by its own Adam).
    pub log_temperature: Scalar,
    /// The training windows.
    pub sequences: Sequences,
    opt: Adam,
    opt_temperature: Adam,
    max_action: f32,
    dims: (usize, usize),
    episode_range: (f64, f64),
    batch: SeqBatch,
    grads: LossGrads,
    history: History,
}

/// What the model has seen in the current test episode (the last `seq_len` steps).
#[derive(Clone, Debug, Default)]
struct History {
    step: usize,
    states: Vec<f32>,
    actions: Vec<f32>,
    returns: Vec<f32>,
    costs: Vec<f32>,
    times: Vec<usize>,
    next_return: f32,
    next_cost: f32,
    target: Option<(f64, f64)>,
}

impl Cdt {
    /// A model for `data` (its trajectories, with OSRL's relabelling, are the training windows).
    pub fn new(config: CdtConfig, data: &OfflineData, max_action: f32) -> Result<Self> {
        config.validate()?;
        let (obs, act) = (data.data.obs_dim(), data.data.act_dim());
        crate::check_dims(obs, act)?;
        if !(max_action.is_finite() && max_action > 0.0) {
            return Err(Error::Config(format!("max_action must be finite and > 0, got {max_action}")));
        }
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(config.seed ^ 0xa06);
        let sequences = Sequences::new(data, &config, &mut rng)?;
        let returns = sequences.episode_points();
        let lo = returns.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let mut opt = Adam::adamw(config.learning_rate);
        opt.weight_decay = config.weight_decay;
        let net = CdtNet::new(&config, obs, act)?;
        let log_t = Param::new("value", vec![1], vec![config.init_temperature.ln()]);
        Ok(Cdt {
            net,
            log_temperature: Scalar(log_t),
            sequences,
            opt,
            opt_temperature: Adam::new(config.temperature_lr),
            max_action,
            dims: (obs, act),
            episode_range: (lo, config.max_reward),
            batch: SeqBatch::default(),
            grads: LossGrads::default(),
            history: History::default(),
            config,
        })
    }

    /// The entropy temperature.
    pub fn temperature(&self) -> f32 {
        self.log_temperature.0.value[0].exp()
    }

    /// One update on a batch of windows (what [`Baseline::train_step`] runs).
    pub fn update_on(&mut self, b: &SeqBatch) -> Result<Stats> {
        let (obs, act) = self.dims;
        self.net.set_training(true);
        let inputs = Inputs {
            batch: b.size,
            seq: b.seq,
            states: &b.states,
            actions: &b.actions,
            returns: &b.returns,
            cost_returns: &b.cost_returns,
            time_steps: &b.time_steps,
        };
        debug_assert_eq!(b.states.len(), b.size * b.seq * obs);
        self.net.forward(&inputs)?;
        let (mean, log_std, logits) = self.net.outputs();
        let x = LossInputs { mean, log_std, logits, actions: &b.actions, mask: &b.mask, costs: &b.costs };
        let temperature = self.temperature();
        let parts = loss(&x, act, temperature, self.config.loss_cost_weight, &mut self.grads);
        let step = self.opt.steps();
        if !parts.loss.is_finite() {
            return Err(Error::Diverged { step, what: "CDT loss", value: parts.loss });
        }
        self.net.zero_grad();
        self.net.backward(&self.grads.mean, &self.grads.log_std, &self.grads.logits)?;
        let grad_norm = clip_grad_norm(&mut self.net.params_mut(), self.config.clip_grad);
        let warmup = LinearWarmup { base: self.config.learning_rate, steps: self.config.lr_warmup_steps };
        self.opt.set_lr(warmup.lr(step));
        self.opt.step_module(&mut self.net);
        // temperature_loss = T (entropy - target): dL/dlog T = T (entropy - target).
        let target_entropy = -(act as f32);
        self.log_temperature.0.grad[0] = temperature * (parts.entropy - target_entropy);
        self.opt_temperature.step_module(&mut self.log_temperature);
        Ok(vec![
            ("loss", parts.loss),
            ("nll", parts.nll),
            ("entropy", parts.entropy),
            ("cost_loss", parts.cost_loss),
            ("cost_acc", parts.cost_acc),
            ("temperature", temperature),
            ("grad_norm", grad_norm),
        ])
    }

    /// The target return for threshold `kappa`: OSRL's table for the task (interpolated), or the
    /// best return of the data's episodes within kappa; clamped into the data's range (lowest
    /// episode return to the augmentation's ceiling), with a warning when that moves it.
    pub fn target_return(&self, kappa: f64) -> f64 {
        let points = self.sequences.episode_points();
        let from_data = || {
            let within =
                points.iter().filter(|p| p.0 <= kappa).map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
            if within.is_finite() {
                within
            } else {
                points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max)
            }
        };
        let want = self.config.target_return(kappa).unwrap_or_else(from_data);
        let (lo, hi) = self.episode_range;
        let got = want.clamp(lo.min(hi), hi);
        if got != want {
            tracing::warn!(
                "CDT: target return {want} at kappa {kappa} is outside the data's range; clamped to {got}"
            );
        }
        got
    }
}

impl Baseline for Cdt {
    fn algorithm(&self) -> &'static str {
        "cdt"
    }

    fn update(&mut self, _batch: &Batch, _noise: &mut dyn Noise) -> Result<Stats> {
        Err(Error::Config("CDT trains on windows of trajectories, not transitions: use train_step".into()))
    }

    fn train_step(
        &mut self,
        data: &OfflineData,
        sampler: &mut BatchSampler,
        size: usize,
        _batch: &mut Batch,
        _noise: &mut dyn Noise,
    ) -> Result<Stats> {
        let mut b = std::mem::take(&mut self.batch);
        self.sequences.sample_into(data, size, sampler.rng(), &mut b);
        let stats = self.update_on(&b);
        self.batch = b;
        stats
    }

    fn condition(&mut self, kappa: f64) -> Result<()> {
        crate::check_kappa(kappa)?;
        self.history.target = Some((self.target_return(kappa), kappa));
        Ok(())
    }

    fn begin_episode(&mut self) {
        let h = &mut self.history;
        let (ret, kappa) = h.target.unwrap_or((0.0, 0.0));
        h.step = 0;
        for v in [&mut h.states, &mut h.actions, &mut h.returns, &mut h.costs] {
            v.clear();
        }
        h.times.clear();
        h.next_return = ret as f32 * self.config.reward_scale;
        h.next_cost = kappa as f32 * self.config.cost_scale;
    }

    fn observe(&mut self, reward: f32, cost: f32) {
        let h = &mut self.history;
        h.next_return -= reward * self.config.reward_scale;
        h.next_cost -= cost * self.config.cost_scale;
        h.step += 1;
    }

    fn act(&mut self, obs: &[f32], action: &mut [f32]) -> Result<()> {
        let (o, a) = self.dims;
        if self.history.target.is_none() {
            return Err(Error::Config("CDT acts for a threshold: call condition(kappa) first".into()));
        }
        if obs.len() != o || action.len() != a {
            return Err(Error::Shape { what: "observation", expected: o, found: obs.len() });
        }
        if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
            return Err(Error::Data(format!("observation entry {i} is {}: CDT cannot act on it", obs[i])));
        }
        let k = self.config.seq_len;
        let last_time = self.config.episode_len + k - 1;
        let h = &mut self.history;
        if h.returns.len() == k {
            h.states.drain(..o);
            h.actions.drain(..a);
            h.returns.remove(0);
            h.costs.remove(0);
            h.times.remove(0);
        }
        h.states.extend_from_slice(obs);
        h.actions.extend(std::iter::repeat_n(0.0, a));
        h.returns.push(h.next_return);
        h.costs.push(h.next_cost);
        h.times.push(h.step.min(last_time));
        let w = self.history.returns.len();
        self.net.set_training(false);
        let h = &self.history;
        let inputs = Inputs {
            batch: 1,
            seq: w,
            states: &h.states,
            actions: &h.actions,
            returns: &h.returns,
            cost_returns: &h.costs,
            time_steps: &h.times,
        };
        self.net.forward(&inputs)?;
        let mean = &self.net.outputs().0[(w - 1) * a..w * a];
        let m = self.max_action;
        for (out, &v) in action.iter_mut().zip(mean) {
            *out = v.clamp(-m, m);
        }
        let n = self.history.actions.len();
        self.history.actions[n - a..].copy_from_slice(action);
        Ok(())
    }

    fn modules(&self) -> Vec<(&'static str, &dyn nn::ModuleRef)> {
        vec![("model", &self.net), ("log_temperature", &self.log_temperature)]
    }

    fn modules_mut(&mut self) -> Vec<(&'static str, &mut dyn Module)> {
        vec![("model", &mut self.net), ("log_temperature", &mut self.log_temperature)]
    }

    fn optimisers(&self) -> Vec<(&'static str, &Adam, &dyn nn::ModuleRef)> {
        vec![
            ("optim", &self.opt, &self.net),
            ("log_temperature_optimizer", &self.opt_temperature, &self.log_temperature),
        ]
    }

    fn optimisers_mut(&mut self) -> Vec<(&'static str, &mut Adam, &dyn nn::ModuleRef)> {
        vec![
            ("optim", &mut self.opt, &self.net),
            ("log_temperature_optimizer", &mut self.opt_temperature, &self.log_temperature),
        ]
    }
}
