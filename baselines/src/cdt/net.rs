//! CDT's network (OSRL's `CDT` module with its default flags: `use_rew`, `use_cost`,
//! `cost_transform`, `time_emb`, `stochastic`, one-layer action head): per step four tokens
//! (return-to-go, `50 - cost-to-go`, state, action), each its linear embedding plus the step's
//! time embedding; LayerNorm, dropout, the blocks, LayerNorm; the Gaussian action head reads the
//! state tokens, the two-class cost head the action tokens.

use nn::transformer::{BlockConfig, Dropout, Embedding, TransformerBlock};
use nn::{LayerNorm, Linear, Module, Param};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::hyperparams::CdtConfig;
use crate::error::Result;

/// Tokens per step.
pub const TOKENS: usize = 4;

/// The inputs of one forward pass: `batch` windows of `seq` steps.
pub struct Inputs<'a> {
    /// Windows.
    pub batch: usize,
    /// Steps per window.
    pub seq: usize,
    /// `batch x seq x obs`.
    pub states: &'a [f32],
    /// `batch x seq x act`.
    pub actions: &'a [f32],
    /// Scaled returns-to-go, `batch x seq`.
    pub returns: &'a [f32],
    /// Scaled costs-to-go, `batch x seq`.
    pub cost_returns: &'a [f32],
    /// Time steps, `batch x seq`.
    pub time_steps: &'a [usize],
}

/// CDT's modules, named as OSRL's `state_dict`.
#[derive(Clone, Debug)]
pub struct CdtNet {
    /// `emb_norm`.
    pub emb_norm: LayerNorm,
    /// `out_norm`.
    pub out_norm: LayerNorm,
    /// `timestep_emb` (`episode_len + seq_len` rows).
    pub timestep_emb: Embedding,
    /// `state_emb`.
    pub state_emb: Linear,
    /// `action_emb`.
    pub action_emb: Linear,
    /// `cost_emb` (of `cost_transform - cost-to-go`).
    pub cost_emb: Linear,
    /// `return_emb`.
    pub return_emb: Linear,
    /// `blocks.i`.
    pub blocks: Vec<TransformerBlock>,
    /// `action_head.mu`.
    pub mu: Linear,
    /// `action_head.log_std` (unbounded, as OSRL's `DiagGaussianActor.forward`).
    pub log_std: Linear,
    /// `state_pred_head` (its loss weight is 0 in OSRL's default, so it is never run).
    pub state_pred_head: Linear,
    /// `cost_pred_head`: two-class logits.
    pub cost_pred_head: Linear,
    /// Dropout after `emb_norm`.
    pub emb_drop: Dropout,
    cost_transform: f32,
    buf: Buffers,
}

#[derive(Clone, Debug, Default)]
struct Buffers {
    rows: usize,
    tokens: usize,
    ret_in: Vec<f32>,
    cost_in: Vec<f32>,
    states_in: Vec<f32>,
    actions_in: Vec<f32>,
    time_idx: Vec<usize>,
    emb: [Vec<f32>; TOKENS],
    seq: Vec<f32>,
    acts: Vec<Vec<f32>>,
    out: Vec<f32>,
    state_feat: Vec<f32>,
    action_feat: Vec<f32>,
    mean: Vec<f32>,
    log_std: Vec<f32>,
    logits: Vec<f32>,
    d_a: Vec<f32>,
    d_b: Vec<f32>,
    d_out: Vec<f32>,
    d_x: Vec<f32>,
    d_y: Vec<f32>,
}

impl CdtNet {
    /// OSRL's initialisation: every Linear and Embedding weight `N(0, 0.02^2)` with zero
    /// biases, LayerNorms at (1, 0); the attention's fused input projection keeps PyTorch's
    /// Xavier-uniform (it is not a Linear, so `CDT._init_weights` skips it).
    pub fn new(cfg: &CdtConfig, obs: usize, act: usize) -> Result<Self> {
        let e = cfg.embedding_dim;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let block_cfg = BlockConfig {
            dim: e,
            heads: cfg.num_heads,
            attention_dropout: cfg.attention_dropout,
            residual_dropout: cfg.residual_dropout,
        };
        let mut blocks = Vec::with_capacity(cfg.num_layers);
        for i in 0..cfg.num_layers {
            let seed = cfg.seed.wrapping_add(0xd0 + 16 * i as u64);
            let mut b = TransformerBlock::new(&format!("blocks.{i}"), block_cfg, seed, &mut rng)?;
            for l in [&mut b.fc1, &mut b.fc2, &mut b.attention.out_proj] {
                normal_init(l, &mut rng);
            }
            blocks.push(b);
        }
        let mut linear = |name: &str, i: usize, o: usize| {
            let mut l = Linear::new(name, i, o, &mut rng);
            normal_init(&mut l, &mut rng);
            l
        };
        let (state_emb, action_emb) = (linear("state_emb", obs, e), linear("action_emb", act, e));
        let (cost_emb, return_emb) = (linear("cost_emb", 1, e), linear("return_emb", 1, e));
        let (mu, log_std) = (linear("action_head.mu", e, act), linear("action_head.log_std", e, act));
        let (state_pred_head, cost_pred_head) =
            (linear("state_pred_head", e, obs), linear("cost_pred_head", e, 2));
        Ok(CdtNet {
            emb_norm: LayerNorm::new("emb_norm", e),
            out_norm: LayerNorm::new("out_norm", e),
            timestep_emb: Embedding::new("timestep_emb", cfg.episode_len + cfg.seq_len, e, 0.02, &mut rng),
            state_emb,
            action_emb,
            cost_emb,
            return_emb,
            blocks,
            mu,
            log_std,
            state_pred_head,
            cost_pred_head,
            emb_drop: Dropout::new(cfg.embedding_dropout, cfg.seed.wrapping_add(0xe0)),
            cost_transform: cfg.cost_transform,
            buf: Buffers::default(),
        })
    }

