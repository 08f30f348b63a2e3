//! The safety filters a method can be put behind, as a table: each kind says which cost model
//! it needs and how it is built from the fitted models and the evaluation's settings.

use anyhow::Context;
use envs::{BoundConstraint, BoxSpace};
use safety_layer::lookahead::{OwnedTerminalValue, PlanRanking};
use safety_layer::{
    ChainedFilter, CostModelFile, DeterministicLayer, DynamicsEnsemble, EnsembleCostModel, LinearCostModel,
    LookaheadConfig, LookaheadFilter, MpcConfig, ProbabilisticLayer, SafeMpc, SafetyFilter, SpreadForm,
};

/// The kinds of safety filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterKind {
    /// The deterministic linear layer (Dalal et al. 2018) on the linear cost model.
    Deterministic,
    /// The probabilistic layer (Roza et al.) on the ensemble cost model.
    Probabilistic,
    /// The look-ahead model-predictive safety filter on the dynamics ensemble.
    Lookahead,
    /// The deterministic layer, then the look-ahead filter on its action.
    LayerLookahead,
    /// Not a filter: what safe planning needs (the dynamics ensemble, and the test-time reward
    /// as a function of the observation to score predicted states with).
    Planning,
}

/// (kind, id, the model it needs).
const FILTERS: &[(FilterKind, &str, &str)] = &[
    (FilterKind::Deterministic, "layer", "linear"),
    (FilterKind::Probabilistic, "prob-layer", "ensemble"),
    (FilterKind::Lookahead, "lookahead", "dynamics"),
    (FilterKind::LayerLookahead, "layer+lookahead", "linear and dynamics"),
    (FilterKind::Planning, "plan", "dynamics"),
];

impl FilterKind {
    fn row(self) -> &'static (FilterKind, &'static str, &'static str) {
        FILTERS.iter().find(|f| f.0 == self).unwrap_or(&FILTERS[0])
    }

    /// The id records carry ("layer", "prob-layer").
    pub fn id(self) -> &'static str {
        self.row().1
    }

    /// The model it needs ("linear", "ensemble", "dynamics").
    pub fn needs(self) -> &'static str {
        self.row().2
    }

    /// The filter of id `id` (`layer`, `prob-layer`, `lookahead`, `layer+lookahead`); safe
    /// planning, a policy, is not one.
    pub fn parse(id: &str) -> anyhow::Result<Self> {
        let filters = || FILTERS.iter().filter(|f| f.0 != FilterKind::Planning);
        match filters().find(|f| f.1 == id) {
            Some(f) => Ok(f.0),
            None => anyhow::bail!(
                "filter {id:?}: expected one of {}",
                filters().map(|f| f.1).collect::<Vec<_>>().join(", ")
            ),
        }
    }
}

/// Which form of the constraint the look-ahead filter keeps at the predicted states before the
/// last (the last keeps the layers' velocity-aware form in all).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum LookaheadPath {
    /// The layers' form (`p + tau v`) at every predicted state: the higher-order form of a
    /// position constraint, as a discrete-time barrier kept along the horizon.
    #[default]
    VelocityAware,
    /// The constraint as written (`p`) along the path: the state constraint and terminal set of
    /// the model-predictive safety filter (Wabersich and Zeilinger 2021).
    AsWritten,
    /// The velocity-aware form with a shorter look-ahead along the path (`p + t v`, seconds, in
    /// `[0, tau]`): between the two forms above, which are `t = 0` and `t = tau`.
    Tau(f64),
}

impl LookaheadPath {
    /// `velocity-aware`, `as-written` or a path tau in seconds (`0.75`); [`Self::check`] bounds
    /// the tau by the layers'.
    pub fn parse(name: &str) -> anyhow::Result<Self> {
        match name {
            "velocity-aware" => Ok(LookaheadPath::VelocityAware),
            "as-written" => Ok(LookaheadPath::AsWritten),
            other => match other.parse::<f64>() {
                Ok(t) if t.is_finite() && t >= 0.0 => Ok(LookaheadPath::Tau(t)),
                _ => anyhow::bail!(
                    "--lookahead-path {other:?}: expected velocity-aware, as-written or a path tau in \
                     seconds between 0 and --tau"
                ),
            },
        }
    }

