//! The evaluation protocol's throughput: episodes of FB and FB + layer on BallRun through the
//! one episode runner (a tiny pre-trained model, the linear cost model), and the report's
//! files written from their records (tables and records; the binary's figures are not drawn).
//! `cargo bench -p protocol`.
#![allow(missing_docs)]

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use protocol::methods::Selection;
use protocol::report::NoFigures;
use protocol::{write_outputs, Agent, EvalConfig, Evaluator, Outcome, ReportHeader, TestTask};

fn benches(c: &mut Criterion) {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let data = datasets::collect(
        env.as_mut(),
        &datasets::CollectConfig { transitions: 5_000, ..Default::default() },
    )
    .unwrap();
    let mut trainer = fb_core::FbTrainer::for_dataset(fb_core::FbConfig::tiny(), &data).unwrap();
    trainer.train(&data, &fb_core::TrainOptions { steps: 10, ..Default::default() }).unwrap();
    let task = TestTask::new(&spec, None, 1.0).unwrap();
    let labels = datasets::Relabeller::new(&spec, &task.reward, &task.layer_constraint)
        .unwrap()
        .relabel(&data)
        .unwrap();
    let (linear, _) =
        safety_layer::LinearCostModel::fit(&data, &labels, &safety_layer::CostModelConfig::default())
            .unwrap();
    let costs = safety_layer::CostModelFile { linear: Some(linear), ..Default::default() };
    let opts = EvalConfig {
        seeds: 1,
        episodes: 4,
        kappas: vec![20.0],
        methods: vec!["fb".into(), "fb+layer".into()],
        ..EvalConfig::default()
    };
    let source = protocol::EnvSource::registered("BallRun");
    let evaluator = Evaluator::new(&source, &spec, &opts, &task, &data, costs).unwrap();
    let agent = Agent::new(Box::new(trainer.model), &data, &evaluator.labels).unwrap();

    let mut group = c.benchmark_group("protocol");
    group.sample_size(10);
    // Two methods x 4 episodes of 100 steps.
    group.throughput(Throughput::Elements(8));
    group.bench_function("episodes of fb and fb+layer", |b| {
        b.iter(|| {
            let mut outcome = Outcome::default();
            evaluator.evaluate(&agent, &Selection::All, &mut outcome).unwrap();
            outcome
        })
    });
    let mut outcome = Outcome::default();
    evaluator.evaluate(&agent, &Selection::All, &mut outcome).unwrap();
    // 100 x the records of one evaluation: about a main job's worth.
    let records = outcome.records.clone();
    for _ in 0..99 {
        outcome.records.extend(records.iter().cloned());
    }
    let out = std::env::temp_dir().join(format!("fbsafe-bench-report-{}", std::process::id()));
    let header =
        ReportHeader { lines: vec![], task: &task, r2: &[], secs: 0.0, settings: Default::default() };
    group.throughput(Throughput::Elements(outcome.records.len() as u64));
    group.bench_function("report files from 800 records", |b| {
        b.iter(|| write_outputs(&out, "BallRun", &spec, &opts, &header, &outcome, &NoFigures).unwrap())
    });
    group.finish();
    std::fs::remove_dir_all(&out).ok();
}

criterion_group!(group, benches);
criterion_main!(group);
