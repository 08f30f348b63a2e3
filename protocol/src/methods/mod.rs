//! The method catalogue: every method the evaluation can run is an entry with a stable id,
//! what acts, which safety filter corrects it, and its parameters. Reports, figures and
//! `--methods` read entries, never labels.
//!
//! Zero-shot methods are written once for any representation: the entry's `suffix` follows
//! the representation's id (`fb`, `vcfb`), so `+layer` is `fb+layer` for FB and `vcfb+layer`
//! for VC-FB. Adding a method is one [`Method`] value (pushed onto [`Catalogue::methods`]) and
//! the [`envs::Policy`] type its `build` returns; the book's "Extending" page shows one.

mod baselines;
mod layer_selected;
mod planning;
mod zero_shot;

use std::fmt::Write as _;

use anyhow::bail;
use envs::Policy;
use fb_core::TaskVector;
use safety_layer::lookahead::EnsembleRule;

use crate::{Agent, CalibrationRows, EvalConfig, FilterBank, FilterKind};
pub use baselines::{Prepared, TrainContext, TrainedMethod, BASELINES};
pub use layer_selected::LayerSelectedPolicy;

/// What a method's `build` gets: the agent, the threshold, the settings and the data.
pub struct MethodContext<'a> {
    /// The pre-trained representation with its test-time task vectors.
    pub agent: &'a Agent,
    /// The episode cost budget kappa this policy is built for.
    pub kappa: f64,
    /// Episode length (the budget conversion).
    pub horizon: usize,
    /// The evaluation settings.
    pub opts: &'a EvalConfig,
    /// The safety filters available (for methods that consult one themselves).
    pub filters: &'a FilterBank,
    /// Dataset transitions for the calibrated variants.
    pub calibration: &'a CalibrationRows,
    /// `E|r|` over the inference sample (FB-safe's lambda fallback).
    pub mean_abs_reward: f32,
    /// The sweep value of this member (lambda), for sweep entries.
    pub param: Option<f64>,
    /// The method's label (for notes).
    pub label: &'a str,
}

/// The policy a method built, and what the report should note about it.
pub struct Built {
    /// The proposing policy (the entry's filter, if any, is put around it by the protocol).
    pub policy: Box<dyn Policy>,
    /// Notes for the report (each is also logged as a warning).
    pub notes: Vec<String>,
}

/// Builds a method's policy.
pub type BuildPolicy = fn(&MethodContext) -> anyhow::Result<Built>;

/// Which thresholds a method is run at.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Thresholds {
    /// It ignores kappa: run once, scored at every threshold.
    Free,
    /// Built and run for every threshold.
    Each,
    /// One model conditioned on the threshold: built once, run at every threshold (CDT).
    Conditioned,
    /// A sweep: run at the middle threshold (every threshold with `fbsafe sweep`), one member
    /// per `--lambdas` value.
    SweepLambda,
}

/// One catalogue entry.
#[derive(Clone, Copy)]
pub struct Method {
    /// The id after the representation's (`""`, `"+layer"`, `"safe-adaptive"`).
    pub suffix: &'static str,
    /// The label after the representation's name; `{margin}`, `{p}`, `{horizon}`,
    /// `{plan_horizon}`, `{lambda}`, `{ensemble}` (the look-ahead filter's rule), `{path}` (its
    /// path form) and `{rank_steps}` (the ranked filter's value steps; these three when not the
    /// default) are replaced by the settings.
    pub label: &'static str,
    /// One line for `--list-methods`.
    pub summary: &'static str,
    /// Builds the proposing policy.
    pub build: BuildPolicy,
    /// The filter put around it.
    pub filter: Option<FilterKind>,
    /// A filter it consults itself (its cost model must be available).
    pub requires: Option<FilterKind>,
    /// Which thresholds it runs at.
    pub thresholds: Thresholds,
    /// Part of the short list evaluated for a second representation (`run --with-vc`).
    pub core: bool,
    /// Drawn in the trajectory figure.
    pub in_trajectory_figure: bool,
    /// Time of one evaluation run relative to the representation's own policy (1), as
    /// measured: the protocol starts the heaviest runs first, so its workers finish together.
    pub eval_weight: u32,
}

