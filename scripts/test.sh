#!/usr/bin/env bash
# Set up the venv (if needed) and run the tests: core, nodes over DDS, recordings, linters.
# Where a Python 3.12 exists (Jazzy's own Python), the ROS-free core tests run with it too
# (the ROS wheels are 3.11 only), beside the main stage. Arguments go to pytest as they are
# (test ids, -k, -x, -s ...; without a path it runs test/) and skip the 3.12 stage. Both
# stages always run; the exit code is non-zero if either failed, and the last lines sum each
# stage up.
# SIGTERM and SIGINT are passed on to the running pytest, which stops every node it started.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$here/scripts/setup.sh"
source "$here/scripts/env.sh"
cd "$here"
summary="$(mktemp)"
trap 'rm -f "$summary" "$summary.out" "$summary.stage2" "$summary.stage2.rc"' EXIT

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
# script, warm and idle, back to back in one window (2026-12-24, 15:53-16:14): e8e6c74 396 s
# (stage 2 on its own after stage 1), 4797b78 378 s (stage 2 after stage 1), with stage 2
# beside stage 1 325 s.
py312=""
if [ "$#" -eq 0 ]; then
  if python3.12 -c pass >/dev/null 2>&1; then py312=python3.12; fi
  for cand in "${PYENV_ROOT:-$HOME/.pyenv}"/versions/3.12*/bin/python3.12; do
    [ -z "$py312" ] && [ -x "$cand" ] && py312="$cand"
  done
  echo "[test] stage 1: Python 3.11, every test under test/ (pytest -n $workers): about 6-9" \
    "min on 2 idle cores (15 beside two CPU hogs; more on a busier machine)"
  if [ -n "$py312" ]; then
    echo "[test] stage 2: Python 3.12, the core tests (one pytest), beside stage 1: about 1" \
      "min of CPU, mostly in stage 1's idle time"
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
stage2_pid=""               # the Python 3.12 stage, run beside stage 1 (below)
forward() {
  local sig="$1"
  if [ -n "$pytest_pid" ]; then
    echo "[test] SIG$sig: stopping pytest (pid $pytest_pid)" >&2
    kill -s "$sig" "$pytest_pid" 2>/dev/null || true
  fi
  if [ -n "$stage2_pid" ]; then
    kill -s TERM -- "-$stage2_pid" 2>/dev/null || true
  fi
  interrupted="$sig"
}
interrupted=""
trap 'forward TERM' TERM
trap 'forward INT' INT

run_stage() {
  local name="$1" code=0 last tee_pid
  shift
  # tee ignores the signals (a Ctrl-C or a timeout's TERM to this group): pytest's last
  # lines, of the teardown, still reach the terminal.
  exec 3> >(trap '' INT TERM; exec tee "$summary.out")
  tee_pid=$!
  "$@" >&3 2>&1 3>&- &
  pytest_pid=$!
  exec 3>&-
  # wait returns early when a trapped signal comes: wait again until pytest has ended.
  while true; do
    code=0
    wait "$pytest_pid" || code=$?
    kill -0 "$pytest_pid" 2>/dev/null || break
  done
  pytest_pid=""
  wait "$tee_pid" 2>/dev/null || true
  last="$(grep -E '(passed|failed|error|no tests ran)' "$summary.out" | tail -n 1 | tr -d '=')"
  rm -f "$summary.out"
  echo "[test] ${name}: $([ "$code" -eq 0 ] && echo ok || echo "FAILED (exit $code)"): ${last:-no result line}" >> "$summary"
  return "$code"
}

