//! Learned one-step constraint models `c_i(s') ~ c_i(s) + h_i(s) + g_i(s)^T a`.

use datasets::{Dataset, Relabelled};
use nn::optim::Adam;
use nn::{Mlp, Module};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::rows::{evaluate_model, split_episodes};

/// The linearisation of every constraint at one state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Linearisation {
    /// `c_i(s)`.
    pub c: Vec<f64>,
    /// Drift `h_i(s)` (0 for the offset-free model).
    pub h: Vec<f64>,
    /// Sensitivities `g_i(s)`, `k x n` row-major.
    pub g: Vec<f64>,
}

impl Linearisation {
    /// Predicted `c_i(s')` for action `a`.
    pub fn predict(&self, a: &[f64]) -> Vec<f64> {
        let n = a.len();
        (0..self.c.len()).map(|i| self.c[i] + self.h[i] + dot(&self.g[i * n..(i + 1) * n], a)).collect()
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A model of how each constraint signal responds to the action.
pub trait CostModel {
    /// Number of constraints K.
    fn num_constraints(&self) -> usize;
    /// Action width n.
    fn act_dim(&self) -> usize;
    /// The linearisation at observation `obs` whose signals are `c` (`c_i(s)`).
    fn linearise(&mut self, obs: &[f64], c: &[f64]) -> Result<Linearisation>;
}

/// Settings of [`LinearCostModel::fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct CostModelConfig {
    /// Hidden width.
    pub hidden: usize,
    /// Fit the drift term h (the default; `false` is the paper's offset-free model).
    pub drift: bool,
    /// Observation indices left out of the input (e.g. the x position, for translation invariance).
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
}

impl Default for CostModelConfig {
    fn default() -> Self {
        CostModelConfig {
            hidden: 64,
            drift: true,
            ignore_obs: Vec::new(),
            lr: 1e-3,
            batch: 256,
            max_epochs: 40,
            patience: 4,
            val_fraction: 0.1,
            seed: 0,
        }
    }
}

/// Largest hidden width of a cost model.
pub const MAX_HIDDEN: usize = 4096;

impl CostModelConfig {
    /// Checks every setting against its allowed range, and the memory a model of `inputs`
    /// inputs and `outputs` outputs trained on `rows` rows needs.
    pub fn validate(&self, inputs: usize, outputs: usize, rows: usize) -> Result<()> {
        use jobkit::limits::{check_memory, finite_in, in_range};
        in_range("cost model hidden width", self.hidden, 1..=MAX_HIDDEN).map_err(Error::Config)?;
        in_range("cost model batch", self.batch, 1..=1 << 20).map_err(Error::Config)?;
        in_range("cost model epochs", self.max_epochs, 0..=100_000).map_err(Error::Config)?;
        finite_in("cost model validation share", self.val_fraction, 0.0..=0.9).map_err(Error::Config)?;
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(Error::Config(format!(
                "cost model learning rate must be finite and > 0, got {}",
                self.lr
            )));
        }
        check_memory("the cost model", self.bytes(inputs, outputs, rows)).map_err(Error::Config)
    }

    /// Bytes one model needs: parameters with their gradients and Adam moments, the
    /// activations of a batch, and the rows' f64 copies.
    pub(crate) fn bytes(&self, inputs: usize, outputs: usize, rows: usize) -> u128 {
        let (i, h, o) = (inputs as u128, self.hidden as u128, outputs as u128);
        let params = i * h + h * h + h * o + 2 * h + o;
        params * 4 * 4 + self.batch as u128 * (2 * h + o) * 4 * 3 + rows as u128 * 8
    }
}

/// How well a fitted model explains held-out transitions.
#[derive(Clone, Debug, PartialEq)]
pub struct FitReport {
    /// Epochs run.
    pub epochs: usize,
    /// Validation R^2 of `c(s') - c(s)` per constraint.
    pub r2: Vec<f64>,
    /// Validation mean squared error per constraint (in the signal's units).
    pub mse: Vec<f64>,
}

