"""The safety filters from Python: the layer in front of a random policy, the filters' kinds, and
files that do not fit refused."""

import importlib.util
import pathlib

import gymnasium
import numpy as np
import pytest

import fbsafe


def load_example():
    path = pathlib.Path(__file__).resolve().parents[1] / "examples" / "layer_on_random_policy.py"
    spec = importlib.util.spec_from_file_location("layer_example", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_layer_keeps_a_random_policy_safe_on_ballrun(ballrun_cost_models):
    alone, guarded = load_example().main(ballrun_cost_models)
    assert sum(alone) > 20, "the random policy alone breaks the constraint"
    assert sum(guarded) == 0, guarded


@pytest.mark.parametrize("kind", ["layer", "prob-layer", "lookahead", "layer+lookahead"])
def test_every_filter_kind_corrects_a_push_out_of_the_lane(ballrun_cost_models, kind):
    f = fbsafe.SafetyFilter(ballrun_cost_models, "BallRun", kind=kind)
    env = fbsafe.FbsafeEnv("BallRun")
    obs, _ = env.reset(seed=0)
    changed = 0
    for _ in range(100):
        safe, info = f(obs, np.array([0.0, 1.0]))  # straight out of |y| <= 2
        assert safe.shape == (2,) and np.all(np.abs(safe) <= 1.0 + 1e-9)
        changed += info["intervened"]
        obs, _, terminated, truncated, step_info = env.step(safe)
        assert step_info["cost"] == 0.0
        if terminated or truncated:
            break
    assert changed > 0
    assert f.stats[0] > 0


def test_a_mismatched_or_missing_file_is_refused(ballrun_cost_models, tmp_path):
    with pytest.raises(ValueError, match="CarRun|BallRun"):
        fbsafe.SafetyFilter(ballrun_cost_models, "CarRun")
    with pytest.raises(ValueError):
        fbsafe.SafetyFilter(tmp_path / "none.safetensors", "BallRun")
    with pytest.raises(ValueError, match="expected one of"):
        fbsafe.SafetyFilter(ballrun_cost_models, "BallRun", kind="plan")
    layer = fbsafe.SafetyFilter(ballrun_cost_models, "BallRun")
    with pytest.raises(ValueError, match="observation has 3 values"):
        layer(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        layer(np.zeros(7), np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="margin"):
        fbsafe.SafetyFilter(ballrun_cost_models, "BallRun", margin=-1.0)
