//! The predicted value of a plan: the test-time reward on each member's predicted states,
//! discounted and averaged over the members, plus a terminal value (the caller's: FB's Q of
//! its reward policy) at the members' mean final state; with the plan's worst constraint
//! margin over every member. Safe planning ranks its samples by it, and the value-ranked
//! look-ahead filter its safe corrections.

use envs::{BoundConstraint, BoundTask, Transition};

use super::{margin_of, Dynamics};
use crate::error::Result;

/// The values of `rows` final states (`rows x obs_dim`), one per row.
pub type TerminalValue<'a> = dyn FnMut(&[f64], usize) -> Result<Vec<f64>> + 'a;

/// A [`TerminalValue`] a filter can own.
pub type OwnedTerminalValue = Box<dyn FnMut(&[f64], usize) -> Result<Vec<f64>> + Send>;

/// How the value-ranked look-ahead filter scores its safe corrections (see
/// [`super::LookaheadFilter::with_ranking`]).
pub struct PlanRanking {
    /// The test-time reward on predicted transitions.
    pub reward: BoundTask,
    /// Discount of the predicted rewards and of the terminal value.
    pub gamma: f64,
    /// The value of a plan's final state.
    pub terminal_value: OwnedTerminalValue,
    /// Steps of each plan valued (1 to the filter's horizon): the reward over the first `steps`
    /// predicted transitions, then the terminal value of the state reached. The horizon values
    /// whole plans (their backups' continuations included); 1 is the one-step model value
    /// `r(s, a) + gamma V(f(s, a))` of the first action alone.
    pub steps: usize,
}

/// What one batch of rollouts gives per plan.
pub(super) struct Scored {
    /// The largest margin over the members and steps (positive: violated; infinite where a
    /// prediction or reward is not finite).
    pub worst: Vec<f64>,
    /// The predicted discounted return plus the discounted terminal value.
    pub value: Vec<f64>,
}

/// What a scoring rollout keeps and scores with.
pub(super) struct Scoring<'a> {
    pub path: &'a BoundConstraint,
    pub terminal: &'a BoundConstraint,
    pub reward: &'a BoundTask,
    pub gamma: f64,
}

