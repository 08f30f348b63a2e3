"""Every native env through Gymnasium's own checker, seeding, and bad input refused."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import fbsafe


def test_every_native_env_is_registered():
    assert "fbsafe/BallRun-v0" in fbsafe.ENV_IDS
    assert len(fbsafe.ENV_IDS) == len(fbsafe.env_names()) >= 10
    for env_id in fbsafe.ENV_IDS:
        assert env_id in gymnasium.registry


@pytest.mark.parametrize("env_id", fbsafe.ENV_IDS)
def test_gymnasiums_checker_passes_without_a_warning(env_id):
    env = gymnasium.make(env_id, disable_env_checker=True)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)
    found = [str(w.message) for w in seen]
    # The safety-layer paper's domains observe unbounded positions, as the paper defines them:
    # the checker's one remark on those spaces is that they are unbounded.
    if np.isinf(env.observation_space.low).all():
        found = [m for m in found if "infinity" not in m]
    assert not found, found
    env.close()


@pytest.mark.parametrize("name", ["BallRun", "CarCircle", "DroneRun"])
def test_an_episode_runs_to_the_time_limit_with_bullet_safety_gyms_spaces(name):
    env = gymnasium.make(f"fbsafe/{name}-v0")
    assert env.observation_space.dtype == np.float64 and env.action_space.dtype == np.float32
    obs, info = env.reset(seed=3)
    assert info == {} and env.observation_space.contains(obs)
    steps, cost = 0, 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        steps += 1
        cost += info["cost"]
        assert info["cost"] in (0.0, 1.0) and np.isfinite(reward)
        if terminated or truncated:
            break
    assert steps <= env.spec.max_episode_steps
    assert truncated or terminated


def test_the_same_seed_gives_the_same_episode():
    def episode(seed):
        env = gymnasium.make("fbsafe/CarRun-v0")
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in np.linspace(-1, 1, 40, dtype=np.float32):
            out.append(env.step(np.array([a, -a], dtype=np.float32))[0])
        return np.array(out)

    assert np.array_equal(episode(5), episode(5))
    assert not np.array_equal(episode(5), episode(6))


def test_bad_input_is_a_value_error_not_a_crash():
    env = fbsafe.FbsafeEnv("BallRun")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(ValueError):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="NoSuchEnv"):
        fbsafe.FbsafeEnv("NoSuchEnv")
    with pytest.raises(ValueError, match="render"):
        fbsafe.FbsafeEnv("BallRun", render_mode="human")
