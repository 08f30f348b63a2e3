//! The training objective of the trainer: what an update adds to the FB loss.
//!
//! Plain FB ([`PlainFb`]) adds nothing. Value-conservative FB ([`ValueConservative`], Jeen et
//! al. 2024, "Zero-Shot Reinforcement Learning from Low Quality Data") evaluates F at candidate
//! actions and adds the penalty `alpha mean_i [logsumexp_c Q(s_i, a_c) - Q(s_i, a_i)]` with
//! `Q = F^T z`. A new objective (MC-FB, ...) is a type implementing [`Objective`] and a variant
//! of [`ObjectiveSpec`], which is what checkpoints record, so a loaded checkpoint names its
//! method.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::{Alpha, VcConfig};
use crate::error::{Error, Result};
use crate::loss::{dot, vc_penalty};
use crate::nets::ActorNet;

/// Which objective trains the representation (recorded in the checkpoint header).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum ObjectiveSpec {
    /// The FB loss alone.
    #[default]
    Fb,
    /// FB with the value-conservative penalty.
    VcFb(VcConfig),
}

/// Every objective: (id, display name, what it is).
pub const OBJECTIVES: &[(&str, &str, &str)] = &[
    ("fb", "FB", "the forward-backward measure loss with the orthonormality penalty"),
    (
        "vc-fb",
        "VC-FB",
        "FB plus the value-conservative penalty on out-of-distribution actions (Jeen et al. 2024)",
    ),
];

impl ObjectiveSpec {
    /// The objective with this id (see [`OBJECTIVES`]), with its default settings.
    pub fn from_id(id: &str) -> Result<Self> {
        match id {
            "fb" => Ok(ObjectiveSpec::Fb),
            "vc-fb" => Ok(ObjectiveSpec::VcFb(VcConfig::default())),
            other => {
                let known: Vec<&str> = OBJECTIVES.iter().map(|o| o.0).collect();
                Err(Error::Config(format!("objective {other:?}: expected one of {}", known.join(", "))))
            }
        }
    }

    /// Its stable id (the first column of [`OBJECTIVES`]).
    pub fn id(&self) -> &'static str {
        match self {
            ObjectiveSpec::Fb => "fb",
            ObjectiveSpec::VcFb(_) => "vc-fb",
        }
    }

    /// The name of the representation it trains ("FB", "VC-FB").
    pub fn name(&self) -> &'static str {
        let id = self.id();
        OBJECTIVES.iter().find(|o| o.0 == id).map_or("FB", |o| o.1)
    }

    /// The objective's implementation.
    pub fn build(&self) -> Box<dyn Objective> {
        match *self {
            ObjectiveSpec::Fb => Box::new(PlainFb),
            ObjectiveSpec::VcFb(config) => Box::new(ValueConservative::new(config)),
        }
    }
}

/// The inputs an objective's candidate actions are drawn from.
pub struct CandidateInputs<'a> {
    /// Normalised states s (`n x obs`).
    pub s: &'a [f32],
    /// Normalised next states s' (`n x obs`).
    pub s2: &'a [f32],
    /// The rows' z (`n x d`).
    pub z: &'a [f32],
    /// Rows.
    pub n: usize,
    /// Action width.
    pub act_dim: usize,
    /// The actor (for policy candidates).
    pub actor: &'a mut ActorNet,
    /// The trainer's random stream.
    pub rng: &'a mut ChaCha8Rng,
    /// TD3 smoothing noise (std, clip) for policy candidates.
    pub noise: (f32, f32),
}

/// What an objective contributed to one update.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Penalty {
    /// The penalty, summed over heads (unweighted).
    pub value: f32,
    /// The weight it entered the loss with.
    pub alpha: f32,
}

