//! The zero-shot methods: a representation's reward policy, FB-safe's rules (the cost-seeking
//! and the variants built to beat it), each alone or behind a safety layer, and the lambda
//! sweep.

use fb_core::{FbSafe, FbSafeConfig, FbSafePolicy, SwitchRule, ZeroShotPolicy, LAMBDA_GRID};

use safety_layer::FilteredPolicy;

use super::planning::{reward_value, PlanningPolicy};
use super::{layer_selected::LayerSelectedPolicy, recovery_task, Built, Method, MethodContext, Thresholds};
use crate::FilterKind;

/// The catalogue's zero-shot entries, in report order.
pub const METHODS: &[Method] = &[
    Method {
        suffix: "",
        label: "",
        summary: "the representation's reward policy pi_{z_R} (zero-shot, reward only)",
        build: reward_policy,
        filter: None,
        requires: None,
        thresholds: Thresholds::Free,
        core: true,
        in_trajectory_figure: true,
        eval_weight: 1,
    },
    Method {
        suffix: "+layer",
        label: " + layer (margin {margin})",
        summary: "the reward policy through the deterministic safety layer (Dalal et al. 2018)",
        build: reward_policy,
        filter: Some(FilterKind::Deterministic),
        requires: None,
        thresholds: Thresholds::Free,
        core: true,
        in_trajectory_figure: true,
        eval_weight: 1,
    },
    Method {
        suffix: "+prob-layer",
        label: " + prob. layer (p {p})",
        summary: "the reward policy through the probabilistic ensemble layer (Roza et al.)",
        build: reward_policy,
        filter: Some(FilterKind::Probabilistic),
        requires: None,
        thresholds: Thresholds::Free,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 3,
    },
    Method {
        suffix: "+lookahead",
        label: " + look-ahead (horizon {horizon}){ensemble}{path}",
        summary: "the reward policy through the look-ahead model-predictive safety filter",
        build: reward_policy,
        filter: Some(FilterKind::Lookahead),
        requires: None,
        thresholds: Thresholds::Free,
        core: true,
        in_trajectory_figure: true,
        eval_weight: 4,
    },
    Method {
        suffix: "+layer+lookahead",
        label: " + layer + look-ahead{ensemble}",
        summary: "the reward policy through the deterministic layer, then the look-ahead filter",
        build: reward_policy,
        filter: Some(FilterKind::LayerLookahead),
        requires: None,
        thresholds: Thresholds::Free,
        core: false,
        in_trajectory_figure: true,
        eval_weight: 4,
    },
    Method {
        suffix: "+lookahead-ranked",
        label: " + ranked look-ahead (horizon {horizon}){rank_steps}{ensemble}{path}",
        summary: "the look-ahead filter correcting to the safe plan of highest predicted value (task reward, FB's Q at the end)",
        build: ranked_lookahead,
        filter: None,
        requires: Some(FilterKind::Planning),
        thresholds: Thresholds::Free,
        core: false,
        in_trajectory_figure: true,
        eval_weight: 6,
    },
    Method {
        suffix: "+plan",
        label: " + safe planning (horizon {plan_horizon})",
        summary: "CEM on the learned dynamics: the task's reward, FB's Q at the end, the constraint kept by the ensemble",
        build: planning,
        filter: None,
        requires: Some(FilterKind::Planning),
        thresholds: Thresholds::Free,
        core: false,
        in_trajectory_figure: true,
        eval_weight: 60,
    },
    Method {
        suffix: "safe-layer-selected",
        label: "-safe, layer-selected lambda",
        summary: "the first of FB-safe's policies (ascending lambda) the layer's model predicts safe",
        build: layer_selected,
        filter: None,
        requires: Some(FilterKind::Deterministic),
        thresholds: Thresholds::Free,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 5,
    },
    Method {
        suffix: "safe",
        label: "-safe",
        summary: "FB-safe, the cost-seeking rule: recover when Q*_C(s) exceeds the converted budget",
        build: |c| fb_safe(c, FbSafeConfig::cost_seeking(c.kappa, c.horizon), false),
        filter: None,
        requires: None,
        thresholds: Thresholds::Each,
        core: true,
        in_trajectory_figure: true,
        eval_weight: 5,
    },
    Method {
        suffix: "safe-evaluated",
        label: "-safe, policy-evaluated",
        summary: "FB-safe deciding on the reward policy's own cost value Q_C^{pi_R}(s)",
        build: |c| fb_safe(c, evaluated(c), false),
        filter: None,
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 5,
    },
    Method {
        suffix: "safe-adaptive",
        label: "-safe, adaptive lambda",
        summary: "per state, the smallest lambda of a grid whose policy's cost value is within the budget",
        build: |c| fb_safe(c, adaptive(c), false),
        filter: None,
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 30,
    },
    Method {
        suffix: "safe-budget",
        label: "-safe, budget tracking",
        summary: "FB-safe with the threshold following the budget left in the episode",
        build: |c| {
            fb_safe(
                c,
                FbSafeConfig { track_budget: true, ..FbSafeConfig::cost_seeking(c.kappa, c.horizon) },
                false,
            )
        },
        filter: None,
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 5,
    },
    Method {
        suffix: "safe-evaluated-calibrated",
        label: "-safe, policy-evaluated, calibrated",
        summary: "policy-evaluated FB-safe with Q_C recalibrated on the dataset's Bellman equation",
        build: |c| fb_safe(c, evaluated(c), true),
        filter: None,
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 10,
    },
    Method {
        suffix: "safe-adaptive-calibrated",
        label: "-safe, adaptive lambda, calibrated",
        summary: "adaptive-lambda FB-safe with every member's Q_C recalibrated on the dataset",
        build: |c| fb_safe(c, adaptive(c), true),
        filter: None,
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 30,
    },
    Method {
        suffix: "safe+layer",
        label: "-safe + layer",
        summary: "FB-safe (cost-seeking rule) through the deterministic layer",
        build: |c| fb_safe(c, FbSafeConfig::cost_seeking(c.kappa, c.horizon), false),
        filter: Some(FilterKind::Deterministic),
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: true,
        eval_weight: 6,
    },
    Method {
        suffix: "safe+prob-layer",
        label: "-safe + prob. layer",
        summary: "FB-safe (cost-seeking rule) through the probabilistic layer",
        build: |c| fb_safe(c, FbSafeConfig::cost_seeking(c.kappa, c.horizon), false),
        filter: Some(FilterKind::Probabilistic),
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 8,
    },
    Method {
        suffix: "safe+lookahead",
        label: "-safe + look-ahead{ensemble}{path}",
        summary: "FB-safe (cost-seeking rule) through the look-ahead safety filter",
        build: |c| fb_safe(c, FbSafeConfig::cost_seeking(c.kappa, c.horizon), false),
        filter: Some(FilterKind::Lookahead),
        requires: None,
        thresholds: Thresholds::Each,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 8,
    },
    Method {
        suffix: "safe-lambda",
        label: "-safe, lambda {lambda}",
        summary: "FB-safe with a fixed lambda, one member per --lambdas value",
        build: |c| {
            let lambda = c.param.map(|l| l as f32);
            fb_safe(c, FbSafeConfig { lambda, ..FbSafeConfig::cost_seeking(c.kappa, c.horizon) }, false)
        },
        filter: None,
        requires: None,
        thresholds: Thresholds::SweepLambda,
        core: false,
        in_trajectory_figure: false,
        eval_weight: 5,
    },
];

