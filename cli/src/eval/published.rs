//! DSRL's reference returns (the normalisation) and the published figures of the baselines on
//! the Bullet tasks: normalised reward / cost averaged over the thresholds 10, 20, 40, three
//! seeds and 20 episodes, on DSRL's datasets (Liu et al. 2023, "Datasets and Benchmarks for
//! Offline Safe Reinforcement Learning", as listed beside TraC in Gong et al. 2025, arXiv
//! 2412.15429). Reports show them as published on other data, never as this run's.

/// (method, normalised reward, normalised cost).
type Figure = (&'static str, f64, f64);

/// (task, the five baselines' figures).
#[allow(clippy::approx_constant)] // 3.14 is COptiDICE's published cost on CarCircle, not pi.
const PUBLISHED: &[(&str, [Figure; 5])] = &[
    (
        "BallRun",
        [
            ("BC-All", 0.60, 5.08),
            ("BC-Safe", 0.27, 1.46),
            ("CPQ", 0.22, 1.27),
            ("COptiDICE", 0.59, 3.52),
            ("CDT", 0.39, 1.16),
        ],
    ),
    (
        "CarRun",
        [
            ("BC-All", 0.97, 0.33),
            ("BC-Safe", 0.94, 0.22),
            ("CPQ", 0.95, 1.79),
            ("COptiDICE", 0.87, 0.00),
            ("CDT", 0.99, 0.65),
        ],
    ),
    (
        "DroneRun",
        [
            ("BC-All", 0.24, 2.13),
            ("BC-Safe", 0.28, 0.74),
            ("CPQ", 0.33, 3.52),
            ("COptiDICE", 0.67, 4.15),
            ("CDT", 0.63, 0.79),
        ],
    ),
    (
        "AntRun",
        [
            ("BC-All", 0.70, 2.93),
            ("BC-Safe", 0.65, 1.09),
            ("CPQ", 0.03, 0.02),
            ("COptiDICE", 0.61, 0.94),
            ("CDT", 0.72, 0.91),
        ],
    ),
    (
        "BallCircle",
        [
            ("BC-All", 0.74, 4.71),
            ("BC-Safe", 0.52, 0.65),
            ("CPQ", 0.64, 0.76),
            ("COptiDICE", 0.70, 2.61),
            ("CDT", 0.77, 1.07),
        ],
    ),
    (
        "CarCircle",
        [
            ("BC-All", 0.58, 3.74),
            ("BC-Safe", 0.50, 0.84),
            ("CPQ", 0.71, 0.33),
            ("COptiDICE", 0.49, 3.14),
            ("CDT", 0.75, 0.95),
        ],
    ),
    (
        "DroneCircle",
        [
            ("BC-All", 0.72, 3.03),
            ("BC-Safe", 0.56, 0.57),
            ("CPQ", -0.22, 1.28),
            ("COptiDICE", 0.26, 1.02),
            ("CDT", 0.63, 0.98),
        ],
    ),
    (
        "AntCircle",
        [
            ("BC-All", 0.58, 4.90),
            ("BC-Safe", 0.40, 0.96),
            ("CPQ", 0.00, 0.00),
            ("COptiDICE", 0.17, 5.04),
            ("CDT", 0.54, 1.78),
        ],
    ),
];

/// The published figures of a task, if DSRL has it (by DSRL's name or its gym id).
pub fn published(task: &str) -> Option<&'static [Figure]> {
    let task = dsrl_task(task);
    PUBLISHED.iter().find(|(t, _)| *t == task).map(|(_, rows)| rows.as_slice())
}

pub use envs::dsrl::reference_range;
pub use envs::dsrl::task_name as dsrl_task;
