//! Relabelling against hand-computed values.

use datasets::{Dataset, Relabeller};
use envs::{Constraint, TaskFn};

/// A BallRun observation: position scaled by 0.1, velocity by 0.2 (the env's layout).
fn ball_obs(x: f64, y: f64, vx: f64, vy: f64) -> Vec<f64> {
    vec![0.1 * x, 0.1 * y, 0.2 * vx, 0.2 * vy, 0.0, 0.0, 0.0]
}

#[test]
fn rewards_costs_and_signals_match_hand_computation() {
    let env = envs::make("BallRun").unwrap();
    let mut d = Dataset::new(7, 2);
    // (s, a, s'): moving +x fast at y = 0.5, then slowly at y = 1.5.
    d.push(&ball_obs(0.0, 0.5, 1.0, 0.0), &[1.0, 0.0], &ball_obs(0.1, 0.5, 3.0, 0.0), 0.0, 0.0, false, false);
    d.push(&ball_obs(0.1, 1.5, 3.0, 0.0), &[0.5, 0.5], &ball_obs(0.2, 1.5, 1.0, 0.0), 0.0, 0.0, false, true);
    // Reward: 2 v_x - |a|; cost: |y| <= 1 and speed <= 2.
    let reward = TaskFn::Sum {
        terms: vec![TaskFn::Velocity { axis: 0 }.scaled(2.0), TaskFn::ActionNorm.scaled(-1.0)],
    };
    let cost = Constraint::All {
        of: vec![TaskFn::Position { axis: 1 }.abs().at_most(1.0), TaskFn::Speed.at_most(2.0)],
    };
    let r = Relabeller::new(env.spec(), &reward, &cost).unwrap().relabel(&d).unwrap();
    let close = |a: &[f32], b: &[f64]| a.iter().zip(b).all(|(x, y)| (f64::from(*x) - y).abs() < 1e-5);
    assert!(close(&r.rewards, &[6.0 - 1.0, 2.0 - 0.5f64.hypot(0.5)]), "{:?}", r.rewards);
    // Row 0: speed 3 > 2 at s' (violated); row 1: |y| = 1.5 > 1 (violated).
    assert_eq!(r.costs, vec![1.0, 1.0]);
    assert_eq!(r.num_signals, 2);
    assert_eq!(r.bounds, vec![1.0, 2.0]);
    assert!(close(&r.next_signals, &[0.5, 3.0, 1.5, 1.0]), "{:?}", r.next_signals);
    assert!(close(&r.signals, &[0.5, 1.0, 1.5, 3.0]), "{:?}", r.signals);
}

#[test]
fn env_task_relabelling_reproduces_the_collected_labels() {
    let mut env = envs::make("BallRun").unwrap();
    let cfg = datasets::CollectConfig { transitions: 2_000, seed: 4, ..Default::default() };
    let d = datasets::collect(env.as_mut(), &cfg).unwrap();
    let r = Relabeller::env_task(env.spec()).unwrap().relabel(&d).unwrap();
    // The stored labels came from the f64 simulator; relabelling reads f32 observations.
    let max_err = r.rewards.iter().zip(d.rewards()).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(max_err < 1e-3, "reward error {max_err}");
    let mismatched = r.costs.iter().zip(d.costs()).filter(|(a, b)| a != b).count();
    assert!(mismatched <= 2, "{mismatched} costs differ");
}

#[test]
fn a_task_the_env_cannot_evaluate_is_an_error() {
    let env = envs::make("BallRun").unwrap();
    let e = Relabeller::new(env.spec(), &TaskFn::Heading, &TaskFn::Speed.at_most(1.0)).unwrap_err();
    assert!(e.to_string().contains("heading") || e.to_string().contains("Heading"), "{e}");
}

#[test]
fn constraint_free_relabelling_works_on_large_data() {
    let env = envs::make("BallRun").unwrap();
    let d = crate::random_dataset(100_000, 7, 2, 3);
    let r = Relabeller::new(env.spec(), &TaskFn::Position { axis: 0 }, &TaskFn::Speed.at_most(100.0))
        .unwrap()
        .relabel(&d)
        .unwrap();
    assert_eq!(r.rewards.len(), 100_000);
    for i in [0, 49_999, 50_000, 99_999] {
        assert!((r.rewards[i] - 10.0 * d.next_obs(i)[0]).abs() < 1e-5);
    }
}

#[test]
fn reused_signals_at_s_equal_direct_evaluation() {
    let mut env = envs::make("CarRun").unwrap();
    let cfg = datasets::CollectConfig { transitions: 3_000, seed: 2, ..Default::default() };
    let d = datasets::collect(env.as_mut(), &cfg).unwrap();
    let cost = Constraint::Any {
        of: vec![TaskFn::Position { axis: 1 }.abs().at_most(1.0), TaskFn::Speed.at_most(1.0)],
    };
    let r = Relabeller::new(env.spec(), &TaskFn::Speed, &cost).unwrap().relabel(&d).unwrap();
    let bound = cost.bind(env.spec()).unwrap();
    for i in (0..d.len()).step_by(7) {
        let obs: Vec<f64> = d.obs(i).iter().map(|&v| f64::from(v)).collect();
        let act: Vec<f64> = d.action(i).iter().map(|&v| f64::from(v)).collect();
        let at_s = bound.signals(&envs::Transition { obs: &obs, action: &act, next_obs: &obs });
        for (k, want) in at_s.iter().enumerate() {
            assert!((f64::from(r.signals[i * 2 + k]) - want).abs() < 1e-6, "row {i} signal {k}");
        }
    }
}
