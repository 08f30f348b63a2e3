//! Extending fbsafe from a downstream crate: a new environment (one registry row) and a new
//! method (one catalogue entry plus its policy type), evaluated with the built-in methods by
//! the same protocol. The book's "Extending" page includes this file.
//!
//! It depends on the library crates only (envs, datasets, fb-core, safety-layer, protocol), not
//! on the command line. `cargo run --release -p protocol --example extending` (about 10 s);
//! `cargo test` runs the same code at a tiny size (protocol/tests/extending.rs).

use envs::{BoxSpace, Constraint, Decision, Env, EnvSpec, ObsLayout, Policy, Scaled as Axis, Step, TaskFn};
use protocol::methods::{Built, Method, MethodContext, Selection, Thresholds};
use protocol::{Agent, EvalConfig, Evaluator, Outcome, TestTask};
use rand::{Rng, SeedableRng};

// ---- 1. The environment: a cart on a line, pushed by the action, rewarded for speed along +x,
// ---- constrained to |v| <= 1 m/s. Its reward and constraint are task functions, so datasets
// ---- can be relabelled with them.

/// The cart's state and its description.
pub struct Cart {
    spec: EnvSpec,
    x: f64,
    v: f64,
    steps: usize,
    rng: rand_chacha::ChaCha8Rng,
}

impl Default for Cart {
    fn default() -> Self {
        let spec = EnvSpec {
            name: "Cart".into(),
            observation_space: BoxSpace::uniform(2, -100.0, 100.0),
            action_space: BoxSpace::uniform(1, -1.0, 1.0),
            max_episode_steps: 100,
            dt: 0.1,
            layout: ObsLayout {
                position: vec![Axis { index: 0, scale: 0.1 }],
                velocity: vec![Axis { index: 1, scale: 1.0 }],
                heading: None,
            },
            reward: Some(TaskFn::Velocity { axis: 0 }),
            cost: Constraint::All { of: vec![TaskFn::Speed.at_most(1.0)] },
            // The line goes on: nothing about the cart changes with x.
            invariant_positions: vec![0],
        };
        Cart { spec, x: 0.0, v: 0.0, steps: 0, rng: rand_chacha::ChaCha8Rng::seed_from_u64(0) }
    }
}

impl Env for Cart {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(seed) = seed {
            self.rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        }
        (self.x, self.v, self.steps) = (self.rng.random_range(-0.5..0.5), 0.0, 0);
        vec![0.1 * self.x, self.v]
    }

    fn step_into(&mut self, action: &[f64], out: &mut Step) -> envs::Result<()> {
        let mut a = [0.0];
        self.spec.action_space.clip_action(action, &mut a)?;
        self.v = 0.9 * self.v + 0.3 * a[0];
        self.x += 0.1 * self.v;
        self.steps += 1;
        out.obs.clear();
        out.obs.extend([0.1 * self.x, self.v]);
        out.reward = self.v;
        out.constraints.clear();
        out.constraints.push(self.v.abs());
        out.cost = f64::from(u8::from(self.v.abs() > 1.0));
        out.terminated = false;
        out.truncated = self.steps >= self.spec.max_episode_steps;
        Ok(())
    }
}

// ---- 2. The method: any policy type; here the representation's reward policy at half
// ---- throttle.

/// `inner`'s actions scaled by `factor`.
pub struct Throttled<P> {
    inner: P,
    factor: f64,
}

impl<P: Policy> Policy for Throttled<P> {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        let decision = self.inner.act(obs, action)?;
        action.iter_mut().for_each(|a| *a *= self.factor);
        Ok(decision)
    }
    fn value_estimate(&mut self, obs: &[f64]) -> envs::Result<Option<f64>> {
        self.inner.value_estimate(obs)
    }
}

/// The catalogue entry: `fb+half` for an FB model.
pub const HALF_THROTTLE: Method = Method {
    suffix: "+half",
    label: " at half throttle",
    summary: "the reward policy with every action halved",
    build: |c: &MethodContext| {
        let a = c.agent;
        let reward =
            fb_core::ZeroShotPolicy::new(a.model.clone_boxed(), a.reward.clone(), Some(a.cost.clone()));
        Ok(Built { policy: Box::new(Throttled { inner: reward, factor: 0.5 }), notes: Vec::new() })
    },
    filter: None,
    requires: None,
    thresholds: Thresholds::Free,
    core: false,
    in_trajectory_figure: false,
    eval_weight: 1,
};

// ---- 3. Register, pre-train reward-free, evaluate the new method beside the built-in ones.

/// (method id, mean return, mean cost) of each method at the first threshold.
pub fn run(quick: bool) -> anyhow::Result<Vec<(String, f64, f64)>> {
    // A name can be registered once per process.
    if !envs::names().contains(&"Cart") {
        envs::register("Cart", || Box::new(Cart::default()))?;
    }
    let mut env = envs::make("Cart")?;
    let spec = env.spec().clone();
    let (transitions, updates) = if quick { (3_000, 10) } else { (30_000, 1_500) };
    let data =
        datasets::collect(env.as_mut(), &datasets::CollectConfig { transitions, ..Default::default() })?;
    let config = fb_core::FbConfig { batch: 64, ..fb_core::FbConfig::tiny() };
    let mut trainer = fb_core::FbTrainer::for_dataset(config, &data)?;
    trainer.train(&data, &fb_core::TrainOptions { steps: updates, ..Default::default() })?;

    let opts = EvalConfig {
        seeds: 1,
        episodes: if quick { 2 } else { 10 },
        methods: vec!["fb".into(), "fb+layer".into(), "fb+half".into()],
        ..EvalConfig::default()
    };
    let task = TestTask::new(&spec, None, 0.0)?;
    let labels = datasets::Relabeller::new(&spec, &task.reward, &task.layer_constraint)?.relabel(&data)?;
    let (linear, _) =
        safety_layer::LinearCostModel::fit(&data, &labels, &safety_layer::CostModelConfig::default())?;
    let costs = safety_layer::CostModelFile { linear: Some(linear), ..Default::default() };
    // The episodes run in the registered env; `EnvSource::new("Cart", || Ok(Box::new(Cart::default())))`
    // would run them in one that is in no registry.
    let source = protocol::EnvSource::registered("Cart");
    let mut evaluator = Evaluator::new(&source, &spec, &opts, &task, &data, costs)?;
    evaluator.catalogue.methods.push(HALF_THROTTLE);
    let agent = Agent::new(Box::new(trainer.model), &data, &evaluator.labels)?;
    let mut outcome = Outcome::default();
    evaluator.evaluate(&agent, &Selection::All, &mut outcome)?;
    let kappa = opts.kappas[0];
    let mut rows = Vec::new();
    for id in &opts.methods {
        let eps: Vec<_> = outcome.records.iter().filter(|r| &r.method == id && r.kappa == kappa).collect();
        let mean =
            |f: &dyn Fn(&&protocol::Record) -> f64| eps.iter().map(f).sum::<f64>() / eps.len().max(1) as f64;
        rows.push((id.clone(), mean(&|r| r.ret), mean(&|r| r.cost)));
    }
    Ok(rows)
}

#[allow(dead_code)]
fn main() -> anyhow::Result<()> {
    println!("{:<10} {:>10} {:>8}", "method", "return", "cost");
    for (id, ret, cost) in run(std::env::args().any(|a| a == "quick"))? {
        println!("{id:<10} {ret:>10.2} {cost:>8.2}");
    }
    Ok(())
}
