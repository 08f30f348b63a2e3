//! A bootstrap ensemble of linear cost models: the mean linearisation and the member spread.

use datasets::{Dataset, Relabelled};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::model::{CostModel, CostModelConfig, FitReport, LinearCostModel, Linearisation};
use crate::rows::split_episodes;

/// How the member spread of `c + h + g^T x` enters a chance constraint (see [`Spread`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SpreadForm {
    /// The exact ensemble spread: `sqrt((1/M) sum_m ((h_m - h) + (g_m - g)^T x)^2)`, the
    /// centred members as a second-order-cone term. It keeps the correlations between the
    /// components of `g` (and the offset) that the members show, at the cost of the diagonal
    /// form, so it is the default.
    #[default]
    Ensemble,
    /// The probabilistic-layer paper's diagonal variance `sqrt(sigma_h^2 + sum_j sigma_j^2 x_j^2)`
    /// (per-component member standard deviations, correlations dropped).
    Diagonal,
    /// `sigma_h + sum_j sigma_j |x_j|`: conservative for every correlation of the components.
    Conservative,
}

impl std::str::FromStr for SpreadForm {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "ensemble" => Ok(SpreadForm::Ensemble),
            "diagonal" => Ok(SpreadForm::Diagonal),
            "conservative" => Ok(SpreadForm::Conservative),
            other => Err(Error::Config(format!(
                "spread form {other:?}: expected one of ensemble, diagonal, conservative"
            ))),
        }
    }
}

/// The standard deviation of one constraint's prediction as a function of the action `x`.
#[derive(Clone, Debug, PartialEq)]
pub enum Spread {
    /// `|L x + l0|_2` with `L` of `rows x n` (row-major) and `l0` of `rows`.
    Norm {
        /// `L`, row-major.
        l: Vec<f64>,
        /// `l0`.
        l0: Vec<f64>,
    },
    /// `offset + sum_j sigma_j |x_j|`.
    L1 {
        /// Per-component weights `sigma_j >= 0`.
        sigma: Vec<f64>,
        /// Constant part `>= 0`.
        offset: f64,
    },
}

impl Spread {
    /// The standard deviation at action `x`.
    pub fn at(&self, x: &[f64]) -> f64 {
        match self {
            Spread::Norm { l, l0 } => {
                let n = x.len();
                l0.iter()
                    .enumerate()
                    .map(|(r, o)| {
                        (o + l[r * n..(r + 1) * n].iter().zip(x).map(|(a, b)| a * b).sum::<f64>()).powi(2)
                    })
                    .sum::<f64>()
                    .sqrt()
            }
            Spread::L1 { sigma, offset } => {
                offset + sigma.iter().zip(x).map(|(s, v)| s * v.abs()).sum::<f64>()
            }
        }
    }

    /// No spread at all (a deterministic constraint).
    pub fn zero(n: usize) -> Self {
        Spread::L1 { sigma: vec![0.0; n], offset: 0.0 }
    }
}

/// The mean linearisation and every member's `h` and `g` at one state.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UncertainLinearisation {
    /// The members' mean.
    pub mean: Linearisation,
    /// Members M.
    pub members: usize,
    /// `h_{m,i}`, `M x K`.
    pub member_h: Vec<f64>,
    /// `g_{m,i}`, `M x K x n`.
    pub member_g: Vec<f64>,
}

impl UncertainLinearisation {
    fn dims(&self) -> (usize, usize, usize) {
        let k = self.mean.c.len();
        let n = self.mean.g.len().checked_div(k).unwrap_or(0);
        (self.members, k, n)
    }

