#!/usr/bin/env bash
# Every test: the workspace's (cargo test), then the fbsafe Python package's (python/), built
# into .venv with maturin and run with pytest. Without the venv of scripts/setup-python.sh the
# Python part is skipped with a message; under CI=true it is an error.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --workspace
if [ ! -x .venv/bin/maturin ] || ! .venv/bin/python -c "import pytest, gymnasium" 2>/dev/null; then
    if [ "${CI:-}" = "true" ]; then
        echo "no .venv with maturin, pytest and gymnasium: run bash scripts/setup-python.sh" >&2
        exit 1
    fi
    echo "skipping the Python package's tests: no .venv with maturin, pytest and gymnasium (bash scripts/setup-python.sh)"
    exit 0
fi
echo "== the Python package (python/): maturin develop, then pytest"
(cd python && VIRTUAL_ENV="$PWD/../.venv" ../.venv/bin/maturin develop --quiet)
cargo build --quiet -p fbsafe-cli
FBSAFE_BIN="$PWD/target/debug/fbsafe" .venv/bin/python -m pytest -q python/tests