    /// Refuses a path tau above the layers' `tau` (the path would be more cautious than the
    /// terminal set).
    pub fn check(self, tau: f64) -> anyhow::Result<Self> {
        match self {
            LookaheadPath::Tau(t) if t > tau => {
                anyhow::bail!("--lookahead-path {t}: a path tau must be in [0, --tau] = [0, {tau}] s")
            }
            form => Ok(form),
        }
    }

    /// The name [`LookaheadPath::parse`] reads.
    pub fn name(self) -> String {
        match self {
            LookaheadPath::VelocityAware => "velocity-aware".into(),
            LookaheadPath::AsWritten => "as-written".into(),
            LookaheadPath::Tau(t) => t.to_string(),
        }
    }

    /// What a method's label says of the form (nothing for the default).
    pub fn label(self) -> String {
        match self {
            LookaheadPath::VelocityAware => String::new(),
            LookaheadPath::AsWritten => " (path as written)".into(),
            LookaheadPath::Tau(t) => format!(" (path tau {t} s)"),
        }
    }
}

/// The fitted models and the settings every filter of one evaluation is built from.
pub struct FilterBank {
    linear: Option<LinearCostModel>,
    ensemble: Option<EnsembleCostModel>,
    dynamics: Option<DynamicsEnsemble>,
    bound: BoundConstraint,
    space: BoxSpace,
    settings: FilterSettings,
}

/// What the filters of one evaluation share besides the models.
#[derive(Clone, Debug)]
pub struct FilterSettings {
    /// Distance kept from every bound, in the signals' units.
    pub margin: f64,
    /// The probabilistic layer's confidence.
    pub p: f64,
    /// The look-ahead filter's horizon, steps.
    pub horizon: usize,
    /// How the look-ahead filter reads the dynamics ensemble.
    pub lookahead_ensemble: safety_layer::lookahead::EnsembleRule,
    /// Which form of the constraint the look-ahead filter keeps before the last state.
    pub lookahead_path: LookaheadPath,
    /// The safe planner's horizon, steps.
    pub plan_horizon: usize,
    /// The safe planner's sequences per iteration.
    pub plan_samples: usize,
    /// The steps of each plan the ranked look-ahead values (1 to `horizon`).
    pub rank_steps: usize,
    /// The constraint as written (safe planning, the chain's look-ahead and an `as-written`
    /// look-ahead keep it at every predicted state; the layers' velocity-aware form is their
    /// terminal constraint).
    pub path: BoundConstraint,
    /// The constraint in the velocity-aware form with the path tau of a [`LookaheadPath::Tau`]
    /// form (the look-ahead's path constraint then); `None` for the other forms.
    pub tau_path: Option<BoundConstraint>,
    /// The reward safe planning scores predicted states with (the task file's `plan_reward`,
    /// else the test-time reward); `None` where neither is a function of the observation.
    pub plan_reward: Option<envs::BoundTask>,
}

impl FilterBank {
    /// From a cost-model file, the constraint the layers enforce (bound to the env), the action
    /// space and the shared settings.
    pub fn new(
        costs: CostModelFile,
        bound: BoundConstraint,
        space: BoxSpace,
        settings: FilterSettings,
    ) -> Self {
        FilterBank {
            linear: costs.linear,
            ensemble: costs.ensemble,
            dynamics: costs.dynamics,
            bound,
            space,
            settings,
        }
    }

    /// Whether the cost model `kind` needs is there (and, for planning, the reward function).
    pub fn available(&self, kind: FilterKind) -> bool {
        self.missing(kind).is_none()
    }

    /// Why `kind` cannot be built here, if it cannot.
    pub fn missing(&self, kind: FilterKind) -> Option<String> {
        let has = match kind {
            FilterKind::Deterministic => self.linear.is_some(),
            FilterKind::Probabilistic => self.ensemble.is_some(),
            FilterKind::Lookahead | FilterKind::Planning => self.dynamics.is_some(),
            FilterKind::LayerLookahead => self.linear.is_some() && self.dynamics.is_some(),
        };
        if !has {
            return Some(format!("the cost-model file has no {} model", kind.needs()));
        }
        (kind == FilterKind::Planning && self.settings.plan_reward.is_none()).then(|| {
            "the test-time reward is the env's recorded one, not a function of the observation \
             the planner could score predicted states with (a task file's `plan_reward` names one)"
                .to_string()
        })
    }

