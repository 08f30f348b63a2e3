//! Batched rollouts of candidate plans through the dynamics ensemble, and the worst constraint
//! margin of each plan, under one of the [`EnsembleRule`]s.

use envs::{BoundConstraint, Transition};

use super::Dynamics;
use crate::error::{Error, Result};

/// How the look-ahead filter reads the dynamics ensemble.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EnsembleRule {
    /// Every member's prediction must keep the constraint: robust to the members' spread, and
    /// as cautious as the most cautious member.
    #[default]
    EveryMember,
    /// The members' mean prediction must keep it (the point estimate, as the one-step layer's
    /// fitted cost model is; the margin is then what covers the model's error).
    Mean,
}

impl EnsembleRule {
    /// `every-member` or `mean`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "every-member" => Ok(EnsembleRule::EveryMember),
            "mean" => Ok(EnsembleRule::Mean),
            other => Err(Error::Config(format!(
                "look-ahead ensemble rule {other:?}: expected every-member or mean"
            ))),
        }
    }

    /// The name [`EnsembleRule::parse`] reads.
    pub fn name(self) -> &'static str {
        match self {
            EnsembleRule::EveryMember => "every-member",
            EnsembleRule::Mean => "mean",
        }
    }
}

/// Buffers of one batched rollout.
#[derive(Default)]
pub(super) struct Rollout {
    states: Vec<f64>,
    next: Vec<f64>,
    /// One member's prediction, for the mean rule.
    member_next: Vec<f64>,
    actions: Vec<f64>,
    signals: Vec<f64>,
    pub(super) worst: Vec<f64>,
}

/// The constraints a rollout keeps and how it reads the ensemble.
pub(super) struct Keep<'a> {
    pub path: &'a BoundConstraint,
    pub terminal: &'a BoundConstraint,
    pub rule: EnsembleRule,
}

/// Rolls `count` plans of `h` steps out from `obs` (through every member, or through the
/// members' mean); writes the worst margin of each plan into `buf.worst`. With a `cutoff`, a
/// plan whose margin exceeds it at some step of one member is rolled no further (neither its
/// later steps nor the later members): its margin is then a lower bound, which is all a
/// safe-or-not decision needs.
#[allow(clippy::too_many_arguments)]
pub(super) fn rollout<D: Dynamics>(
    dynamics: &mut D,
    keep: &Keep,
    obs: &[f64],
    plans: &[f64],
    count: usize,
    h: usize,
    cutoff: Option<f64>,
    buf: &mut Rollout,
) -> Result<()> {
    let (d, n) = (dynamics.obs_dim(), dynamics.act_dim());
    buf.worst.clear();
    buf.worst.resize(count, f64::NEG_INFINITY);
    let (path_signals, terminal_signals) = (keep.path.num_signals(), keep.terminal.num_signals());
    buf.signals.resize(path_signals.max(terminal_signals), 0.0);
    let passes = match keep.rule {
        EnsembleRule::EveryMember => dynamics.members(),
        EnsembleRule::Mean => 1,
    };
    let mut alive: Vec<usize> = Vec::with_capacity(count);
    for m in 0..passes {
        alive.clear();
        alive.extend((0..count).filter(|&j| cutoff.is_none_or(|c| buf.worst[j] <= c)));
        buf.states.clear();
        (0..alive.len()).for_each(|_| buf.states.extend_from_slice(obs));
        for t in 0..h {
            let rows = alive.len();
            if rows == 0 {
                break;
            }
            buf.next.resize(rows * d, 0.0);
            buf.actions.resize(rows * n, 0.0);
            for (r, &j) in alive.iter().enumerate() {
                let at = &plans[(j * h + t) * n..(j * h + t + 1) * n];
                buf.actions[r * n..(r + 1) * n].copy_from_slice(at);
            }
            match keep.rule {
                EnsembleRule::EveryMember => {
                    dynamics.step_few(m, &buf.states, &buf.actions, rows, &mut buf.next)?
                }
                EnsembleRule::Mean => mean_step(dynamics, rows, buf)?,
            }
            let mut kept = 0;
            for r in 0..rows {
                let j = alive[r];
                let tr = Transition {
                    obs: &buf.states[r * d..(r + 1) * d],
                    action: &buf.actions[r * n..(r + 1) * n],
                    next_obs: &buf.next[r * d..(r + 1) * d],
                };
                let mut worst = margin_of(keep.path, &tr, &mut buf.signals[..path_signals]);
                if t + 1 == h {
                    worst = worst.max(margin_of(keep.terminal, &tr, &mut buf.signals[..terminal_signals]));
                }
                // A model that diverges is no evidence of safety.
                let worst = if worst.is_finite() { worst } else { f64::INFINITY };
                buf.worst[j] = buf.worst[j].max(worst);
                // Past the cutoff, a plan's later steps cannot make it safe again: drop its row.
                if cutoff.is_none_or(|c| buf.worst[j] <= c) {
                    alive[kept] = j;
                    buf.next.copy_within(r * d..(r + 1) * d, kept * d);
                    kept += 1;
                }
            }
            alive.truncate(kept);
            buf.next.truncate(kept * d);
            std::mem::swap(&mut buf.states, &mut buf.next);
        }
    }
    Ok(())
}

/// The members' mean next state of `rows` rows of `buf.states` and `buf.actions`, into `buf.next`.
fn mean_step<D: Dynamics>(dynamics: &mut D, rows: usize, buf: &mut Rollout) -> Result<()> {
    let members = dynamics.members();
    buf.next.iter_mut().for_each(|x| *x = 0.0);
    buf.member_next.resize(buf.next.len(), 0.0);
    for m in 0..members {
        dynamics.step_few(m, &buf.states, &buf.actions, rows, &mut buf.member_next)?;
        buf.next.iter_mut().zip(&buf.member_next).for_each(|(sum, x)| *sum += x);
    }
    let scale = 1.0 / members as f64;
    buf.next.iter_mut().for_each(|x| *x *= scale);
    Ok(())
}

/// The margin of `c` on `t`, its leaf signals written into `signals` (`c`'s count of them).
pub(super) fn margin_of(c: &BoundConstraint, t: &Transition, signals: &mut [f64]) -> f64 {
    c.signals_into(t, signals);
    c.margin_from_signals(signals)
}
