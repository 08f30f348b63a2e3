//! FB and VC-FB hyperparameters, with the defaults the reference implementations agree on
//! (controllable_agent, metamotivo, zero-shot-rl).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::objective::ObjectiveSpec;

/// How the two F heads are combined: in the TD target and in the actor loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadAggregation {
    /// Elementwise minimum (controllable_agent, zero-shot-rl).
    Min,
    /// Mean (metamotivo).
    Mean,
}

/// The conservative penalty's weight alpha.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Alpha {
    /// A fixed alpha (zero-shot-rl's `--lagrange False` default is 0.01).
    Fixed {
        /// The weight.
        value: f32,
    },
    /// alpha = exp(log_alpha) tuned by the dual loss `-0.5 alpha (P - target)` (P detached),
    /// starting at alpha = 1 (zero-shot-rl's default: target 50, Adam 1e-4).
    Lagrangian {
        /// The target penalty tau.
        target: f32,
        /// Adam learning rate of log alpha.
        lr: f32,
    },
}

/// VC-FB (value-conservative FB, Jeen et al. 2024) settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VcConfig {
    /// The penalty weight.
    pub alpha: Alpha,
    /// Uniform random candidate actions per row (6 in the reference).
    pub uniform_actions: usize,
    /// Policy candidates at s, and again at s' (2 each in the reference).
    pub policy_actions: usize,
}

impl Default for VcConfig {
    fn default() -> Self {
        VcConfig {
            alpha: Alpha::Lagrangian { target: 50.0, lr: 1e-4 },
            uniform_actions: 6,
            policy_actions: 2,
        }
    }
}

/// Largest hidden width.
pub const MAX_HIDDEN: usize = 8192;
/// Largest dimension of z.
pub const MAX_Z_DIM: usize = 1024;
/// Largest batch (the measure matrices are batch x batch).
pub const MAX_BATCH: usize = 16384;

/// Every hyperparameter of FB pre-training. [`FbConfig::default`] is the small CPU preset;
/// [`FbConfig::paper`] the sizes of the reference code.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FbConfig {
    /// Width of every hidden layer.
    pub hidden: usize,
    /// Dimension d of z, F and B.
    pub z_dim: usize,
    /// Discount gamma.
    pub gamma: f32,
    /// Polyak rate of the F and B targets.
    pub tau: f32,
    /// Adam learning rate of F and B.
    pub lr_fb: f32,
    /// Adam learning rate of the actor.
    pub lr_actor: f32,
    /// Mini-batch size N (the measure matrices are N x N).
    pub batch: usize,
    /// Share of rows whose z is the normalised B of a dataset state instead of the sphere prior.
    pub z_mix_ratio: f32,
    /// Weight of the orthonormality penalty (controllable_agent's form).
    pub ortho_coef: f32,
    /// Aggregation of the heads in the TD target.
    pub target_aggregation: HeadAggregation,
    /// Aggregation of the heads in the actor loss.
    pub actor_aggregation: HeadAggregation,
    /// Std of the TD3 smoothing noise on actions.
    pub policy_noise: f32,
    /// Clip of that noise.
    pub noise_clip: f32,
    /// Normalise observations with the dataset's mean and std (stored with the model).
    pub normalize_obs: bool,
    /// Clamp every gradient element to [-c, c] (zero-shot-rl clamps at 1; off by default).
    pub grad_clip_value: Option<f32>,
    /// The training objective: plain FB or FB with the value-conservative penalty.
    pub objective: ObjectiveSpec,
    /// Seed of initialisation, sampling and noise.
    pub seed: u64,
}

impl Default for FbConfig {
    /// The CPU preset: hidden 256, d 32, batch 512, gamma 0.98, Adam 1e-4, tau 0.01.
    fn default() -> Self {
        FbConfig {
            hidden: 256,
            z_dim: 32,
            gamma: 0.98,
            tau: 0.01,
            lr_fb: 1e-4,
            lr_actor: 1e-4,
            batch: 512,
            z_mix_ratio: 0.5,
            ortho_coef: 1.0,
            target_aggregation: HeadAggregation::Min,
            actor_aggregation: HeadAggregation::Min,
            policy_noise: 0.2,
            noise_clip: 0.3,
            normalize_obs: true,
            grad_clip_value: None,
            objective: ObjectiveSpec::Fb,
            seed: 0,
        }
    }
}

