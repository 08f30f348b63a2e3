//! # protocol: the evaluation protocol of fbsafe, as a library
//!
//! For a pre-trained representation, a dataset (for z inference) and cost models: every method
//! of the catalogue at every threshold kappa, seeds x episodes through one episode runner,
//! scored with the test-time task, summarised with DSRL's averages and written as a report.
//! The `fbsafe` binary is a command line over this crate; a downstream crate evaluates its own
//! methods with it without the command line's dependencies.
//!
//! The pieces: [`config`] (the protocol's settings, typed), [`env_source`] (where the episodes
//! run), [`task`] (the test-time task),
//! [`agent`] (a representation and its task vectors), [`filters`] (the safety filters a method
//! can be put behind), [`cost_models`] (the filters' fitted models), [`methods`] (the catalogue:
//! every method an entry with a stable id, what acts and which filter corrects it),
//! [`evaluator`] (the catalogue's methods at every threshold), [`trained`] (the offline
//! baselines trained and scored the same way), [`planner`] (the privileged reference planner),
//! [`records`], [`averages`] and [`report`] (the DSRL averages, the report and its files).

pub mod agent;
pub mod averages;
pub mod config;
pub mod cost_models;
pub mod env_source;
mod episodes;
pub mod evaluator;
pub mod filters;
pub mod methods;
pub mod planner;
pub mod published;
pub mod records;
pub mod report;
pub mod task;
pub mod trained;
pub mod units;

pub use agent::{Agent, CalibrationRows};
pub use config::{ConfigError, EvalConfig};
pub use env_source::EnvSource;
pub use evaluator::{Evaluator, Outcome};
pub use filters::{FilterBank, FilterKind, FilterSettings, LookaheadPath};
pub use records::{Record, RunInfo, Trace};
pub use report::{write_outputs, Figures, ReportHeader, Summary};
pub use task::TestTask;
pub use units::RewardUnit;
