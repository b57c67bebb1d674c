#!/usr/bin/env bash
# Set up the venv (if needed) and run the tests: core, nodes over DDS, recordings, linters.
# Then, where a Python 3.12 exists (Jazzy's own Python), run the ROS-free core tests with it
# too (the ROS wheels are 3.11 only). Arguments go to pytest as they are (test ids, -k, -x,
# -s ...; without a path it runs test/) and skip the 3.12 stage. Both stages always run; the
# exit code is non-zero if either failed, and the last lines sum each stage up.
# SIGTERM and SIGINT are passed on to the running pytest, which stops every node it started.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
source "$here/scripts/env.sh"
cd "$here"
# Bytecode is cached, outside the checkout, even where the shell sets PYTHONDONTWRITEBYTECODE
# (this machine's image does): each pytest worker would otherwise rewrite and compile every
# test module afresh, 12 CPU s a worker against 4 from the cache (the suite's collection).
unset PYTHONDONTWRITEBYTECODE
export PYTHONPYCACHEPREFIX="$VIRTUAL_ENV/pycache"
summary="$(mktemp)"
trap 'rm -f "$summary" "$summary.out" "$summary.venv312" "$summary.venv312.rc"' EXIT

# Stage 1 runs TEST_WORKERS pytest workers (default 3): a third of its time the node tests
# wait on simulated or real time, and a third worker fills it on 2 cores (2026-12-24, 867
# tests, idle: 598 s with 2 workers, 513 s with 3, on a slower machine). More cores: more
# workers.
workers="${TEST_WORKERS:-3}"
# The stages and what they take on 2 cores, measured 2026-12-24 on two machines: stage 1
# (869 tests) 338 s idle on the faster, 558 s beside two CPU hogs there; 513 s idle on the
# slower, 856-892 s beside the hogs; stage 2 106 s idle, 90-227 s beside the hogs. Before
# issue 15 (e8e6c74, 615 tests, pytest -n 2) stage 1 took 252 s idle and 422 s beside the
# hogs on the faster machine, 570 s idle and 1,172 s beside the hogs on the slower. The whole
# script, warm and idle, back to back (2026-12-24, 17:14-17:43): e8e6c74 374 s, 92bb8d5 418 s.
# With the nodes forked (test/node_forkserver.py), the faster sim step, the probe's
# EventsExecutor and the bytecode cache, back to back in a slower hour: 19:25-19:42 e8e6c74
# 510 s, e34b444 436 s (stage 1 357 s); 20:07-20:24 de6c277 468 s (stage 1 387 s), e8e6c74 516 s.
# With the sim on the EventsExecutor: 22:34-22:49 82d9d91 395 s (stages 341 s, 52 s), e8e6c74
# 484 s; beside two hogs 22:50-23:17 e8e6c74 615 s, 82d9d91 567 s (stages 465 s, 98 s).
# Stage 2 beside stage 1 was tried and left out: at nice 10 it starved beside two CPU hogs
# (still running 26 min on); at the normal priority it saved nothing (419 s against 418 s).
py312=""
if [ "$#" -eq 0 ]; then
  if python3.12 -c pass >/dev/null 2>&1; then py312=python3.12; fi
  for cand in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12; do
    [ -z "$py312" ] && [ -x "$cand" ] && py312="$cand"
  done
  echo "[test] stage 1: Python 3.11, every test under test/ (pytest -n $workers): about 6" \
    "min on 2 idle cores (8-10 beside two CPU hogs; more on a busier machine)"
  if [ -n "$py312" ]; then
    echo "[test] stage 2: Python 3.12, the core tests (pytest -n 2): about 1 min idle, 2" \
      "beside two hogs (.venv312, the first time, is made while stage 1 runs)"
  else
    echo "[test] stage 2: Python 3.12, the core tests: skipped (no Python 3.12 here)"
  fi
else
  echo "[test] pytest $* (Python 3.11; the Python 3.12 stage is skipped with arguments)"
fi

