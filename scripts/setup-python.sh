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
.venv/bin/python -c "import gymnasium, h5py; print('venv ready: .venv/bin/python (gymnasium', gymnasium.__version__, '/ h5py', h5py.__version__ + ')')"
