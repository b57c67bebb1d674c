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
The node tests' fork server (``node_forkserver``): a forked node is the node a user starts.

What a test can see of a node process: its domain, parameters, working folder, log, exit
code for each way it ends, and that it ends with the test process. Each is checked against
an exec'd node of the same command (``NodeProcess``); the death of the server (the parent
of its nodes) by SIGKILL ends its nodes too.
"""

from __future__ import annotations

import os
import signal
import time

from nav_msgs.msg import Odometry
import node_forkserver
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import ForkedNodeProcess, NodeProcess, TestNode

WAIT = 60.0


def test_a_forked_node_runs_with_its_domain_parameters_folder_and_log(
        domain_id, node_processes, tmp_path, monkeypatch):
    """A forked sim publishes on its own domain with its parameters, from its folder."""
    sim = node_processes.start('sim', params={'rate': 50.0, 'initial_x': 1.5},
                               cwd=str(tmp_path))
    assert isinstance(sim, ForkedNodeProcess)
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        assert probe.wait_for(lambda: len(odom) > 0, WAIT), sim.describe()
        assert odom.last.pose.pose.position.x == 1.5
    assert os.readlink(f'/proc/{sim.pid}/cwd') == str(tmp_path)
    # No cwd: the test process's folder at the start, as an exec'd node inherits it.
    (tmp_path / 'here').mkdir()
    monkeypatch.chdir(tmp_path / 'here')
    other = node_processes.start('sim', params={'publish_clock': False})
    assert other.wait_for_output('unicycle sim at', WAIT), other.describe()
    assert os.readlink(f'/proc/{other.pid}/cwd') == str(tmp_path / 'here')
    assert other.stop() == 0, other.describe()
    assert os.getpgid(sim.pid) == sim.pid            # a session and group of its own
    assert sim.stop() == 0, sim.describe()           # SIGINT: as exec'd
    assert 'unicycle sim at' in sim.output()


def test_exit_codes_match_an_execd_node(domain_id, node_processes, tmp_path):
    """Bad parameters (exit 1), SIGINT (0), SIGTERM (0), SIGKILL (-9): forked as exec'd."""
    def pair(params):
        forked = node_processes.start('sim', params=params)
        execd = NodeProcess('sim', domain_id, params=params, log_dir=str(tmp_path),
                            die_with_parent=True)
        node_processes.processes.append(execd)
        execd.start()
        assert isinstance(forked, ForkedNodeProcess)
        return forked, execd

    for proc in pair({'rate': -5.0}):
        assert proc.wait(WAIT) == 1, proc.describe()
        assert 'rate: must be > 0' in proc.output(), proc.describe()
    for sig, code in ((signal.SIGINT, 0), (signal.SIGTERM, 0), (signal.SIGKILL, -9)):
        for proc in pair({'rate': 50.0}):
            assert proc.wait_for_output('unicycle sim at', WAIT), proc.describe()
            proc.send_signal(sig)
            assert proc.wait(WAIT) == code, (sig, proc.describe())


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGKILL], ids=['SIGTERM', 'SIGKILL'])
def test_the_servers_death_ends_its_nodes(domain_id, node_processes, sig):
    """
    The server's end ends its nodes: SIGTERM (its test process died) or SIGKILL.

    SIGTERM: the server SIGTERMs each node, as the kernel does an exec'd node of a dead test
    process; SIGKILL: the kernel SIGTERMs them (their parent died).
    """
    sims = [node_processes.start('sim') for _ in range(2)]
    for sim in sims:
        assert sim.wait_for_output('unicycle sim at', WAIT), sim.describe()
    os.kill(node_forkserver.SERVER.pid, sig)
    deadline = time.monotonic() + WAIT
    while any(os.path.exists(f'/proc/{s.pid}') for s in sims) and time.monotonic() < deadline:
        time.sleep(0.05)
    # Gone (the server's init-reaped zombies have no /proc entry left once reaped).
    assert not [s.pid for s in sims if os.path.exists(f'/proc/{s.pid}/cmdline') and
                open(f'/proc/{s.pid}/cmdline', 'rb').read()]
    for sim in sims:
        assert sim.poll() is not None
    # The next node starts a new server.
    again = node_processes.start('sim')
    assert again.wait_for_output('unicycle sim at', WAIT), again.describe()
    assert again.stop() == 0
