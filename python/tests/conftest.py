"""What the filter tests need: a cost-model file of BallRun's constraint, made with the `fbsafe`
binary the workspace builds (FBSAFE_BIN, else target/release or target/debug)."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def fbsafe_binary():
    candidates = [os.environ.get("FBSAFE_BIN")] + [str(ROOT / "target" / p / "fbsafe") for p in ("release", "debug")]
    for c in candidates:
        if c and os.access(c, os.X_OK):
            return c
    return None


def fbsafe_runner():
    """`run(*args)`: the binary with `args`; skips (fails under CI=true) when there is none."""
    binary = fbsafe_binary()
    if binary is None:
        if os.environ.get("CI") == "true":
            pytest.fail("no fbsafe binary (build it with cargo build -p fbsafe-cli, or set FBSAFE_BIN)")
        pytest.skip("no fbsafe binary: cargo build -p fbsafe-cli")
    return lambda *args: subprocess.run([binary, *args, "--log-level", "warn"], check=True, capture_output=True)


@pytest.fixture(scope="session")
def ballrun_cost_models(tmp_path_factory):
    """The cost models (linear, ensemble, dynamics) of BallRun's own constraint."""
    run = fbsafe_runner()
    out = tmp_path_factory.mktemp("ballrun")
    data, costs = out / "data.hdf5", out / "costs.safetensors"
    run("collect", "--env", "BallRun", "--transitions", "20000", "--out", str(data))
    run("fit-cost", "--env", "BallRun", "--data", str(data), "--kind", "all", "--out", str(costs))
    return costs


@pytest.fixture(scope="session")
def ballrun_run(tmp_path_factory):
    """A tiny `fbsafe train` of BallRun: (checkpoint, dataset)."""
    run = fbsafe_runner()
    out = tmp_path_factory.mktemp("train")
    data, model = out / "data.hdf5", out / "fb.safetensors"
    run("collect", "--env", "BallRun", "--transitions", "5000", "--out", str(data))
    run("train", "--env", "BallRun", "--data", str(data), "--preset", "tiny", "--steps", "20", "--out", str(model))
    return model, data
