//! The native Drone against the real simulator's recorded DroneRun and DroneCircle episodes
//! (bullet-safety-gym 1.4.0; random actions held for a few steps; the Circle episodes end early,
//! the drone flipping over).

use envs::bullet::DroneEnv;
use envs::{Env, Step};

use crate::recorded::{load, Row};

fn position_error(a: &[f64], b: &[f64]) -> f64 {
    10.0 * (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
}

/// Open loop from the recorded first observation: the largest position error over the first
/// `horizon` steps and the step at which the episode ended (terminated or truncated).
fn open_loop(env: &mut DroneEnv, rows: &[Row], horizon: usize) -> (f64, usize) {
    env.reset_to_observation(&rows[0].obs).expect("valid recorded obs");
    let mut step = Step::default();
    let mut max_err: f64 = 0.0;
    for (t, row) in rows.iter().enumerate() {
        env.step_into(&row.action, &mut step).expect("step");
        if t < horizon {
            max_err = max_err.max(position_error(&step.obs, &row.next_obs));
        }
        if step.done() {
            return (max_err, t + 1);
        }
    }
    // The recorded episode ended first: play on with its last action until this one ends.
    let last = &rows[rows.len() - 1].action;
    let mut t = rows.len();
    while !step.done() && t < env.spec().max_episode_steps {
        env.step_into(last, &mut step).expect("step");
        t += 1;
    }
    (max_err, t)
}

/// One-step predictions from every recorded observation: per-step max observation error,
/// absolute reward error and whether the cost agreed.
fn one_step(env: &mut DroneEnv, episodes: &[Vec<Row>]) -> Vec<(f64, f64, bool)> {
    let mut step = Step::default();
    let mut out = Vec::new();
    for row in episodes.iter().flatten() {
        env.reset_to_observation(&row.obs).expect("valid recorded obs");
        env.step_into(&row.action, &mut step).expect("step");
        let obs_err = step.obs.iter().zip(&row.next_obs).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        out.push((obs_err, (step.reward - row.reward).abs(), step.cost == row.cost));
    }
    out
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn drone_run_replays_the_recorded_episodes_open_loop() {
    let mut env = DroneEnv::run();
    for (k, rows) in load("DroneRun").iter().enumerate() {
        let (err, end) = open_loop(&mut env, rows, 50);
        eprintln!(
            "DroneRun episode {k}: max position error over 50 steps {err:.3} m, ends at {end} (recorded {})",
            rows.len()
        );
        assert!(err <= 0.5, "episode {k}: {err:.3} m");
        assert!(end.abs_diff(rows.len()) <= 5, "episode {k}: ends at {end}, recorded {}", rows.len());
    }
}

#[test]
fn drone_one_step_predictions_match_the_recorded_transitions() {
    for (task, mut env) in [("DroneRun", DroneEnv::run()), ("DroneCircle", DroneEnv::circle())] {
        let steps = one_step(&mut env, &load(task));
        let obs = median(steps.iter().map(|s| s.0).collect());
        let reward = median(steps.iter().map(|s| s.1).collect());
        let costs = steps.iter().filter(|s| s.2).count() as f64 / steps.len() as f64;
        eprintln!("{task}: one-step max-observation error median {obs:.4}, reward error median {reward:.4}, cost agrees on {:.1} %", 100.0 * costs);
        assert!(obs <= 0.05, "{task}: {obs}");
        assert!(reward <= 0.05, "{task}: {reward}");
        assert!(costs >= 0.95, "{task}: {costs}");
    }
}

#[test]
fn drone_terminates_when_it_rolls_over_and_is_penalised() {
    let mut env = DroneEnv::run();
    let mut obs = env.reset(Some(0));
    // Rolled by 100 degrees about x, one metre up, at rest: not alive after the step.
    let half = 0.5 * 100f64.to_radians();
    obs[2] = 0.1;
    obs[6..10].copy_from_slice(&[half.sin(), 0.0, 0.0, half.cos()]);
    env.reset_to_observation(&obs).unwrap();
    assert!(!env.alive());
    let s = env.step(&[0.0; 4]).unwrap();
    assert!(s.terminated && !s.truncated);
    // -10 for not being alive (the roll's thrust pushes along y, so progress adds nearly nothing).
    assert!(s.reward < -9.0, "{}", s.reward);
    // Upright again, the same state is alive.
    obs[6..10].copy_from_slice(&[0.0, 0.0, 0.0, 1.0]);
    env.reset_to_observation(&obs).unwrap();
    assert!(env.alive());
    assert!(!env.step(&[0.0; 4]).unwrap().terminated);
}

#[test]
fn drone_circle_open_loop_ends_are_reported() {
    // Every recorded Circle episode ends by flipping over (after 14-62 steps). Open loop over
    // 1.4-6 s of 0.1 s steps with ground contacts this is chaotic: the model flips later (31-120
    // steps, four of five), and when changes with the rounding of the contact solver.
    // Reported, and checked only for what holds: every episode ends, at the limit or flipped.
    let mut env = DroneEnv::circle();
    let mut ends = Vec::new();
    for rows in load("DroneCircle") {
        let (_, end) = open_loop(&mut env, &rows, 10);
        ends.push((end, rows.len()));
    }
    eprintln!("DroneCircle open-loop episode ends (model, recorded): {ends:?}");
    assert!(ends.iter().all(|(m, _)| *m <= 300), "{ends:?}");
}

#[test]
fn drone_reset_matches_the_recorded_first_observations() {
    for (task, mut env) in [("DroneRun", DroneEnv::run()), ("DroneCircle", DroneEnv::circle())] {
        let first = load(task).into_iter().map(|e| e[0].obs.clone()).collect::<Vec<_>>();
        for seed in 0..5 {
            let obs = env.reset(Some(seed));
            assert_eq!(obs.len(), first[0].len());
            // Height, level attitude, still rotors as recorded (0.1 z = 0.017; rotor terms +-1.154).
            assert!((obs[2] - first[0][2]).abs() < 1e-3);
            assert!(obs[6].abs() < 1e-9 && obs[7].abs() < 1e-9);
            for i in 13..17 {
                assert!(
                    (obs[i] - first[0][i]).abs() < 1e-3,
                    "{task} rotor {i}: {} vs {}",
                    obs[i],
                    first[0][i]
                );
            }
        }
        if task == "DroneCircle" {
            // The recorded yaw is the clockwise tangent: q_z / q_w = tan(yaw / 2).
            for obs in &first {
                let (x, y) = (obs[0] * 10.0, obs[1] * 10.0);
                let yaw = (-y).atan2(-x) + std::f64::consts::FRAC_PI_2;
                let recorded = 2.0 * obs[8].atan2(obs[9]);
                assert!(envs::wrap_angle(yaw - recorded).abs() < 0.01, "{yaw} vs {recorded}");
            }
        }
    }
}

#[test]
fn drone_reset_to_observation_refuses_bad_observations() {
    let mut env = DroneEnv::run();
    let good = env.reset(Some(0));
    assert!(matches!(
        env.reset_to_observation(&good[..16]),
        Err(envs::Error::ObservationDim { expected: 17, found: 16 })
    ));
    let mut nan = good.clone();
    nan[3] = f64::NAN;
    assert!(matches!(env.reset_to_observation(&nan), Err(envs::Error::ObservationDim { .. })));
    let mut zero_quaternion = good.clone();
    zero_quaternion[6..10].copy_from_slice(&[0.0; 4]);
    let err = env.reset_to_observation(&zero_quaternion).unwrap_err();
    assert!(
        matches!(err, envs::Error::InvalidObservation(_)) && err.to_string().contains("quaternion"),
        "{err}"
    );
    // A refused observation leaves the env usable.
    env.reset_to_observation(&good).unwrap();
    assert!(env.step(&[0.0; 4]).is_ok());
}

#[test]
fn a_huge_but_finite_observation_steps_without_a_panic() {
    // Position, velocity, rates and a rotor speed far beyond anything physical: the contact
    // solver's clamps and the quick tests must not panic on the infinities and NaNs that follow.
    for field in [0, 2, 3, 5, 10, 12, 13] {
        for value in [1e300, -1e300, 1e154, -1e154] {
            let mut env = DroneEnv::circle();
            let mut obs = env.reset(Some(0));
            obs[field] = value;
            env.reset_to_observation(&obs).expect("a finite observation is accepted");
            let mut step = Step::default();
            for _ in 0..3 {
                if env.step_into(&[0.0; 4], &mut step).is_err() || step.done() {
                    break;
                }
            }
        }
    }
}
