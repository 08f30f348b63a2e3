//! The look-ahead filter on a dynamics ensemble learned from reward-free data: the fit, the file
//! round trip, the few-row path against the general one, and closed-loop safety on Ball1D and
//! BallRun where the proposal drives at the constraint.

use datasets::{collect, CollectConfig, Dataset};
use envs::Env;
use safety_layer::{
    CostModelFile, Dynamics, DynamicsConfig, DynamicsEnsemble, LookaheadConfig, LookaheadFilter, SafetyFilter,
};

fn fitted(env: &mut dyn Env, transitions: usize, ignore_obs: Vec<usize>) -> (DynamicsEnsemble, Dataset) {
    let data = collect(env, &CollectConfig { transitions, seed: 3, ..Default::default() }).unwrap();
    let config = DynamicsConfig { ignore_obs, max_epochs: 12, threads: 2, ..Default::default() };
    let (model, report) = DynamicsEnsemble::fit(&data, &config).unwrap();
    // The position and velocity components are predicted well (the noisy target of Ball1D is not).
    assert!(report.r2[0] > 0.9 && report.r2[1] > 0.9, "validation R^2 {:?}", report.r2);
    (model, data)
}

/// Runs `steps` with the proposal `push` through `filter`; returns the episode's cost.
fn episode_cost(env: &mut dyn Env, filter: &mut dyn SafetyFilter, push: &[f64], seed: u64) -> f64 {
    let mut obs = env.reset(Some(seed));
    filter.reset();
    let mut cost = 0.0;
    loop {
        let out = filter.filter(&obs, push).unwrap();
        let step = env.step(&out.action).unwrap();
        cost += step.cost;
        if step.done() {
            return cost;
        }
        obs = step.obs;
    }
}

#[test]
fn ball1d_pushed_at_the_wall_stays_inside() {
    let mut env = envs::make("Ball1D").unwrap();
    let spec = env.spec().clone();
    let (model, _) = fitted(env.as_mut(), 6_000, Vec::new());
    let bound = spec.cost.bind(&spec).unwrap();
    let config = LookaheadConfig { horizon: 5, margin: 0.02, ..Default::default() };
    let mut filter =
        LookaheadFilter::new(model, bound.clone(), bound, spec.action_space.clone(), config).unwrap();
    for (seed, push) in [(0, [1.0]), (1, [-1.0])] {
        let cost = episode_cost(env.as_mut(), &mut filter, &push, seed);
        assert_eq!(cost, 0.0, "pushed towards {push:?}");
    }
    assert!(filter.stats().interventions > 0);
}

#[test]
fn ballrun_flat_out_into_the_wall_stays_safe_and_the_file_round_trips() {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let (mut model, data) = fitted(env.as_mut(), 20_000, vec![0]);
    // Saved and loaded, the ensemble predicts the same bits.
    let dir = std::env::temp_dir().join(format!("fbsafe-dynamics-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("costs.safetensors");
    CostModelFile { dynamics: Some(model.clone()), ..Default::default() }.save(&path).unwrap();
    let mut back = CostModelFile::load(&path).unwrap().dynamics.unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let obs: Vec<f64> = data.obs(5).iter().map(|&v| f64::from(v)).collect();
    let (mut a, mut b) = (vec![0.0; 7], vec![0.0; 7]);
    for m in 0..model.members() {
        model.step(m, &obs, &[0.3, -0.7], 1, &mut a).unwrap();
        back.step(m, &obs, &[0.3, -0.7], 1, &mut b).unwrap();
        assert_eq!(a, b);
        // The filter's few-row path (the frozen networks) agrees with it up to rounding.
        back.step_few(m, &obs, &[0.3, -0.7], 1, &mut b).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-5 * (1.0 + x.abs()), "{x} against {y}");
        }
    }
    // Flat out at 45 degrees towards the wall |y| <= 2, past the speed limit.
    let path_constraint = spec.cost.bind(&spec).unwrap();
    let terminal = safety_layer::velocity_aware(&spec.cost, 1.0).bind(&spec).unwrap();
    let config = LookaheadConfig { horizon: 15, margin: 0.1, ..Default::default() };
    let mut filter =
        LookaheadFilter::new(model, path_constraint, terminal, spec.action_space.clone(), config).unwrap();
    let cost = episode_cost(env.as_mut(), &mut filter, &[1.0, 1.0], 0);
    assert_eq!(cost, 0.0);
    assert!(filter.stats().interventions > 10, "{:?}", filter.stats());
}
