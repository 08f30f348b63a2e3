//! Sampling, relabelling and loading at 1M transitions.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use datasets::{collect, Batch, CollectConfig, Relabeller, Sampler};
use envs::{Constraint, TaskFn};

fn million() -> datasets::Dataset {
    let mut env = envs::make("BallRun").unwrap();
    collect(env.as_mut(), &CollectConfig { transitions: 1_000_000, seed: 0, ..Default::default() }).unwrap()
}

fn benches(c: &mut Criterion) {
    let data = million();
    let mut sampler = Sampler::new(&data, 0).unwrap();
    let mut batch = Batch::default();
    c.bench_function("sample 1024 of 1M", |b| b.iter(|| sampler.sample_into(1024, &mut batch)));

    let env = envs::make("BallRun").unwrap();
    // A composite task: progress along +x minus an action penalty; |y| <= 2 and speed <= 2.5.
    let reward = TaskFn::Sum {
        terms: vec![
            TaskFn::Progress { target: vec![1e4, 0.0] }.scaled(10.0),
            TaskFn::ActionNorm.scaled(-0.5),
        ],
    };
    let cost = Constraint::All {
        of: vec![TaskFn::Position { axis: 1 }.abs().at_most(2.0), TaskFn::Speed.at_most(2.5)],
    };
    let relabeller = Relabeller::new(env.spec(), &reward, &cost).unwrap();
    let mut g = c.benchmark_group("1M transitions");
    g.sample_size(10);
    g.bench_function("relabel (reward, cost, 2 signals at s and s')", |b| {
        b.iter(|| relabeller.relabel(&data).unwrap())
    });
    let path = std::env::temp_dir().join(format!("fbsafe-bench-{}.hdf5", std::process::id()));
    datasets::save(&data, &path).unwrap();
    g.bench_function("load DSRL HDF5", |b| b.iter(|| datasets::load(&path).unwrap()));
    g.finish();
    std::fs::remove_file(&path).ok();
}

criterion_group!(group, benches);
criterion_main!(group);
