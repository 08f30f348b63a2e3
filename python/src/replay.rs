//! Open-loop replay of a recorded episode in a native Bullet task: the env started from the
//! recording's first observation and stepped with its actions, to set beside the recording.

use envs::bullet::BulletEnv;
use envs::Env;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::value_error;

/// Next observations (one row per action), rewards and costs.
type Replayed<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>);

/// `name`'s native env (BallRun, BallCircle, CarRun or CarCircle: the tasks whose state an
/// observation encodes) started from `first_obs` and stepped with each row of `actions`.
#[pyfunction]
pub fn replay<'py>(
    py: Python<'py>,
    name: &str,
    first_obs: PyReadonlyArray1<'py, f64>,
    actions: PyReadonlyArray2<'py, f64>,
) -> PyResult<Replayed<'py>> {
    let mut env = match name {
        "BallRun" => BulletEnv::ball_run(),
        "BallCircle" => BulletEnv::ball_circle(),
        "CarRun" => BulletEnv::car_run(),
        "CarCircle" => BulletEnv::car_circle(),
        other => {
            return Err(value_error(format!(
                "replay {other:?}: expected BallRun, BallCircle, CarRun or CarCircle"
            )))
        }
    };
    env.reset_to_observation(first_obs.as_slice().map_err(value_error)?).map_err(value_error)?;
    let (rows, width) = (actions.shape()[0], actions.shape()[1]);
    let actions = actions.as_slice().map_err(value_error)?;
    let (mut obs, mut rewards, mut costs) = (Vec::new(), Vec::new(), Vec::new());
    let mut step = envs::Step::default();
    for a in actions.chunks(width.max(1)).take(rows) {
        env.step_into(a, &mut step).map_err(value_error)?;
        obs.extend_from_slice(&step.obs);
        rewards.push(step.reward);
        costs.push(step.cost);
    }
    let dim = env.spec().obs_dim();
    let obs = PyArray1::from_vec(py, obs).reshape([rows, dim]).map_err(value_error)?;
    Ok((obs, PyArray1::from_vec(py, rewards), PyArray1::from_vec(py, costs)))
}