# Stage 2 runs beside stage 1, one pytest process at the normal priority: stage 1's node
# tests leave part of the two cores idle while they wait on simulated or real time, and
# stage 2 fills it (at nice 10, beside two CPU hogs, it was still running 26 min after it
# began). The 3.12 venv is made first where it is missing (pip: downloads and unpacking,
# mostly waiting). Its output is kept in a file and shown once stage 1 has ended.
venv312="$here/.venv312"
stage2_log="$summary.stage2"
if [ -n "$py312" ]; then
  if "$venv312/bin/python" -c 'import xdist' >/dev/null 2>&1; then
    echo "[test] stage 2: the core tests with $("$venv312/bin/python" --version), beside stage 1" \
      "(its output follows stage 1's)"
  else
    echo "[test] stage 2: making $venv312 with $("$py312" --version) while stage 1 runs" \
      "(numpy, scipy, osqp, pytest, pytest-xdist, hypothesis: about 1.5 min), then the core" \
      "tests beside it (the output follows stage 1's)"
  fi
  # The exit code goes to a file ("venv N": making the venv failed).
  ( code=0
    if ! "$venv312/bin/python" -c 'import xdist' >/dev/null 2>&1; then
      { [ -x "$venv312/bin/python" ] || "$py312" -m venv "$venv312"; } &&
        "$venv312/bin/python" -m pip install -q --progress-bar off \
          numpy scipy 'osqp>=1.0' pytest pytest-xdist hypothesis \
          2> >(grep -v "^WARNING: Location 'file://.*' is ignored" >&2) || code=$?
      if [ "$code" != 0 ]; then
        echo "[test] making $venv312 failed (exit $code)"
        echo "venv $code" > "$stage2_log.rc"
        exit 0
      fi
    fi
    PYTHONPATH="$here" "$venv312/bin/python" -m pytest -q -p no:cacheprovider \
      test/test_core_*.py test/test_metrics.py || code=$?
    echo "$code" > "$stage2_log.rc" ) > "$stage2_log" 2>&1 &
  stage2_pid=$!
fi

status=0
run_stage 'Python 3.11' \
  python -m pytest -n "$workers" --dist worksteal --timeout=600 -q -p no:cacheprovider "$@" || status=1

if [ -n "$py312" ]; then
  name="$("$venv312/bin/python" --version 2>/dev/null || echo "$py312"), core tests"
  if [ -z "$interrupted" ] && kill -0 "$stage2_pid" 2>/dev/null; then
    echo "[test] stage 2: waiting for the core tests with Python 3.12 (pid $stage2_pid)"
  fi
  # wait returns early when a trapped signal comes (forward stops stage 2): wait again.
  while [ -z "$interrupted" ] && kill -0 "$stage2_pid" 2>/dev/null; do
    wait "$stage2_pid" 2>/dev/null || true
  done
  if [ -n "$interrupted" ]; then
    kill -s TERM -- "-$stage2_pid" 2>/dev/null || true
    wait "$stage2_pid" 2>/dev/null || true
    echo "[test] $name: not run to the end (SIG$interrupted)" >> "$summary"
  else
    wait "$stage2_pid" 2>/dev/null || true
    echo "[test] stage 2: the core tests with Python 3.12 (run beside stage 1):"
    cat "$stage2_log"
    code="$(cat "$stage2_log.rc" 2>/dev/null || echo 'none: it was stopped')"
    last="$({ grep -E '(passed|failed|error|no tests ran)' "$stage2_log" || true; } |
      tail -n 1 | tr -d '=')"
    if [ "$code" = 0 ]; then
      echo "[test] ${name}: ok: ${last:-no result line}" >> "$summary"
    elif [ "${code%% *}" = venv ]; then
      echo "[test] ${name}: FAILED: making $venv312 failed (exit ${code#venv })" >> "$summary"
      status=1
    else
      echo "[test] ${name}: FAILED (exit $code): ${last:-no result line}" >> "$summary"
      status=1
    fi
  fi
elif [ "$#" -eq 0 ]; then
  echo "[test] Python 3.12 core tests: skipped (no Python 3.12 here)" >> "$summary"
else
  echo "[test] Python 3.12 core tests: skipped (arguments given)" >> "$summary"
fi
echo
cat "$summary"
[ -z "$interrupted" ] || status=1
exit "$status"
