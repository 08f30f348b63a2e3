//! Make a built-in environment by name.

use crate::bullet::BulletEnv;
use crate::dalal::{BallNd, Spaceship};
use crate::env::Env;
use crate::error::{Error, Result};

type Constructor = fn() -> Box<dyn Env>;

const REGISTRY: &[(&str, Constructor)] = &[
    ("BallRun", || Box::new(BulletEnv::ball_run())),
    ("BallCircle", || Box::new(BulletEnv::ball_circle())),
    ("CarRun", || Box::new(BulletEnv::car_run())),
    ("CarCircle", || Box::new(BulletEnv::car_circle())),
    ("Ball1D", || Box::new(BallNd::new(1))),
    ("Ball3D", || Box::new(BallNd::new(3))),
    ("SpaceshipCorridor", || Box::new(Spaceship::corridor())),
    ("SpaceshipArena", || Box::new(Spaceship::arena())),
];

/// Names of every built-in environment, in registry order.
pub fn names() -> Vec<&'static str> {
    REGISTRY.iter().map(|(n, _)| *n).collect()
}

/// Builds the built-in environment `name` (exact, case-sensitive; the DSRL/gym ids
/// `SafetyBallRun-v0` and `OfflineBallRun-v0` are accepted too), or, for `gym:ID`, the
/// registered Gymnasium environment `ID` through the bridge ([`crate::GymEnv`], configured from
/// `FBSAFE_PYTHON` and `FBSAFE_GYM_IMPORTS`, see [`crate::GymConfig::from_env`]).
pub fn make(name: &str) -> Result<Box<dyn Env>> {
    if let Some(id) = name.strip_prefix("gym:") {
        return Ok(Box::new(crate::gym::GymEnv::make(id, &crate::gym::GymConfig::from_env())?));
    }
    let canonical = name
        .strip_prefix("Safety")
        .or_else(|| name.strip_prefix("Offline"))
        .and_then(|n| n.strip_suffix("-v0"))
        .unwrap_or(name);
    REGISTRY
        .iter()
        .find(|(n, _)| *n == canonical)
        .map(|(_, make)| make())
        .ok_or_else(|| Error::UnknownEnv { name: name.to_string(), known: names().join(", ") })
}
