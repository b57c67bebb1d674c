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
The run test/test_killed_run.py kills: a lockstep closed loop that waits once it is up.

Not collected by the suite (not ``test_*.py``): that test runs it in a pytest of its own
(``test/`` is on ``sys.path`` for ``test/conftest.py``), with ``KILLED_RUN_READY`` naming
the file to write once the nodes are up. The nodes are those of the incident the test is
about: a lockstep ``sim``, a ``controller``, a ``path_publisher``.
"""

import os

from geometry_msgs.msg import TwistStamped
from lockstep_helpers import lockstep_sim
from nav_msgs.msg import Odometry, Path
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode

from mpc_follower.nodes.path_publisher import PATH_QOS

READY_ENV = 'KILLED_RUN_READY'
WAIT = 120.0          # s: deadline of the start-up on a loaded machine
LINGER = 600.0        # s: how long the nodes then run, unless killed


def test_nodes_up_then_wait(domain_id, node_processes):
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        cmds = probe.subscribe(TwistStamped, 'cmd_vel')
        path = probe.subscribe(Path, 'path', PATH_QOS)
        node_processes.start('sim', params=lockstep_sim((0.0, 0.0, 0.0), 0.05, 20.0))
        node_processes.start('controller', params={'use_sim_time': True,
                                                   'enable_stamped_cmd_vel': True})
        node_processes.start('path_publisher', params={'shape': 'straight_line'})
        assert probe.wait_for(lambda: len(odom) > 0 and len(cmds) > 0 and
                              path.last is not None, WAIT), node_processes.describe()
        # Written whole, then renamed: the test must never read a ready file half-written.
        ready = os.environ[READY_ENV]
        with open(ready + '.part', 'w') as part:
            part.write(' '.join(str(p.pid) for p in node_processes.processes))
        os.replace(ready + '.part', ready)
        probe.wait_for(lambda: not all(p.running() for p in node_processes.processes), LINGER)
    raise AssertionError('not killed: ' + node_processes.describe())