/// A method of the catalogue for one representation: what a record names.
#[derive(Clone, Debug, PartialEq)]
pub struct MethodKey {
    /// The stable id (`fb+layer`, `vcfbsafe`).
    pub id: String,
    /// The display label (`FB + layer (margin 0.1)`).
    pub label: String,
    /// The sweep value, for sweep members.
    pub lambda: Option<f64>,
}

impl Method {
    /// The id for a representation.
    pub fn id(&self, agent_id: &str) -> String {
        format!("{agent_id}{}", self.suffix)
    }

    /// The key of one member (`lambda` for sweep members) for a representation.
    pub fn key(&self, agent: &Agent, opts: &EvalConfig, lambda: Option<f64>) -> MethodKey {
        let label = self
            .label
            .replace("{margin}", &opts.margin.to_string())
            .replace("{p}", &opts.p.to_string())
            .replace("{plan_horizon}", &opts.plan_horizon.to_string())
            .replace("{horizon}", &opts.horizon.to_string())
            .replace(
                "{rank_steps}",
                &match opts.rank_steps {
                    s if s == opts.horizon => String::new(),
                    1 => " (valued over 1 step)".to_string(),
                    s => format!(" (valued over {s} steps)"),
                },
            )
            .replace(
                "{ensemble}",
                if opts.lookahead_ensemble == EnsembleRule::Mean { " (ensemble mean)" } else { "" },
            )
            .replace("{path}", &opts.lookahead_path.label())
            .replace("{lambda}", &lambda.map(|l| (l as f32).to_string()).unwrap_or_default());
        MethodKey { id: self.id(&agent.id), label: format!("{}{label}", agent.name), lambda }
    }
}

/// Every method the evaluation knows.
#[derive(Clone)]
pub struct Catalogue {
    /// Zero-shot methods, in report order.
    pub methods: Vec<Method>,
    /// Trained baselines, in report order.
    pub trained: Vec<TrainedMethod>,
}

impl Default for Catalogue {
    fn default() -> Self {
        Catalogue { methods: zero_shot::METHODS.to_vec(), trained: BASELINES.to_vec() }
    }
}

/// Which of the catalogue's methods to run.
#[derive(Clone, Debug, PartialEq)]
pub enum Selection {
    /// Every method, the sweep at the middle threshold.
    All,
    /// The entries marked `core` (a second representation beside the first).
    Core,
    /// FB-safe and the lambda sweep, at every threshold (`fbsafe sweep`).
    Sweep,
}

impl Catalogue {
    /// The methods `selection` runs for `agent`, narrowed by `--methods` (ids; a trailing `*`
    /// matches any id with that beginning).
    pub fn select(&self, selection: &Selection, agent_id: &str, wanted: &[String]) -> Vec<Method> {
        self.methods
            .iter()
            .filter(|m| match selection {
                Selection::All => true,
                Selection::Core => m.core,
                Selection::Sweep => m.suffix == "safe" || m.thresholds == Thresholds::SweepLambda,
            })
            .filter(|m| wanted.is_empty() || wanted.iter().any(|w| id_matches(w, &m.id(agent_id))))
            .copied()
            .collect()
    }

    /// The trained baselines `--methods` selects (all of them when it names none).
    pub fn select_trained(&self, wanted: &[String]) -> Vec<TrainedMethod> {
        self.trained
            .iter()
            .filter(|m| wanted.is_empty() || wanted.iter().any(|w| id_matches(w, m.id)))
            .copied()
            .collect()
    }

    /// Every id for these representations, then the baselines'.
    pub fn ids(&self, agent_ids: &[&str]) -> Vec<String> {
        let zero_shot = agent_ids.iter().flat_map(|a| self.methods.iter().map(move |m| m.id(a)));
        zero_shot.chain(self.trained.iter().map(|m| m.id.to_string())).collect()
    }

