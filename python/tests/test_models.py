"""FB checkpoints and DSRL datasets from Python."""

import gymnasium
import numpy as np
import pytest

import fbsafe


def test_a_dataset_round_trips_and_relabels(ballrun_run, tmp_path):
    _, path = ballrun_run
    data = fbsafe.load_dataset(path)
    n = len(data["rewards"])
    assert data["observations"].shape == (n, 7) and data["actions"].shape == (n, 2)
    assert data["observations"].dtype == np.float32 and data["terminals"].dtype == bool
    for suffix in ("npz", "hdf5"):
        copy = tmp_path / f"copy.{suffix}"
        fbsafe.save_dataset(copy, data)
        again = fbsafe.load_dataset(copy)
        for key in data:
            assert np.array_equal(data[key], again[key]), key
    # The env's own task relabels the collected rewards and costs as recorded.
    rewards, costs = fbsafe.relabel(path, "BallRun")
    assert np.allclose(rewards, data["rewards"], atol=1e-4) and np.array_equal(costs, data["costs"])
    bad = dict(data, rewards=data["rewards"][:-1])
    with pytest.raises(ValueError):
        fbsafe.save_dataset(tmp_path / "bad.npz", bad)


def test_a_checkpoint_infers_z_acts_and_evaluates_q(ballrun_run):
    path, data_path = ballrun_run
    model = fbsafe.FbModel(path, env="BallRun")
    assert model.name == "FB" and (model.obs_dim, model.act_dim) == (7, 2)
    data = fbsafe.load_dataset(data_path)
    task = model.infer_z(data["next_observations"], data["rewards"])
    assert task.z.shape == (model.z_dim,)
    assert np.isclose(np.linalg.norm(task.z), np.sqrt(model.z_dim), rtol=1e-4)
    assert np.isclose(task.mean_reward, data["rewards"].mean(), rtol=1e-4)
    b = model.embed_backward(data["next_observations"][:10])
    assert b.shape == (10, model.z_dim)
    actions = model.act(data["observations"][:5], task)
    assert actions.shape == (5, 2) and np.all(np.abs(actions) <= 1.0)
    q = model.q(data["observations"][:5], actions, task)
    assert q.shape == (5,) and np.all(np.isfinite(q))
    # The policy drives the Gymnasium env.
    env = gymnasium.make("fbsafe/BallRun-v0")
    obs, _ = env.reset(seed=0)
    act = model.policy(task)
    for _ in range(5):
        obs, *_ = env.step(act(obs))
    with pytest.raises(ValueError, match="width"):
        model.act(np.zeros((2, 3)), task)
    with pytest.raises(ValueError):
        fbsafe.FbModel(path, env="CarCircle")


def test_fb_safe_acts_and_counts_its_recovery_steps(ballrun_run):
    path, data_path = ballrun_run
    model = fbsafe.FbModel(path, env="BallRun")
    data = fbsafe.load_dataset(data_path)
    policy = model.safe_policy(data["next_observations"], data["rewards"], data["costs"], kappa=10, horizon=100)
    env = gymnasium.make("fbsafe/BallRun-v0")
    obs, _ = env.reset(seed=0)
    policy.begin_episode()
    for _ in range(20):
        action = policy(obs)
        assert action.shape == (2,) and isinstance(policy.recovered, bool)
        obs, *_ = env.step(action)
    assert 0.0 <= policy.recovery_share <= 1.0 and policy.lambda_ > 0
    # A budget below zero is refused with fb-core's words.
    with pytest.raises(ValueError, match="kappa"):
        model.safe_policy(data["next_observations"], data["rewards"], data["costs"], kappa=-1, horizon=100)
