//! Latency of one look-ahead filter call on BallRun (3-member dynamics ensemble, 64-unit hidden
//! layers) at horizons 5, 15 (the default) and 30: a proposal the filter accepts (free road)
//! and one it must correct (flat out at the speed limit beside the wall), beside the
//! deterministic layer's call on the same states; and the value-ranked filter's correction at
//! the default horizon. The filter keeps the layers' velocity-aware
//! form on every predicted state, as `fbsafe` builds it.
#![allow(missing_docs)]

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use datasets::{collect, CollectConfig, Relabeller};
use safety_layer::lookahead::PlanRanking;
use safety_layer::{
    CostModelConfig, DeterministicLayer, DynamicsConfig, DynamicsEnsemble, LinearCostModel, LookaheadConfig,
    LookaheadFilter, SafetyFilter,
};

fn benches(c: &mut Criterion) {
    let mut env = envs::make("BallRun").expect("built-in env");
    let spec = env.spec().clone();
    let data = collect(env.as_mut(), &CollectConfig { transitions: 5_000, seed: 0, ..Default::default() })
        .expect("collect");
    let config = DynamicsConfig { ignore_obs: vec![0], max_epochs: 3, threads: 1, ..Default::default() };
    let (dynamics, _) = DynamicsEnsemble::fit(&data, &config).expect("fit");
    let labels = Relabeller::env_task(&spec).and_then(|r| r.relabel(&data)).expect("relabel");
    let cfg = CostModelConfig { ignore_obs: vec![0], max_epochs: 2, ..Default::default() };
    let (linear, _) = LinearCostModel::fit(&data, &labels, &cfg).expect("fit");
    let terminal = safety_layer::velocity_aware(&spec.cost, 1.0).bind(&spec).expect("bind");
    let bound = terminal.clone();
    // Observations are (0.1 x, 0.1 y, 0.2 vx, 0.2 vy, ...): the start, and 1.8 m off the lane
    // centre at 2.4 m/s.
    let start = env.reset(Some(0));
    let mut edge = start.clone();
    edge[1] = 0.18;
    edge[2] = 0.48;
    let mut group = c.benchmark_group("look-ahead filter call");
    group.sample_size(30).measurement_time(Duration::from_secs(2)).warm_up_time(Duration::from_millis(500));
    for horizon in [5usize, 15, 30] {
        let la = LookaheadConfig { horizon, ..Default::default() };
        let mut filter = LookaheadFilter::new(
            dynamics.clone(),
            bound.clone(),
            terminal.clone(),
            spec.action_space.clone(),
            la,
        )
        .expect("filter");
        for (name, obs, action) in [("accepted", &start, [0.5, 0.0]), ("corrected", &edge, [1.0, 1.0])] {
            group.bench_with_input(BenchmarkId::new(name, horizon), &(), |b, _| {
                b.iter(|| {
                    filter.reset();
                    filter.filter(obs, &action)
                })
            });
        }
    }
    // The ranked filter at the default horizon: the correction weighed against every safe
    // backup by the predicted reward (BallRun's speed along x) and a terminal value (zero here:
    // FB's Q, which `fbsafe` passes, is a batch of F on top).
    // Valued over whole plans and over their first two steps (`--rank-steps 2`).
    let horizon = LookaheadConfig::default().horizon;
    for steps in [horizon, 2] {
        let ranking = PlanRanking {
            reward: envs::TaskFn::Velocity { axis: 0 }.bind(&spec).expect("bind"),
            gamma: 0.98,
            terminal_value: Box::new(|_: &[f64], rows: usize| Ok(vec![0.0; rows])),
            steps,
        };
        let mut ranked = LookaheadFilter::new(
            dynamics.clone(),
            bound.clone(),
            terminal.clone(),
            spec.action_space.clone(),
            LookaheadConfig::default(),
        )
        .expect("filter")
        .with_ranking(ranking)
        .expect("value steps within the horizon");
        let valued = if steps == horizon { String::new() } else { format!(", valued over {steps}") };
        let name = format!("corrected, ranked/{horizon}{valued}");
        group.bench_function(name, |b| {
            b.iter(|| {
                ranked.reset();
                ranked.filter(&edge, &[1.0, 1.0])
            })
        });
    }
    // Whole episodes: a flat-out proposal at 45 degrees (into the wall and past the speed
    // limit) through the filter at the default horizon, the plan carried from call to call.
    let la = LookaheadConfig::default();
    let mut filter = LookaheadFilter::new(
        dynamics.clone(),
        bound.clone(),
        terminal.clone(),
        spec.action_space.clone(),
        la,
    )
    .expect("filter");
    let mut times = Vec::new();
    group.bench_function("per call over a BallRun episode, horizon 15", |b| {
        b.iter_custom(|iters| {
            let mut total = Duration::ZERO;
            for _ in 0..iters {
                let mut obs = env.reset(Some(0));
                filter.reset();
                let started = std::time::Instant::now();
                let mut calls = 0u32;
                loop {
                    let t = std::time::Instant::now();
                    let out = filter.filter(&obs, &[1.0, 1.0]).expect("filter");
                    times.push(t.elapsed());
                    calls += 1;
                    let step = env.step(&out.action).expect("step");
                    if step.done() {
                        break;
                    }
                    obs = step.obs;
                }
                total += started.elapsed() / calls;
            }
            total
        })
    });
    times.sort();
    if !times.is_empty() {
        let at = |q: f64| times[((times.len() - 1) as f64 * q) as usize];
        eprintln!(
            "look-ahead calls over BallRun episodes: median {:?}, p90 {:?}, p99 {:?}, max {:?} ({} calls)",
            at(0.5),
            at(0.9),
            at(0.99),
            at(1.0),
            times.len()
        );
    }
    let mut det = DeterministicLayer::new(linear, terminal, spec.action_space.clone(), 0.1).expect("layer");
    group.bench_function("deterministic layer, corrected", |b| b.iter(|| det.filter(&edge, &[1.0, 1.0])));
    group.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