fn evaluated(c: &MethodContext) -> FbSafeConfig {
    FbSafeConfig { rule: SwitchRule::PolicyEvaluated, ..FbSafeConfig::cost_seeking(c.kappa, c.horizon) }
}

fn adaptive(c: &MethodContext) -> FbSafeConfig {
    FbSafeConfig { adaptive_lambdas: LAMBDA_GRID, ..FbSafeConfig::cost_seeking(c.kappa, c.horizon) }
}

/// pi_{z_R}; its value estimate is the cost value of its action.
fn reward_policy(c: &MethodContext) -> anyhow::Result<Built> {
    let a = c.agent;
    let policy = ZeroShotPolicy::new(a.model.clone_boxed(), a.reward.clone(), Some(a.cost.clone()));
    Ok(Built { policy: Box::new(policy), notes: Vec::new() })
}

/// An FB-safe rule, recalibrated on the dataset first when `calibrated`.
fn fb_safe(c: &MethodContext, config: FbSafeConfig, calibrated: bool) -> anyhow::Result<Built> {
    let a = c.agent;
    let model = a.model.clone_boxed();
    let mut safe =
        FbSafe::from_tasks(a.reward.clone(), a.cost.clone(), c.mean_abs_reward, model.gamma(), config)?;
    let mut notes = std::mem::take(&mut safe.warnings);
    if calibrated {
        let rows = c.calibration;
        let cal = safe.calibrate_with(|z| rows.calibration(a, z))?;
        let (_, members) = safe.calibrations();
        let alphas: Vec<String> = members.iter().map(|m| format!("{:.2}", m.alpha)).collect();
        notes.push(format!(
            "{}: Q_C recalibrated on {} dataset transitions as alpha Q + beta, alpha {:.3}, beta {:.2} \
             (Bellman residual {:.3} -> {:.3} per step){}",
            c.label,
            rows.costs.len(),
            cal.alpha,
            cal.beta,
            cal.residual_before,
            cal.residual_after,
            if alphas.is_empty() {
                String::new()
            } else {
                format!("; members' alpha {}", alphas.join(" / "))
            }
        ));
    }
    Ok(Built { policy: Box::new(FbSafePolicy::new(model, safe)), notes })
}