impl FbConfig {
    /// The reference sizes: hidden 1024, d 50, batch 1024.
    pub fn paper() -> Self {
        FbConfig { hidden: 1024, z_dim: 50, batch: 1024, ..FbConfig::default() }
    }

    /// A tiny model for tests and CI.
    pub fn tiny() -> Self {
        FbConfig { hidden: 64, z_dim: 16, batch: 128, ..FbConfig::default() }
    }

    /// A size preset by name: `tiny`, `cpu` (the default) or `paper`.
    pub fn preset(name: &str) -> Result<Self> {
        match name {
            "tiny" => Ok(FbConfig::tiny()),
            "cpu" => Ok(FbConfig::default()),
            "paper" => Ok(FbConfig::paper()),
            other => Err(Error::Config(format!("preset {other:?}: expected tiny, cpu or paper"))),
        }
    }

    /// VC-FB with the reference candidate counts and a Lagrangian alpha; the actor learning
    /// rate is lowered to 3e-5 as in zero-shot-rl.
    pub fn with_vc(self) -> Self {
        self.with_objective(ObjectiveSpec::VcFb(VcConfig::default()))
    }

    /// This configuration trained with `objective` (VC-FB lowers the actor learning rate to
    /// 3e-5, as zero-shot-rl does).
    pub fn with_objective(self, objective: ObjectiveSpec) -> Self {
        match objective {
            ObjectiveSpec::Fb => FbConfig { objective, ..self },
            ObjectiveSpec::VcFb(_) => FbConfig { objective, lr_actor: 3e-5, ..self },
        }
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(m));
        use jobkit::limits::in_range;
        in_range("hidden", self.hidden, 1..=MAX_HIDDEN).map_err(Error::Config)?;
        in_range("z_dim", self.z_dim, 1..=MAX_Z_DIM).map_err(Error::Config)?;
        // At least 2: the loss uses off-diagonal pairs.
        in_range("batch", self.batch, 2..=MAX_BATCH).map_err(Error::Config)?;
        if !(0.0..1.0).contains(&self.gamma) {
            return bad(format!("gamma {} must be in [0, 1)", self.gamma));
        }
        if !(0.0..=1.0).contains(&self.tau) || !(0.0..=1.0).contains(&self.z_mix_ratio) {
            return bad(format!("tau {} and z_mix_ratio {} must be in [0, 1]", self.tau, self.z_mix_ratio));
        }
        if !(self.lr_fb > 0.0 && self.lr_actor > 0.0) {
            return bad("learning rates must be positive".into());
        }
        if let ObjectiveSpec::VcFb(vc) = &self.objective {
            if vc.uniform_actions + 2 * vc.policy_actions == 0 {
                return bad("VC-FB needs at least one candidate action".into());
            }
            in_range("VC-FB candidate actions", vc.uniform_actions + 2 * vc.policy_actions, 1..=64)
                .map_err(Error::Config)?;
        }
        Ok(())
    }

    /// Bytes a trainer of this configuration needs for observations of `obs` and actions of
    /// `act`: the parameters of F, B, the actor and the targets with gradients and Adam moments,
    /// the batch's activations (candidates included) and the batch x batch matrices.
    pub fn trainer_bytes(&self, obs: usize, act: usize) -> u128 {
        let (h, d, n) = (self.hidden as u128, self.z_dim as u128, self.batch as u128);
        let (o, a) = (obs as u128, act as u128);
        let net = |input: u128, output: u128| input * h + 2 * h * h + h * output + 6 * h + output;
        let params = 2 * net(o + a, h) + 2 * net(o + d, h) + 2 * net(h, d) + net(o, d) + 2 * net(o + d, a);
        let candidates = match self.objective {
            ObjectiveSpec::Fb => 1,
            ObjectiveSpec::VcFb(vc) => 1 + (vc.uniform_actions + 2 * vc.policy_actions) as u128,
        };
        params * 4 * 6 + n * candidates * h * 4 * 16 + n * n * 4 * 6
    }
}
