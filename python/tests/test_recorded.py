"""The package's BallRun beside recordings of the real Bullet-Safety-Gym that no fit read
(envs/tests/fixtures/held-out: seed 2 of held random actions), open loop from each recorded
episode's first observation, judged as the Rust fidelity test judges it."""

import pathlib

import numpy as np
import pytest

import fbsafe

HELD_OUT = pathlib.Path(__file__).resolve().parents[2] / "envs" / "tests" / "fixtures" / "held-out"


def episodes(path):
    rows = np.genfromtxt(path, delimiter=",", names=True)
    names = rows.dtype.names
    cols = lambda prefix: np.stack([rows[n] for n in names if n[0] == prefix and n[1:].isdigit()], axis=1)
    actions, obs, next_obs = cols("a"), cols("o"), cols("n")
    for e in np.unique(rows["episode"]):
        at = rows["episode"] == e
        yield obs[at][0], actions[at], next_obs[at], rows["reward"][at], rows["cost"][at]


@pytest.mark.parametrize("behaviour", ["held-random", "periodic"])
def test_ballrun_replays_the_real_simulators_held_out_episodes(behaviour):
    count = 0
    for first, actions, recorded_obs, recorded_rewards, recorded_costs in episodes(HELD_OUT / f"BallRun-{behaviour}.csv"):
        obs, rewards, costs = fbsafe.replay("BallRun", first, actions)
        assert obs.shape == recorded_obs.shape
        assert np.max(np.abs(obs - recorded_obs)) <= 0.05
        assert abs(rewards.sum() - recorded_rewards.sum()) <= 0.05 * abs(recorded_rewards.sum())
        assert abs(costs.sum() - recorded_costs.sum()) <= 3.0
        count += 1
    assert count == 5


def test_replay_refuses_what_it_cannot_replay():
    with pytest.raises(ValueError, match="expected BallRun"):
        fbsafe.replay("DroneRun", np.zeros(17), np.zeros((1, 4)))
    with pytest.raises(ValueError):
        fbsafe.replay("BallRun", np.zeros(3), np.zeros((1, 2)))
