#!/usr/bin/env bash
# Creates .venv with the real Bullet-Safety-Gym (for `fbsafe bench envs --python .venv/bin/python`).
# Python 3.11 has the pybullet 3.2.7 wheel; 3.12+ would build it from source.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
"$PY" -m venv .venv
.venv/bin/pip install --quiet --upgrade pip
.venv/bin/pip install --quiet "pybullet==3.2.7" "bullet-safety-gym==1.4.0" "gymnasium==0.28.1" numpy
echo "venv ready: .venv/bin/python"
