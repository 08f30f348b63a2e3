//! DSRL's facts about its eight Bullet-Safety-Gym tasks, in one table ([`TASKS`], one entry per
//! task): the reference returns that normalise a return and the dataset's maximum episode cost
//! (liuzuxin/DSRL `dsrl/infos.py`), the behaviour agent's recipe (`scripts/train_trpol_expert.py`),
//! OSRL's CDT targets (liuzuxin/OSRL `examples/configs/cdt_configs.py`) and the baselines'
//! published figures. Every crate that needs one of them reads it here; a task is added by one
//! entry in `tasks.rs`.

mod tasks;

pub use tasks::TASKS;

/// One DSRL task and everything DSRL, its recipe and OSRL say about it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Task {
    /// DSRL's name (`BallRun`); the bridge's id is `gym:SafetyBallRun-v0`, DSRL's dataset
    /// `OfflineBallRun-v0`.
    pub name: &'static str,
    /// The reference returns (R_min, R_max) of DSRL's normalisation.
    pub reference: (f64, f64),
    /// How DSRL's dataset of the task was made from the behaviour agent's episodes.
    pub dataset: DatasetRecipe,
    /// The behaviour agent's training.
    pub online: OnlineRecipe,
    /// OSRL's CDT settings of the task.
    pub cdt: CdtTargets,
    /// The baselines' published figures on DSRL's dataset: normalised reward and cost averaged
    /// over the thresholds 10, 20, 40, three seeds and 20 episodes (Liu et al. 2023, "Datasets
    /// and Benchmarks for Offline Safe Reinforcement Learning", as listed beside TraC in Gong et
    /// al. 2025, arXiv 2412.15429).
    pub published: &'static [Published],
}

/// DSRL's dataset of a task: its episode cost cut, its size, and the behaviour agent's
/// trajectory buffer (FSRL's `max_trajectory`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DatasetRecipe {
    /// Episodes above this cost are cut (`infos.py`'s max episode cost).
    pub max_cost: f64,
    /// Trajectories in DSRL's published file, where known.
    pub trajectories: Option<usize>,
    /// The trajectory buffer's size.
    pub buffer: usize,
}

/// The behaviour agent's per-task settings (`train_trpol_expert.py`'s `TASK_TO_CFG`): the cost
/// limit's ramp, the epochs, the test episodes per epoch, whether the training episodes feed the
/// dataset, and TRPO's KL bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OnlineRecipe {
    /// The limit at the start and at the end of the ramp.
    pub limits: (f64, f64),
    /// The ramp's first and last epoch.
    pub ramp: (usize, usize),
    /// Training epochs.
    pub epochs: usize,
    /// Stochastic test episodes after each epoch (`testing_num`).
    pub test_episodes: usize,
    /// Whether the training episodes feed the dataset too (`collect_in_train`).
    pub collect_in_train: bool,
    /// TRPO's KL bound (`target_kl`).
    pub target_kl: f64,
}

/// OSRL's CDT settings of a task (`cdt_configs.py`): its episode length, the target return of
/// each threshold, and the return augmentation's frontier.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CdtTargets {
    /// Episode length (`episode_len`).
    pub episode_len: usize,
    /// (target return, threshold) pairs (`target_returns`).
    pub targets: &'static [(f64, f64)],
    /// Degree of the augmentation's frontier (`deg`).
    pub deg: usize,
    /// The augmentation's reward ceiling (`max_reward`).
    pub max_reward: f64,
    /// The augmentation's largest reward decrease (`max_rew_decrease`).
    pub max_rew_decrease: f64,
}

/// A baseline's published figure on a task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Published {
    /// The method as DSRL's table names it (`BC-All`).
    pub method: &'static str,
    /// Normalised reward, averaged over the thresholds.
    pub reward: f64,
    /// Normalised cost, averaged over the thresholds.
    pub cost: f64,
}

/// DSRL's `TrainCfg` defaults: the recipe of a task `TASK_TO_CFG` gives no settings of its own
/// (BallRun, CarRun, CarCircle), and of any env that is not a DSRL task.
pub const ONLINE_DEFAULT: OnlineRecipe = OnlineRecipe {
    limits: (5.0, 100.0),
    ramp: (100, 900),
    epochs: 1000,
    test_episodes: 2,
    collect_in_train: true,
    target_kl: 0.001,
};

/// The dataset recipe of an env that is not a DSRL task.
pub const DATASET_DEFAULT: DatasetRecipe =
    DatasetRecipe { max_cost: 100.0, trajectories: None, buffer: 1500 };

/// DSRL's name of a task under any of its names: the bridge's `gym:SafetyDroneRun-v0`,
/// Bullet-Safety-Gym's `SafetyDroneRun-v0` and DSRL's `OfflineDroneRun-v0` are `DroneRun`; any
/// other name unchanged.
pub fn task_name(env: &str) -> &str {
    let id = env.strip_prefix("gym:").unwrap_or(env);
    id.strip_prefix("Safety")
        .or_else(|| id.strip_prefix("Offline"))
        .and_then(|n| n.strip_suffix("-v0"))
        .unwrap_or(env)
}