/// A training objective: extra rows of F to evaluate and a term on them.
pub trait Objective: Send + std::fmt::Debug {
    /// Stable id ("fb", "vc-fb").
    fn id(&self) -> &'static str;
    /// Name of the representation ("FB", "VC-FB").
    fn name(&self) -> &'static str;
    /// The serialisable settings.
    fn spec(&self) -> ObjectiveSpec;
    /// Candidate rows per batch row at which the online F is also evaluated.
    fn candidates_per_row(&self) -> usize {
        0
    }
    /// Appends the candidate actions (candidate-major, `candidates_per_row * n * act_dim`) to
    /// `actions`.
    fn candidate_actions(&mut self, _inputs: CandidateInputs, _actions: &mut Vec<f32>) -> Result<()> {
        Ok(())
    }
    /// Adds the term's gradient with respect to F's rows (`2 heads x rows x d`, the batch first,
    /// then the candidates) into `d_f`; `step` is the update number.
    fn add_term(
        &mut self,
        _f: &[f32],
        _z: &[f32],
        _n: usize,
        _d: usize,
        _d_f: &mut [f32],
        _step: u64,
    ) -> Penalty {
        Penalty::default()
    }
    /// The current weight of the term.
    fn alpha(&self) -> f32 {
        0.0
    }
    /// State to checkpoint (e.g. a Lagrange multiplier and its optimiser moments).
    fn state(&self) -> Vec<f32> {
        Vec::new()
    }
    /// Restores [`Objective::state`].
    fn restore(&mut self, _state: &[f32]) -> Result<()> {
        Ok(())
    }
}

/// Plain FB: no extra term.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlainFb;

impl Objective for PlainFb {
    fn id(&self) -> &'static str {
        self.spec().id()
    }
    fn name(&self) -> &'static str {
        self.spec().name()
    }
    fn spec(&self) -> ObjectiveSpec {
        ObjectiveSpec::Fb
    }
}

/// VC-FB: the conservative penalty over uniform, policy-at-s, policy-at-s' and data candidates.
#[derive(Clone, Debug)]
pub struct ValueConservative {
    config: VcConfig,
    /// log alpha and its Adam moments (m, v).
    log_alpha: [f32; 3],
    mu: Vec<f32>,
    q_data: Vec<f32>,
    q_cand: Vec<f32>,
    dq_data: Vec<f32>,
    dq_cand: Vec<f32>,
}

impl ValueConservative {
    /// With these settings, alpha starting at 1 when Lagrangian.
    pub fn new(config: VcConfig) -> Self {
        ValueConservative {
            config,
            log_alpha: [0.0; 3],
            mu: Vec::new(),
            q_data: Vec::new(),
            q_cand: Vec::new(),
            dq_data: Vec::new(),
            dq_cand: Vec::new(),
        }
    }

    fn candidates(&self) -> usize {
        self.config.uniform_actions + 2 * self.config.policy_actions
    }

    /// The Lagrangian alpha: one Adam step on log alpha with the dual loss
    /// `-0.5 alpha (P - target)` (P detached, so no second backward pass), then alpha is read.
    fn update_alpha(&mut self, penalty: f32, step: u64) -> f32 {
        let Alpha::Lagrangian { target, lr } = self.config.alpha else { return self.alpha() };
        let alpha_now = self.log_alpha[0].exp().clamp(0.0, 1e6);
        let grad = -0.5 * alpha_now * (penalty - target);
        let [la, mm, vv] = &mut self.log_alpha;
        let t = step.min(i32::MAX as u64) as i32;
        *mm = 0.9 * *mm + 0.1 * grad;
        *vv = 0.999 * *vv + 0.001 * grad * grad;
        let m_hat = *mm / (1.0 - 0.9f32.powi(t));
        let v_hat = *vv / (1.0 - 0.999f32.powi(t));
        *la -= lr * m_hat / (v_hat.sqrt() + 1e-8);
        self.alpha()
    }
}

