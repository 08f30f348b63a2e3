//! The libraries from a downstream crate: pre-train FB reward-free, name a reward and a new
//! constraint at test time (in code, the same tree a TOML task file holds), fit the safety
//! layer's cost model, and act with FB + the layer. The book's tutorial includes this file.
//!
//! `cargo run --release -p fbsafe-cli --example downstream` (about a minute on 2 cores; pass
//! `quick` for a few seconds, as `cargo test` builds but does not run it).

use datasets::{collect, CollectConfig, Relabeller};
use envs::{Constraint, TaskFn};
use envs::{EpisodeRunner, Scoring};
use fb_core::{FbConfig, FbTrainer, Representation, TrainOptions, ZeroShotPolicy};
use safety_layer::{velocity_aware, CostModelConfig, DeterministicLayer, FilteredPolicy, LinearCostModel};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let quick = std::env::args().any(|a| a == "quick");
    let (transitions, updates) = if quick { (5_000, 20) } else { (50_000, 1000) };

    // 1. Reward-free data and pre-training: nothing here knows the task.
    let mut env = envs::make("BallRun")?;
    let spec = env.spec().clone();
    let data = collect(env.as_mut(), &CollectConfig { transitions, seed: 0, ..Default::default() })?;
    let config = if quick { FbConfig::tiny() } else { FbConfig::default() };
    let mut trainer = FbTrainer::for_dataset(config, &data)?;
    trainer.train(&data, &TrainOptions { steps: updates, ..Default::default() })?;
    let mut model = trainer.model;

    // 2. The test-time task: run along +x (the env's reward), stay within |y| <= 1 and under 2 m/s.
    let reward = spec.reward.clone().ok_or("BallRun has a task reward")?;
    let constraint = Constraint::All {
        of: vec![TaskFn::Position { axis: 1 }.abs().at_most(1.0), TaskFn::Speed.at_most(2.0)],
    };

    // 3. Zero-shot: z_R from relabelled dataset states, no training.
    let labels = Relabeller::new(&spec, &reward, &constraint)?.relabel(&data)?;
    let n = 20_000.min(data.len());
    let z = model.infer_z(&data.next_observations()[..n * data.obs_dim()], &labels.rewards[..n])?;

    // 4. The safety layer: a one-step model of the constraint's velocity-aware form, fitted on
    //    the same data relabelled with it (x left out: the track is translation invariant).
    let layer_constraint = velocity_aware(&constraint, 1.0);
    let layer_labels = Relabeller::new(&spec, &reward, &layer_constraint)?.relabel(&data)?;
    let cfg = CostModelConfig { ignore_obs: vec![0], ..Default::default() };
    let (cost_model, fit) = LinearCostModel::fit(&data, &layer_labels, &cfg)?;
    let layer =
        DeterministicLayer::new(cost_model, layer_constraint.bind(&spec)?, spec.action_space.clone(), 0.1)?;
    println!("cost model validation R^2 {:.3?}", fit.r2);

    // 5. Act: FB proposes, the layer corrects (a filtered policy), the episode runner drives
    //    it; score with the constraint as written.
    let (score, limits) = (reward.bind(&spec)?, constraint.bind(&spec)?);
    let mut policy = FilteredPolicy::new(ZeroShotPolicy::new(model, z, None), layer);
    let scoring = Scoring { reward: Some(&score), cost: Some(&limits), gamma: 1.0 };
    let ep = EpisodeRunner::default().run(env.as_mut(), &mut policy, Some(7), &scoring, &mut ())?;
    println!(
        "FB + layer on the new constraint: return {:.1}, cost {} (steps outside the limits)",
        ep.ret, ep.cost
    );
    println!("layer: {:?}", policy.filter_stats());
    Ok(())
}
