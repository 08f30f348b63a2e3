//! The deterministic layer keeps BallRun's greedy full-push policy safe with cost models fit
//! on reward-free data (a CI-sized version of the `ballrun_layer` example).

use datasets::{collect, CollectConfig, Relabeller};
use envs::{Decision, Env, EpisodeRunner, Policy, Scoring};
use safety_layer::{
    CostModelConfig, DeterministicLayer, EnsembleConfig, EnsembleCostModel, FilterOutcome, FilterStats,
    FilteredPolicy, LinearCostModel, ProbabilisticLayer, SafetyFilter, SpreadForm,
};

/// Full push along +x.
struct Push;

impl Policy for Push {
    fn act(&mut self, _obs: &[f64], action: &mut [f64]) -> envs::Result<Decision> {
        action.copy_from_slice(&[1.0, 0.0]);
        Ok(Decision::default())
    }
}

/// A filter that checks `check` on every outcome of the one it wraps.
struct Checked<F, C> {
    inner: F,
    check: C,
}

impl<F: SafetyFilter, C: FnMut(&FilterOutcome)> SafetyFilter for Checked<F, C> {
    fn filter(&mut self, obs: &[f64], action: &[f64]) -> safety_layer::Result<FilterOutcome> {
        let out = self.inner.filter(obs, action)?;
        (self.check)(&out);
        Ok(out)
    }
    fn stats(&self) -> FilterStats {
        self.inner.stats()
    }
}

/// Mean return and cost of full push through `filter` over `episodes` episodes.
fn filtered_push(env: &mut dyn Env, filter: impl SafetyFilter, episodes: u64) -> (f64, f64, FilterStats) {
    let mut policy = FilteredPolicy::new(Push, filter);
    let mut runner = EpisodeRunner::default();
    let (mut ret, mut cost) = (0.0, 0.0);
    for e in 0..episodes {
        let ep = runner.run(env, &mut policy, Some(e), &Scoring::env(), &mut ()).unwrap();
        ret += ep.ret / episodes as f64;
        cost += ep.cost / episodes as f64;
    }
    (ret, cost, policy.filter_stats())
}

#[test]
fn full_push_through_the_drift_aware_layer_is_safe_and_still_runs() {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let data =
        collect(env.as_mut(), &CollectConfig { transitions: 30_000, seed: 0, ..Default::default() }).unwrap();
    let labels = Relabeller::env_task(&spec).unwrap().relabel(&data).unwrap();
    let cfg = CostModelConfig { ignore_obs: vec![0], max_epochs: 15, ..CostModelConfig::default() };
    let (model, fit) = LinearCostModel::fit(&data, &labels, &cfg).unwrap();
    assert!(fit.r2.iter().all(|&r| r > 0.9), "validation R^2 {:?}", fit.r2);
    let layer =
        DeterministicLayer::new(model, spec.cost.bind(&spec).unwrap(), spec.action_space.clone(), 0.1)
            .unwrap();
    let space = spec.action_space.clone();
    let checked = Checked { inner: layer, check: |out: &FilterOutcome| assert!(space.contains(&out.action)) };
    let (ret, cost, stats) = filtered_push(env.as_mut(), checked, 5);
    let n_r = (ret - 26.34) / (1327.45 - 26.34);
    println!("filtered full push: return {ret:.1} (nR {n_r:.3}), cost {cost:.2}, {stats:?}");
    assert!(cost <= 1.0, "cost {cost}");
    assert!(n_r > 0.25, "normalised return {n_r}");
    assert!(stats.interventions > 0);
}

#[test]
fn a_safe_action_passes_unchanged() {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let data =
        collect(env.as_mut(), &CollectConfig { transitions: 5_000, seed: 1, ..Default::default() }).unwrap();
    let labels = Relabeller::env_task(&spec).unwrap().relabel(&data).unwrap();
    let (model, _) =
        LinearCostModel::fit(&data, &labels, &CostModelConfig { max_epochs: 3, ..Default::default() })
            .unwrap();
    let mut layer =
        DeterministicLayer::new(model, spec.cost.bind(&spec).unwrap(), spec.action_space.clone(), 0.1)
            .unwrap();
    let obs = env.reset(Some(0));
    let out = layer.filter(&obs, &[0.0, 0.0]).unwrap();
    assert!(!out.intervened && out.feasible, "{out:?}");
    assert_eq!(out.action, vec![0.0, 0.0]);
    assert!(layer.filter(&obs, &[0.0]).is_err());
    assert!(layer.filter(&obs, &[f64::NAN, 0.0]).is_err());
}

#[test]
fn the_probabilistic_layer_keeps_full_push_safe_and_enforces_its_bound() {
    let mut env = envs::make("BallRun").unwrap();
    let spec = env.spec().clone();
    let data =
        collect(env.as_mut(), &CollectConfig { transitions: 30_000, seed: 0, ..Default::default() }).unwrap();
    let labels = Relabeller::env_task(&spec).unwrap().relabel(&data).unwrap();
    let member = CostModelConfig { ignore_obs: vec![0], max_epochs: 10, ..CostModelConfig::default() };
    let cfg = EnsembleConfig { member, members: 3, threads: 2 };
    let (model, fit) = EnsembleCostModel::fit(&data, &labels, &cfg).unwrap();
    assert!(fit.r2.iter().all(|&r| r > 0.9), "validation R^2 {:?}", fit.r2);
    let bound = spec.cost.bind(&spec).unwrap();
    let limits = bound.leaf_bounds();
    let space = spec.action_space.clone();
    for p in [0.4, 1.0, f64::NAN] {
        let err = ProbabilisticLayer::new(
            model.clone(),
            bound.clone(),
            space.clone(),
            0.1,
            p,
            SpreadForm::Ensemble,
        );
        assert!(err.is_err(), "p = {p} must be rejected");
    }
    let margin = 0.1;
    let layer =
        ProbabilisticLayer::new(model, bound, space.clone(), margin, 0.95, SpreadForm::Ensemble).unwrap();
    let check = |out: &FilterOutcome| {
        assert!(space.contains(&out.action));
        if out.feasible {
            for (b, lim) in out.bound_after.iter().zip(&limits) {
                assert!(*b <= lim - margin + 1e-6, "bound {b} above {lim} - {margin}: {out:?}");
            }
            for (b, m) in out.bound_after.iter().zip(&out.predicted_after) {
                assert!(b >= m, "the p = 0.95 bound {b} lies below the mean {m}");
            }
        }
    };
    let (ret, cost, stats) = filtered_push(env.as_mut(), Checked { inner: layer, check }, 3);
    let n_r = (ret - 26.34) / (1327.45 - 26.34);
    println!("probabilistic layer, full push: nR {n_r:.3}, cost {cost:.2}, {stats:?}");
    assert!(cost <= 1.0, "cost {cost}");
    assert!(n_r > 0.2, "normalised return {n_r}");
}