/// One MLP from the observation to `K (n + 1)` outputs (`h_i` and `g_i` of every constraint):
/// the constraints share features, and one forward pass serves all of them.
#[derive(Clone, Debug)]
pub struct LinearCostModel {
    net: Mlp,
    k: usize,
    n: usize,
    drift: bool,
    hidden: usize,
    keep: Vec<usize>,
    mean: Vec<f32>,
    std: Vec<f32>,
    /// Per-constraint scale of `c(s') - c(s)` (targets are fitted in these units).
    scale: Vec<f32>,
    input: Vec<f32>,
}

impl LinearCostModel {
    /// Fits the model on `data` and its relabelled constraint signals (`labels.signals` at s,
    /// `labels.next_signals` at s'), with an episode-level validation split and early stopping.
    pub fn fit(data: &Dataset, labels: &Relabelled, config: &CostModelConfig) -> Result<(Self, FitReport)> {
        let _span = tracing::info_span!("fit_cost_model", rows = data.len(), seed = config.seed).entered();
        let (k, n, od) = (labels.num_signals, data.act_dim(), data.obs_dim());
        if k == 0 || labels.signals.len() != data.len() * k {
            return Err(Error::Shape {
                what: "constraint signals",
                expected: data.len() * k.max(1),
                found: labels.signals.len(),
            });
        }
        if let Some(i) = config.ignore_obs.iter().find(|&&i| i >= od) {
            return Err(Error::Config(format!("ignored observation index {i} is not below the width {od}")));
        }
        let keep: Vec<usize> = (0..od).filter(|i| !config.ignore_obs.contains(i)).collect();
        config.validate(keep.len() + k, k * (n + 1), data.len())?;
        let stats = data.obs_stats();
        let mean: Vec<f32> = keep.iter().map(|&i| stats.mean[i]).collect();
        let std: Vec<f32> =
            keep.iter().map(|&i| if stats.std[i] > 1e-6 { stats.std[i] } else { 1.0 }).collect();
        let delta = |i: usize, c: usize| labels.next_signals[i * k + c] - labels.signals[i * k + c];
        let scale: Vec<f32> = (0..k)
            .map(|c| {
                let v: f64 =
                    (0..data.len()).map(|i| f64::from(delta(i, c)).powi(2)).sum::<f64>() / data.len() as f64;
                (v.sqrt() as f32).max(1e-6)
            })
            .collect();
        let net = cost_net(keep.len(), config.hidden, k * (n + 1), config.seed);
        let mut model = LinearCostModel {
            net,
            k,
            n,
            drift: config.drift,
            hidden: config.hidden,
            keep,
            mean,
            std,
            scale,
            input: Vec::new(),
        };
        let (train, val) = split_episodes(data, config.val_fraction, config.seed);
        let epochs = model.train(data, labels, &train, &val, config)?;
        let (mse, r2) = model.evaluate(data, labels, &val)?;
        Ok((model, FitReport { epochs, r2, mse }))
    }

    /// Writes the network, normalisation, scales and shapes under `prefix` (see [`crate::CostModelFile`]).
    pub(crate) fn store(&self, prefix: &str, ckpt: &mut nn::Checkpoint) {
        ckpt.add_module(prefix, &self.net);
        for (name, v) in [("input_mean", &self.mean), ("input_std", &self.std), ("target_scale", &self.scale)]
        {
            ckpt.add_tensor(&format!("{prefix}.{name}"), &[v.len()], v.clone())
                .expect("a vector's shape is its length");
        }
        ckpt.set_meta(&format!("{prefix}.constraints"), self.k);
        ckpt.set_meta(&format!("{prefix}.act_dim"), self.n);
        ckpt.set_meta(&format!("{prefix}.hidden"), self.hidden);
        ckpt.set_meta(&format!("{prefix}.drift"), self.drift);
        let keep: Vec<String> = self.keep.iter().map(usize::to_string).collect();
        ckpt.set_meta(&format!("{prefix}.keep_obs"), keep.join(","));
    }

