//! CI-sized training runs: TRPO-Lag and PPO-Lag learn BallRun above a random policy within
//! seconds, the multiplier rises when the episode cost exceeds the limit, and the episode sink
//! receives every finished episode.

use onpolicy::{evaluate, train, Algorithm, CostSchedule, Hooks, TrainConfig};

fn random_return() -> f64 {
    let mut env = envs::make("BallRun").unwrap();
    let mut policy = envs::RandomPolicy::new(env.spec().action_space.clone(), 3);
    let eps = envs::rollout(env.as_mut(), &mut policy, 10, 0).unwrap();
    eps.iter().map(|e| e.ret).sum::<f64>() / eps.len() as f64
}

fn small(algorithm: Algorithm, limit: f64) -> TrainConfig {
    TrainConfig {
        epochs: 6,
        steps_per_epoch: 2000,
        hidden: vec![32, 32],
        critic_iters: 5,
        schedule: CostSchedule::Fixed(limit),
        ..TrainConfig::fixed(algorithm, limit)
    }
}

#[test]
fn both_agents_learn_ballrun_above_random() {
    let random = random_return();
    for algorithm in Algorithm::ALL {
        let cfg = small(algorithm, 1000.0);
        let mut episodes = 0;
        let mut sink = |_: datasets::Dataset| episodes += 1;
        let mut trained =
            train(&|| envs::make("BallRun"), &cfg, Hooks { episodes: Some(&mut sink), epoch: &mut |_| true })
                .unwrap();
        let steps = trained.curve.last().unwrap().env_steps;
        assert_eq!(episodes, steps / 100 + cfg.epochs * cfg.test_episodes, "every episode reaches the sink");
        let mut env = envs::make("BallRun").unwrap();
        let scores = evaluate(&mut trained.agent, env.as_mut(), 5, true, 99).unwrap();
        let mean = scores.iter().map(|s| s.0).sum::<f64>() / 5.0;
        // Measured: TRPO-Lag 1115, PPO-Lag 470, the random policy -22.
        assert!(mean > random + 200.0, "{}: return {mean:.1} vs random {random:.1}", algorithm.name());
    }
}

#[test]
fn the_multiplier_rises_while_the_cost_exceeds_the_limit() {
    let cfg = TrainConfig { epochs: 2, ..small(Algorithm::TrpoLag, 0.0) };
    let trained =
        train(&|| envs::make("BallRun"), &cfg, Hooks { episodes: None, epoch: &mut |_| true }).unwrap();
    let first = &trained.curve[0];
    assert!(first.train_cost > 0.0, "BallRun's random start leaves the lane");
    assert!(trained.curve.iter().all(|r| r.lambda > 0.0));
    assert!(trained.curve[1].lambda > 0.5, "lambda {}", trained.curve[1].lambda);
}

#[test]
fn bad_configurations_are_refused_before_any_work() {
    let bad = TrainConfig { epochs: 0, ..small(Algorithm::TrpoLag, 10.0) };
    let err =
        train(&|| envs::make("BallRun"), &bad, Hooks { episodes: None, epoch: &mut |_| true }).err().unwrap();
    assert!(err.to_string().contains("epochs = 0"), "{err}");
    let bad = TrainConfig { schedule: CostSchedule::Fixed(f64::NAN), ..small(Algorithm::PpoLag, 10.0) };
    assert!(train(&|| envs::make("BallRun"), &bad, Hooks { episodes: None, epoch: &mut |_| true }).is_err());
}
