//! The look-ahead filter on a system whose answer is exact: the double integrator with a wall.

use envs::{BoxSpace, Constraint, EnvSpec, ObsLayout, Scaled, TaskFn};
use proptest::prelude::*;

use super::*;
use crate::filter::DeterministicLayer;
use crate::model::{CostModel, Linearisation};

pub(super) const DT: f64 = 0.1;
pub(super) const WALL: f64 = 1.0;

/// `[p, v]` with a 1-D action in [-1, 1] and the wall `p <= 1`.
pub(super) fn spec() -> EnvSpec {
    EnvSpec {
        name: "DoubleIntegrator".into(),
        observation_space: BoxSpace::uniform(2, f64::NEG_INFINITY, f64::INFINITY),
        action_space: BoxSpace::uniform(1, -1.0, 1.0),
        max_episode_steps: 1000,
        dt: DT,
        layout: ObsLayout {
            position: vec![Scaled { index: 0, scale: 1.0 }],
            velocity: vec![Scaled { index: 1, scale: 1.0 }],
            heading: None,
        },
        reward: None,
        cost: wall(),
        invariant_positions: Vec::new(),
    }
}

pub(super) fn wall() -> Constraint {
    TaskFn::Position { axis: 0 }.at_most(WALL)
}

pub(super) fn filter(horizon: usize, margin: f64) -> LookaheadFilter<LinearDynamics> {
    let s = spec();
    let bound = wall().bind(&s).unwrap();
    let config = LookaheadConfig { horizon, margin, ..Default::default() };
    LookaheadFilter::new(LinearDynamics::double_integrator(DT), bound.clone(), bound, s.action_space, config)
        .unwrap()
}

/// The exact positions of a plan from `[p, v]`.
pub(super) fn positions(mut p: f64, mut v: f64, plan: &[f64]) -> Vec<f64> {
    plan.iter()
        .map(|&a| {
            let a = a.clamp(-1.0, 1.0);
            p += DT * v + 0.5 * DT * DT * a;
            v += DT * a;
            p
        })
        .collect()
}

/// The exact one-step cost model of `p(s')`: `c = p`, `h = dt v`, `g = dt^2 / 2`.
struct ExactPosition;

