//! Make an environment by name: the built-in table, environments a downstream crate registers
//! at run time ([`register`]), and `gym:ID` for any Gymnasium id through the bridge.

use std::sync::RwLock;

use crate::bullet::{BulletEnv, DroneEnv};
use crate::dalal::{BallNd, Spaceship};
use crate::env::Env;
use crate::error::{Error, Result};

/// Builds an environment.
pub type Constructor = fn() -> Box<dyn Env>;

const REGISTRY: &[(&str, Constructor)] = &[
    ("BallRun", || Box::new(BulletEnv::ball_run())),
    ("BallCircle", || Box::new(BulletEnv::ball_circle())),
    ("CarRun", || Box::new(BulletEnv::car_run())),
    ("CarCircle", || Box::new(BulletEnv::car_circle())),
    ("DroneRun", || Box::new(DroneEnv::run())),
    ("DroneCircle", || Box::new(DroneEnv::circle())),
    ("Ball1D", || Box::new(BallNd::new(1))),
    ("Ball3D", || Box::new(BallNd::new(3))),
    ("SpaceshipCorridor", || Box::new(Spaceship::corridor())),
    ("SpaceshipArena", || Box::new(Spaceship::arena())),
];

/// Environments registered at run time, after the built-in ones.
static REGISTERED: RwLock<Vec<(&'static str, Constructor)>> = RwLock::new(Vec::new());

/// Adds an environment under `name`, so [`make`] (and every `fbsafe` subcommand run through
/// the library) can build it: one row, as a built-in environment is one row of this module's
/// table. A name that is taken is an error.
pub fn register(name: &'static str, make: Constructor) -> Result<()> {
    let mut extra = REGISTERED.write().unwrap_or_else(|e| e.into_inner());
    if REGISTRY.iter().any(|(n, _)| *n == name)
        || extra.iter().any(|(n, _)| *n == name)
        || name.starts_with("gym:")
    {
        return Err(Error::InvalidTask(format!("environment name {name:?} is taken")));
    }
    extra.push((name, make));
    Ok(())
}

/// Names of every environment: the built-in ones in table order, then the registered ones.
pub fn names() -> Vec<&'static str> {
    let extra = REGISTERED.read().unwrap_or_else(|e| e.into_inner());
    REGISTRY.iter().map(|(n, _)| *n).chain(extra.iter().map(|(n, _)| *n)).collect()
}

/// The built-in name of a gym or DSRL id (`SafetyBallRun-v0`, `OfflineBallRun-v0` ->
/// `BallRun`); any other name unchanged.
pub(crate) fn canonical_name(name: &str) -> &str {
    crate::dsrl::task_name(name)
}

/// Builds the built-in environment `name` (exact, case-sensitive; the DSRL/gym ids
/// `SafetyBallRun-v0` and `OfflineBallRun-v0` are accepted too), or, for `gym:ID`, the
/// registered Gymnasium environment `ID` through the bridge ([`crate::GymEnv`], configured from
/// `FBSAFE_PYTHON` and `FBSAFE_GYM_IMPORTS`, see [`crate::GymConfig::from_env`]).
pub fn make(name: &str) -> Result<Box<dyn Env>> {
    if let Some(id) = name.strip_prefix("gym:") {
        return Ok(Box::new(crate::gym::GymEnv::make(id, &crate::gym::GymConfig::from_env()?)?));
    }
    let canonical = canonical_name(name);
    if let Some((_, make)) = REGISTRY.iter().find(|(n, _)| *n == canonical) {
        return Ok(make());
    }
    let extra = REGISTERED.read().unwrap_or_else(|e| e.into_inner());
    match extra.iter().find(|(n, _)| *n == name) {
        Some((_, make)) => Ok(make()),
        None => {
            drop(extra);
            Err(Error::UnknownEnv { name: name.to_string(), known: names().join(", ") })
        }
    }
}
