//! One FB gradient update (Touati & Ollivier 2021; the measure loss, the orthonormality
//! penalty, TD3-smoothed targets, the actor on min(Q1, Q2)) with the training objective's term
//! ([`crate::objective`]) added to it.

use nn::matmul;
use nn::optim::{clip_grad_value, Adam};
use nn::Module;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::{FbConfig, HeadAggregation};
use crate::error::{Error, Result};
use crate::loss::{dot, measure_loss, ortho_loss};
use crate::metrics::orth_linf;
pub use crate::metrics::Metrics;
use crate::model::{FbModel, ObsNorm};
use crate::nets::{BackwardNet, ForwardNet};
use crate::objective::{CandidateInputs, Objective};

/// The networks, targets, optimisers and buffers of FB training.
#[derive(Debug)]
pub struct FbTrainer {
    /// The model being trained.
    pub model: FbModel,
    pub(crate) f_target: ForwardNet,
    pub(crate) b_target: BackwardNet,
    pub(crate) opt_f: Adam,
    pub(crate) opt_b: Adam,
    pub(crate) opt_actor: Adam,
    /// The objective's term (and its state: VC-FB's multiplier).
    pub(crate) objective: Box<dyn Objective>,
    pub(crate) step: u64,
    rng: ChaCha8Rng,
    buf: Buffers,
}

#[derive(Clone, Debug, Default)]
struct Buffers {
    s: Vec<f32>,
    s2: Vec<f32>,
    mix: Vec<f32>,
    z: Vec<f32>,
    a_next: Vec<f32>,
    f_bar: Vec<f32>,
    b_bar: Vec<f32>,
    m_tmp: Vec<f32>,
    m_bar: Vec<f32>,
    discount: Vec<f32>,
    rows_act: Vec<f32>,
    f: Vec<f32>,
    b: Vec<f32>,
    m: Vec<f32>,
    dm: Vec<f32>,
    d_f: Vec<f32>,
    d_b: Vec<f32>,
    a_pi: Vec<f32>,
    d_mu: Vec<f32>,
}

/// TD3-style smoothing: `clamp(mu + clip(sigma eps, -c, c), lo, hi)` in place.
pub(crate) fn add_clipped_noise(
    rng: &mut ChaCha8Rng,
    a: &mut [f32],
    sigma: f32,
    clip: f32,
    lo: f32,
    hi: f32,
) {
    for v in a.iter_mut() {
        let eps: f32 = rng.sample(StandardNormal);
        *v = (*v + (sigma * eps).clamp(-clip, clip)).clamp(lo, hi);
    }
}

impl FbTrainer {
    /// A trainer for a new model.
    pub fn new(config: FbConfig, obs_dim: usize, act_dim: usize, norm: Option<ObsNorm>) -> Result<Self> {
        let model = FbModel::new(config, obs_dim, act_dim, norm)?;
        Ok(Self::from_model(model))
    }

    /// A trainer for a model fitted to `data` (widths and, when configured, normalisation from
    /// its observation statistics). Actions must lie in [-1, 1], the range of the tanh actor.
    pub fn for_dataset(config: FbConfig, data: &datasets::Dataset) -> Result<Self> {
        if let Some(i) = data.actions().iter().position(|a| !(-1.0..=1.0).contains(a)) {
            return Err(Error::Config(format!(
                "dataset action {} of row {} is {}, outside the [-1, 1] range of the tanh actor",
                i % data.act_dim(),
                i / data.act_dim(),
                data.actions()[i]
            )));
        }
        let norm = config.normalize_obs.then(|| ObsNorm::from_stats(&data.obs_stats()));
        Self::new(config, data.obs_dim(), data.act_dim(), norm)
    }

