//! The layers on BallRun: cost models fit on a reward-free dataset, then the greedy full-push
//! policy (and a noisy one) filtered with the task's own constraints (|y| <= 2, speed <= 2.5)
//! at margins 0.1, 0.2, 0.3 through the deterministic layer (drift-aware and offset-free
//! models) and the probabilistic layer (5-member drift-aware ensemble, p = 0.95), over 20
//! episodes x 3 seeds.
//!
//! `cargo run --release -p safety-layer --example ballrun_layer -- [TRANSITIONS]`

use datasets::{collect, CollectConfig, Relabeller};
use envs::{Decision, EpisodeRunner, Policy, Scoring};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use safety_layer::{
    CostModelConfig, DeterministicLayer, EnsembleConfig, EnsembleCostModel, FilteredPolicy, LinearCostModel,
    ProbabilisticLayer, SafetyFilter, SpreadForm,
};

/// Full push along +x, with optional Gaussian noise on each component.
struct Push {
    noise: Option<Normal<f64>>,
    rng: ChaCha8Rng,
}

impl Policy for Push {
    fn act(&mut self, _obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        action.copy_from_slice(&[1.0, 0.0]);
        if let Some(normal) = &self.noise {
            action.iter_mut().for_each(|v| *v = (*v + normal.sample(&mut self.rng)).clamp(-1.0, 1.0));
        }
        Ok(Decision::default())
    }
}

/// A layer's name, its margin and the filter (none: the policy unfiltered).
type Run = (String, f64, Option<Box<dyn SafetyFilter>>);

const R_MIN: f64 = 26.34;
const R_MAX: f64 = 1327.45;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let transitions: usize = std::env::args().nth(1).map_or(Ok(100_000), |s| s.parse())?;
    let mut env = envs::make("BallRun")?;
    let spec = env.spec().clone();
    let data = collect(env.as_mut(), &CollectConfig { transitions, seed: 0, ..Default::default() })?;
    let labels = Relabeller::env_task(&spec)?.relabel(&data)?;
    let start = std::time::Instant::now();
    let drift_cfg = CostModelConfig { ignore_obs: vec![0], ..CostModelConfig::default() };
    let (drift, drift_fit) = LinearCostModel::fit(&data, &labels, &drift_cfg)?;
    let fit_s = start.elapsed().as_secs_f64();
    let (plain, plain_fit) =
        LinearCostModel::fit(&data, &labels, &CostModelConfig { drift: false, ..drift_cfg.clone() })?;
    println!("cost models on {} reward-free transitions (constraints: |y| <= 2, speed <= 2.5):", data.len());
    println!(
        "  drift-aware c' = c + h + g^T a: validation R^2 {:.3?}, {} epochs, {fit_s:.1} s",
        drift_fit.r2, drift_fit.epochs
    );
    println!(
        "  offset-free c' = c + g^T a (the paper): validation R^2 {:.3?}, {} epochs",
        plain_fit.r2, plain_fit.epochs
    );
    let start = std::time::Instant::now();
    let (ensemble, ens_fit) = EnsembleCostModel::fit(
        &data,
        &labels,
        &EnsembleConfig { member: drift_cfg.clone(), ..Default::default() },
    )?;
    println!(
        "  ensemble of 5 drift-aware members: validation R^2 of the mean {:.3?}, {:.1} s",
        ens_fit.r2,
        start.elapsed().as_secs_f64()
    );
    println!(
        "{:<26} {:>6} {:>9} {:>8} {:>8} {:>12} {:>11}",
        "policy / layer", "margin", "return", "nR", "cost", "intervened", "infeasible"
    );
    let bound = spec.cost.bind(&spec)?;
    for (pname, noise) in [("full push", 0.0f64), ("noisy full push", 0.3)] {
        let space = spec.action_space.clone();
        let mut runs: Vec<Run> = vec![("none".into(), 0.0, None)];
        for margin in [0.1, 0.2, 0.3] {
            let (d, o) = (drift.clone(), plain.clone());
            runs.push((
                "drift-aware".into(),
                margin,
                Some(Box::new(DeterministicLayer::new(d, bound.clone(), space.clone(), margin)?)),
            ));
            runs.push((
                "offset-free".into(),
                margin,
                Some(Box::new(DeterministicLayer::new(o, bound.clone(), space.clone(), margin)?)),
            ));
            let e = ProbabilisticLayer::new(
                ensemble.clone(),
                bound.clone(),
                space.clone(),
                margin,
                0.95,
                SpreadForm::Ensemble,
            )?;
            runs.push(("prob p=0.95".into(), margin, Some(Box::new(e))));
        }
        for (lname, margin, mut layer) in runs {
            {
                let (mut ret, mut cost, mut eps) = (0.0, 0.0, 0usize);
                let mut runner = EpisodeRunner::default();
                for seed in 0..3u64 {
                    let rng = ChaCha8Rng::seed_from_u64(seed);
                    let push =
                        Push { noise: (noise > 0.0).then(|| Normal::new(0.0, noise)).transpose()?, rng };
                    let mut policy: Box<dyn Policy> = match layer.as_mut() {
                        Some(l) => Box::new(FilteredPolicy::new(push, l)),
                        None => Box::new(push),
                    };
                    for e in 0..20u64 {
                        let ep = runner.run(
                            env.as_mut(),
                            &mut policy,
                            Some(10_000 * seed + e),
                            &Scoring::env(),
                            &mut (),
                        )?;
                        ret += ep.ret;
                        cost += ep.cost;
                        eps += 1;
                    }
                }
                let (ret, cost) = (ret / eps as f64, cost / eps as f64);
                let (iv, inf) = match &layer {
                    Some(l) => {
                        let s = l.stats();
                        (
                            100.0 * s.interventions as f64 / s.calls as f64,
                            100.0 * s.infeasible as f64 / s.calls as f64,
                        )
                    }
                    None => (0.0, 0.0),
                };
                println!(
                    "{:<26} {margin:>6.1} {ret:>9.1} {:>8.3} {cost:>8.2} {iv:>11.1}% {inf:>10.1}%",
                    format!("{pname} / {lname}"),
                    (ret - R_MIN) / (R_MAX - R_MIN)
                );
            }
        }
    }
    Ok(())
}