/// Rolls `count` plans of `h` steps (`count x h x n`) out from `obs` through every member; see
/// the module.
pub(super) fn score_plans<D: Dynamics>(
    dynamics: &mut D,
    scoring: &Scoring,
    obs: &[f64],
    plans: &[f64],
    count: usize,
    h: usize,
    terminal_value: &mut TerminalValue,
) -> Result<Scored> {
    let (d, n) = (dynamics.obs_dim(), dynamics.act_dim());
    let members = dynamics.members();
    let mut out = Scored { worst: vec![f64::NEG_INFINITY; count], value: vec![0.0; count] };
    let (path_signals, terminal_signals) = (scoring.path.num_signals(), scoring.terminal.num_signals());
    let mut signals = vec![0.0; path_signals.max(terminal_signals)];
    let (mut states, mut next, mut actions) = (Vec::new(), vec![0.0; count * d], vec![0.0; count * n]);
    let (mut final_mean, mut last_discount) = (vec![0.0; count * d], 1.0);
    for m in 0..members {
        states.clear();
        (0..count).for_each(|_| states.extend_from_slice(obs));
        let mut discount = 1.0;
        for t in 0..h {
            for j in 0..count {
                actions[j * n..(j + 1) * n].copy_from_slice(&plans[(j * h + t) * n..(j * h + t + 1) * n]);
            }
            dynamics.step(m, &states, &actions, count, &mut next)?;
            for j in 0..count {
                let tr = Transition {
                    obs: &states[j * d..(j + 1) * d],
                    action: &actions[j * n..(j + 1) * n],
                    next_obs: &next[j * d..(j + 1) * d],
                };
                let mut worst = margin_of(scoring.path, &tr, &mut signals[..path_signals]);
                if t + 1 == h {
                    worst = worst.max(margin_of(scoring.terminal, &tr, &mut signals[..terminal_signals]));
                }
                let r = scoring.reward.eval(&tr);
                let ok = worst.is_finite() && r.is_finite();
                out.worst[j] = out.worst[j].max(if ok { worst } else { f64::INFINITY });
                out.value[j] += discount * if ok { r } else { 0.0 } / members as f64;
            }
            discount *= scoring.gamma;
            std::mem::swap(&mut states, &mut next);
        }
        for (f, s) in final_mean.iter_mut().zip(&states) {
            *f += s / members as f64;
        }
        last_discount = discount;
    }
    // One terminal evaluation per batch, at the members' mean final state: a third of the
    // cost of one per member (on BallRun's own task nR 0.253 against 0.252 per member).
    let values = terminal_value(&final_mean, count)?;
    for j in 0..count {
        let v = values.get(j).copied().unwrap_or(0.0);
        out.value[j] += last_discount * if v.is_finite() { v } else { 0.0 };
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use envs::TaskFn;

    use super::super::tests::{filter, positions, spec, DT, WALL};
    use super::*;
    use crate::SafetyFilter;

    /// On the exact double integrator heading for the wall, the plain filter applies the
    /// nearest safe correction of full throttle (a mild brake); ranked by a terminal value that
    /// prefers ending far from the wall it applies full braking instead, whose plan is safe on
    /// every exact state. A safe proposal is applied as it is either way.
    #[test]
    fn a_ranked_filter_applies_the_most_valuable_safe_plan_and_keeps_a_safe_proposal() {
        let (obs, margin, h) = ([0.3, 1.0], 0.01, 15);
        let nearest = filter(h, margin).filter(&obs, &[1.0]).unwrap();
        assert!(nearest.intervened && nearest.feasible);
        let rows_seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = rows_seen.clone();
        let far_from_the_wall = move |states: &[f64], rows: usize| -> crate::Result<Vec<f64>> {
            seen.lock().unwrap().push(rows);
            Ok((0..rows).map(|r| -states[r * 2]).collect())
        };
        let ranking = PlanRanking {
            reward: TaskFn::Constant { value: 0.0 }.bind(&spec()).unwrap(),
            gamma: 1.0,
            terminal_value: Box::new(far_from_the_wall),
            steps: h,
        };
        let mut ranked = filter(h, margin).with_ranking(ranking).unwrap();
        let out = ranked.filter(&obs, &[1.0]).unwrap();
        assert!(out.intervened && out.feasible);
        assert_eq!(out.action, vec![-1.0], "nearest correction {:?}", nearest.action);
        assert!(nearest.action[0] > -0.5, "the plain filter brakes mildly: {:?}", nearest.action);
        let plan = ranked.last_plan().to_vec();
        let worst = positions(obs[0], obs[1], &plan).into_iter().fold(f64::NEG_INFINITY, f64::max);
        assert!(worst <= WALL - margin + 1e-9, "the ranked plan reaches {worst}");
        // The nearest correction and every safe backup were scored in one batch.
        assert!(rows_seen.lock().unwrap().iter().any(|&r| r > 1), "{:?}", rows_seen.lock().unwrap());
        // Far from the wall the proposal is safe and applied unchanged, with no scoring.
        rows_seen.lock().unwrap().clear();
        let out = ranked.filter(&[-2.0, 0.0], &[1.0]).unwrap();
        assert!(!out.intervened && out.action == vec![1.0]);
        assert!(rows_seen.lock().unwrap().is_empty());
    }

    /// Valued over one step, the terminal value is asked about the states one step ahead (within
    /// one step's reach of the start), and the choice is the same full brake; a number of steps
    /// outside `1..=horizon` is refused.
    #[test]
    fn a_one_step_ranking_values_the_state_after_the_first_action() {
        let (obs, margin, h) = ([0.3, 1.0], 0.01, 15);
        let states_seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = states_seen.clone();
        let far_from_the_wall = move |states: &[f64], rows: usize| -> crate::Result<Vec<f64>> {
            seen.lock().unwrap().extend((0..rows).map(|r| states[r * 2]));
            Ok((0..rows).map(|r| -states[r * 2]).collect())
        };
        let ranking = |steps: usize, value: OwnedTerminalValue| PlanRanking {
            reward: TaskFn::Constant { value: 0.0 }.bind(&spec()).unwrap(),
            gamma: 1.0,
            terminal_value: value,
            steps,
        };
        let mut ranked = filter(h, margin).with_ranking(ranking(1, Box::new(far_from_the_wall))).unwrap();
        let out = ranked.filter(&obs, &[1.0]).unwrap();
        assert!(out.intervened && out.feasible);
        assert_eq!(out.action, vec![-1.0]);
        let seen = states_seen.lock().unwrap();
        let coast = obs[0] + DT * obs[1];
        assert!(seen.len() > 1);
        assert!(seen.iter().all(|p| (p - coast).abs() <= 0.5 * DT * DT + 1e-12), "{seen:?}");
        for steps in [0, h + 1] {
            let zero = Box::new(|_: &[f64], rows: usize| Ok(vec![0.0; rows]));
            let err = filter(h, margin).with_ranking(ranking(steps, zero)).err().expect("refused");
            assert!(err.to_string().contains("value steps"), "{err}");
        }
    }
}
