//! The recordings of the real Bullet-Safety-Gym 1.4.0 in `tests/fixtures/` (made by
//! `scripts/record_bullet.py`), split by use: `fit/` holds what the models were fitted or tuned
//! on (the original held random actions, seed 1 of three more behaviours), `held-out/` what no
//! fit script reads (seed 2 of every behaviour, and a trained policy's actions, absent from
//! `fit/`).

use std::path::PathBuf;

use envs::bullet::fidelity::{RecordedStep, Recording};

pub(crate) type Row = RecordedStep;

/// The fixtures folder of one set (`fit` or `held-out`).
pub(crate) fn folder(set: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(set)
}

/// A recording of `task` under `behaviour` in one set.
pub(crate) fn recording(set: &str, task: &str, behaviour: &str) -> Recording {
    let path = folder(set).join(format!("{task}-{behaviour}.csv"));
    Recording::read(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// The 5 original recorded episodes of `task` (random actions held for 1-9 steps), the ones the
/// models were fitted or tuned on.
pub(crate) fn load(task: &str) -> Vec<Vec<Row>> {
    let episodes = recording("fit", task, "held-random").episodes;
    assert_eq!(episodes.len(), 5, "{task}: 5 recorded episodes");
    episodes
}