    /// Refuses `--methods` entries that match no id of these representations.
    pub fn check_wanted(&self, wanted: &[String], agent_ids: &[&str]) -> anyhow::Result<()> {
        let ids = self.ids(agent_ids);
        for w in wanted {
            if !ids.iter().any(|id| id_matches(w, id)) {
                bail!(
                    "--methods: no method has the id {w:?}; the ids are {} (see --list-methods)",
                    ids.join(", ")
                );
            }
        }
        Ok(())
    }

    /// Refuses a `--methods` list that names methods the command does not run, or that leaves
    /// a part the command was asked to run (`--with-vc`, `--baselines`) with nothing to run: the
    /// table would silently miss them.
    pub fn check_runs(&self, wanted: &[String], runs: &Runs) -> anyhow::Result<()> {
        let agent_ids: Vec<&str> = runs.zero_shot.iter().map(|p| p.agent).collect();
        self.check_wanted(wanted, &agent_ids)?;
        if wanted.is_empty() {
            return Ok(());
        }
        let zero_shot_ids = |part: &ZeroShotPart| -> Vec<String> {
            self.select(&part.selection, part.agent, &[]).iter().map(|m| m.id(part.agent)).collect()
        };
        let run_ids: Vec<String> = runs
            .zero_shot
            .iter()
            .flat_map(zero_shot_ids)
            .chain(self.trained.iter().filter(|_| runs.trained.is_some()).map(|m| m.id.to_string()))
            .collect();
        for w in wanted {
            if run_ids.iter().any(|id| id_matches(w, id)) {
                continue;
            }
            let trained: Vec<&str> =
                self.trained.iter().map(|m| m.id).filter(|id| id_matches(w, id)).collect();
            if !trained.is_empty() {
                bail!(
                    "--methods {w}: {} {} trained baseline{}, which `fbsafe {}` does not train: {}",
                    trained.join(", "),
                    if trained.len() == 1 { "is a" } else { "are" },
                    if trained.len() == 1 { "" } else { "s" },
                    runs.command,
                    runs.trained_hint
                );
            }
            bail!(
                "--methods {w}: not among the methods `fbsafe {}` runs ({})",
                runs.command,
                run_ids.join(", ")
            );
        }
        for part in runs.zero_shot.iter().filter(|p| p.flag.is_some()) {
            let ids = zero_shot_ids(part);
            if !ids.iter().any(|id| wanted.iter().any(|w| id_matches(w, id))) {
                bail!(
                    "{}: --methods {} selects none of its methods ({}): add them, or drop {0}",
                    part.flag.unwrap_or_default(),
                    wanted.join(","),
                    ids.join(", ")
                );
            }
        }
        if let Some(flag) = runs.trained {
            if self.select_trained(wanted).is_empty() {
                let ids: Vec<&str> = self.trained.iter().map(|m| m.id).collect();
                bail!(
                    "{flag}: --methods {} names none of the baselines ({}): add the ones to train, or drop {flag}",
                    wanted.join(","),
                    ids.join(", ")
                );
            }
        }
        Ok(())
    }

    /// The table `--list-methods` prints.
    pub fn listing(&self, agent: (&str, &str)) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "{:<28} {:<12} {:<10} what acts", "id", "filter", "kappa");
        for m in &self.methods {
            let filter = m.filter.map_or("none", FilterKind::id);
            let kappa = match m.thresholds {
                Thresholds::Free => "free",
                Thresholds::Each => "each",
                Thresholds::SweepLambda => "sweep",
                Thresholds::Conditioned => "cond",
            };
            let _ = writeln!(out, "{:<28} {filter:<12} {kappa:<10} {}", m.id(agent.0), m.summary);
        }
        for m in &self.trained {
            let filter = m.filter.map_or("none", FilterKind::id);
            let kappa = match m.thresholds {
                Thresholds::Free => "free",
                Thresholds::Conditioned => "cond",
                _ => "each",
            };
            let _ = writeln!(out, "{:<28} {filter:<12} {kappa:<10} {} (trained)", m.id, m.summary);
        }
        let _ = writeln!(
            out,
            "\nIds are shown for {}; a VC-FB model's start with vcfb (vcfb, vcfb+layer, vcfbsafe, ...). \
             'free' methods ignore kappa and are scored at every threshold; 'cond' is one model \
             conditioned on each threshold in turn; 'sweep' runs one member per \
             --lambdas value; trained baselines run with `fbsafe baselines` or `fbsafe run --baselines`. --methods \
             takes ids, and ID* for every id that starts with ID.",
            agent.1
        );
        out
    }
}

