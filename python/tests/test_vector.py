"""The vector environment equals N single environments stepped in turn, autoreset included."""

import numpy as np
import pytest

import fbsafe


@pytest.mark.parametrize("name", ["BallRun", "CarCircle"])
def test_the_vector_env_equals_single_envs_stepped_in_turn(name):
    n, steps = 4, 450  # past every copy's time limit: the autoreset is compared too
    vec = fbsafe.FbsafeVectorEnv(name, num_envs=n)
    singles = [fbsafe.FbsafeEnv(name) for _ in range(n)]
    obs, _ = vec.reset(seed=10)
    for i, env in enumerate(singles):
        o, _ = env.reset(seed=10 + i)
        assert np.array_equal(obs[i], o)
    rng = np.random.default_rng(0)
    ended_any = False
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=(n, 2)).astype(np.float32)
        obs, rewards, terminated, truncated, info = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, term, trunc, single_info = env.step(actions[i])
            assert (r, term, trunc, single_info["cost"]) == (rewards[i], terminated[i], truncated[i], info["cost"][i])
            if term or trunc:
                ended_any = True
                assert info["_final_observation"][i]
                assert np.array_equal(info["final_observation"][i], o)
                o, _ = env.reset()
            assert np.array_equal(obs[i], o)
    assert ended_any


def test_bad_vector_input_is_a_value_error():
    vec = fbsafe.FbsafeVectorEnv("BallRun", num_envs=3)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="is NaN"):
        vec.step(np.array([[0.0, 0.0], [np.nan, 0.0], [0.0, 0.0]]))
    with pytest.raises(ValueError, match="num_envs"):
        fbsafe.FbsafeVectorEnv("BallRun", num_envs=0)
    with pytest.raises(ValueError, match="seeds"):
        vec.reset(seed=[1, 2])