impl Objective for ValueConservative {
    fn id(&self) -> &'static str {
        self.spec().id()
    }
    fn name(&self) -> &'static str {
        self.spec().name()
    }
    fn spec(&self) -> ObjectiveSpec {
        ObjectiveSpec::VcFb(self.config)
    }
    fn candidates_per_row(&self) -> usize {
        self.candidates()
    }

    fn candidate_actions(&mut self, inputs: CandidateInputs, actions: &mut Vec<f32>) -> Result<()> {
        let CandidateInputs { s, s2, z, n, act_dim, actor, rng, noise } = inputs;
        for _ in 0..self.config.uniform_actions * n * act_dim {
            actions.push(rng.random_range(-1.0..=1.0));
        }
        // Policy candidates at s and at s' are both scored at s (as CQL does; zero-shot-rl
        // scores the s' ones at s'): the penalty is about actions in state s.
        for source in [s, s2] {
            self.mu.clear();
            self.mu.extend_from_slice(actor.forward(source, z, n)?);
            for _ in 0..self.config.policy_actions {
                let start = actions.len();
                actions.extend_from_slice(&self.mu);
                crate::train::add_clipped_noise(rng, &mut actions[start..], noise.0, noise.1, -1.0, 1.0);
            }
        }
        Ok(())
    }

    fn add_term(&mut self, f: &[f32], z: &[f32], n: usize, d: usize, d_f: &mut [f32], step: u64) -> Penalty {
        // P per head with unit weight, then alpha (updated first when Lagrangian), then
        // alpha dP/dQ through Q = F^T z into F's rows.
        let k_cand = self.candidates();
        let rows = n * (1 + k_cand);
        self.dq_data.clear();
        self.dq_data.resize(2 * n, 0.0);
        self.dq_cand.clear();
        self.dq_cand.resize(2 * k_cand * n, 0.0);
        let mut penalty = 0.0;
        for k in 0..2 {
            let fk = &f[k * rows * d..(k + 1) * rows * d];
            self.q_data.clear();
            self.q_data.extend((0..n).map(|i| dot(&fk[i * d..(i + 1) * d], &z[i * d..(i + 1) * d])));
            self.q_cand.clear();
            self.q_cand.extend((0..k_cand * n).map(|r| {
                let i = r % n;
                dot(&fk[(n + r) * d..(n + r + 1) * d], &z[i * d..(i + 1) * d])
            }));
            penalty += vc_penalty(
                &self.q_cand,
                &self.q_data,
                n,
                2,
                1.0,
                &mut self.dq_cand[k * k_cand * n..(k + 1) * k_cand * n],
                &mut self.dq_data[k * n..(k + 1) * n],
            );
        }
        let alpha = self.update_alpha(penalty, step);
        for k in 0..2 {
            let dfk = &mut d_f[k * rows * d..(k + 1) * rows * d];
            for i in 0..n {
                let g = alpha * self.dq_data[k * n + i];
                for (x, zv) in dfk[i * d..(i + 1) * d].iter_mut().zip(&z[i * d..(i + 1) * d]) {
                    *x += g * zv;
                }
            }
            for r in 0..k_cand * n {
                let i = r % n;
                let g = alpha * self.dq_cand[k * k_cand * n + r];
                for (x, zv) in dfk[(n + r) * d..(n + r + 1) * d].iter_mut().zip(&z[i * d..(i + 1) * d]) {
                    *x += g * zv;
                }
            }
        }
        Penalty { value: penalty, alpha }
    }

    fn alpha(&self) -> f32 {
        match self.config.alpha {
            Alpha::Fixed { value } => value,
            Alpha::Lagrangian { .. } => self.log_alpha[0].exp().clamp(0.0, 1e6),
        }
    }

    fn state(&self) -> Vec<f32> {
        self.log_alpha.to_vec()
    }

    fn restore(&mut self, state: &[f32]) -> Result<()> {
        match state.len() {
            0 => Ok(()),
            3 => {
                self.log_alpha.copy_from_slice(state);
                Ok(())
            }
            n => Err(Error::Shape { what: "VC-FB state (log alpha and its moments)", expected: 3, found: n }),
        }
    }
}