    /// The spread of constraint `i`'s prediction in the given form (population statistics over
    /// the members, as deep-ensemble uncertainty is usually read).
    pub fn spread(&self, i: usize, form: SpreadForm) -> Spread {
        let (m, k, n) = self.dims();
        let inv_m = 1.0 / m.max(1) as f64;
        let dh = |j: usize| self.member_h[j * k + i] - self.mean.h[i];
        let dg = |j: usize, c: usize| self.member_g[(j * k + i) * n + c] - self.mean.g[i * n + c];
        match form {
            SpreadForm::Ensemble => {
                let s = inv_m.sqrt();
                Spread::Norm {
                    l: (0..m).flat_map(|j| (0..n).map(move |c| (j, c))).map(|(j, c)| s * dg(j, c)).collect(),
                    l0: (0..m).map(|j| s * dh(j)).collect(),
                }
            }
            SpreadForm::Diagonal | SpreadForm::Conservative => {
                let sd_h = ((0..m).map(|j| dh(j).powi(2)).sum::<f64>() * inv_m).sqrt();
                let sd_g: Vec<f64> =
                    (0..n).map(|c| ((0..m).map(|j| dg(j, c).powi(2)).sum::<f64>() * inv_m).sqrt()).collect();
                if form == SpreadForm::Conservative {
                    return Spread::L1 { sigma: sd_g, offset: sd_h };
                }
                let mut l = vec![0.0; (n + 1) * n];
                for c in 0..n {
                    l[c * n + c] = sd_g[c];
                }
                let mut l0 = vec![0.0; n + 1];
                l0[n] = sd_h;
                Spread::Norm { l, l0 }
            }
        }
    }
}

/// A cost model that also says how unsure it is.
pub trait UncertainCostModel: CostModel {
    /// The mean linearisation and the members at observation `obs` with signals `c`.
    fn linearise_uncertain(&mut self, obs: &[f64], c: &[f64]) -> Result<UncertainLinearisation>;
}

/// `M` [`LinearCostModel`]s (default 5), each trained on its own bootstrap resample (with
/// replacement) of the training episodes' rows from its own initialisation, as the
/// probabilistic-layer code does with mbrl-lib; the validation split is shared. The members
/// train in parallel threads.
#[derive(Clone, Debug)]
pub struct EnsembleCostModel {
    members: Vec<LinearCostModel>,
    out: UncertainLinearisation,
}

/// Settings of [`EnsembleCostModel::fit`]: the members' settings and their number.
#[derive(Clone, Debug, PartialEq)]
pub struct EnsembleConfig {
    /// Settings of every member (each gets its own seed derived from `member.seed`).
    pub member: CostModelConfig,
    /// Members M (at least 2).
    pub members: usize,
    /// Threads for training the members (0: all cores).
    pub threads: usize,
}

/// Worker threads for fitting `members` models: `requested` (0: every core), at most one per member.
pub(crate) fn member_threads(requested: usize, members: usize) -> usize {
    match requested {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        t => t,
    }
    .min(members)
}

/// Most members of an ensemble.
pub const MAX_MEMBERS: usize = 64;

impl EnsembleConfig {
    /// Checks the member count (`2..=64`) and the memory all members need at once.
    pub fn validate(&self, inputs: usize, outputs: usize, rows: usize) -> Result<()> {
        jobkit::limits::in_range("ensemble members", self.members, 2..=MAX_MEMBERS).map_err(Error::Config)?;
        self.member.validate(inputs, outputs, rows)?;
        let all = self.member.bytes(inputs, outputs, rows) * self.members as u128;
        jobkit::limits::check_memory("the ensemble", all).map_err(Error::Config)
    }
}

impl Default for EnsembleConfig {
    fn default() -> Self {
        EnsembleConfig { member: CostModelConfig::default(), members: 5, threads: 0 }
    }
}

