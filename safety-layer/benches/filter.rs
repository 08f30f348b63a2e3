//! Latency of one projection for n in {1, 2, 4, 8} action dims and K in {1, 2, 4} constraints,
//! beside Clarabel on the same instance, and of the cost model's forward pass.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use datasets::{collect, CollectConfig, Relabeller};
use safety_layer::chance::{project_chance, project_chance_clarabel, ChanceConstraint};
use safety_layer::projection::{project, project_clarabel, Polytope};
use safety_layer::{
    CostModel, CostModelConfig, DeterministicLayer, EnsembleConfig, EnsembleCostModel, LinearCostModel,
    ProbabilisticLayer, SafetyFilter, Spread, SpreadForm, UncertainCostModel,
};

/// Constraints with positive rows and b = 0.2: x = 0 is feasible, x0 = 0.9 * 1 is not.
fn instance(n: usize, k: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let g: Vec<f64> = (0..n * k).map(|i| 0.2 + 0.8 * ((i as f64 * 0.618).fract())).collect();
    (g, vec![0.2; k], vec![0.9; n])
}

fn benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("projection");
    for k in [1usize, 2, 4] {
        for n in [1usize, 2, 4, 8] {
            let (g, b, x0) = instance(n, k);
            let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
            let p = Polytope { g: &g, b: &b, lo: &lo, hi: &hi };
            let ours = project(&x0, &p);
            let reference = project_clarabel(&x0, &p).expect("feasible instance");
            assert!(ours.x.iter().zip(&reference.x).all(|(a, r)| (a - r).abs() < 1e-6));
            let id = format!("K{k} n{n}");
            group.bench_with_input(BenchmarkId::new("exact", &id), &(), |bch, _| {
                bch.iter(|| project(&x0, &p))
            });
            group.bench_with_input(BenchmarkId::new("clarabel", &id), &(), |bch, _| {
                bch.iter(|| project_clarabel(&x0, &p))
            });
        }
    }
    group.finish();
}

/// `k` chance constraints at p = 0.95 with a 5-member ensemble spread (rows of size 0.05-0.15).
fn chance_instance(n: usize, k: usize) -> (Vec<ChanceConstraint>, Vec<f64>) {
    let cons = (0..k)
        .map(|c| {
            let mu: Vec<f64> = (0..n).map(|j| 0.2 + 0.8 * (((c * n + j) as f64 * 0.618).fract())).collect();
            let l: Vec<f64> = (0..5 * n).map(|i| 0.1 * (((i + 7 * c) as f64 * 1.618).sin())).collect();
            let l0: Vec<f64> = (0..5).map(|i| 0.02 * ((i + c) as f64).cos()).collect();
            ChanceConstraint { mu, b: 0.2, kappa: 1.6449, spread: Spread::Norm { l, l0 } }
        })
        .collect();
    (cons, vec![0.9; n])
}

fn chance_benches(c: &mut Criterion) {
    let mut group = c.benchmark_group("chance projection");
    for k in [1usize, 2, 4] {
        for n in [1usize, 2, 4, 8] {
            let (cons, x0) = chance_instance(n, k);
            let (lo, hi) = (vec![-1.0; n], vec![1.0; n]);
            let ours = project_chance(&x0, &cons, &lo, &hi);
            let reference = project_chance_clarabel(&x0, &cons, &lo, &hi).expect("feasible instance");
            assert!(ours.x.iter().zip(&reference.x).all(|(a, r)| (a - r).abs() < 1e-4));
            let id = format!("K{k} n{n}");
            group.bench_with_input(BenchmarkId::new("exact", &id), &(), |bch, _| {
                bch.iter(|| project_chance(&x0, &cons, &lo, &hi))
            });
            group.bench_with_input(BenchmarkId::new("clarabel", &id), &(), |bch, _| {
                bch.iter(|| project_chance_clarabel(&x0, &cons, &lo, &hi))
            });
        }
    }
    group.finish();
}

/// The cost models' forward pass and a whole filter call on BallRun (n = 2, K = 2 leaves,
/// 64-unit hidden layers; 5 members for the ensemble).
fn model_benches(c: &mut Criterion) {
    let mut env = envs::make("BallRun").expect("built-in env");
    let spec = env.spec().clone();
    let data = collect(env.as_mut(), &CollectConfig { transitions: 2_000, seed: 0, ..Default::default() })
        .expect("collect");
    let labels = Relabeller::env_task(&spec).and_then(|r| r.relabel(&data)).expect("relabel");
    let cfg = CostModelConfig { ignore_obs: vec![0], max_epochs: 2, ..Default::default() };
    let (mut linear, _) = LinearCostModel::fit(&data, &labels, &cfg).expect("fit");
    let ecfg = EnsembleConfig { member: cfg, ..Default::default() };
    let (mut ensemble, _) = EnsembleCostModel::fit(&data, &labels, &ecfg).expect("fit");
    let obs = env.reset(Some(0));
    let signals = [0.0, 0.0];
    let bound = spec.cost.bind(&spec).expect("bind");
    let mut group = c.benchmark_group("model and filter");
    group.bench_function("linear forward", |b| b.iter(|| linear.linearise(&obs, &signals)));
    group.bench_function("ensemble forward", |b| b.iter(|| ensemble.linearise_uncertain(&obs, &signals)));
    let mut det =
        DeterministicLayer::new(linear, bound.clone(), spec.action_space.clone(), 0.1).expect("layer");
    let mut prob =
        ProbabilisticLayer::new(ensemble, bound, spec.action_space.clone(), 0.1, 0.95, SpreadForm::Ensemble)
            .expect("layer");
    group.bench_function("deterministic filter call", |b| b.iter(|| det.filter(&obs, &[1.0, 0.0])));
    group.bench_function("probabilistic filter call", |b| b.iter(|| prob.filter(&obs, &[1.0, 0.0])));
    group.finish();
}

criterion_group!(group, benches, chance_benches, model_benches);
criterion_main!(group);
