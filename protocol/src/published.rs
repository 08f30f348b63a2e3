//! DSRL's reference returns (the normalisation) and the baselines' published figures on its
//! datasets, read from `envs::dsrl` (their one home). Reports show them as published on other
//! data, never as this run's.

pub use envs::dsrl::reference_range;
pub use envs::dsrl::task_name as dsrl_task;

/// The published figures of a task, if DSRL has it (by any of its names).
pub fn published(task: &str) -> Option<&'static [envs::dsrl::Published]> {
    envs::dsrl::task(task).map(|t| t.published)
}
