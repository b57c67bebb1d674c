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
The node graph of a simulated run, described once for ``demo`` and the launch file.

Four nodes, each a console script of this package: the simulated robot (the clock source
on simulated time), the path publisher, the MPC controller and the recorder. For each: its
executable, its ROS node name, its remappings, and how it takes the two settings both ends
of a connection must agree on: simulated time (the sim publishes ``/clock``, every other
node follows it) and stamped ``cmd_vel`` (the controller publishes and the sim subscribes
``TwistStamped``, or both ``Twist``). ``parameters()`` gives a node's parameters from
those two settings and the run's own values; the values may be plain (the demo) or launch
substitutions (``launch/follow_path.launch.py``), so this module imports neither ROS nor
launch. ``map_frame()``: the path publisher's parameters of a run in the map frame, with the
path publisher standing in for localization (``map -> odom`` on ``/tf``, one correction).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

PACKAGE = 'mpc_follower'


@dataclasses.dataclass(frozen=True)
class GraphNode:
    """One node of the graph: what runs it, its name, and its shared settings."""

    executable: str                 # console script (installed in lib/mpc_follower)
    name: str                       # ROS node name
    clock_source: bool = False      # publishes /clock (publish_clock) instead of following it
    stamped_parameter: Optional[str] = None     # its switch for a stamped cmd_vel
    remappings: tuple[tuple[str, str], ...] = ()

    def parameters(self, use_sim_time: Any, stamped: Any = False,
                   **values: Any) -> dict[str, Any]:
        """
        Return this node's parameters: the clock, the cmd_vel stamping, then ``values``.

        ``use_sim_time`` becomes ``publish_clock`` for the clock source and ``use_sim_time``
        for every other node; ``stamped`` goes to the node's ``stamped_parameter`` (if any).
        """
        params = {'publish_clock' if self.clock_source else 'use_sim_time': use_sim_time}
        if self.stamped_parameter is not None:
            params[self.stamped_parameter] = stamped
        params.update(values)
        return params

    def ros_args(self) -> list[str]:
        """Return the node's name and remappings as ``--ros-args`` arguments."""
        args = ['-r', f'__node:={self.name}']
        for source, target in self.remappings:
            args += ['-r', f'{source}:={target}']
        return args


SIM = GraphNode('sim', 'unicycle_sim', clock_source=True, stamped_parameter='cmd_vel_stamped')
PATH_PUBLISHER = GraphNode('path_publisher', 'path_publisher')
CONTROLLER = GraphNode('controller', 'mpc_follower', stamped_parameter='enable_stamped_cmd_vel')
RECORDER = GraphNode('recorder', 'recorder')
NODES = {node.executable: node for node in (SIM, PATH_PUBLISHER, CONTROLLER, RECORDER)}


# A run in the map frame: the path in MAP_FRAME, the path publisher publishing map -> odom
# (a localization stand-in) and moving it once by MAP_CORRECTION [dx, dy, dyaw] (m, m, rad);
# the sim's odom -> base_link completes the tree (its publish_tf, on by default).
MAP_FRAME = 'map'
MAP_CORRECTION = (0.0, 0.05, 0.035)


def map_frame(correction_time: Any, correction: Any = MAP_CORRECTION) -> dict[str, Any]:
    """Return the path publisher's values of a map-frame run, corrected at ``correction_time``."""
    return {'frame_id': MAP_FRAME, 'publish_map_to_odom': True,
            'correction_time': correction_time,
            'correction': list(correction) if isinstance(correction, tuple) else correction}