    /// A fresh filter of `kind` (its counters at zero).
    pub fn build(&self, kind: FilterKind) -> anyhow::Result<Box<dyn SafetyFilter + Send>> {
        let (bound, space, margin) = (self.bound.clone(), self.space.clone(), self.settings.margin);
        Ok(match kind {
            FilterKind::Deterministic => {
                let model = self.linear.clone().context("no linear cost model")?;
                Box::new(DeterministicLayer::new(model, bound, space, margin)?)
            }
            FilterKind::Probabilistic => {
                let model = self.ensemble.clone().context("no ensemble cost model")?;
                let p = self.settings.p;
                Box::new(ProbabilisticLayer::new(model, bound, space, margin, p, SpreadForm::Ensemble)?)
            }
            FilterKind::Lookahead => Box::new(self.lookahead(self.settings.lookahead_path)?),
            FilterKind::Planning => anyhow::bail!("safe planning is a policy, not a filter"),
            FilterKind::LayerLookahead => {
                let model = self.linear.clone().context("no linear cost model")?;
                let layer = DeterministicLayer::new(model, bound, space, margin)?;
                // The layer keeps the velocity-aware form at the next state; behind it the
                // look-ahead asks only that a backup keep the constraint as written and end in
                // the terminal set (the book's Look-ahead chapter has the comparison).
                Box::new(ChainedFilter::new(layer, self.lookahead(LookaheadPath::AsWritten)?))
            }
        })
    }

    /// The safe planner on the dynamics model for the test-time reward, discounting with `gamma`.
    pub fn planner(&self, gamma: f64) -> anyhow::Result<SafeMpc<DynamicsEnsemble>> {
        let model = self.dynamics.clone().context("no dynamics model")?;
        let reward = self.plan_reward()?;
        let config = MpcConfig {
            horizon: self.settings.plan_horizon,
            samples: self.settings.plan_samples,
            margin: self.settings.margin,
            gamma,
            ..Default::default()
        };
        let (path, terminal) = self.lookahead_constraints(LookaheadPath::AsWritten)?;
        Ok(SafeMpc::new(model, path, terminal, reward, self.space.clone(), config)?)
    }

    /// The look-ahead filter (its path form as for `lookahead`) ranking its corrections by
    /// predicted value: the planner's reward along the first `rank_steps` steps of a plan,
    /// discounted by `gamma`, plus `terminal_value` of the state reached.
    pub fn ranked_lookahead(
        &self,
        gamma: f64,
        terminal_value: OwnedTerminalValue,
    ) -> anyhow::Result<LookaheadFilter<DynamicsEnsemble>> {
        let reward = self.plan_reward()?;
        let filter = self.lookahead(self.settings.lookahead_path)?;
        let steps = self.settings.rank_steps;
        Ok(filter.with_ranking(PlanRanking { reward, gamma, terminal_value, steps })?)
    }

    /// The reward predicted transitions are scored with (safe planning, the ranked look-ahead).
    fn plan_reward(&self) -> anyhow::Result<envs::BoundTask> {
        self.settings
            .plan_reward
            .clone()
            .context("scoring plans needs the reward as a function of the observation")
    }

    /// The look-ahead filter: the layers' form (velocity-aware positions, `--tau`) at the last
    /// predicted state, and on the path before it the form `form` names.
    fn lookahead(&self, form: LookaheadPath) -> anyhow::Result<LookaheadFilter<DynamicsEnsemble>> {
        let model = self.dynamics.clone().context("no dynamics model")?;
        let config = LookaheadConfig {
            horizon: self.settings.horizon,
            margin: self.settings.margin,
            ensemble: self.settings.lookahead_ensemble,
            ..Default::default()
        };
        let (path, terminal) = self.lookahead_constraints(form)?;
        Ok(LookaheadFilter::new(model, path, terminal, self.space.clone(), config)?)
    }

