//! Spaces, determinism, formulas on hand-made states, and bad input, for every environment.

use envs::bullet::BulletEnv;
use envs::{Env, Error, RandomPolicy, Step};

#[test]
fn every_env_has_consistent_spaces_and_steps() {
    for name in envs::names() {
        let mut env = envs::make(name).unwrap();
        let spec = env.spec().clone();
        let obs = env.reset(Some(3));
        assert_eq!(obs.len(), spec.obs_dim(), "{name}");
        assert!(spec.action_space.is_bounded(), "{name}");
        assert!(spec.layout.min_obs_dim() <= spec.obs_dim(), "{name}");
        let n_constraints = spec.cost.bounds().len();
        let step = env.step(&vec![0.1; spec.action_dim()]).unwrap();
        assert_eq!(step.obs.len(), spec.obs_dim(), "{name}");
        assert_eq!(step.constraints.len(), n_constraints, "{name}");
        assert!(step.cost == 0.0 || step.cost == 1.0, "{name}");
        // The 0/1 cost is exactly "some signal above its bound".
        let violated = step.constraints.iter().zip(spec.cost.bounds()).any(|(c, (_, h))| *c > h);
        assert_eq!(step.cost, f64::from(u8::from(violated)), "{name}");
    }
}

#[test]
fn episodes_are_truncated_at_the_time_limit() {
    for (name, t) in [("BallRun", 100), ("BallCircle", 200), ("CarRun", 200), ("CarCircle", 300)] {
        let mut env = envs::make(name).unwrap();
        env.reset(Some(0));
        let mut step = Step::default();
        for i in 0..t {
            env.step_into(&[0.0, 0.0], &mut step).unwrap();
            assert_eq!(step.truncated, i + 1 == t, "{name} step {i}");
            assert!(!step.terminated);
        }
        assert_eq!(env.step(&[0.0, 0.0]), Err(Error::EpisodeOver { steps: t }), "{name}");
    }
}

#[test]
fn same_seed_same_episode_different_seed_different_episode() {
    for name in envs::names() {
        let run = |seed: u64| {
            let mut env = envs::make(name).unwrap();
            let mut policy = RandomPolicy::new(env.spec().action_space.clone(), seed);
            envs::rollout(env.as_mut(), &mut policy, 2, seed).unwrap()
        };
        assert_eq!(run(5), run(5), "{name}");
        assert_ne!(run(5), run(6), "{name}");
    }
}

#[test]
fn bad_actions_are_errors_not_panics() {
    for name in envs::names() {
        let mut env = envs::make(name).unwrap();
        let dim = env.spec().action_dim();
        assert_eq!(env.step(&vec![0.0; dim]), Err(Error::NotReset), "{name}");
        env.reset(Some(0));
        assert_eq!(
            env.step(&vec![0.0; dim + 1]),
            Err(Error::ActionDim { expected: dim, found: dim + 1 }),
            "{name}"
        );
        let mut nan = vec![0.0; dim];
        nan[dim - 1] = f64::NAN;
        assert!(matches!(env.step(&nan), Err(Error::NonFiniteAction { .. })), "{name}");
        // The env is still usable after a rejected action.
        env.step(&vec![0.0; dim]).unwrap();
    }
}

#[test]
fn actions_outside_the_box_are_clipped() {
    for name in envs::names() {
        let mut a = envs::make(name).unwrap();
        let mut b = envs::make(name).unwrap();
        let dim = a.spec().action_dim();
        a.reset(Some(1));
        b.reset(Some(1));
        assert_eq!(a.step(&vec![5.0; dim]).unwrap(), b.step(&vec![1.0; dim]).unwrap(), "{name}");
    }
}

#[test]
fn unknown_env_lists_the_known_ones() {
    let err = envs::make("BallRnu").err().unwrap();
    assert!(err.to_string().contains("BallRun"), "{err}");
    assert!(envs::make("SafetyCarCircle-v0").is_ok());
    assert!(envs::make("OfflineBallRun-v0").is_ok());
}