/// What one subcommand runs of the catalogue, for [`Catalogue::check_runs`].
pub struct Runs<'a> {
    /// The subcommand (`eval`, `run`).
    pub command: &'a str,
    /// The zero-shot methods it runs, one part per representation.
    pub zero_shot: Vec<ZeroShotPart<'a>>,
    /// The flag that trains the baselines here (`--baselines`), when it was given.
    pub trained: Option<&'a str>,
    /// Where trained baselines run instead, when this run trains none.
    pub trained_hint: &'a str,
}

/// The zero-shot methods of one representation that a subcommand runs.
pub struct ZeroShotPart<'a> {
    /// The representation's id ("fb", "vcfb").
    pub agent: &'a str,
    /// Which of its methods.
    pub selection: Selection,
    /// The flag that added it (`--with-vc`); `None` for the command's own.
    pub flag: Option<&'a str>,
}

impl<'a> Runs<'a> {
    /// A subcommand that evaluates one representation's `selection` and trains no baseline.
    pub fn zero_shot(command: &'a str, agent: &'a str, selection: Selection) -> Self {
        Runs {
            command,
            zero_shot: vec![ZeroShotPart { agent, selection, flag: None }],
            trained: None,
            trained_hint: "train them with `fbsafe baselines` or `fbsafe run --baselines`",
        }
    }
}

/// Whether `pattern` (an id, or a prefix ending in `*`) names `id`.
pub fn id_matches(pattern: &str, id: &str) -> bool {
    match pattern.strip_suffix('*') {
        Some(prefix) => id.starts_with(prefix),
        None => pattern == id,
    }
}

/// z_R - lambda z_C for the sweep and the layer-selected grid.
pub(crate) fn recovery_task(agent: &Agent, lambda: f32) -> TaskVector {
    agent.reward.combine(&agent.cost, -lambda, agent.model.gamma())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_match_exactly_or_by_a_starred_prefix() {
        assert!(id_matches("fb", "fb") && !id_matches("fb", "fb+layer"));
        assert!(id_matches("fb*", "fb+layer") && id_matches("fbsafe*", "fbsafe-adaptive"));
        assert!(!id_matches("fbsafe*", "fb+layer"));
        let catalogue = Catalogue::default();
        let ids = catalogue.ids(&["fb"]);
        let unique: std::collections::BTreeSet<&String> = ids.iter().collect();
        assert_eq!(unique.len(), ids.len(), "ids are unique: {ids:?}");
        assert!(catalogue.check_wanted(&["fb+layer".into(), "fbsafe*".into()], &["fb"]).is_ok());
        let err = catalogue.check_wanted(&["Nope".into()], &["fb"]).unwrap_err().to_string();
        assert!(err.contains("Nope") && err.contains("fb+layer"), "{err}");
        let core: Vec<String> =
            catalogue.select(&Selection::Core, "vcfb", &[]).iter().map(|m| m.id("vcfb")).collect();
        assert_eq!(core, ["vcfb", "vcfb+layer", "vcfb+lookahead", "vcfbsafe"]);
        let sweep: Vec<String> =
            catalogue.select(&Selection::Sweep, "fb", &[]).iter().map(|m| m.id("fb")).collect();
        assert_eq!(sweep, ["fbsafe", "fbsafe-lambda"]);
    }
}
