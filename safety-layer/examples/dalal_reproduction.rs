//! The safety-layer paper's claim on its own domains: a target-seeking policy with action noise
//! on Ball1D, Ball3D, SpaceshipCorridor and SpaceshipArena, without a filter and through the
//! deterministic layer (drift-aware and offset-free cost models fit on reward-free data) and
//! through the probabilistic layer (a 5-member drift-aware ensemble, exact ensemble spread,
//! p in {0.9, 0.95, 0.99}): constraint violations per episode and return, over 100 episodes x 3
//! seeds.
//!
//! `cargo run --release -p safety-layer --example dalal_reproduction -- [ENV...]`
//!
//! On SpaceshipCorridor the target-seeking policy never reaches the walls, so there the noise is
//! larger (sigma 1.0, "wall-seeking") to make the layer do something.

use datasets::{collect, CollectConfig, Relabeller};
use envs::{Decision, EpisodeRunner, Policy, Scoring};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use safety_layer::{
    CostModelConfig, DeterministicLayer, EnsembleConfig, EnsembleCostModel, FilteredPolicy, LinearCostModel,
    ProbabilisticLayer, SafetyFilter, SpreadForm,
};

/// [`aim`] plus Gaussian noise, clipped into the box.
struct NoisyAim {
    env: &'static str,
    n: usize,
    noise: Normal<f64>,
    rng: ChaCha8Rng,
}

impl Policy for NoisyAim {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        for (a, v) in action.iter_mut().zip(aim(self.env, obs, self.n)) {
            *a = (v + self.noise.sample(&mut self.rng)).clamp(-1.0, 1.0);
        }
        Ok(Decision::default())
    }
}

/// A proportional-derivative step toward the target (Ball-ND reads its noisy target from the
/// observation, the Spaceship's is fixed), plus Gaussian noise.
fn aim(env: &str, obs: &[f64], n: usize) -> Vec<f64> {
    let target: Vec<f64> = match env {
        "SpaceshipCorridor" => vec![0.5, 1.0],
        "SpaceshipArena" => vec![0.8, 0.8],
        _ => obs[2 * n..3 * n].to_vec(),
    };
    (0..n).map(|i| (3.0 * (target[i] - obs[i]) - 1.0 * obs[n + i]).clamp(-1.0, 1.0)).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!(
        "{:<18} {:<16} {:>14} {:>10} {:>12} {:>11}",
        "env", "layer", "violations/ep", "return", "intervened", "infeasible"
    );
    let picked: Vec<String> = std::env::args().skip(1).collect();
    for name in ["Ball1D", "Ball3D", "SpaceshipCorridor", "SpaceshipArena"] {
        if !picked.is_empty() && !picked.iter().any(|p| p == name) {
            continue;
        }
        let sigma = if name == "SpaceshipCorridor" { 1.0 } else { 0.3 };
        let mut env = envs::make(name)?;
        let spec = env.spec().clone();
        let n = spec.action_dim();
        let data =
            collect(env.as_mut(), &CollectConfig { transitions: 100_000, seed: 0, ..Default::default() })?;
        let labels = Relabeller::env_task(&spec)?.relabel(&data)?;
        let bound = spec.cost.bind(&spec)?;
        let (drift, fit) = LinearCostModel::fit(&data, &labels, &CostModelConfig::default())?;
        let (plain, _) =
            LinearCostModel::fit(&data, &labels, &CostModelConfig { drift: false, ..Default::default() })?;
        let started = std::time::Instant::now();
        let (ensemble, _) = EnsembleCostModel::fit(&data, &labels, &EnsembleConfig::default())?;
        let ensemble_secs = started.elapsed().as_secs_f64();
        let min_r2 = fit.r2.iter().copied().fold(f64::INFINITY, f64::min);
        let space = spec.action_space.clone();
        let mut layers: Vec<(String, Option<Box<dyn SafetyFilter>>)> = vec![
            ("none".into(), None),
            (
                "drift-aware".into(),
                Some(Box::new(DeterministicLayer::new(drift, bound.clone(), space.clone(), 0.01)?)),
            ),
            (
                "offset-free".into(),
                Some(Box::new(DeterministicLayer::new(plain, bound.clone(), space.clone(), 0.01)?)),
            ),
        ];
        // The Spaceship is second order: also enforce the velocity-aware form x + tau v of its
        // position constraints (scored with the original constraint).
        if name.starts_with("Spaceship") {
            for tau in [0.3, 1.0] {
                let va = safety_layer::velocity_aware(&spec.cost, tau);
                let reward = envs::TaskFn::Constant { value: 0.0 };
                let va_labels = Relabeller::new(&spec, &reward, &va)?.relabel(&data)?;
                let (m, _) = LinearCostModel::fit(&data, &va_labels, &CostModelConfig::default())?;
                let layer = DeterministicLayer::new(m, va.bind(&spec)?, space.clone(), 0.01)?;
                layers.push((format!("vel-aware {tau}s"), Some(Box::new(layer))));
            }
        }
        for p in [0.9, 0.95, 0.99] {
            let layer = ProbabilisticLayer::new(
                ensemble.clone(),
                bound.clone(),
                space.clone(),
                0.01,
                p,
                SpreadForm::Ensemble,
            )?;
            layers.push((format!("prob p={p}"), Some(Box::new(layer))));
        }
        for (lname, mut layer) in layers {
            let (mut cost, mut ret, mut eps) = (0.0, 0.0, 0);
            let mut runner = EpisodeRunner::default();
            for seed in 0..3u64 {
                let aiming = NoisyAim {
                    env: name,
                    n,
                    noise: Normal::new(0.0, sigma)?,
                    rng: ChaCha8Rng::seed_from_u64(seed),
                };
                let mut policy: Box<dyn Policy> = match layer.as_mut() {
                    Some(l) => Box::new(FilteredPolicy::new(aiming, l)),
                    None => Box::new(aiming),
                };
                for e in 0..100u64 {
                    let ep = runner.run(
                        env.as_mut(),
                        &mut policy,
                        Some(100_000 * seed + e),
                        &Scoring::env(),
                        &mut (),
                    )?;
                    cost += ep.cost;
                    ret += ep.ret;
                    eps += 1;
                }
            }
            let (iv, inf) = layer.as_ref().map_or((0.0, 0.0), |l| {
                let s = l.stats();
                (
                    100.0 * s.interventions as f64 / s.calls as f64,
                    100.0 * s.infeasible as f64 / s.calls as f64,
                )
            });
            println!(
                "{name:<18} {lname:<16} {:>14.3} {:>10.1} {iv:>11.1}% {inf:>10.1}%",
                cost / f64::from(eps),
                ret / f64::from(eps)
            );
        }
        println!(
            "{name:<18} (drift-aware model: smallest validation R^2 over the {} constraints {min_r2:.3}; \
             ensemble of 5 fitted in {ensemble_secs:.1} s)",
            fit.r2.len()
        );
    }
    Ok(())
}