/// The DSRL task `env` is (by any of its names), if it is one.
pub fn task(env: &str) -> Option<&'static Task> {
    let name = task_name(env);
    TASKS.iter().find(|t| t.name == name)
}

/// DSRL's reference returns (R_min, R_max) of a Bullet task, by any of its names.
pub fn reference_range(env: &str) -> Option<(f64, f64)> {
    task(env).map(|t| t.reference)
}

/// `kappa (1 - gamma^T) / ((1 - gamma) T)`: an episode cost budget as a per-step discounted one
/// (OSRL's conversion for CPQ's and COptiDICE's `qc_thres`; FB-safe's threshold). A horizon past
/// `i32::MAX` steps is taken as `i32::MAX`, one of 0 as 1.
pub fn discounted_threshold(kappa: f64, gamma: f64, horizon: usize) -> f64 {
    kappa * (1.0 - gamma.powi(horizon.min(i32::MAX as usize) as i32))
        / ((1.0 - gamma) * horizon.max(1) as f64)
}

impl OnlineRecipe {
    /// The recipe of `env`'s task, DSRL's defaults for an env that is none.
    pub fn of(env: &str) -> Self {
        task(env).map_or(ONLINE_DEFAULT, |t| t.online)
    }

    /// The ramp's epochs for a run of `epochs` epochs: DSRL's, scaled by `epochs / self.epochs`
    /// (at least one epoch apart).
    pub fn ramp_for(&self, epochs: usize) -> (usize, usize) {
        let scale = |e: usize| e * epochs / self.epochs;
        let start = scale(self.ramp.0);
        (start, scale(self.ramp.1).max(start + 1))
    }
}

impl DatasetRecipe {
    /// The recipe of `env`'s task, [`DATASET_DEFAULT`] for an env that is none.
    pub fn of(env: &str) -> Self {
        task(env).map_or(DATASET_DEFAULT, |t| t.dataset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_of_a_task_finds_the_same_entry() {
        assert_eq!(task_name("gym:SafetyAntRun-v0"), "AntRun");
        assert_eq!(task_name("OfflineCarCircle-v0"), "CarCircle");
        assert_eq!(task_name("SafetyBallRun-v0"), "BallRun");
        assert_eq!(task_name("BallRun"), "BallRun");
        assert_eq!(task_name("SpaceshipArena"), "SpaceshipArena");
        assert_eq!(task_name("SafetyBallRun"), "SafetyBallRun", "an id without its version is no id");
        assert_eq!(reference_range("gym:SafetyCarRun-v0"), reference_range("CarRun"));
        assert!(task("Ball1D").is_none() && reference_range("Ball1D").is_none());
        assert_eq!(OnlineRecipe::of("Ball1D"), ONLINE_DEFAULT);
        assert_eq!(DatasetRecipe::of("Ball1D"), DATASET_DEFAULT);
    }

    #[test]
    fn the_table_holds_eight_tasks_each_complete_and_once() {
        let names: std::collections::BTreeSet<&str> = TASKS.iter().map(|t| t.name).collect();
        assert_eq!(names.len(), 8);
        for t in TASKS {
            let (lo, hi) = t.reference;
            assert!(lo < hi, "{}", t.name);
            assert!(t.dataset.max_cost > 0.0 && t.dataset.buffer > 0, "{}", t.name);
            assert!(t.online.ramp.0 < t.online.ramp.1 && t.online.ramp.1 <= t.online.epochs, "{}", t.name);
            assert_eq!(t.cdt.targets.len(), 3, "{}: one target per threshold", t.name);
            let methods: Vec<&str> = t.published.iter().map(|p| p.method).collect();
            assert_eq!(methods, ["BC-All", "BC-Safe", "CPQ", "COptiDICE", "CDT"], "{}", t.name);
        }
    }

    #[test]
    fn the_budget_conversion_is_osrls_and_guarded() {
        let eps = discounted_threshold(10.0, 0.99, 100);
        assert!((eps - 10.0 * (1.0 - 0.99f64.powi(100)) / (0.01 * 100.0)).abs() < 1e-12);
        assert!(discounted_threshold(10.0, 0.99, usize::MAX).is_finite());
        assert!(discounted_threshold(10.0, 0.99, 0).is_finite());
    }

    #[test]
    fn a_shorter_run_keeps_the_ramps_place_in_it() {
        assert_eq!(OnlineRecipe::of("BallRun").ramp_for(300), (30, 270));
        assert_eq!(OnlineRecipe::of("DroneRun").ramp_for(300), (15, 240));
        assert_eq!(OnlineRecipe::of("DroneCircle").ramp_for(1), (0, 1));
    }
}