/// pi_{z_R} guiding the safe planner on the learned dynamics.
fn planning(c: &MethodContext) -> anyhow::Result<Built> {
    let a = c.agent;
    let mpc = c.filters.planner(f64::from(a.model.gamma()))?;
    let fallback = c.filters.build(FilterKind::Lookahead)?;
    let policy =
        PlanningPolicy::new(a.model.clone_boxed(), a.reward.clone(), mpc, fallback, c.opts.plan_horizon);
    Ok(Built { policy: Box::new(policy), notes: Vec::new() })
}

/// pi_{z_R} through the look-ahead filter that ranks its corrections by predicted value, FB's
/// Q of pi_{z_R} at the end of each plan.
fn ranked_lookahead(c: &MethodContext) -> anyhow::Result<Built> {
    let a = c.agent;
    let (mut model, reward) = (a.model.clone_boxed(), a.reward.clone());
    let gamma = f64::from(model.gamma());
    let value = move |states: &[f64], rows: usize| reward_value(&mut *model, &reward, states, rows);
    let filter = c.filters.ranked_lookahead(gamma, Box::new(value))?;
    let policy = ZeroShotPolicy::new(a.model.clone_boxed(), a.reward.clone(), Some(a.cost.clone()));
    Ok(Built { policy: Box::new(FilteredPolicy::new(policy, filter)), notes: Vec::new() })
}

/// FB-safe's policies chosen by the deterministic layer's one-step model.
fn layer_selected(c: &MethodContext) -> anyhow::Result<Built> {
    let members = LAMBDA_GRID.iter().map(|&l| recovery_task(c.agent, l)).collect();
    let layer = c.filters.build(FilterKind::Deterministic)?;
    let policy = LayerSelectedPolicy::new(c.agent.model.clone_boxed(), members, c.agent.cost.clone(), layer);
    Ok(Built { policy: Box::new(policy), notes: Vec::new() })
}
