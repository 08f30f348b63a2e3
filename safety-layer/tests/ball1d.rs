//! On Ball1D the true one-step model is known: an action sets the velocity, then four damped
//! sub-steps move the ball by `k a` with `k = 0.1 (1 + 0.95 + 0.95^2 + 0.95^3) = 0.37099`, from
//! any state (kollerlukas/safe-explorer's Ball-ND). The constraint signals are `-x` (for `x >= 0.1`)
//! and `x` (for `x <= 0.9`), so the learned sensitivities must be `-k` and `+k`, and the drift 0.
//!
//! The data are uniform random actions, as in the paper. With the default mixture behaviour
//! (held and OU actions, which the observed velocity predicts) g was off by up to 2.7 % at the
//! start state: a persistent action lets the model trade `g a` for a drift in `v`.

use datasets::{collect, BehaviourKind, CollectConfig, Relabeller};
use safety_layer::{
    CostModel, CostModelConfig, EnsembleConfig, EnsembleCostModel, LinearCostModel, SpreadForm,
    UncertainCostModel,
};

const K: f64 = 0.1 * (1.0 + 0.95 + 0.9025 + 0.857_375);
/// Stated tolerance: 2 % of k on g, 0.005 (1.3 % of k) on the drift, at every probed state.
const G_TOL: f64 = 0.02 * K;
const H_TOL: f64 = 0.005;

fn data() -> (datasets::Dataset, datasets::Relabelled) {
    let mut env = envs::make("Ball1D").unwrap();
    let spec = env.spec().clone();
    let data = collect(
        env.as_mut(),
        &CollectConfig { transitions: 20_000, seed: 3, behaviour: BehaviourKind::Uniform },
    )
    .unwrap();
    let labels = Relabeller::env_task(&spec).unwrap().relabel(&data).unwrap();
    (data, labels)
}

fn probe(model: &mut dyn CostModel, data: &datasets::Dataset, drift: bool) {
    for row in (0..data.len()).step_by(97).take(200) {
        let obs: Vec<f64> = data.obs(row).iter().map(|&v| f64::from(v)).collect();
        let x = obs[0];
        // Inside the unit interval (the dataset's terminal rows may sit just outside).
        if !(0.0..=1.0).contains(&x) {
            continue;
        }
        let lin = model.linearise(&obs, &[-x, x]).unwrap();
        assert!((lin.g[0] + K).abs() < G_TOL, "g_lower {} vs {} at x = {x} (drift {drift})", lin.g[0], -K);
        assert!((lin.g[1] - K).abs() < G_TOL, "g_upper {} vs {} at x = {x} (drift {drift})", lin.g[1], K);
        if drift {
            assert!(lin.h.iter().all(|h| h.abs() < H_TOL), "drift {:?} at x = {x}", lin.h);
        } else {
            assert_eq!(lin.h, vec![0.0, 0.0]);
        }
    }
}

#[test]
fn learned_sensitivities_match_the_analytic_ones() {
    let (data, labels) = data();
    for drift in [true, false] {
        let cfg = CostModelConfig { drift, max_epochs: 40, ..Default::default() };
        let (mut model, fit) = LinearCostModel::fit(&data, &labels, &cfg).unwrap();
        assert!(fit.r2.iter().all(|&r| r > 0.999), "R^2 {:?}", fit.r2);
        probe(&mut model, &data, drift);
    }
}

#[test]
fn the_ensemble_agrees_and_is_sure_of_it() {
    let (data, labels) = data();
    let cfg = EnsembleConfig {
        member: CostModelConfig { max_epochs: 40, ..Default::default() },
        members: 3,
        threads: 2,
    };
    let (mut model, fit) = EnsembleCostModel::fit(&data, &labels, &cfg).unwrap();
    assert!(fit.r2.iter().all(|&r| r > 0.999), "R^2 {:?}", fit.r2);
    probe(&mut model, &data, true);
    let obs: Vec<f64> = data.obs(10).iter().map(|&v| f64::from(v)).collect();
    let lin = model.linearise_uncertain(&obs, &[-obs[0], obs[0]]).unwrap();
    assert_eq!((lin.members, lin.member_g.len()), (3, 6));
    // The members' spread at a full action is a small fraction of the effect of the action.
    for form in [SpreadForm::Ensemble, SpreadForm::Diagonal, SpreadForm::Conservative] {
        let s = lin.spread(1, form).at(&[1.0]);
        assert!(s < 0.05 * K, "{form:?} spread {s}");
    }
    // The exact spread never exceeds the conservative bound.
    for a in [-1.0, -0.3, 0.0, 0.5, 1.0] {
        let exact = lin.spread(1, SpreadForm::Ensemble).at(&[a]);
        let bound = lin.spread(1, SpreadForm::Conservative).at(&[a]);
        assert!(exact <= bound + 1e-12, "{exact} > {bound} at a = {a}");
    }
}