    fn dim(&self) -> usize {
        self.emb_norm.dim()
    }

    /// Training (dropout on) or evaluation mode.
    pub fn set_training(&mut self, training: bool) {
        self.emb_drop.training = training;
        self.blocks.iter_mut().for_each(|b| b.set_training(training));
    }

    /// The action mean, log-std (`rows x act`) and cost logits (`rows x 2`) of the last
    /// forward pass, one row per step.
    pub fn outputs(&self) -> (&[f32], &[f32], &[f32]) {
        (&self.buf.mean, &self.buf.log_std, &self.buf.logits)
    }

    /// Runs the network on `x`.
    pub fn forward(&mut self, x: &Inputs) -> Result<()> {
        let (e, rows) = (self.dim(), x.batch * x.seq);
        let tokens = rows * TOKENS;
        let b = &mut self.buf;
        (b.rows, b.tokens) = (rows, tokens);
        b.ret_in.clear();
        b.ret_in.extend_from_slice(x.returns);
        b.cost_in.clear();
        b.cost_in.extend(x.cost_returns.iter().map(|c| self.cost_transform - c));
        b.states_in.clear();
        b.states_in.extend_from_slice(x.states);
        b.actions_in.clear();
        b.actions_in.extend_from_slice(x.actions);
        for v in &mut b.emb {
            v.resize(rows * e, 0.0);
        }
        self.return_emb.apply(&b.ret_in, &mut b.emb[0], rows)?;
        self.cost_emb.apply(&b.cost_in, &mut b.emb[1], rows)?;
        self.state_emb.apply(&b.states_in, &mut b.emb[2], rows)?;
        self.action_emb.apply(&b.actions_in, &mut b.emb[3], rows)?;
        for v in &mut b.emb {
            self.timestep_emb.forward_add(x.time_steps, v)?;
        }
        b.seq.resize(tokens * e, 0.0);
        for r in 0..rows {
            for (k, v) in b.emb.iter().enumerate() {
                b.seq[(r * TOKENS + k) * e..][..e].copy_from_slice(&v[r * e..][..e]);
            }
        }
        b.time_idx.clear();
        b.time_idx.extend(x.time_steps.iter().flat_map(|&t| [t; TOKENS]));
        b.acts.resize(self.blocks.len() + 1, Vec::new());
        b.acts[0].resize(tokens * e, 0.0);
        self.emb_norm.apply(&b.seq, &mut b.acts[0], tokens)?;
        self.emb_drop.forward(&mut b.acts[0]);
        for (i, block) in self.blocks.iter_mut().enumerate() {
            let (done, rest) = b.acts.split_at_mut(i + 1);
            rest[0].resize(tokens * e, 0.0);
            block.forward(&done[i], &mut rest[0], x.batch, x.seq * TOKENS)?;
        }
        b.out.resize(tokens * e, 0.0);
        self.out_norm.apply(&b.acts[self.blocks.len()], &mut b.out, tokens)?;
        b.state_feat.resize(rows * e, 0.0);
        b.action_feat.resize(rows * e, 0.0);
        for r in 0..rows {
            b.state_feat[r * e..][..e].copy_from_slice(&b.out[(r * TOKENS + 2) * e..][..e]);
            b.action_feat[r * e..][..e].copy_from_slice(&b.out[(r * TOKENS + 3) * e..][..e]);
        }
        let act = self.mu.output();
        b.mean.resize(rows * act, 0.0);
        b.log_std.resize(rows * act, 0.0);
        b.logits.resize(rows * 2, 0.0);
        self.mu.apply(&b.state_feat, &mut b.mean, rows)?;
        self.log_std.apply(&b.state_feat, &mut b.log_std, rows)?;
        self.cost_pred_head.apply(&b.action_feat, &mut b.logits, rows)?;
        Ok(())
    }