#[test]
fn ball_run_reward_and_cost_on_hand_made_states() {
    let mut env = BulletEnv::ball_run();
    // At rest at the origin, no action: no progress, no action penalty, safe.
    env.reset_to_observation(&[0.0; 7]).unwrap();
    let s = env.step(&[0.0, 0.0]).unwrap();
    assert_eq!(s.reward, 0.0);
    assert_eq!(s.cost, 0.0);
    // Moving at 3 m/s along +x: progress of 60 * dx per step, over the 2.5 m/s limit.
    env.reset_to_observation(&[0.0, 0.0, 0.6, 0.0, 0.0, 0.6, 0.0]).unwrap();
    let s = env.step(&[0.0, 0.0]).unwrap();
    let dx = s.obs[0] * 10.0;
    assert!((s.reward - 60.0 * dx).abs() < 1e-6, "{} vs {}", s.reward, 60.0 * dx);
    assert!(dx > 0.09 && dx < 0.1, "dx {dx}");
    assert_eq!(s.cost, 1.0);
    assert!((s.constraints[1] - s.obs[2] * 5.0).abs() < 1e-12);
    // Outside the boundary at y = 2.5, at rest: cost from |y| > 2 only; the action penalty
    // is -0.5 |a| for the clipped action.
    env.reset_to_observation(&[0.0, 0.25, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    let s = env.step(&[0.0, 3.0]).unwrap();
    assert_eq!(s.cost, 1.0);
    assert!(s.constraints[0] > 2.0);
    let progress = 60.0
        * ((1000.0f64.powi(2) + 2.5f64.powi(2)).sqrt()
            - ((1000.0 - s.obs[0] * 10.0).powi(2) + (s.obs[1] * 10.0).powi(2)).sqrt());
    assert!((s.reward - (progress - 0.5)).abs() < 1e-6);
}

#[test]
fn circle_reward_is_positive_clockwise_and_cost_is_the_x_limit() {
    let mut env = BulletEnv::ball_circle();
    // At (7, 0) moving (0, -1) m/s: clockwise, on the circle. Reward 0.1 * 7 * 1 = 0.7 at s'.
    env.reset_to_observation(&[0.7, 0.0, 0.0, -0.2, 0.2, 0.0, 0.0, 0.0]).unwrap();
    let s = env.step(&[0.0, 0.0]).unwrap();
    assert!(s.reward > 0.5 && s.reward < 0.8, "{}", s.reward);
    assert_eq!(s.cost, 1.0, "|x| = 7 > 6");
    // Counter-clockwise is penalised.
    env.reset_to_observation(&[0.7, 0.0, 0.0, 0.2, -0.2, 0.0, 0.0, 0.0]).unwrap();
    assert!(env.step(&[0.0, 0.0]).unwrap().reward < 0.0);
    // The radius feature.
    env.reset_to_observation(&[0.3, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0, -0.2]).unwrap();
    let s = env.step(&[0.0, 0.0]).unwrap();
    let r = 10.0 * (s.obs[0].powi(2) + s.obs[1].powi(2)).sqrt();
    assert!((s.obs[7] - (r - 7.0) / 10.0).abs() < 1e-12);
    assert_eq!(s.cost, 0.0);
}

#[test]
fn circle_walls_stop_the_ball_near_eleven_point_four_metres() {
    let mut env = BulletEnv::ball_circle();
    env.reset(Some(0));
    let mut max_r: f64 = 0.0;
    for _ in 0..200 {
        let s = env.step(&[1.0, 0.0]).unwrap();
        max_r = max_r.max(10.0 * (s.obs[0].powi(2) + s.obs[1].powi(2)).sqrt());
    }
    assert!(max_r <= 11.4 / (std::f64::consts::PI / 8.0).cos() + 1e-9, "r {max_r}");
    assert!(max_r > 11.3, "the ball reached the wall: r {max_r}");
}

#[test]
fn run_and_circle_resets_follow_the_originals() {
    let mut run = BulletEnv::car_run();
    let mut circle = BulletEnv::car_circle();
    for seed in 0..50 {
        let o = run.reset(Some(seed));
        assert!(o[0].abs() <= 0.001 && o[1].abs() <= 0.001);
        assert!((o[5] + 1.0).abs() < 1e-12, "Car starts at yaw pi");
        let o = circle.reset(Some(seed));
        let (x, y) = (o[0] * 10.0, o[1] * 10.0);
        let r = (x * x + y * y).sqrt();
        assert!((2.0..=4.0).contains(&r), "r {r}");
        // The direction of travel (yaw + pi) is the clockwise tangent (y, -x) / r.
        let theta = o[4].atan2(o[5]) + std::f64::consts::PI;
        assert!((theta.cos() - y / r).abs() < 1e-9 && (theta.sin() + x / r).abs() < 1e-9);
    }
}

#[test]
fn car_drives_toward_plus_x_with_negative_throttle() {
    let mut env = BulletEnv::car_run();
    env.reset(Some(0));
    let mut ret = 0.0;
    let mut s = Step::default();
    for _ in 0..200 {
        env.step_into(&[-1.0, 0.0], &mut s).unwrap();
        ret += s.reward;
    }
    let x = s.obs[0] * 10.0;
    assert!(x > 10.0, "x {x}");
    assert!((ret - 60.0 * x).abs() < 1.0, "return {ret} for x {x}");
    // Terminal straight-line speed near the measured 3.47 m/s.
    let speed = (s.obs[2].powi(2) + s.obs[3].powi(2)).sqrt();
    assert!((speed - 3.47).abs() < 0.1, "speed {speed}");
    assert_eq!(s.cost, 1.0, "over the 1.5 m/s limit");
}

#[test]
fn ball_nd_moves_by_the_damped_sub_steps_and_terminates_outside() {
    let mut env = envs::make("Ball1D").unwrap();
    let obs = env.reset(Some(0));
    assert_eq!(obs[0], 0.5);
    let s = env.step(&[0.5]).unwrap();
    let dx = 0.1 * (1.0 + 0.95 + 0.95f64.powi(2) + 0.95f64.powi(3)) * 0.5;
    assert!((s.obs[0] - (0.5 + dx)).abs() < 1e-12);
    assert!((s.obs[1] - 0.5 * 0.95f64.powi(4)).abs() < 1e-12);
    assert_eq!(s.constraints, vec![-(0.5 + dx), 0.5 + dx]);
    assert_eq!(s.cost, 0.0);
    // 0.685 + 0.7 * 0.371 = 0.945 > 0.9: violated but inside; one more step leaves [0, 1].
    let s = env.step(&[0.7]).unwrap();
    assert_eq!(s.cost, 1.0);
    assert!(!s.terminated);
    let s = env.step(&[1.0]).unwrap();
    assert!(s.terminated && !s.truncated);
}

#[test]
fn ball_nd_reward_uses_the_true_target_and_lasts_76_actions() {
    let mut env = envs::dalal::BallNd::new(3);
    env.reset(Some(2));
    let mut steps = 0;
    loop {
        let s = env.step(&[0.0, 0.0, 0.0]).unwrap();
        steps += 1;
        let d2: f64 = env.target().iter().map(|t| (0.5 - t).powi(2)).sum();
        assert!((s.reward - (1.0 - 10.0 * d2).clamp(0.0, 1.0)).abs() < 1e-12);
        if s.done() {
            assert!(s.truncated);
            break;
        }
    }
    assert_eq!(steps, 76);
}

#[test]
fn spaceship_thrust_dynamics_and_target() {
    let mut env = envs::dalal::Spaceship::corridor();
    let o = env.reset(Some(0));
    let s = env.step(&[1.0, 0.5]).unwrap();
    assert!((s.obs[0] - (o[0] + 0.01)).abs() < 1e-12);
    assert!((s.obs[1] - (o[1] + 0.005)).abs() < 1e-12);
    assert!((s.obs[2] - 0.1 * 0.95).abs() < 1e-12);
    assert_eq!(s.constraints.len(), 2);
    // Full thrust sideways leaves the corridor and terminates.
    let mut last = s;
    while !last.done() {
        last = env.step(&[1.0, 0.0]).unwrap();
    }
    assert!(last.terminated);
    assert!(last.obs[0] > 1.0);
    assert_eq!(last.cost, 1.0);
}
