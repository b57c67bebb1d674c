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
and the node's construction follow: SIGINT 0.1 to 0.3 s after the start lands in those
phases, before the node spins. It used to end the process with a ``KeyboardInterrupt``
traceback and exit code -2.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from typing import Any

import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401

DELAYS = (0.1, 0.2, 0.3)   # s after the process starts
READY = {'controller': 'ready:', 'sim': 'unicycle sim at', 'path_publisher': 'published',
         'recorder': 'recording'}


@pytest.mark.parametrize('node', sorted(READY))
def test_sigint_during_startup_exits_0_without_traceback(node: str, node_processes: Any,
                                                         tmp_path: Any) -> None:
    failures = []
    for k, delay in enumerate(DELAYS):
        params = {'output_dir': str(tmp_path), 'bag_name': f'bag{k}'} \
            if node == 'recorder' else {}
        proc = node_processes.start(node, params=params)
        time.sleep(delay)     # the signal's timing is the point, not a wait for discovery
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=20.0)
        output = proc.output()
        phase = 'running' if READY[node] in output else 'starting'
        print(f'[startup] {node}: SIGINT after {delay} s ({phase}) -> exit code {code}')
        if code != 0 or 'Traceback' in output:
            failures.append(proc.describe())
    assert not failures, '\n\n'.join(failures)


def test_other_importers_keep_their_sigint_handling() -> None:
    """Importing a node module outside its console script leaves SIGINT alone."""
    code = ('import signal\n'
            'import mpc_follower.nodes.controller\n'
            'print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == 'True', result.stdout