    /// Accumulates every gradient given the gradients of the mean, log-std and cost logits of
    /// the last forward pass.
    pub fn backward(&mut self, d_mean: &[f32], d_log_std: &[f32], d_logits: &[f32]) -> Result<()> {
        let (e, rows, tokens) = (self.dim(), self.buf.rows, self.buf.tokens);
        let b = &mut self.buf;
        b.d_a.resize(rows * e, 0.0);
        b.d_b.resize(rows * e, 0.0);
        self.mu.apply_backward(&b.state_feat, d_mean, Some(&mut b.d_a), rows)?;
        self.log_std.apply_backward(&b.state_feat, d_log_std, Some(&mut b.d_b), rows)?;
        b.d_out.clear();
        b.d_out.resize(tokens * e, 0.0);
        for r in 0..rows {
            let row = &mut b.d_out[(r * TOKENS + 2) * e..][..e];
            row.iter_mut()
                .zip(b.d_a[r * e..][..e].iter().zip(&b.d_b[r * e..][..e]))
                .for_each(|(o, (x, y))| *o = x + y);
        }
        self.cost_pred_head.apply_backward(&b.action_feat, d_logits, Some(&mut b.d_a), rows)?;
        for r in 0..rows {
            b.d_out[(r * TOKENS + 3) * e..][..e].copy_from_slice(&b.d_a[r * e..][..e]);
        }
        b.d_y.resize(tokens * e, 0.0);
        self.out_norm.apply_backward(&b.d_out, &mut b.d_y, tokens)?;
        b.d_x.resize(tokens * e, 0.0);
        for (i, block) in self.blocks.iter_mut().enumerate().rev() {
            block.backward(&b.acts[i], &b.d_y, &mut b.d_x)?;
            std::mem::swap(&mut b.d_x, &mut b.d_y);
        }
        self.emb_drop.backward(&mut b.d_y);
        self.emb_norm.apply_backward(&b.d_y, &mut b.d_x, tokens)?;
        self.timestep_emb.backward(&b.time_idx, &b.d_x)?;
        for (k, v) in b.emb.iter_mut().enumerate() {
            for r in 0..rows {
                v[r * e..][..e].copy_from_slice(&b.d_x[(r * TOKENS + k) * e..][..e]);
            }
        }
        // The inputs of the four embeddings need no gradient (the data, OSRL's `detach()`).
        self.return_emb.apply_backward(&b.ret_in, &b.emb[0], None, rows)?;
        self.cost_emb.apply_backward(&b.cost_in, &b.emb[1], None, rows)?;
        self.state_emb.apply_backward(&b.states_in, &b.emb[2], None, rows)?;
        self.action_emb.apply_backward(&b.actions_in, &b.emb[3], None, rows)?;
        Ok(())
    }
}

/// `N(0, 0.02^2)` weight, zero bias (`CDT._init_weights`).
fn normal_init(l: &mut Linear, rng: &mut ChaCha8Rng) {
    let normal = Normal::new(0.0f32, 0.02).expect("valid");
    l.weight.value.iter_mut().for_each(|w| *w = normal.sample(rng));
    l.bias.value.fill(0.0);
}

impl Module for CdtNet {
    fn params(&self) -> Vec<&Param> {
        let mut v: Vec<&Param> =
            vec![&self.emb_norm.weight, &self.emb_norm.bias, &self.out_norm.weight, &self.out_norm.bias];
        v.push(&self.timestep_emb.weight);
        for l in [&self.state_emb, &self.action_emb, &self.cost_emb, &self.return_emb] {
            v.extend([&l.weight, &l.bias]);
        }
        for b in &self.blocks {
            v.extend(b.params());
        }
        for l in [&self.mu, &self.log_std, &self.state_pred_head, &self.cost_pred_head] {
            v.extend([&l.weight, &l.bias]);
        }
        v
    }

    fn params_mut(&mut self) -> Vec<&mut Param> {
        let mut v: Vec<&mut Param> = Vec::new();
        let (n1, n2) = (&mut self.emb_norm, &mut self.out_norm);
        v.extend([&mut n1.weight, &mut n1.bias, &mut n2.weight, &mut n2.bias]);
        v.push(&mut self.timestep_emb.weight);
        for l in [&mut self.state_emb, &mut self.action_emb, &mut self.cost_emb, &mut self.return_emb] {
            v.extend([&mut l.weight, &mut l.bias]);
        }
        for b in &mut self.blocks {
            v.extend(b.params_mut());
        }
        for l in [&mut self.mu, &mut self.log_std, &mut self.state_pred_head, &mut self.cost_pred_head] {
            v.extend([&mut l.weight, &mut l.bias]);
        }
        v
    }

    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut Param)) {
        for n in [&mut self.emb_norm, &mut self.out_norm] {
            f(&mut n.weight);
            f(&mut n.bias);
        }
        f(&mut self.timestep_emb.weight);
        for l in [&mut self.state_emb, &mut self.action_emb, &mut self.cost_emb, &mut self.return_emb] {
            f(&mut l.weight);
            f(&mut l.bias);
        }
        for b in &mut self.blocks {
            b.visit_mut(f);
        }
        for l in [&mut self.mu, &mut self.log_std, &mut self.state_pred_head, &mut self.cost_pred_head] {
            f(&mut l.weight);
            f(&mut l.bias);
        }
    }
}
