# Copyright 2026 mpc_follower developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Nothing outlives a killed test run: its node processes end with it, however it is killed.

Each case runs test/data/killed_run_target.py (a lockstep sim, a controller and a
path_publisher that run on once up) in a pytest of its own, with a marker in its
environment that every process of that run inherits; once the nodes are up it kills the
run from outside and waits until no process with the marker is left (a deadline, on a
loaded machine). The cases: SIGTERM to ``scripts/test.sh`` (what a CI timeout sends; the
script passes it on to pytest, whose xdist workers stop their tests and nodes), and SIGKILL
to a pytest without workers (its nodes die with it: the kernel SIGTERMs them).
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

import pytest
from ros_helpers import DIE_WITH_PARENT

ROOT = Path(__file__).resolve().parents[1]
TARGET = ROOT / 'test' / 'data' / 'killed_run_target.py'
MARKER_ENV = 'MPC_FOLLOWER_KILLED_RUN'
READY_ENV = 'KILLED_RUN_READY'
UP_DEADLINE = 240.0      # s: a pytest, its workers and three nodes start (a loaded machine)
GONE_DEADLINE = 60.0     # s: after the kill, every process of the run has ended
NODES = 3


def marked(marker: str) -> dict[int, str]:
    """Return pid -> command line of every live process with ``marker`` in its environment."""
    needle = f'{MARKER_ENV}={marker}'.encode()
    found = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/environ', 'rb') as f:
                if needle not in f.read().split(b'\0'):
                    continue
            with open(f'/proc/{entry}/cmdline', 'rb') as f:
                cmdline = f.read().replace(b'\0', b' ').decode(errors='replace').strip()
        except OSError:         # gone meanwhile, or not ours to read
            continue
        if cmdline:             # a zombie has none: it has ended, only not been reaped
            found[int(entry)] = cmdline
    return found


def wait_until(predicate, timeout: float) -> bool:
    """Poll ``predicate`` every 0.2 s until it holds or ``timeout`` s pass; return it."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() >= deadline:
            return bool(predicate())
        time.sleep(0.2)
    return True


CASES = {
    'SIGTERM to scripts/test.sh': (['bash', str(ROOT / 'scripts' / 'test.sh')],
                                   signal.SIGTERM),
    'SIGKILL to pytest': ([sys.executable, '-m', 'pytest', '-p', 'no:xdist'], signal.SIGKILL),
}


@pytest.mark.parametrize('case', list(CASES))
def test_a_killed_run_leaves_no_process(case, tmp_path):
    command, sig = CASES[case]
    marker = uuid.uuid4().hex
    ready = tmp_path / 'ready'
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(('PYTEST_', 'KILLED_RUN_'))}
    # One xdist worker: the target is one test, and two idle workers would only start up.
    env.update({MARKER_ENV: marker, READY_ENV: str(ready), 'TEST_WORKERS': '1'})
    args = [str(TARGET), '-q', '-p', 'no:cacheprovider', '--basetemp', str(tmp_path / 'run')]
    log = open(tmp_path / 'run.log', 'wb')
    run = subprocess.Popen(command + args, cwd=ROOT, env=env, stdin=subprocess.DEVNULL,
                           stdout=log, stderr=subprocess.STDOUT, preexec_fn=DIE_WITH_PARENT)

    def output() -> str:
        return (tmp_path / 'run.log').read_text(errors='replace')[-4000:]

    try:
        assert wait_until(lambda: ready.exists() or run.poll() is not None, UP_DEADLINE), \
            f'the nodes did not come up:\n{output()}'
        assert ready.exists(), f'the run ended before its nodes were up:\n{output()}'
        nodes = [int(pid) for pid in ready.read_text().split()]
        up = marked(marker)
        assert len(nodes) == NODES and set(nodes) <= set(up), (nodes, up)
        run.send_signal(sig)
        killed = time.monotonic()
        gone = wait_until(lambda: not marked(marker), GONE_DEADLINE)
        left = marked(marker)
        print(f'[killed run] {case}: {len(up)} processes up; {len(left)} left '
              f'{time.monotonic() - killed:.1f} s after the signal')
        assert gone, f'left running after {case}: {left}\n{output()}'
    finally:
        for pid in marked(marker):      # a failed case: leave nothing behind either
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        if run.poll() is None:
            run.kill()
        run.wait()
        log.close()