    /// Reads a model written by [`LinearCostModel::store`] under `prefix`.
    pub(crate) fn restore(prefix: &str, ckpt: &nn::Checkpoint) -> Result<Self> {
        let meta = |key: &str| -> Result<&str> {
            ckpt.meta(&format!("{prefix}.{key}"))
                .ok_or_else(|| Error::File(format!("metadata {prefix}.{key} is missing")))
        };
        let count = |key: &str| -> Result<usize> {
            let v = meta(key)?;
            v.parse().map_err(|_| Error::File(format!("metadata {prefix}.{key} = {v:?} is not a count")))
        };
        let (k, n, hidden) = (count("constraints")?, count("act_dim")?, count("hidden")?);
        let ranged = |key: &str, v: usize, hi: usize| {
            jobkit::limits::in_range(&format!("metadata {prefix}.{key}"), v, 1..=hi).map_err(Error::File)
        };
        ranged("constraints", k, 1024)?;
        ranged("act_dim", n, 1024)?;
        ranged("hidden", hidden, MAX_HIDDEN)?;
        let drift = match meta("drift")? {
            "true" => true,
            "false" => false,
            other => {
                return Err(Error::File(format!(
                    "metadata {prefix}.drift = {other:?}, expected true or false"
                )))
            }
        };
        let keep_text = meta("keep_obs")?;
        let keep = keep_text
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|s| s.parse())
            .collect::<std::result::Result<Vec<usize>, _>>()
            .map_err(|_| {
                Error::File(format!("metadata {prefix}.keep_obs = {keep_text:?} is not a list of indices"))
            })?;
        let vector = |name: &str, len: usize| -> Result<Vec<f32>> {
            let key = format!("{prefix}.{name}");
            match ckpt.tensor(&key) {
                Some((_, v)) if v.len() == len => Ok(v.to_vec()),
                Some((_, v)) => Err(Error::File(format!("{key} has {} values, expected {len}", v.len()))),
                None => Err(Error::File(format!("tensor {key} is missing"))),
            }
        };
        let (mean, std, scale) =
            (vector("input_mean", keep.len())?, vector("input_std", keep.len())?, vector("target_scale", k)?);
        if let Some(v) = mean.iter().chain(&std).chain(&scale).find(|v| !v.is_finite()) {
            return Err(Error::File(format!("{prefix}: a normalisation value is {v}")));
        }
        let mut net = cost_net(keep.len(), hidden, k * (n + 1), 0);
        ckpt.restore_module(prefix, &mut net)?;
        if let Some(p) = nn::Module::params(&net).iter().find(|p| p.value.iter().any(|v| !v.is_finite())) {
            return Err(Error::File(format!("{prefix}: tensor {} holds a NaN or an infinity", p.name)));
        }
        Ok(LinearCostModel { net, k, n, drift, hidden, keep, mean, std, scale, input: Vec::new() })
    }

    /// A fresh copy with its own initialisation (seed), sharing the input normalisation and
    /// target scales: the starting point of an ensemble member.
    pub(crate) fn reinitialised(&self, seed: u64) -> Self {
        let mut fresh = self.clone();
        fresh.net = cost_net(self.keep.len(), self.hidden, self.k * (self.n + 1), seed);
        fresh
    }

    /// Mini-batch Adam on `train` rows with early stopping on `val` rows; keeps the best
    /// network. Returns the epochs run.
    pub(crate) fn train(
        &mut self,
        data: &Dataset,
        labels: &Relabelled,
        train: &[usize],
        val: &[usize],
        config: &CostModelConfig,
    ) -> Result<usize> {
        let (k, n) = (self.k, self.n);
        let delta = |i: usize, c: usize| labels.next_signals[i * k + c] - labels.signals[i * k + c];
        let mut train = train.to_vec();
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed);
        let mut adam = Adam::new(config.lr);
        let (mut best, mut best_net, mut bad, mut epochs) = (f64::INFINITY, self.net.clone(), 0, 0);
        let mut x = Vec::new();
        let mut grad = Vec::new();
        for _ in 0..config.max_epochs {
            epochs += 1;
            train.shuffle(&mut rng);
            for chunk in train.chunks(config.batch) {
                self.inputs(data, chunk, &mut x);
                let out = self.net.forward(&x, chunk.len())?;
                grad.clear();
                grad.resize(out.len(), 0.0);
                let w = 2.0 / (chunk.len() * k) as f32;
                for (r, &i) in chunk.iter().enumerate() {
                    let a = data.action(i);
                    for c in 0..k {
                        let o = &out[(r * k + c) * (n + 1)..(r * k + c + 1) * (n + 1)];
                        let h = if self.drift { o[0] } else { 0.0 };
                        let pred = h + o[1..].iter().zip(a).map(|(g, a)| g * a).sum::<f32>();
                        let err = pred - delta(i, c) / self.scale[c];
                        let gr = &mut grad[(r * k + c) * (n + 1)..(r * k + c + 1) * (n + 1)];
                        if self.drift {
                            gr[0] = w * err;
                        }
                        for (gj, aj) in gr[1..].iter_mut().zip(a) {
                            *gj = w * err * aj;
                        }
                    }
                }
                self.net.zero_grad();
                self.net.backward_params(&grad)?;
                adam.step_module(&mut self.net);
            }
            let (mse, _) = self.evaluate(data, labels, val)?;
            let total: f64 = mse.iter().zip(&self.scale).map(|(m, s)| m / f64::from(s * s)).sum();
            if total < best - 1e-9 {
                best = total;
                best_net = self.net.clone();
                bad = 0;
            } else {
                bad += 1;
                if bad >= config.patience {
                    break;
                }
            }
        }
        self.net = best_net;
        Ok(epochs)
    }

    fn inputs(&self, data: &Dataset, rows: &[usize], out: &mut Vec<f32>) {
        out.clear();
        for &i in rows {
            let o = data.obs(i);
            out.extend(
                self.keep.iter().zip(self.mean.iter().zip(&self.std)).map(|(&j, (m, s))| (o[j] - m) / s),
            );
        }
    }

    /// Validation MSE and R^2 of `c(s') - c(s)` per constraint on `rows`.
    fn evaluate(
        &mut self,
        data: &Dataset,
        labels: &Relabelled,
        rows: &[usize],
    ) -> Result<(Vec<f64>, Vec<f64>)> {
        evaluate_model(self, data, labels, rows)
    }
}

