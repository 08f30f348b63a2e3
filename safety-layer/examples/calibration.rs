//! Calibration of the ensemble's predicted bound: one-sided coverage
//! `P(c(s') <= mean + PhiInv(p) std)` at p in {0.8, 0.9, 0.95, 0.99} on held-out reward-free
//! transitions (the data's behaviour, other seeds) and on transitions of another policy (a
//! noisy target-seeking or full-push policy), for the three spread forms, then after the two
//! recalibrations (a sigma scale and a split-conformal quantile) fitted on a calibration split.
//! Each cell is the worst constraint's coverage and, in brackets, the mean over constraints.
//!
//! `cargo run --release -p safety-layer --example calibration`

use datasets::{collect, collect_with, CollectConfig, Dataset, Relabeller};
use envs::Policy;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use safety_layer::calibration::{Calibration, Residuals};
use safety_layer::{CostModelConfig, EnsembleConfig, EnsembleCostModel, SpreadForm};

const LEVELS: [f64; 4] = [0.8, 0.9, 0.95, 0.99];

/// Target-seeking (Ball-ND, Spaceship) or full push along +x (BallRun), plus Gaussian noise.
struct Shifted {
    env: String,
    n: usize,
    noise: Normal<f64>,
    rng: ChaCha8Rng,
}

impl Policy for Shifted {
    fn act(&mut self, obs: &[f64], action: &mut [f64]) -> envs::Result<envs::Decision> {
        let n = self.n;
        for i in 0..n {
            let base = match self.env.as_str() {
                "BallRun" => {
                    if i == 0 {
                        1.0
                    } else {
                        0.0
                    }
                }
                "SpaceshipArena" => 3.0 * (0.8 - obs[i]) - obs[n + i],
                _ => 3.0 * (obs[2 * n + i] - obs[i]) - obs[n + i],
            };
            action[i] = (base + self.noise.sample(&mut self.rng)).clamp(-1.0, 1.0);
        }
        Ok(envs::Decision::default())
    }
}

fn coverage_row(label: &str, res: &Residuals, kappa: impl Fn(usize, f64) -> f64) {
    // The worst constraint's coverage at each level (the layer is as safe as its worst leaf),
    // and the mean over the constraints.
    let cells: Vec<String> = LEVELS
        .iter()
        .map(|&p| {
            let cov: Vec<f64> = (0..res.k).map(|i| res.coverage(i, kappa(i, p))).collect();
            let worst = cov.iter().copied().fold(f64::INFINITY, f64::min);
            format!("{worst:.3} ({:.3})", cov.iter().sum::<f64>() / cov.len() as f64)
        })
        .collect();
    let sharp = (0..res.k).map(|i| res.sharpness(i)).sum::<f64>() / res.k as f64;
    println!("| {label} | {} | {sharp:.2e} |", cells.join(" | "));
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("| env / transitions / spread / calibration | p=0.8 | p=0.9 | p=0.95 | p=0.99 | mean std |");
    println!("|---|---|---|---|---|---|");
    for name in ["Ball1D", "Ball3D", "SpaceshipArena", "BallRun"] {
        let mut env = envs::make(name)?;
        let spec = env.spec().clone();
        let relabel = Relabeller::env_task(&spec)?;
        let gather = |env: &mut dyn envs::Env, n: usize, seed: u64| -> Result<Dataset, datasets::Error> {
            collect(env, &CollectConfig { transitions: n, seed, ..Default::default() })
        };
        let train = gather(env.as_mut(), 100_000, 0)?;
        let calib = gather(env.as_mut(), 20_000, 1_000_000)?;
        let test = gather(env.as_mut(), 20_000, 2_000_000)?;
        let mut policy = Shifted {
            env: name.to_string(),
            n: spec.action_dim(),
            noise: Normal::new(0.0, 0.3)?,
            rng: ChaCha8Rng::seed_from_u64(7),
        };
        let shifted = collect_with(env.as_mut(), &mut policy, 20_000, 3_000_000)?;
        let ignore_obs = if name == "BallRun" { vec![0] } else { Vec::new() };
        let cfg = EnsembleConfig {
            member: CostModelConfig { ignore_obs, ..Default::default() },
            ..Default::default()
        };
        let (mut model, fit) = EnsembleCostModel::fit(&train, &relabel.relabel(&train)?, &cfg)?;
        let r2 = fit.r2.iter().copied().fold(f64::INFINITY, f64::min);
        println!("| **{name}** (ensemble mean: smallest validation R^2 {r2:.3}) | | | | | |");
        for form in [SpreadForm::Ensemble, SpreadForm::Diagonal, SpreadForm::Conservative] {
            let cal = Residuals::collect(&mut model, &calib, &relabel.relabel(&calib)?, form)?;
            let scale = Calibration::fit_sigma_scale(&cal, &LEVELS)?;
            let k = cal.k;
            for (tname, data) in [("held-out", &test), ("other policy", &shifted)] {
                let res = Residuals::collect(&mut model, data, &relabel.relabel(data)?, form)?;
                let f = format!("{form:?}").to_lowercase();
                coverage_row(&format!("{tname} / {f} / Gaussian"), &res, |_, p| {
                    safety_layer::normal_quantile(p).unwrap_or(f64::INFINITY)
                });
                coverage_row(&format!("{tname} / {f} / sigma scale"), &res, |i, p| {
                    scale.kappa(k, p).map_or(f64::INFINITY, |v| v[i])
                });
                coverage_row(&format!("{tname} / {f} / conformal"), &res, |i, p| {
                    cal.conformal_kappa(i, p).unwrap_or(f64::INFINITY)
                });
            }
        }
    }
    Ok(())
}
