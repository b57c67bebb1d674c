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
The sim and the controller without tf2_msgs (an install without the interface build).

tf2_msgs is hidden for real: a folder first on ``PYTHONPATH`` holds a ``tf2_msgs`` package
whose import fails, as it does where the package is missing. The sim then publishes its scan
in the base frame (there is no ``/tf_static`` to place a laser frame), and the controller,
which has no TF either, uses it: it slows down before an obstacle on the path.
"""

from __future__ import annotations

from pathlib import Path as FilePath

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Path
import numpy as np
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from sensor_msgs.msg import LaserScan

from mpc_follower.conversions import array_to_path, diagnostic_status_values
from mpc_follower.nodes.path_publisher import PATH_QOS

WAIT = 120.0      # s (wall): deadline of each wait on a loaded machine, not a figure


def without_tf2_msgs(folder: FilePath) -> dict[str, str]:
    """Return the environment of a process in which ``import tf2_msgs`` fails."""
    package = folder / 'tf2_msgs'
    package.mkdir(parents=True)
    (package / '__init__.py').write_text(
        "raise ImportError(\"No module named 'tf2_msgs' (hidden by the test)\")\n")
    return {'PYTHONPATH': str(folder)}


def controller_status(msg: DiagnosticArray) -> dict[str, str]:
    for status in msg.status:
        values = diagnostic_status_values(status)
        if 'collision_status' in values:
            return values
    return {}


def test_without_tf2_msgs_the_scan_is_in_the_base_frame(domain_id, node_processes, tmp_path):
    env = without_tf2_msgs(tmp_path / 'shim')
    sim = node_processes.start('sim', env=env, params={
        'obstacles': '[{type: circle, x: 2.0, y: 0.0, radius: 0.2}]'})
    controller = node_processes.start('controller', env=env, params={
        'desired_linear_vel': 0.3, 'max_linear_vel': 0.5})
    with TestNode(domain_id) as probe:
        scans = probe.subscribe(LaserScan, 'scan', qos_profile_sensor_data)
        diagnostics = probe.subscribe(DiagnosticArray, '/diagnostics', 100)
        cmds = probe.subscribe(Twist, 'cmd_vel', 100)
        path = probe.create_publisher(Path, 'path', PATH_QOS)
        line = np.column_stack([np.linspace(0.0, 4.0, 41), np.zeros(41)])
        path.publish(array_to_path(line, 'odom'))
        assert probe.wait_for(lambda: len(scans) > 0, WAIT), sim.describe()
        assert scans.last.header.frame_id == 'base_link'
        assert probe.wait_for_subscribers(path, 1, WAIT), controller.describe()
        # The controller drives, then limits its speed for the obstacle it sees.

        def collision_statuses() -> set[str]:
            return {controller_status(m).get('collision_status', '')
                    for m in diagnostics.messages}

        assert probe.wait_for(lambda: collision_statuses() & {'limited', 'blocked'}, WAIT), \
            controller.describe()
        assert any(m.linear.x > 0.05 for m in cmds.messages), controller.describe()
    assert 'scan_error' not in collision_statuses(), collision_statuses()
    assert "the scan is cast from the origin of 'base_link'" in sim.output(), sim.describe()
    assert 'tf2_msgs is not installed' in sim.output()
    assert 'no TF: the tf2_msgs package is not installed' in controller.output()
    assert sim.stop() == 0 and controller.stop() == 0