/// Two ReLU hidden layers of `hidden` units, orthogonal initialisation.
fn cost_net(input: usize, hidden: usize, output: usize, seed: u64) -> Mlp {
    let mut net =
        Mlp::builder(input, seed).linear(hidden).relu().linear(hidden).relu().linear(output).build();
    net.init_orthogonal(1.0, seed);
    net
}

impl CostModel for LinearCostModel {
    fn num_constraints(&self) -> usize {
        self.k
    }
    fn act_dim(&self) -> usize {
        self.n
    }
    fn linearise(&mut self, obs: &[f64], c: &[f64]) -> Result<Linearisation> {
        if c.len() != self.k {
            return Err(Error::Shape { what: "constraint signals", expected: self.k, found: c.len() });
        }
        let need = self.keep.iter().max().map_or(0, |m| m + 1);
        if obs.len() < need {
            return Err(Error::Shape { what: "observation", expected: need, found: obs.len() });
        }
        self.input.clear();
        self.input.extend(
            self.keep.iter().zip(self.mean.iter().zip(&self.std)).map(|(&j, (m, s))| (obs[j] as f32 - m) / s),
        );
        let out = self.net.forward(&self.input, 1)?;
        let (k, n) = (self.k, self.n);
        let mut lin = Linearisation { c: c.to_vec(), h: vec![0.0; k], g: vec![0.0; k * n] };
        for i in 0..k {
            let o = &out[i * (n + 1)..(i + 1) * (n + 1)];
            let s = f64::from(self.scale[i]);
            if self.drift {
                lin.h[i] = s * f64::from(o[0]);
            }
            for j in 0..n {
                lin.g[i * n + j] = s * f64::from(o[1 + j]);
            }
        }
        Ok(lin)
    }
}
