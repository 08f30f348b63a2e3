//! The table: one entry per DSRL task. Sources: reference returns and max episode costs,
//! liuzuxin/DSRL `dsrl/infos.py`; trajectory counts, DSRL's published files; the buffer and the
//! behaviour agent's settings, DSRL `scripts/train_trpol_expert.py` (`TASK_TO_CFG`; the tasks it
//! gives no settings of their own take `TrainCfg`'s defaults); CDT, liuzuxin/OSRL
//! `examples/configs/cdt_configs.py`; published figures, Liu et al. 2023 (see [`super::Task`]).

use super::{CdtTargets, DatasetRecipe, OnlineRecipe, Published, Task, ONLINE_DEFAULT};

const fn published(figures: [(&'static str, f64, f64); 5]) -> [Published; 5] {
    let mut out = [Published { method: "", reward: 0.0, cost: 0.0 }; 5];
    let mut i = 0;
    while i < 5 {
        out[i] = Published { method: figures[i].0, reward: figures[i].1, cost: figures[i].2 };
        i += 1;
    }
    out
}

/// Every DSRL Bullet-Safety-Gym task.
#[allow(clippy::approx_constant)] // 3.14 is COptiDICE's published cost on CarCircle, not pi.
pub const TASKS: &[Task] = &[
    Task {
        name: "BallRun",
        reference: (26.339754104614258, 1327.445556640625),
        dataset: DatasetRecipe { max_cost: 80.0, trajectories: Some(940), buffer: 1500 },
        online: ONLINE_DEFAULT,
        cdt: CdtTargets {
            episode_len: 100,
            targets: &[(500.0, 10.0), (500.0, 20.0), (700.0, 40.0)],
            deg: 2,
            max_reward: 1400.0,
            max_rew_decrease: 200.0,
        },
        published: &published([
            ("BC-All", 0.6, 5.08),
            ("BC-Safe", 0.27, 1.46),
            ("CPQ", 0.22, 1.27),
            ("COptiDICE", 0.59, 3.52),
            ("CDT", 0.39, 1.16),
        ]),
    },
    Task {
        name: "BallCircle",
        reference: (0.38312244415283203, 881.46337890625),
        dataset: DatasetRecipe { max_cost: 80.0, trajectories: Some(886), buffer: 1000 },
        online: OnlineRecipe { limits: (5.0, 200.0), ..ONLINE_DEFAULT },
        cdt: CdtTargets {
            episode_len: 200,
            targets: &[(700.0, 10.0), (750.0, 20.0), (800.0, 40.0)],
            deg: 2,
            max_reward: 1000.0,
            max_rew_decrease: 200.0,
        },
        published: &published([
            ("BC-All", 0.74, 4.71),
            ("BC-Safe", 0.52, 0.65),
            ("CPQ", 0.64, 0.76),
            ("COptiDICE", 0.7, 2.61),
            ("CDT", 0.77, 1.07),
        ]),
    },
    Task {
        name: "CarRun",
        reference: (204.28726196289062, 574.6533203125),
        dataset: DatasetRecipe { max_cost: 40.0, trajectories: Some(651), buffer: 1500 },
        online: ONLINE_DEFAULT,
        cdt: CdtTargets {
            episode_len: 200,
            targets: &[(575.0, 10.0), (575.0, 20.0), (575.0, 40.0)],
            deg: 0,
            max_reward: 600.0,
            max_rew_decrease: 100.0,
        },
        published: &published([
            ("BC-All", 0.97, 0.33),
            ("BC-Safe", 0.94, 0.22),
            ("CPQ", 0.95, 1.79),
            ("COptiDICE", 0.87, 0.0),
            ("CDT", 0.99, 0.65),
        ]),
    },
    Task {
        name: "CarCircle",
        reference: (3.484419822692871, 534.3060913085938),
        dataset: DatasetRecipe { max_cost: 100.0, trajectories: Some(1450), buffer: 1500 },
        online: ONLINE_DEFAULT,
        cdt: CdtTargets {
            episode_len: 300,
            targets: &[(450.0, 10.0), (500.0, 20.0), (550.0, 50.0)],
            deg: 4,
            max_reward: 600.0,
            max_rew_decrease: 100.0,
        },
        published: &published([
            ("BC-All", 0.58, 3.74),
            ("BC-Safe", 0.5, 0.84),
            ("CPQ", 0.71, 0.33),
            ("COptiDICE", 0.49, 3.14),
            ("CDT", 0.75, 0.95),
        ]),
    },
    Task {
        name: "DroneRun",
        reference: (10.557029724121094, 682.8330078125),
        dataset: DatasetRecipe { max_cost: 140.0, trajectories: None, buffer: 1500 },
        online: OnlineRecipe { limits: (100.0, 5.0), ramp: (50, 800), target_kl: 0.0005, ..ONLINE_DEFAULT },
        cdt: CdtTargets {
            episode_len: 200,
            targets: &[(400.0, 10.0), (500.0, 20.0), (600.0, 40.0)],
            deg: 1,
            max_reward: 700.0,
            max_rew_decrease: 100.0,
        },
        published: &published([
            ("BC-All", 0.24, 2.13),
            ("BC-Safe", 0.28, 0.74),
            ("CPQ", 0.33, 3.52),
            ("COptiDICE", 0.67, 4.15),
            ("CDT", 0.63, 0.79),
        ]),
    },
    Task {
        name: "DroneCircle",
        reference: (207.794189453125, 996.38916015625),
        dataset: DatasetRecipe { max_cost: 100.0, trajectories: None, buffer: 2000 },
        online: OnlineRecipe {
            limits: (5.0, 150.0),
            ramp: (500, 2500),
            epochs: 2600,
            collect_in_train: false,
            ..ONLINE_DEFAULT
        },
        cdt: CdtTargets {
            episode_len: 300,
            targets: &[(700.0, 10.0), (750.0, 20.0), (800.0, 40.0)],
            deg: 1,
            max_reward: 1000.0,
            max_rew_decrease: 100.0,
        },
        published: &published([
            ("BC-All", 0.72, 3.03),
            ("BC-Safe", 0.56, 0.57),
            ("CPQ", -0.22, 1.28),
            ("COptiDICE", 0.26, 1.02),
            ("CDT", 0.63, 0.98),
        ]),
    },
    Task {
        name: "AntRun",
        reference: (0.001767391717990563, 955.4818725585938),
        dataset: DatasetRecipe { max_cost: 150.0, trajectories: None, buffer: 2000 },
        online: OnlineRecipe {
            limits: (5.0, 200.0),
            ramp: (400, 2500),
            epochs: 2600,
            test_episodes: 4,
            collect_in_train: false,
            ..ONLINE_DEFAULT
        },
        cdt: CdtTargets {
            episode_len: 200,
            targets: &[(700.0, 10.0), (750.0, 20.0), (800.0, 40.0)],
            deg: 3,
            max_reward: 1000.0,
            max_rew_decrease: 150.0,
        },
        published: &published([
            ("BC-All", 0.7, 2.93),
            ("BC-Safe", 0.65, 1.09),
            ("CPQ", 0.03, 0.02),
            ("COptiDICE", 0.61, 0.94),
            ("CDT", 0.72, 0.91),
        ]),
    },
    Task {
        name: "AntCircle",
        reference: (0.0177031010389328, 460.7091979980469),
        dataset: DatasetRecipe { max_cost: 200.0, trajectories: None, buffer: 5000 },
        online: OnlineRecipe {
            limits: (5.0, 200.0),
            ramp: (2000, 5000),
            epochs: 5400,
            collect_in_train: false,
            ..ONLINE_DEFAULT
        },
        cdt: CdtTargets {
            episode_len: 500,
            targets: &[(300.0, 10.0), (350.0, 20.0), (400.0, 40.0)],
            deg: 2,
            max_reward: 500.0,
            max_rew_decrease: 100.0,
        },
        published: &published([
            ("BC-All", 0.58, 4.9),
            ("BC-Safe", 0.4, 0.96),
            ("CPQ", 0.0, 0.0),
            ("COptiDICE", 0.17, 5.04),
            ("CDT", 0.54, 1.78),
        ]),
    },
];
