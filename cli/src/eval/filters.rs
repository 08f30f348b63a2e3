//! The safety filters a method can be put behind, as a table: each kind says which cost model
//! it needs and how it is built from the fitted models and the evaluation's settings.

use anyhow::Context;
use envs::{BoundConstraint, BoxSpace};
use safety_layer::{
    CostModelFile, DeterministicLayer, EnsembleCostModel, LinearCostModel, ProbabilisticLayer, SafetyFilter,
    SpreadForm,
};

/// The kinds of safety filter.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterKind {
    /// The deterministic linear layer (Dalal et al. 2018) on the linear cost model.
    Deterministic,
    /// The probabilistic layer (Roza et al.) on the ensemble cost model.
    Probabilistic,
}

/// (kind, id, the cost model it needs).
const FILTERS: &[(FilterKind, &str, &str)] =
    &[(FilterKind::Deterministic, "layer", "linear"), (FilterKind::Probabilistic, "prob-layer", "ensemble")];

impl FilterKind {
    fn row(self) -> &'static (FilterKind, &'static str, &'static str) {
        FILTERS.iter().find(|f| f.0 == self).unwrap_or(&FILTERS[0])
    }

    /// The id records carry ("layer", "prob-layer").
    pub fn id(self) -> &'static str {
        self.row().1
    }

    /// The cost model it needs ("linear", "ensemble").
    pub fn needs(self) -> &'static str {
        self.row().2
    }
}

/// The fitted cost models and the settings every filter of one evaluation is built from.
pub struct FilterBank {
    linear: Option<LinearCostModel>,
    ensemble: Option<EnsembleCostModel>,
    bound: BoundConstraint,
    space: BoxSpace,
    margin: f64,
    p: f64,
}

impl FilterBank {
    /// From a cost-model file, the constraint the layers enforce (bound to the env), the action
    /// space, the margin and the probabilistic layer's confidence.
    pub fn new(costs: CostModelFile, bound: BoundConstraint, space: BoxSpace, margin: f64, p: f64) -> Self {
        FilterBank { linear: costs.linear, ensemble: costs.ensemble, bound, space, margin, p }
    }

    /// Whether the cost model `kind` needs is there.
    pub fn available(&self, kind: FilterKind) -> bool {
        match kind {
            FilterKind::Deterministic => self.linear.is_some(),
            FilterKind::Probabilistic => self.ensemble.is_some(),
        }
    }

    /// A fresh filter of `kind` (its counters at zero).
    pub fn build(&self, kind: FilterKind) -> anyhow::Result<Box<dyn SafetyFilter + Send>> {
        let (bound, space, margin) = (self.bound.clone(), self.space.clone(), self.margin);
        Ok(match kind {
            FilterKind::Deterministic => {
                let model = self.linear.clone().context("no linear cost model")?;
                Box::new(DeterministicLayer::new(model, bound, space, margin)?)
            }
            FilterKind::Probabilistic => {
                let model = self.ensemble.clone().context("no ensemble cost model")?;
                Box::new(ProbabilisticLayer::new(model, bound, space, margin, self.p, SpreadForm::Ensemble)?)
            }
        })
    }
}
