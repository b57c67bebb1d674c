#!/usr/bin/env bash
# Make (or refresh) the project's virtual environment: ROS 2 Jazzy wheels, test tools, and this
# package installed in editable mode. Idempotent; safe to run again.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MPC_FOLLOWER_VENV:-$here/.venv}"
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3
stamp="$venv/.mpc_follower_setup"
inputs="$(cat "$here/requirements-ros.txt" "$here/requirements-test.txt" "$here/setup.py" | sha1sum)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$inputs" ]; then
  echo "[setup] creating $venv with $($python --version 2>&1)"
  "$python" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip 'setuptools<80' wheel
  "$venv/bin/python" -m pip install -q -r "$here/requirements-ros.txt" -r "$here/requirements-test.txt"
  "$venv/bin/python" -m pip install -q --no-build-isolation -e "$here"
  echo "$inputs" > "$stamp"
fi
