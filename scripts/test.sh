#!/usr/bin/env bash
# Set up the venv (if needed) and run every test: core, nodes over DDS, recordings, linters.
# Then, where a Python 3.12 exists (Jazzy's own Python), run the ROS-free core tests with it
# too (the ROS wheels are 3.11 only). Arguments go to the main pytest run (and skip the 3.12
# stage). Both stages always run; the exit code is non-zero if either failed, and the last
# lines sum each stage up.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
source "$here/scripts/env.sh"
cd "$here"
summary="$(mktemp)"
trap 'rm -f "$summary" "$summary.out"' EXIT

# run_stage NAME COMMAND...: run a pytest command, remember its closing line and exit code.
run_stage() {
  local name="$1" code=0 last
  shift
  "$@" 2>&1 | tee "$summary.out" || code=$?
  last="$(grep -E '(passed|failed|error|no tests ran)' "$summary.out" | tail -n 1 | tr -d '=')"
  rm -f "$summary.out"
  echo "[test] ${name}: $([ "$code" -eq 0 ] && echo ok || echo "FAILED (exit $code)"): ${last:-no result line}" >> "$summary"
  return "$code"
}

status=0
run_stage 'Python 3.11, all tests' \
  python -m pytest -n 2 --timeout=600 -q -p no:cacheprovider "$@" test || status=1

if [ "$#" -eq 0 ]; then
  py312=""
  if python3.12 -c pass >/dev/null 2>&1; then py312=python3.12; fi
  for cand in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12; do
    [ -z "$py312" ] && [ -x "$cand" ] && py312="$cand"
  done
  if [ -n "$py312" ]; then
    venv312="$here/.venv312"
    if [ ! -x "$venv312/bin/pytest" ]; then
      echo "[test] creating $venv312 for the core tests with $("$py312" --version)"
      "$py312" -m venv "$venv312"
      "$venv312/bin/python" -m pip install -q numpy scipy 'osqp>=1.0' pytest hypothesis \
        2> >(grep -v "^WARNING: Location 'file://.*' is ignored" >&2)
    fi
    echo "[test] core tests with $("$venv312/bin/python" --version)"
    PYTHONPATH="$here" run_stage "$("$venv312/bin/python" --version), core tests" \
      "$venv312/bin/python" -m pytest -q -p no:cacheprovider \
      test/test_core_*.py test/test_metrics.py || status=1
  else
    echo "[test] Python 3.12 core tests: skipped (no Python 3.12 here)" >> "$summary"
  fi
else
  echo "[test] Python 3.12 core tests: skipped (arguments given)" >> "$summary"
fi
echo
cat "$summary"
exit "$status"
