//! One FB and one VC-FB update at the CPU preset and the paper sizes, and acting latency.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion};
use datasets::{Batch, Dataset, Sampler};
use fb_core::{FbConfig, FbTrainer, Representation};
use rand::{Rng, SeedableRng};

fn random_data(obs: usize, act: usize, n: usize) -> Dataset {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut d = Dataset::new(obs, act);
    for i in 0..n {
        let s: Vec<f64> = (0..obs).map(|_| rng.random_range(-1.0..1.0)).collect();
        let s2: Vec<f64> = (0..obs).map(|_| rng.random_range(-1.0..1.0)).collect();
        let a: Vec<f64> = (0..act).map(|_| rng.random_range(-1.0..1.0)).collect();
        d.push(&s, &a, &s2, 0.0, 0.0, false, i % 100 == 99);
    }
    d
}

fn bench_update(c: &mut Criterion, name: &str, config: FbConfig) {
    let data = random_data(7, 2, 20_000);
    let mut sampler = Sampler::new(&data, 0).unwrap();
    let mut t = FbTrainer::for_dataset(config.clone(), &data).unwrap();
    let (mut batch, mut states) = (Batch::default(), Vec::new());
    let mut g = c.benchmark_group("fb update");
    g.sample_size(10);
    g.bench_function(name, |b| {
        b.iter(|| {
            sampler.sample_into(config.batch, &mut batch);
            sampler.sample_states_into(config.batch, &mut states);
            t.update(&batch, &states).unwrap()
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_update(c, "FB cpu preset (h256 d32 b512)", FbConfig::default());
    bench_update(c, "VC-FB cpu preset (h256 d32 b512)", FbConfig::default().with_vc());
    bench_update(c, "FB paper size (h1024 d50 b1024)", FbConfig::paper());
    let data = random_data(7, 2, 1000);
    let mut t = FbTrainer::for_dataset(FbConfig::default(), &data).unwrap();
    let z = vec![1.0f32; 32];
    let obs = [0.1f32; 7];
    let mut action = [0.0f32; 2];
    c.bench_function("act one observation (cpu preset)", |b| {
        b.iter(|| t.model.act(&obs, &z, &mut action).unwrap())
    });
}

criterion_group!(group, benches);
criterion_main!(group);
