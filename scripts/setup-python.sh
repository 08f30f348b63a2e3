#!/usr/bin/env bash
# Creates (or completes) .venv with everything the Python-side tests and benches use:
# the real Bullet-Safety-Gym for the Gymnasium bridge (`gym:SafetyBallRun-v0`, the bridge tests,
# `fbsafe bench envs|bridge --python .venv/bin/python`) and h5py for the DSRL file interop tests.
# Python 3.11 has the pybullet 3.2.7 wheel; 3.12+ would build it from source.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
if ! .venv/bin/python -c "import h5py, numpy, gymnasium, pybullet, bullet_safety_gym" 2>/dev/null; then
    [ -x .venv/bin/python ] || "$PY" -m venv .venv
    .venv/bin/pip install --quiet --upgrade pip
    .venv/bin/pip install --quiet "pybullet==3.2.7" "bullet-safety-gym==1.4.0" "gymnasium==0.28.1" numpy h5py
fi
# maturin builds the fbsafe Python package (python/) into the venv; pytest runs its tests.
if ! .venv/bin/python -c "import pytest" 2>/dev/null || [ ! -x .venv/bin/maturin ]; then
    .venv/bin/pip install --quiet "maturin>=1.5,<2" pytest
fi
.venv/bin/python -c "import gymnasium, h5py; print('venv ready: .venv/bin/python (gymnasium', gymnasium.__version__, '/ h5py', h5py.__version__ + ')')"

# A second venv for Safety-Gymnasium (`gym:SafetyPointGoal1Gymnasium-v0` and the other
# *Gymnasium-v0 ids it registers), which needs Python 3.10: safety-gymnasium 1.0.0 does not import
# on 3.11 and pins pygame 2.1.0, which has no 3.11 wheel. Skipped (with a message) where no Python
# 3.10 is found; the tests that use it are skipped then.
PY310=${PYTHON310:-}
for candidate in python3.10 "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.10.*/bin/python; do
    [ -n "$PY310" ] && break
    if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c "import sys; assert sys.version_info[:2] == (3, 10)" 2>/dev/null; then
        PY310=$candidate
    fi
done
SG=.venv-safety-gymnasium
if [ -z "$PY310" ]; then
    echo "no Python 3.10 found (set PYTHON310): $SG not made, the Safety-Gymnasium tests will be skipped"
    exit 0
fi
if ! $SG/bin/python -c "import safety_gymnasium" 2>/dev/null; then
    [ -x $SG/bin/python ] || "$PY310" -m venv $SG
    $SG/bin/pip install --quiet --upgrade pip
    $SG/bin/pip install --quiet "safety-gymnasium==1.0.0" "mujoco==2.3.3" "gymnasium==0.28.1" \
        "gymnasium-robotics==1.2.2" "numpy==1.23.5" "pygame==2.1.0"
fi
$SG/bin/python -c "import safety_gymnasium; print('venv ready: $SG/bin/python (safety-gymnasium', safety_gymnasium.__version__ + ')')" 2>/dev/null \
    | grep -v Adroit