# run_stage NAME COMMAND...: run a pytest command, remember its closing line and exit code.
# pytest runs in the background so that a SIGTERM or SIGINT to this script reaches it at
# once (bash runs no trap while it waits for a foreground command); it stops its tests,
# whose nodes end with them.
set -m                      # pytest in a process group of its own: it gets each signal once
pytest_pid=""
forward() {
  local sig="$1"
  if [ -n "$pytest_pid" ]; then
    echo "[test] SIG$sig: stopping pytest (pid $pytest_pid)" >&2
    kill -s "$sig" "$pytest_pid" 2>/dev/null || true
  fi
  if [ -n "$venv312_pid" ]; then
    kill -s TERM -- "-$venv312_pid" 2>/dev/null || true
  fi
  interrupted="$sig"
}
interrupted=""
trap 'forward TERM' TERM
trap 'forward INT' INT

run_stage() {
  local name="$1" code=0 last
  shift
  # tee ignores the signals (a Ctrl-C or a timeout's TERM to this group): pytest's last
  # lines, of the teardown, still reach the terminal.
  "$@" > >(trap '' INT TERM; exec tee "$summary.out") 2>&1 &
  pytest_pid=$!
  # wait returns early when a trapped signal comes: wait again until pytest has ended.
  while true; do
    code=0
    wait "$pytest_pid" || code=$?
    kill -0 "$pytest_pid" 2>/dev/null || break
  done
  pytest_pid=""
  wait 2>/dev/null || true     # the tee
  last="$(grep -E '(passed|failed|error|no tests ran)' "$summary.out" | tail -n 1 | tr -d '=')"
  rm -f "$summary.out"
  echo "[test] ${name}: $([ "$code" -eq 0 ] && echo ok || echo "FAILED (exit $code)"): ${last:-no result line}" >> "$summary"
  return "$code"
}

# The 3.12 venv is made (pip: downloads and unpacking, mostly waiting) while stage 1 runs.
venv312="$here/.venv312"
venv312_log="$summary.venv312"
venv312_pid=""
if [ -n "$py312" ] && ! "$venv312/bin/python" -c 'import xdist' >/dev/null 2>&1; then
  echo "[test] stage 2: making $venv312 with $("$py312" --version) in the background while" \
    "stage 1 runs (numpy, scipy, osqp, pytest, pytest-xdist, hypothesis: about 1.5 min)"
  # Its exit code goes to a file: the bare wait for the tee below may reap it first.
  ( code=0
    { [ -x "$venv312/bin/python" ] || "$py312" -m venv "$venv312"; } &&
      "$venv312/bin/python" -m pip install -q --progress-bar off \
        numpy scipy 'osqp>=1.0' pytest pytest-xdist hypothesis || code=$?
    echo "$code" > "$venv312_log.rc" ) > "$venv312_log" 2>&1 &
  venv312_pid=$!
fi

status=0
run_stage 'Python 3.11' \
  python -m pytest -n "$workers" --dist worksteal --timeout=600 -q -p no:cacheprovider "$@" || status=1

if [ -n "$interrupted" ]; then
  echo "[test] Python 3.12 core tests: not run (SIG$interrupted)" >> "$summary"
elif [ "$#" -eq 0 ]; then
  if [ -n "$py312" ]; then
    if [ -n "$venv312_pid" ]; then
      echo "[test] stage 2: waiting for $venv312 (pid $venv312_pid)"
      wait "$venv312_pid" 2>/dev/null || true
      venv312_pid=""
      code="$(cat "$venv312_log.rc" 2>/dev/null || echo 'none: it was stopped')"
      grep -v "^WARNING: Location 'file://.*' is ignored" "$venv312_log" >&2 || true
      if [ "$code" != 0 ]; then
        echo "[test] $py312 core tests: FAILED: making $venv312 failed (exit $code)" >> "$summary"
        status=1
      fi
    fi
    if "$venv312/bin/python" -c 'import xdist' >/dev/null 2>&1; then
      echo "[test] stage 2: the core tests with $("$venv312/bin/python" --version)"
      PYTHONPATH="$here" run_stage "$("$venv312/bin/python" --version), core tests" \
        "$venv312/bin/python" -m pytest -n 2 --dist worksteal -q -p no:cacheprovider \
        test/test_core_*.py test/test_metrics.py || status=1
    fi
  else
    echo "[test] Python 3.12 core tests: skipped (no Python 3.12 here)" >> "$summary"
  fi
else
  echo "[test] Python 3.12 core tests: skipped (arguments given)" >> "$summary"
fi
echo
cat "$summary"
[ -z "$interrupted" ] || status=1
exit "$status"