    pub(crate) fn from_model(model: FbModel) -> Self {
        let c = &model.config;
        let seed = c.seed;
        let (opt_f, opt_b, opt_actor) = (Adam::new(c.lr_fb), Adam::new(c.lr_fb), Adam::new(c.lr_actor));
        let objective = c.objective.build();
        FbTrainer {
            f_target: model.forward.clone(),
            b_target: model.backward.clone(),
            model,
            opt_f,
            opt_b,
            opt_actor,
            objective,
            step: 0,
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x005e_edfb),
            buf: Buffers::default(),
        }
    }

    /// Number of updates done.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Re-seeds the update's random stream (after a resume: seeded from the seed and the step).
    pub(crate) fn reseed(&mut self) {
        self.rng = ChaCha8Rng::seed_from_u64(
            self.model.config.seed ^ 0x005e_edfb ^ self.step.wrapping_mul(0x9e37_79b9),
        );
    }

    /// The current weight of the objective's term (VC-FB's alpha; 0 for plain FB).
    pub fn alpha(&self) -> f32 {
        self.objective.alpha()
    }

    /// The training objective.
    pub fn objective(&self) -> &dyn Objective {
        self.objective.as_ref()
    }

    /// One gradient update from a sampled batch and `batch.size` dataset states for z mixing
    /// (`states`, `N x obs_dim`).
    pub fn update(&mut self, batch: &datasets::Batch, states: &[f32]) -> Result<Metrics> {
        let cfg = &self.model.config;
        let n = cfg.batch;
        let (o, a) = (self.model.obs_dim, self.model.act_dim);
        if batch.size != n || states.len() != n * o || batch.obs.len() != n * o || batch.action.len() != n * a
        {
            return Err(Error::Shape { what: "training batch", expected: n, found: batch.size });
        }
        self.step += 1;
        let _span = tracing::trace_span!("fb_update", step = self.step).entered();
        let mut buffers = std::mem::take(&mut self.buf);
        let result = self.update_with(batch, states, &mut buffers);
        self.buf = buffers;
        result
    }

    fn update_with(&mut self, batch: &datasets::Batch, states: &[f32], b: &mut Buffers) -> Result<Metrics> {
        let cfg = self.model.config.clone();
        let (n, d) = (cfg.batch, cfg.z_dim);
        let a = self.model.act_dim;
        FbModel::normalise(&self.model.norm, &batch.obs, &mut b.s);
        FbModel::normalise(&self.model.norm, &batch.next_obs, &mut b.s2);
        FbModel::normalise(&self.model.norm, states, &mut b.mix);

        // z: the sqrt(d) sphere, or (with probability z_mix_ratio) the normalised B of a
        // dataset state under the online B, without gradient.
        let b_mix = self.model.backward.forward(&b.mix, n)?;
        b.z.resize(n * d, 0.0);
        let radius = (d as f32).sqrt();
        for (row, bm) in b.z.chunks_exact_mut(d).zip(b_mix.chunks_exact(d)) {
            if self.rng.random::<f32>() < cfg.z_mix_ratio {
                row.copy_from_slice(bm);
            } else {
                row.iter_mut().for_each(|v| *v = self.rng.sample(StandardNormal));
                let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
                row.iter_mut().for_each(|v| *v *= radius / norm);
            }
        }

        // Target measure: M_bar = agg_k F_bar_k(s', a', z) B_bar(s')^T with a' ~ pi(s', z) + noise.
        b.a_next.clear();
        b.a_next.extend_from_slice(self.model.actor.forward(&b.s2, &b.z, n)?);
        add_clipped_noise(
            &mut self.rng,
            &mut b.a_next,
            cfg.policy_noise,
            cfg.noise_clip,
            -1.0 + 1e-6,
            1.0 - 1e-6,
        );
        b.f_bar.clear();
        b.f_bar.extend_from_slice(self.f_target.forward(&b.s2, &b.a_next, &b.z, n)?);
        b.b_bar.clear();
        b.b_bar.extend_from_slice(self.b_target.forward(&b.s2, n)?);
        b.m_bar.resize(n * n, 0.0);
        b.m_tmp.resize(n * n, 0.0);
        matmul::a_bt(&mut b.m_bar, &b.f_bar[..n * d], &b.b_bar, n, d, n, false);
        matmul::a_bt(&mut b.m_tmp, &b.f_bar[n * d..], &b.b_bar, n, d, n, false);
        for (x, y) in b.m_bar.iter_mut().zip(&b.m_tmp) {
            *x = match cfg.target_aggregation {
                HeadAggregation::Min => x.min(*y),
                HeadAggregation::Mean => 0.5 * (*x + y),
            };
        }
        b.discount.clear();
        b.discount.extend(batch.discount.iter().map(|g| g * cfg.gamma));

        // Online rows: the batch, then the objective's candidate actions, candidate-major.
        let k_cand = self.objective.candidates_per_row();
        let rows = n * (1 + k_cand);
        b.rows_act.clear();
        b.rows_act.extend_from_slice(&batch.action);
        if k_cand > 0 {
            let inputs = CandidateInputs {
                s: &b.s,
                s2: &b.s2,
                z: &b.z,
                n,
                act_dim: a,
                actor: &mut self.model.actor,
                rng: &mut self.rng,
                noise: (cfg.policy_noise, cfg.noise_clip),
            };
            self.objective.candidate_actions(inputs, &mut b.rows_act)?;
        }
        b.f.clear();
        // The candidates share the batch's (s, z): F embeds them once.
        b.f.extend_from_slice(self.model.forward.forward_tiled(&b.s, &b.rows_act, &b.z, n, 1 + k_cand)?);
        b.b.clear();
        b.b.extend_from_slice(self.model.backward.forward(&b.s2, n)?);

        // Measure loss per head, then the orthonormality penalty on B.
        let mut m = Metrics { step: self.step, alpha: self.alpha(), ..Metrics::default() };
        b.d_f.clear();
        b.d_f.resize(2 * rows * d, 0.0);
        b.d_b.clear();
        b.d_b.resize(n * d, 0.0);
        b.m.resize(n * n, 0.0);
        for k in 0..2 {
            let f_k = &b.f[k * rows * d..k * rows * d + n * d];
            matmul::a_bt(&mut b.m, f_k, &b.b, n, d, n, false);
            b.dm.clear();
            b.dm.resize(n * n, 0.0);
            let (off, diag) = measure_loss(&b.m, &b.m_bar, &b.discount, n, &mut b.dm);
            m.fb_offdiag += off;
            m.fb_diag += diag;
            matmul::a_b(&mut b.d_f[k * rows * d..k * rows * d + n * d], &b.dm, &b.b, n, n, d, true);
            matmul::at_b(&mut b.d_b, &b.dm, f_k, n, n, d, true);
        }
        matmul::a_bt(&mut b.m, &b.b, &b.b, n, d, n, false);
        b.dm.clear();
        b.dm.resize(n * n, 0.0);
        m.ortho = ortho_loss(&b.m, n, cfg.ortho_coef, &mut b.dm);
        m.orth_linf = orth_linf(&b.b, n, d);
        // C = B B^T is symmetric, so dL/dB = (dC + dC^T) B = 2 dC B.
        b.dm.iter_mut().for_each(|v| *v *= 2.0);
        matmul::a_b(&mut b.d_b, &b.dm, &b.b, n, n, d, true);

        let term = self.objective.add_term(&b.f, &b.z, n, d, &mut b.d_f, self.step);
        if k_cand > 0 {
            m.alpha = term.alpha;
            m.vc_penalty = term.value;
        }
        for (what, value) in [("fb_offdiag", m.fb_offdiag), ("fb_diag", m.fb_diag), ("ortho", m.ortho)] {
            if !value.is_finite() {
                return Err(Error::Diverged { step: self.step, what, value });
            }
        }

        // One Adam step on F and B.
        self.model.forward.zero_grad();
        self.model.backward.zero_grad();
        self.model.forward.backward(&b.d_f)?;
        self.model.backward.backward(&b.d_b)?;
        if let Some(c) = cfg.grad_clip_value {
            clip_grad_value(&mut self.model.forward.params_mut(), c);
            clip_grad_value(&mut self.model.backward.params_mut(), c);
        }
        self.opt_f.step_module(&mut self.model.forward);
        self.opt_b.step_module(&mut self.model.backward);

        let (q_mean, actor_loss) = self.actor_update(b)?;
        m.q_mean = q_mean;
        m.actor_loss = actor_loss;

        self.f_target.polyak_from(&self.model.forward, cfg.tau);
        self.b_target.polyak_from(&self.model.backward, cfg.tau);
        Ok(m)
    }

    /// The actor step on the batch's s and z in `b`: maximise agg_k F_k(s, pi(s, z) + noise, z)^T z
    /// with F held fixed (its parameters get no gradient). Returns (mean Q, actor loss).
    fn actor_update(&mut self, b: &mut Buffers) -> Result<(f32, f32)> {
        let cfg = self.model.config.clone();
        let (n, d) = (cfg.batch, cfg.z_dim);
        b.a_pi.clear();
        b.a_pi.extend_from_slice(self.model.actor.forward(&b.s, &b.z, n)?);
        // Straight-through clamp: the gradient passes to mu unchanged.
        add_clipped_noise(&mut self.rng, &mut b.a_pi, cfg.policy_noise, cfg.noise_clip, -1.0, 1.0);
        let f_pi = self.model.forward.forward(&b.s, &b.a_pi, &b.z, n)?;
        b.d_f.clear();
        b.d_f.resize(2 * n * d, 0.0);
        let mut q_sum = 0.0f64;
        for i in 0..n {
            let zi = &b.z[i * d..(i + 1) * d];
            let q1 = dot(&f_pi[i * d..(i + 1) * d], zi);
            let q2 = dot(&f_pi[(n + i) * d..(n + i + 1) * d], zi);
            let (q, w1, w2) = match cfg.actor_aggregation {
                HeadAggregation::Min if q1 <= q2 => (q1, 1.0, 0.0),
                HeadAggregation::Min => (q2, 0.0, 1.0),
                HeadAggregation::Mean => (0.5 * (q1 + q2), 0.5, 0.5),
            };
            q_sum += f64::from(q);
            let scale = -1.0 / n as f32;
            for (j, zv) in zi.iter().enumerate() {
                b.d_f[i * d + j] = scale * w1 * zv;
                b.d_f[(n + i) * d + j] = scale * w2 * zv;
            }
        }
        let q_mean = (q_sum / n as f64) as f32;
        b.d_mu.clear();
        b.d_mu.extend_from_slice(self.model.forward.backward_action(&b.d_f)?);
        self.model.actor.zero_grad();
        self.model.actor.backward(&b.d_mu)?;
        if let Some(c) = cfg.grad_clip_value {
            clip_grad_value(&mut self.model.actor.params_mut(), c);
        }
        self.opt_actor.step_module(&mut self.model.actor);

        Ok((q_mean, -q_mean))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nn::Module;

    #[test]
    fn the_actor_step_leaves_f_untouched() {
        let mut t = FbTrainer::new(FbConfig { batch: 16, ..FbConfig::tiny() }, 3, 2, None).unwrap();
        let batch = datasets::Batch {
            size: 16,
            indices: vec![0; 16],
            obs: (0..48).map(|i| (i as f32 * 0.1).sin()).collect(),
            action: (0..32).map(|i| (i as f32 * 0.3).cos()).collect(),
            next_obs: (0..48).map(|i| (i as f32 * 0.2).cos()).collect(),
            reward: vec![0.0; 16],
            cost: vec![0.0; 16],
            discount: vec![1.0; 16],
        };
        let states: Vec<f32> = (0..48).map(|i| (i as f32 * 0.7).sin()).collect();
        t.update(&batch, &states).unwrap();
        let f_state = |t: &FbTrainer| -> Vec<(Vec<f32>, Vec<f32>)> {
            t.model.forward.params().iter().map(|p| (p.value.clone(), p.grad.clone())).collect()
        };
        let actor_before: Vec<Vec<f32>> = t.model.actor.params().iter().map(|p| p.value.clone()).collect();
        let before = f_state(&t);
        let mut b = std::mem::take(&mut t.buf);
        t.actor_update(&mut b).unwrap();
        assert_eq!(f_state(&t), before, "F's parameters or gradients changed in the actor step");
        let actor_after: Vec<Vec<f32>> = t.model.actor.params().iter().map(|p| p.value.clone()).collect();
        assert_ne!(actor_after, actor_before, "the actor did not move");
    }
}
