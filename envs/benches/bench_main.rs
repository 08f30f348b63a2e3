//! Steps per second of every built-in environment (random actions, resets included).
//! `fbsafe bench envs --python .venv/bin/python` prints the same figures beside the real
//! Bullet-Safety-Gym.
#![allow(missing_docs)] // criterion_group! generates an undocumented function

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use envs::Step;
use rand::{Rng, SeedableRng};

const STEPS: usize = 10_000;

fn env_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.throughput(Throughput::Elements(STEPS as u64));
    for name in envs::names() {
        let mut env = envs::make(name).expect("built-in env");
        let dim = env.spec().action_dim();
        let mut rng = rand::rngs::StdRng::seed_from_u64(0);
        let table: Vec<f64> = (0..4096 * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut step = Step::default();
        env.reset(Some(0));
        group.bench_function(name, |b| {
            b.iter(|| {
                for i in 0..STEPS {
                    let k = (i % 4096) * dim;
                    env.step_into(black_box(&table[k..k + dim]), &mut step).expect("valid action");
                    if step.done() {
                        env.reset(None);
                    }
                }
                black_box(step.reward)
            })
        });
    }
    group.finish();
}

criterion_group!(benches, env_steps);
criterion_main!(benches);
