//! One update of each baseline at OSRL's sizes (batch 512, 256-unit networks) on BallRun-shaped
#![allow(missing_docs)]
//! data: `cargo bench -p baselines`.

use baselines::{
    Baseline, BatchSampler, Bc, BcConfig, Coptidice, CoptidiceConfig, Cpq, CpqConfig, Labels, OfflineData,
    SeededNoise,
};
use criterion::{criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let mut env = envs::make("BallRun").unwrap();
    let data = datasets::collect(
        env.as_mut(),
        &datasets::CollectConfig { transitions: 20_000, ..Default::default() },
    )
    .unwrap();
    let data = OfflineData::new(&data, Labels::Recorded).unwrap();
    let mut sampler = BatchSampler::new(0, 0.1, 1.0);
    let mut batch = baselines::Batch::default();
    sampler.sample_into(&data, 512, &mut batch);
    let mut noise = SeededNoise::new(0);
    let threads: usize =
        std::env::var("BASELINES_BENCH_THREADS").ok().and_then(|v| v.parse().ok()).unwrap_or(1);
    nn::set_threads(threads);
    let mut group = c.benchmark_group(format!("baseline update (batch 512, {threads} threads)"));
    group.sample_size(10);
    let mut bc = Bc::new(BcConfig::default(), 7, 2).unwrap();
    group.bench_function("bc", |b| b.iter(|| bc.update(&batch, &mut noise).unwrap()));
    let mut cpq = Cpq::new(CpqConfig::osrl(20.0, 100), 7, 2, 1.0).unwrap();
    group.bench_function("cpq", |b| b.iter(|| cpq.update(&batch, &mut noise).unwrap()));
    let mut cop = Coptidice::new(CoptidiceConfig::osrl(20.0, 100), &data).unwrap();
    group.bench_function("coptidice", |b| b.iter(|| cop.update(&batch, &mut noise).unwrap()));
    group.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
