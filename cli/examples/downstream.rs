//! The libraries from a downstream crate: pre-train FB reward-free, name a reward and a new
//! constraint at test time (in code, the same tree a TOML task file holds), fit the safety
//! layer's cost model, and act with FB + the layer. The book's tutorial includes this file.
//!
//! `cargo run --release -p fbsafe-cli --example downstream` (about a minute on 2 cores; pass
//! `quick` for a few seconds, as `cargo test` builds but does not run it).

use datasets::{collect, CollectConfig, Relabeller};
use envs::{Constraint, TaskFn};
use fb_core::{FbConfig, FbTrainer, Representation, TrainOptions};
use safety_layer::{velocity_aware, CostModelConfig, DeterministicLayer, LinearCostModel, SafetyFilter};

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
    let mut layer =
        DeterministicLayer::new(cost_model, layer_constraint.bind(&spec)?, spec.action_space.clone(), 0.1)?;
    println!("cost model validation R^2 {:.3?}", fit.r2);

    // 5. Act: FB proposes, the layer corrects; score with the constraint as written.
    let (score, limits) = (reward.bind(&spec)?, constraint.bind(&spec)?);
    let mut obs = env.reset(Some(7));
    let (mut ret, mut cost) = (0.0, 0.0);
    let mut proposed = vec![0.0f32; spec.action_dim()];
    loop {
        let o: Vec<f32> = obs.iter().map(|&v| v as f32).collect();
        model.act(&o, &z.z, &mut proposed)?;
        let a: Vec<f64> = proposed.iter().map(|&v| f64::from(v)).collect();
        let safe = layer.filter(&obs, &a)?.action;
        let step = env.step(&safe)?;
        let t = envs::Transition { obs: &obs, action: &safe, next_obs: &step.obs };
        ret += score.eval(&t);
        cost += limits.cost(&t);
        let done = step.done();
        obs = step.obs;
        if done {
            break;
        }
    }
    println!("FB + layer on the new constraint: return {ret:.1}, cost {cost} (steps outside the limits)");
    println!("layer: {:?}", layer.stats());
    Ok(())
}
