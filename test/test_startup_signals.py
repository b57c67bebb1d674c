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
Ctrl-C (SIGINT) while a node process starts: exit code 0 and no traceback.

A node's module imports take about 0.3 s (rclpy, numpy, scipy, osqp), then ``rclpy.init``
and the node's construction follow. It used to end the process with a ``KeyboardInterrupt``
traceback and exit code -2. Each phase is hit for sure through the start-up pause hook
(``mpc_follower.nodes.STARTUP_PAUSE_ENV``): the process says which phase it is in and waits
there for the signal. The timed signals (0 to 0.3 s after the handlers are in) cover what
lies between those points.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from typing import Any

import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401

from mpc_follower.nodes import STARTUP_PAUSE_ENV, STARTUP_PHASES, STARTUP_REPORT

# The start-up itself is the subject: every node exec'd as users start it (not forked by
# ros_helpers' node_forkserver, whose nodes have imported already).
EXEC_NODES = True
DELAYS = (0.0, 0.05, 0.1, 0.2, 0.3)   # s after the handlers are in
READY = {'controller': 'ready:', 'sim': 'unicycle sim at', 'path_publisher': 'published',
         'recorder': 'recording'}
WAIT = 60.0


def _params(node: str, tmp_path: Any, k: int) -> dict[str, Any]:
    return {'output_dir': str(tmp_path), 'bag_name': f'bag{k}'} if node == 'recorder' else {}


@pytest.mark.parametrize('node', sorted(READY))
def test_sigint_in_each_startup_phase_exits_0_without_traceback(node: str, node_processes: Any,
                                                                tmp_path: Any) -> None:
    """The hook pauses the node in a phase; SIGINT there: exit 0, no traceback, no spin."""
    procs = {phase: node_processes.start(node, params=_params(node, tmp_path, k),
                                         env={STARTUP_PAUSE_ENV: phase})
             for k, phase in enumerate(STARTUP_PHASES)}
    for phase, proc in procs.items():
        assert proc.wait_for_output(f'startup phase: {phase}', WAIT), proc.describe()
        proc.send_signal(signal.SIGINT)
    for phase, proc in procs.items():
        assert proc.wait(WAIT) == 0, proc.describe()
        output = proc.output()
        assert 'Traceback' not in output, proc.describe()
        # Before the node is built it never gets ready; once built it stops without spinning.
        assert (READY[node] in output) == (phase == 'node_built'), (phase, proc.describe())


@pytest.mark.parametrize('node', sorted(READY))
def test_sigint_during_startup_exits_0_without_traceback(node: str, node_processes: Any,
                                                         tmp_path: Any) -> None:
    """SIGINT some time after the handlers are in (the 'imports' phase): exit 0, no traceback."""
    failures = []
    for k, delay in enumerate(DELAYS):
        proc = node_processes.start(node, params=_params(node, tmp_path, k),
                                    env={STARTUP_PAUSE_ENV: STARTUP_REPORT})
        # Before that line the interpreter itself starts (not covered, see mpc_follower.nodes).
        assert proc.wait_for_output('startup phase: imports', WAIT), proc.describe()
        time.sleep(delay)     # the signal's timing is the point, not a wait for discovery
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=WAIT)
        if code != 0 or 'Traceback' in proc.output():
            failures.append(proc.describe())
    assert not failures, '\n\n'.join(failures)


def test_other_importers_keep_their_sigint_handling() -> None:
    """Importing the node modules (no console script) leaves SIGINT alone."""
    code = ('import signal\n'
            'import mpc_follower.nodes.controller, mpc_follower.nodes.sim\n'
            'import mpc_follower.nodes.path_publisher, mpc_follower.nodes.recorder\n'
            'import mpc_follower.nodes.controller_node, mpc_follower.nodes.sim_node\n'
            'import mpc_follower.nodes.excite_node, mpc_follower.nodes.recorder_node\n'
            'print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == 'True', result.stdout
