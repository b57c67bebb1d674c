#!/usr/bin/env bash
# Set up the venv (if needed) and run every test: core, nodes over DDS, recordings, linters.
# Then, where a Python 3.12 exists (Jazzy's own Python), run the ROS-free core tests with it
# too (the ROS wheels are 3.11 only). Arguments go to the main pytest run.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
source "$here/scripts/env.sh"
cd "$here"
python -m pytest -n 2 --timeout=600 -q -p no:cacheprovider "$@" test
if [ "$#" -eq 0 ]; then
  py312=""
  if python3.12 -c pass >/dev/null 2>&1; then py312=python3.12; fi
  for cand in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12; do
    [ -z "$py312" ] && [ -x "$cand" ] && py312="$cand"
  done
  if [ -n "$py312" ]; then
    venv312="$here/.venv312"
    if [ ! -x "$venv312/bin/pytest" ]; then
      "$py312" -m venv "$venv312"
      "$venv312/bin/python" -m pip install -q numpy scipy 'osqp>=1.0' pytest hypothesis
    fi
    echo "[test] core tests with $("$venv312/bin/python" --version)"
    PYTHONPATH="$here" "$venv312/bin/python" -m pytest -q -p no:cacheprovider \
      test/test_core_*.py test/test_metrics.py
  else
    echo "[test] no Python 3.12 here: core tests ran with 3.11 only"
  fi
fi
