//! TRPO-Lagrangian's policy step, as FSRL's `TRPOLagrangian.learn` takes it: the surrogate
//! `L = (mean(-ratio A_r) + lambda mean(ratio A_c)) / (1 + lambda)`, its gradient `g`, the
//! natural direction `d = -F^-1 g` by 10 conjugate-gradient steps on exact Fisher-vector
//! products (damping 0.1), the largest step `sqrt(2 delta / d'Fd)` on the KL ellipsoid, and a
//! backtracking line search (x0.8, 10 tries) accepting the first step with
//! `KL(old || new) < delta` and a lower surrogate. As in FSRL, when every try fails the last
//! (smallest) step is kept. The critics then take `critic_iters` Adam steps.

use crate::agent::{Agent, Prepared};
use crate::error::{Error, Result};

/// What one TRPO step did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrpoStep {
    /// Surrogate before the step.
    pub loss: f64,
    /// KL of the accepted step.
    pub kl: f64,
    /// Backtracks taken (10 = the search failed).
    pub backtracks: usize,
    /// Step length along the natural direction.
    pub step_size: f64,
}

/// TRPO's constants (FSRL's defaults).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrpoParams {
    /// KL bound `delta` (0.001).
    pub target_kl: f64,
    /// Line-search shrink factor (0.8).
    pub backtrack_coeff: f64,
    /// Line-search tries (10).
    pub max_backtracks: usize,
    /// Conjugate-gradient iterations (10).
    pub cg_iters: usize,
    /// Damping added to the Fisher matrix (0.1).
    pub damping: f32,
}

impl Default for TrpoParams {
    fn default() -> Self {
        Self { target_kl: 0.001, backtrack_coeff: 0.8, max_backtracks: 10, cg_iters: 10, damping: 0.1 }
    }
}

/// The surrogate at the policy's last forward and, with `grad`, the per-row gradient of the
/// surrogate with respect to each log-probability.
pub fn surrogate(agent: &Agent, b: &Prepared, grad: Option<&mut Vec<f64>>) -> f64 {
    let mut logp = vec![0.0; b.rows];
    agent.policy.log_prob(&b.actions, &mut logp);
    let lambda = agent.lagrangian.lambda();
    let scale = agent.lagrangian.rescaling();
    let n = b.rows as f64;
    let mut loss = 0.0;
    let mut g = grad;
    if let Some(g) = g.as_deref_mut() {
        g.resize(b.rows, 0.0);
    }
    for i in 0..b.rows {
        let ratio = (logp[i] - b.logp_old[i]).exp();
        let w = scale * (-b.adv_reward[i] + lambda * b.adv_cost[i]);
        loss += ratio * w / n;
        if let Some(g) = g.as_deref_mut() {
            g[i] = ratio * w / n;
        }
    }
    loss
}

/// A damped Fisher-vector product `v -> (F + damping I) v`, written into its second argument.
pub type Fvp<'a> = dyn FnMut(&[f64], &mut Vec<f64>) -> Result<()> + 'a;

/// Conjugate gradients for `F x = b` from `x = 0` (FSRL's `_conjugate_gradients`, residual
/// tolerance 1e-10), with `fvp` the damped Fisher-vector product.
pub fn conjugate_gradients(b: &[f64], iters: usize, fvp: &mut Fvp<'_>) -> Result<Vec<f64>> {
    let mut x = vec![0.0; b.len()];
    let mut r = b.to_vec();
    let mut p = b.to_vec();
    let mut z = Vec::new();
    let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut rdotr = dot(&r, &r);
    for _ in 0..iters {
        fvp(&p, &mut z)?;
        let alpha = rdotr / dot(&p, &z);
        for i in 0..x.len() {
            x[i] += alpha * p[i];
            r[i] -= alpha * z[i];
        }
        let new_rdotr = dot(&r, &r);
        if new_rdotr < 1e-10 {
            break;
        }
        let beta = new_rdotr / rdotr;
        for i in 0..p.len() {
            p[i] = r[i] + beta * p[i];
        }
        rdotr = new_rdotr;
    }
    Ok(x)
}

/// The damped Fisher-vector product at the policy's last forward, in f64.
fn fvp_f64(agent: &mut Agent, damping: f32, v: &[f64], out: &mut Vec<f64>) -> Result<()> {
    let v32: Vec<f32> = v.iter().map(|&x| x as f32).collect();
    let (mut o32, mut scratch) = (Vec::new(), Vec::new());
    agent.policy.fisher_vector(&v32, damping, &mut o32, &mut scratch)?;
    out.clear();
    out.extend(o32.iter().map(|&x| f64::from(x)));
    Ok(())
}

/// The natural-gradient direction `-F^-1 g` and the gradient `g` of the surrogate at the
/// current policy (a forward on the batch first).
pub fn natural_direction(
    agent: &mut Agent,
    b: &Prepared,
    p: &TrpoParams,
) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    agent.policy.forward(&b.obs, b.rows)?;
    let mut d_logp = Vec::new();
    let loss = surrogate(agent, b, Some(&mut d_logp));
    agent.policy.zero_grad();
    let mut scratch = Vec::new();
    agent.policy.backward_log_prob(&b.actions, &d_logp, &mut scratch)?;
    let mut g32 = Vec::new();
    agent.policy.flat_grads(&mut g32);
    let g: Vec<f64> = g32.iter().map(|&x| f64::from(x)).collect();
    let damping = p.damping;
    let x = conjugate_gradients(&g, p.cg_iters, &mut |v, out| fvp_f64(agent, damping, v, out))?;
    Ok((x.iter().map(|v| -v).collect(), g, loss))
}

/// One TRPO policy step on the batch (FSRL's learn loop body, without the critics).
pub fn policy_step(agent: &mut Agent, b: &Prepared, p: &TrpoParams) -> Result<TrpoStep> {
    let (dir, _g, loss) = natural_direction(agent, b, p)?;
    let old_mean = agent.policy.mean.clone();
    let old_log_std = agent.policy.log_std.value.clone();
    let mut fd = Vec::new();
    fvp_f64(agent, p.damping, &dir, &mut fd)?;
    let shs: f64 = dir.iter().zip(&fd).map(|(a, b)| a * b).sum();
    let mut step = (2.0 * p.target_kl / shs).sqrt();
    if !step.is_finite() {
        return Err(Error::NonFinite("the TRPO step size"));
    }
    let mut flat = Vec::new();
    agent.policy.flat_params(&mut flat);
    let mut trial = flat.clone();
    let mut out = TrpoStep { loss, ..Default::default() };
    for i in 0..p.max_backtracks {
        for k in 0..flat.len() {
            trial[k] = (f64::from(flat[k]) + step * dir[k]) as f32;
        }
        agent.policy.set_flat_params(&trial);
        agent.policy.forward(&b.obs, b.rows)?;
        let new_loss = surrogate(agent, b, None);
        let kl = agent.policy.kl_from(&old_mean, &old_log_std);
        out.kl = kl;
        out.backtracks = i;
        if kl < p.target_kl && new_loss < loss {
            out.step_size = step;
            return Ok(out);
        }
        if i + 1 < p.max_backtracks {
            step *= p.backtrack_coeff;
        }
    }
    out.backtracks = p.max_backtracks;
    out.step_size = 0.0;
    Ok(out)
}