impl EnsembleCostModel {
    /// Fits the members on bootstrap resamples of `data`'s training episodes. The report gives
    /// the validation R^2 and MSE of the members' mean and the largest member epoch count.
    pub fn fit(data: &Dataset, labels: &Relabelled, config: &EnsembleConfig) -> Result<(Self, FitReport)> {
        let _span =
            tracing::info_span!("fit_ensemble", rows = data.len(), members = config.members).entered();
        let (k, od) = (labels.num_signals, data.obs_dim());
        let inputs = (0..od).filter(|i| !config.member.ignore_obs.contains(i)).count() + k;
        config.validate(inputs, k * (data.act_dim() + 1), data.len())?;
        // A zero-epoch fit gives the shared normalisation and scales.
        let base_cfg = CostModelConfig { max_epochs: 0, ..config.member.clone() };
        let (base, _) = LinearCostModel::fit(data, labels, &base_cfg)?;
        let (train, val) = split_episodes(data, config.member.val_fraction, config.member.seed);
        let seeds: Vec<u64> =
            (0..config.members as u64).map(|m| config.member.seed.wrapping_add(1000 * (m + 1))).collect();
        let threads = member_threads(config.threads, config.members);
        let fit_member = |seed: u64| -> Result<(LinearCostModel, usize)> {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let boot: Vec<usize> =
                (0..train.len()).map(|_| train[rng.random_range(0..train.len())]).collect();
            let mut member = base.reinitialised(seed);
            let cfg = CostModelConfig { seed, ..config.member.clone() };
            let epochs = member.train(data, labels, &boot, &val, &cfg)?;
            Ok((member, epochs))
        };
        // Members go to the threads one at a time as they free up (early stopping makes their
        // times differ); each is seeded by its index, so the result does not depend on the
        // threads. nn stays on one thread inside each.
        let results = nn::matmul::with_threads(1, || {
            jobkit::parallel::map_ordered(threads, seeds.len(), || Ok(()), |_, i| fit_member(seeds[i]))
        })?;
        let mut members = Vec::with_capacity(seeds.len());
        let mut epochs = 0;
        for (m, e) in results {
            epochs = epochs.max(e);
            members.push(m);
        }
        let mut model = EnsembleCostModel { members, out: UncertainLinearisation::default() };
        let (mse, r2) = crate::rows::evaluate_model(&mut model, data, labels, &val)?;
        Ok((model, FitReport { epochs, r2, mse }))
    }

    /// An ensemble of already fitted members (at least 2, all of one shape), e.g. loaded from a file.
    pub fn from_members(members: Vec<LinearCostModel>) -> Result<Self> {
        if members.len() < 2 {
            return Err(Error::Config(format!(
                "an ensemble needs at least 2 members, got {}",
                members.len()
            )));
        }
        let shape = |m: &LinearCostModel| (m.num_constraints(), m.act_dim());
        if let Some(odd) = members.iter().find(|m| shape(m) != shape(&members[0])) {
            return Err(Error::Config(format!(
                "ensemble members disagree: (constraints, action width) {:?} and {:?}",
                shape(&members[0]),
                shape(odd)
            )));
        }
        Ok(EnsembleCostModel { members, out: UncertainLinearisation::default() })
    }

    /// The members.
    pub fn members(&self) -> &[LinearCostModel] {
        &self.members
    }
}

impl CostModel for EnsembleCostModel {
    fn num_constraints(&self) -> usize {
        self.members[0].num_constraints()
    }
    fn act_dim(&self) -> usize {
        self.members[0].act_dim()
    }
    fn linearise(&mut self, obs: &[f64], c: &[f64]) -> Result<Linearisation> {
        Ok(self.linearise_uncertain(obs, c)?.mean)
    }
}

impl UncertainCostModel for EnsembleCostModel {
    fn linearise_uncertain(&mut self, obs: &[f64], c: &[f64]) -> Result<UncertainLinearisation> {
        let (k, n, m) = (self.num_constraints(), self.act_dim(), self.members.len());
        let out = &mut self.out;
        out.members = m;
        out.member_h.clear();
        out.member_g.clear();
        out.mean = Linearisation { c: c.to_vec(), h: vec![0.0; k], g: vec![0.0; k * n] };
        for member in &mut self.members {
            let lin = member.linearise(obs, c)?;
            out.member_h.extend_from_slice(&lin.h);
            out.member_g.extend_from_slice(&lin.g);
            out.mean.h.iter_mut().zip(&lin.h).for_each(|(a, b)| *a += b / m as f64);
            out.mean.g.iter_mut().zip(&lin.g).for_each(|(a, b)| *a += b / m as f64);
        }
        Ok(out.clone())
    }
}
