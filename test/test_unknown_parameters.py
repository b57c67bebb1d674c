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
A start-up parameter that a node does not know is a warning, for every node, over DDS.

One params file shared by the five nodes (a section for each, and ``/**``) holds a typo
for each; each node warns on ``/rosout`` about its own typo, naming the closest parameter it
has, and about nothing else: not the other nodes' sections, not what ROS itself takes
(``use_sim_time``, ``qos_overrides.*``).
"""

from __future__ import annotations

import re

from rcl_interfaces.msg import Log
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode

WAIT = 120.0      # s (wall): deadline on a loaded machine, not a figure
ROSOUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Node name -> (executable, its typo, the name it should suggest).
TYPOS = {
    'mpc_follower': ('controller', 'desired_linear_velocity', 'desired_linear_vel'),
    'unicycle_sim': ('sim', 'cmd_timout', 'cmd_timeout'),
    'path_publisher': ('path_publisher', 'republish_perod', 'republish_period'),
    'recorder': ('recorder', 'output_directory', 'output_dir'),
    'excite': ('excite', 'step_durations', 'step_duration'),
}
PARAMS_FILE = """
/**:
  ros__parameters:
    use_sim_time: false
mpc_follower:
  ros__parameters:
    desired_linear_velocity: 0.3
    desired_linear_vel: 0.2
    qos_overrides./odom.subscription.depth: 5
unicycle_sim:
  ros__parameters:
    cmd_timout: 0.4
    rate: 40.0
path_publisher:
  ros__parameters:
    republish_perod: 1.0
    shape: circle
recorder:
  ros__parameters:
    output_directory: /tmp
    output_dir: {bags}
excite:
  ros__parameters:
    step_durations: 1.0
    max_linear_vel: 0.1
"""


def test_every_node_warns_of_its_own_unknown_parameters_only(domain_id, node_processes,
                                                             tmp_path):
    params = tmp_path / 'shared.yaml'
    params.write_text(PARAMS_FILE.format(bags=tmp_path / 'bags'))
    with TestNode(domain_id) as probe:
        logs = probe.subscribe(Log, '/rosout', ROSOUT_QOS)
        # (excite's odometry remapped away: it waits instead of driving the sim.)
        procs = {name: node_processes.start(executable, ros_args=[
            '--params-file', str(params), *(['-r', 'odom:=no_odom'] if name == 'excite' else [])])
            for name, (executable, _, _) in TYPOS.items()}

        def unknown() -> dict[str, list[str]]:
            found: dict[str, list[str]] = {}
            for msg in logs.messages:
                if msg.level == Log.WARN and 'unknown parameter' in msg.msg:
                    found.setdefault(msg.name, []).append(msg.msg)
            return found

        assert probe.wait_for(lambda: set(unknown()) == set(TYPOS), WAIT), \
            (unknown(), node_processes.describe())
    for name, (_, typo, close) in TYPOS.items():
        warning = unknown()[name][0]
        assert re.search(rf"unknown parameter '{typo}' ignored: node /{name} has no parameter "
                         rf"of that name \(did you mean '{close}'\?\)", warning), warning
    # All of each node's warnings (its output, complete once it has stopped): that one only.
    for name, proc in procs.items():
        assert proc.running(), proc.describe()
        assert proc.stop() == 0, proc.describe()
        assert proc.output().count('unknown parameter') == 1, proc.describe()
