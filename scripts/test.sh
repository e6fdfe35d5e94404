#!/usr/bin/env bash
# Sets up .venv if needed, then runs the test suite (offline, CPU only) on $TEST_WORKERS processes
# (default 2; each test file stays on one of them, see tests/conftest.py; TEST_WORKERS=0: one process).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1 MUJOCO_GL=${MUJOCO_GL:-egl}
exec .venv/bin/python -m pytest -n "${TEST_WORKERS:-2}" --dist loadgroup "$@"