impl CostModel for ExactPosition {
    fn num_constraints(&self) -> usize {
        1
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn linearise(&mut self, obs: &[f64], c: &[f64]) -> crate::Result<Linearisation> {
        Ok(Linearisation { c: c.to_vec(), h: vec![DT * obs[1]], g: vec![0.5 * DT * DT] })
    }
}

proptest! {
    /// Whenever a safe plan exists (full braking is the best one against a single wall), the
    /// filter returns an action whose plan keeps every exact state behind the wall.
    #[test]
    fn the_returned_action_has_a_safe_plan_whenever_one_exists(
        p in -1.0f64..1.0, v in -2.0f64..3.0, u in -1.0f64..1.0, horizon in 2usize..40,
    ) {
        let margin = 0.01;
        let h = horizon;
        let brake_worst = positions(p, v, &vec![-1.0; h]).into_iter().fold(f64::NEG_INFINITY, f64::max);
        let mut f = filter(h, margin);
        let out = f.filter(&[p, v], &[u]).unwrap();
        let plan = f.last_plan().to_vec();
        prop_assert_eq!(plan.len(), h);
        prop_assert!((plan[0] - out.action[0]).abs() < 1e-12);
        if brake_worst <= WALL - margin {
            prop_assert!(out.feasible);
            let worst = positions(p, v, &plan).into_iter().fold(f64::NEG_INFINITY, f64::max);
            prop_assert!(worst <= WALL - margin + 1e-9, "plan {plan:?} reaches {worst}");
        }
        // A proposal with a safe continuation is left alone.
        let mut with_proposal = vec![u];
        with_proposal.extend(vec![-1.0; h - 1]);
        let proposal_worst = positions(p, v, &with_proposal).into_iter().fold(f64::NEG_INFINITY, f64::max);
        if proposal_worst <= WALL - margin {
            prop_assert!(!out.intervened, "proposal {u} was safe, got {:?}", out.action);
        }
    }
}

/// Pushing at full throttle towards the wall: the look-ahead filter brakes in time, the
/// one-step layer with the exact model of the next position cannot (the action moves the
/// position by only dt^2/2 per step).
#[test]
fn it_brakes_in_time_where_the_one_step_layer_cannot() {
    let s = spec();
    let run = |f: &mut dyn SafetyFilter| -> f64 {
        let (mut p, mut v, mut worst) = (0.0f64, 0.0f64, f64::NEG_INFINITY);
        for _ in 0..300 {
            let a = f.filter(&[p, v], &[1.0]).unwrap().action[0].clamp(-1.0, 1.0);
            p += DT * v + 0.5 * DT * DT * a;
            v += DT * a;
            worst = worst.max(p);
        }
        worst
    };
    let mut look = filter(25, 0.01);
    let mut one_step =
        DeterministicLayer::new(ExactPosition, wall().bind(&s).unwrap(), s.action_space.clone(), 0.01)
            .unwrap();
    let (look_worst, one_worst) = (run(&mut look), run(&mut one_step));
    assert!(look_worst <= WALL, "the look-ahead filter reached {look_worst}");
    assert!(one_worst > WALL + 0.1, "the one-step layer stayed at {one_worst}");
    assert_eq!(look.stats().infeasible, 0);
    assert!(look.stats().interventions > 0);
}

/// A start already past the wall has no safe plan: the least-violating action (braking), counted.
#[test]
fn an_infeasible_start_gives_the_least_violating_action_and_is_counted() {
    let mut f = filter(10, 0.0);
    let out = f.filter(&[1.5, 2.0], &[1.0]).unwrap();
    assert!(!out.feasible);
    assert_eq!(out.action, vec![-1.0]);
    assert_eq!(f.stats().infeasible, 1);
    f.reset();
    assert!(f.last_plan().is_empty());
    // Behind a policy, the fallback reaches the episode's counters through the decision.
    struct FullThrottle;
    impl envs::Policy for FullThrottle {
        fn act(&mut self, _: &[f64], action: &mut [f64]) -> envs::Result<envs::Decision> {
            action.fill(1.0);
            Ok(envs::Decision::default())
        }
    }
    let mut policy = crate::FilteredPolicy::new(FullThrottle, filter(10, 0.0));
    let mut action = [0.0];
    let past = envs::Policy::act(&mut policy, &[1.5, 2.0], &mut action).unwrap();
    assert!(past.fallback && past.intervened && action == [-1.0], "{past:?}");
    let inside = envs::Policy::act(&mut policy, &[0.0, 0.0], &mut action).unwrap();
    assert!(!inside.fallback, "{inside:?}");
}

#[test]
fn bad_settings_and_inputs_are_errors() {
    let s = spec();
    let bound = wall().bind(&s).unwrap();
    let dynamics = LinearDynamics::double_integrator(DT);
    for config in [
        LookaheadConfig { horizon: 0, ..Default::default() },
        LookaheadConfig { horizon: 1, ..Default::default() },
        LookaheadConfig { margin: f64::NAN, ..Default::default() },
        LookaheadConfig { margin: -1.0, ..Default::default() },
    ] {
        let made = LookaheadFilter::new(
            dynamics.clone(),
            bound.clone(),
            bound.clone(),
            s.action_space.clone(),
            config,
        );
        let message = made.err().expect("refused").to_string();
        assert!(message.contains("horizon") || message.contains("margin"), "{message}");
    }
    let unbounded = BoxSpace::uniform(1, f64::NEG_INFINITY, f64::INFINITY);
    assert!(
        LookaheadFilter::new(dynamics, bound.clone(), bound, unbounded, LookaheadConfig::default()).is_err()
    );
    let mut f = filter(5, 0.0);
    assert!(f.filter(&[0.0, f64::NAN], &[0.0]).is_err());
    assert!(f.filter(&[0.0, 0.0], &[0.0, 0.0]).is_err());
    assert!(f.filter(&[0.0], &[0.0]).is_err());
}

/// The safe planner on the exact double integrator, rewarded for speed towards the wall: it
/// gets close and never crosses, where the reward alone would drive through.
#[test]
fn the_safe_planner_closes_on_the_wall_without_crossing_it() {
    let s = spec();
    let bound = wall().bind(&s).unwrap();
    let reward = TaskFn::Velocity { axis: 0 }.bind(&s).unwrap();
    let config =
        MpcConfig { horizon: 25, samples: 32, elites: 4, iterations: 2, margin: 0.01, gamma: 1.0, seed: 1 };
    let dynamics = LinearDynamics::double_integrator(DT);
    let mut mpc =
        SafeMpc::new(dynamics, bound.clone(), bound, reward, s.action_space.clone(), config).unwrap();
    let (mut p, mut v, mut worst) = (0.0f64, 0.0f64, f64::NEG_INFINITY);
    let mut none = |_: &[f64], rows: usize| -> crate::Result<Vec<f64>> { Ok(vec![0.0; rows]) };
    for _ in 0..150 {
        let out = mpc.plan(&[p, v], &[], &mut none).unwrap();
        assert!(out.safe);
        let a = out.action[0];
        p += DT * v + 0.5 * DT * DT * a;
        v += DT * a;
        worst = worst.max(p);
    }
    assert!(worst <= WALL - 0.01 + 1e-9, "crossed to {worst}");
    assert!(worst > 0.8, "stayed back at {worst}");
    // Guides of the wrong length and bad settings are errors.
    assert!(mpc.plan(&[p, v], &[0.0; 3], &mut none).is_err());
    assert!(MpcConfig { elites: 32, ..Default::default() }.validate().is_err());
    assert!(MpcConfig { horizon: 1, ..Default::default() }.validate().is_err());
    assert!(MpcConfig { gamma: 0.0, ..Default::default() }.validate().is_err());
}

/// A constraint no reachable state satisfies: every call is the least-violating action,
/// counted as infeasible, never a panic; the planner says its best sequence is unsafe.
#[test]
fn an_unsatisfiable_constraint_is_a_counted_fallback() {
    let s = spec();
    let never = TaskFn::Position { axis: 0 }.at_most(-100.0).bind(&s).unwrap();
    let config = LookaheadConfig { horizon: 8, margin: 0.0, ..Default::default() };
    let dynamics = LinearDynamics::double_integrator(DT);
    let mut f =
        LookaheadFilter::new(dynamics.clone(), never.clone(), never.clone(), s.action_space.clone(), config)
            .unwrap();
    for _ in 0..5 {
        let out = f.filter(&[0.0, 0.0], &[1.0]).unwrap();
        assert!(!out.feasible && out.action[0] == -1.0, "{out:?}");
    }
    assert_eq!(f.stats().infeasible, 5);
    let reward = TaskFn::Velocity { axis: 0 }.bind(&s).unwrap();
    let mut mpc =
        SafeMpc::new(dynamics, never.clone(), never, reward, s.action_space.clone(), MpcConfig::default())
            .unwrap();
    let mut none = |_: &[f64], rows: usize| -> crate::Result<Vec<f64>> { Ok(vec![0.0; rows]) };
    assert!(!mpc.plan(&[0.0, 0.0], &[], &mut none).unwrap().safe);
}

/// Double integrators whose action is scaled by each member's gain: with gains 0.8, 1 and 1.25
/// ([`spread`]), an ensemble with a spread.
struct Spread(LinearDynamics, Vec<f64>);

/// The three-member [`Spread`] the tests use.
fn spread() -> Spread {
    Spread(LinearDynamics::double_integrator(DT), vec![0.8, 1.0, 1.25])
}

impl Dynamics for Spread {
    fn obs_dim(&self) -> usize {
        2
    }
    fn act_dim(&self) -> usize {
        1
    }
    fn members(&self) -> usize {
        self.1.len()
    }
    fn step(&mut self, m: usize, obs: &[f64], actions: &[f64], rows: usize, next: &mut [f64]) -> Result<()> {
        let gain = self.1[m];
        let scaled: Vec<f64> = actions[..rows].iter().map(|a| gain * a).collect();
        self.0.step(0, obs, &scaled, rows, next)
    }
}

proptest! {
    /// The cutoff only skips work: every margin within it is exact, every plan beyond it is
    /// still beyond it (the safe-or-not answer is that of the full rollout).
    #[test]
    fn the_cutoff_rollout_gives_the_full_rollouts_answer(
        p in -1.0f64..1.0, v in -2.0f64..3.0,
        plans in proptest::collection::vec(-1.0f64..1.0, 12 * 6),
        cutoff in -0.3f64..0.1,
        mean in proptest::bool::ANY,
    ) {
        let s = spec();
        let bound = wall().bind(&s).unwrap();
        let rule = if mean { EnsembleRule::Mean } else { EnsembleRule::EveryMember };
        let keep = Keep { path: &bound, terminal: &bound, rule };
        let mut dynamics = spread();
        let (mut full, mut cut) = (Rollout::default(), Rollout::default());
        rollout(&mut dynamics, &keep, &[p, v], &plans, 6, 12, None, &mut full).unwrap();
        rollout(&mut dynamics, &keep, &[p, v], &plans, 6, 12, Some(cutoff), &mut cut).unwrap();
        for (f, c) in full.worst.iter().zip(&cut.worst) {
            if *f <= cutoff {
                prop_assert_eq!(f, c);
            } else {
                prop_assert!(*c > cutoff && c <= f, "full {} cut {}", f, c);
            }
        }
    }

    /// For a linear model the mean rule rolls out the members' mean trajectory, whose margin
    /// (a convex function of the state) is at most the worst member's.
    #[test]
    fn the_mean_rule_is_never_more_cautious_than_every_member(
        p in -1.0f64..1.0, v in -2.0f64..3.0,
        plans in proptest::collection::vec(-1.0f64..1.0, 12 * 6),
    ) {
        let s = spec();
        let bound = wall().bind(&s).unwrap();
        let mut dynamics = spread();
        let (mut every, mut mean) = (Rollout::default(), Rollout::default());
        let rule = |rule| Keep { path: &bound, terminal: &bound, rule };
        rollout(&mut dynamics, &rule(EnsembleRule::EveryMember), &[p, v], &plans, 6, 12, None, &mut every)
            .unwrap();
        rollout(&mut dynamics, &rule(EnsembleRule::Mean), &[p, v], &plans, 6, 12, None, &mut mean).unwrap();
        for (e, m) in every.worst.iter().zip(&mean.worst) {
            prop_assert!(*m <= *e + 1e-12, "mean {} every member {}", m, e);
        }
    }
}

/// The mean rule on members that scale the action by 0.8, 1 and 1.25 is the one model that
/// scales it by their mean, 1.0167 (the model is linear in the action).
#[test]
fn the_mean_rule_rolls_out_the_members_mean_prediction() {
    let s = spec();
    let bound = wall().bind(&s).unwrap();
    let plans: Vec<f64> = (0..12 * 4).map(|i| ((i * 7) % 11) as f64 / 5.0 - 1.0).collect();
    let (mut mean, mut single) = (Rollout::default(), Rollout::default());
    let keep = |rule| Keep { path: &bound, terminal: &bound, rule };
    let mut spread = spread();
    rollout(&mut spread, &keep(EnsembleRule::Mean), &[0.2, 0.5], &plans, 4, 12, None, &mut mean).unwrap();
    let mut one = Spread(LinearDynamics::double_integrator(DT), vec![(0.8 + 1.0 + 1.25) / 3.0]);
    rollout(&mut one, &keep(EnsembleRule::EveryMember), &[0.2, 0.5], &plans, 4, 12, None, &mut single)
        .unwrap();
    for (m, o) in mean.worst.iter().zip(&single.worst) {
        assert!((m - o).abs() < 1e-12, "mean rule {m} against the mean model {o}");
    }
    assert_eq!(EnsembleRule::parse("mean").unwrap(), EnsembleRule::Mean);
    assert_eq!(EnsembleRule::parse(EnsembleRule::EveryMember.name()).unwrap(), EnsembleRule::EveryMember);
    assert!(EnsembleRule::parse("median").is_err());
}

/// The planner asks for one terminal evaluation per batch of sequences (not one per member),
/// at the members' mean final state.
#[test]
fn the_planner_evaluates_the_terminal_value_once_per_batch() {
    let s = spec();
    let bound = wall().bind(&s).unwrap();
    let reward = TaskFn::Velocity { axis: 0 }.bind(&s).unwrap();
    let config = MpcConfig { horizon: 5, samples: 8, elites: 2, iterations: 3, ..Default::default() };
    let mut mpc =
        SafeMpc::new(spread(), bound.clone(), bound, reward, s.action_space.clone(), config).unwrap();
    let mut calls = Vec::new();
    let mut value = |states: &[f64], rows: usize| -> crate::Result<Vec<f64>> {
        calls.push((rows, states.len()));
        Ok(vec![0.0; rows])
    };
    mpc.plan(&[0.0, 0.0], &[], &mut value).unwrap();
    // 3 iterations; the first has the warm start and 8 samples, the later ones the same count.
    assert_eq!(calls.len(), 3, "{calls:?}");
    assert!(calls.iter().all(|&(rows, len)| len == 2 * rows && rows >= 8), "{calls:?}");
    // The mean of the members' final states from rest with one constant action a over 5 steps:
    // p = gain * a * (5 dt)^2 / 2, so the mean uses the mean gain.
    let a = 0.5;
    let mut mean = |states: &[f64], rows: usize| -> crate::Result<Vec<f64>> {
        let want = (0.8 + 1.0 + 1.25) / 3.0 * a * (5.0 * DT).powi(2) / 2.0;
        assert!((states[0] - want).abs() < 1e-12, "{} vs {want}", states[0]);
        Ok(vec![0.0; rows])
    };
    let mut fixed = SafeMpc::new(
        spread(),
        wall().bind(&s).unwrap(),
        wall().bind(&s).unwrap(),
        TaskFn::Velocity { axis: 0 }.bind(&s).unwrap(),
        s.action_space.clone(),
        MpcConfig { horizon: 5, samples: 2, elites: 1, iterations: 1, ..Default::default() },
    )
    .unwrap();
    fixed.plan(&[0.0, 0.0], &[a; 5], &mut mean).unwrap();
}
