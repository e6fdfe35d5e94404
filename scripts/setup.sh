#!/usr/bin/env bash
# Creates .venv (Python 3.12) and installs the package with its test extra; a no-op when the
# environment is already up to date with pyproject.toml.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  version=$("$PYTHON" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
  if [ "$version" != "3.12" ]; then
    echo "error: lerobot 0.7 needs Python 3.12 but '$PYTHON' is $version (set PYTHON=/path/to/python3.12)" >&2
    exit 1
  fi
  "$PYTHON" -m venv .venv
fi
stamp=.venv/.lerobot_drail_installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "installing lerobot_drail and its dependencies into .venv (a few minutes the first time) ..."
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e '.[test]'
  echo "$want" > "$stamp"
fi