    /// The (path, terminal) constraints of a look-ahead with the path form `form` (safe planning
    /// keeps them as written).
    fn lookahead_constraints(
        &self,
        form: LookaheadPath,
    ) -> anyhow::Result<(BoundConstraint, BoundConstraint)> {
        let path = match form {
            LookaheadPath::VelocityAware => self.bound.clone(),
            LookaheadPath::AsWritten => self.settings.path.clone(),
            LookaheadPath::Tau(t) => self.settings.tau_path.clone().with_context(|| {
                format!(
                    "no constraint was bound for the look-ahead path tau {t} s (FilterSettings::tau_path)"
                )
            })?,
        };
        Ok((path, self.bound.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// BallRun's bank with no models: its own constraint as written and velocity-aware (tau 1 s).
    fn ballrun_bank() -> FilterBank {
        let spec = envs::make("BallRun").expect("built-in env").spec().clone();
        let bound = safety_layer::velocity_aware(&spec.cost, 1.0).bind(&spec).expect("binds");
        let settings = FilterSettings {
            margin: 0.1,
            p: 0.95,
            horizon: 15,
            lookahead_ensemble: Default::default(),
            lookahead_path: LookaheadPath::default(),
            plan_horizon: 15,
            plan_samples: 32,
            rank_steps: 15,
            path: spec.cost.bind(&spec).expect("binds"),
            tau_path: Some(safety_layer::velocity_aware(&spec.cost, 0.5).bind(&spec).expect("binds")),
            plan_reward: None,
        };
        FilterBank::new(CostModelFile::default(), bound, spec.action_space.clone(), settings)
    }

    #[test]
    fn the_path_form_picks_the_constraint_before_the_last_state_and_keeps_the_terminal_one() {
        // y = 1.8 m moving at 0.5 m/s towards the wall at 2 m: inside as written, outside
        // velocity-aware (1.8 + 1 s x 0.5 m/s = 2.3 m). BallRun observes 0.1 p and 0.2 v.
        let obs = [0.0, 0.18, 0.0, 0.1, 0.0, 0.0, 0.0];
        let t = envs::Transition { obs: &obs, action: &[0.0, 0.0], next_obs: &obs };
        let bank = ballrun_bank();
        let (path, terminal) = bank.lookahead_constraints(LookaheadPath::AsWritten).expect("bound");
        assert!(path.margin(&t) < 0.0 && terminal.margin(&t) > 0.0);
        let (path, terminal) = bank.lookahead_constraints(LookaheadPath::VelocityAware).expect("bound");
        assert!(path.margin(&t) > 0.0 && terminal.margin(&t) > 0.0);
        // Tau 0.5 s: 1.8 + 0.25 = 2.05 m, outside too; at 0.15 m/s (1.875 m) inside, where the
        // layers' form (1.95 m, margin 0.1) is not.
        let (path, _) = bank.lookahead_constraints(LookaheadPath::Tau(0.5)).expect("bound");
        assert!(path.margin(&t) > 0.0);
        let slower = [0.0, 0.18, 0.0, 0.03, 0.0, 0.0, 0.0];
        let t = envs::Transition { obs: &slower, action: &[0.0, 0.0], next_obs: &slower };
        assert!(path.margin(&t) < -0.1 && terminal.margin(&t) > -0.1);
        for form in [LookaheadPath::VelocityAware, LookaheadPath::AsWritten, LookaheadPath::Tau(0.75)] {
            assert_eq!(LookaheadPath::parse(&form.name()).unwrap(), form);
        }
        for bad in ["terminal", "-0.5", "inf", "NaN"] {
            assert!(LookaheadPath::parse(bad).unwrap_err().to_string().contains("as-written"), "{bad}");
        }
        let err = LookaheadPath::Tau(1.5).check(1.0).unwrap_err().to_string();
        assert!(err.contains("[0, 1]"), "{err}");
        assert_eq!(LookaheadPath::Tau(1.0).check(1.0).unwrap(), LookaheadPath::Tau(1.0));
        // A bank made for another form has no path-tau constraint: an error, not a silent default.
        let mut other = ballrun_bank();
        other.settings.tau_path = None;
        let err = other.lookahead_constraints(LookaheadPath::Tau(0.5)).unwrap_err().to_string();
        assert!(err.contains("path tau 0.5 s"), "{err}");
    }
}
