#!/usr/bin/env bash
# Completes .venv (made by scripts/setup-python.sh) with the Python peers of the online agents:
# PyTorch, tianshou 0.5.0 and FSRL (fast-safe-rl 0.1.0), for `fbsafe bench online --python
# .venv/bin/python` and `scripts/peers/fsrl_peer.py`. FSRL pulls wandb, whose import fails with
# current sentry-sdk; the peer stubs it, so it is removed. tianshou 0.5.0 needs NumPy < 2.
# Not needed by the tests (the golden values they read are committed).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup-python.sh >/dev/null
if ! .venv/bin/python -c "import torch, tianshou, fsrl" 2>/dev/null; then
    .venv/bin/pip install --quiet "torch==2.5.1" "tianshou==0.5.0" "fast-safe-rl==0.1.0" "numpy<2"
    .venv/bin/pip uninstall --quiet -y wandb || true
fi
.venv/bin/python -c "import torch, tianshou, fsrl; print('peers ready: torch', torch.__version__, '/ tianshou', tianshou.__version__)"
