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
The excitation's console script (``excite``): its parameters, ``--help`` and ``main``, no rclpy.

The node (``ExciteNode``: the run for ``identify``, what it does and how it keeps safe: its
docstring) is ``excite_node``, imported when the node starts; the names of that module are
also answered here (``from mpc_follower.nodes.excite import ExciteNode`` imports it then).
"""

from __future__ import annotations

import math
import sys
from typing import Any

from mpc_follower.nodes.runner import NodeInfo, NodeModule, run_node, Topic

STOP_ACK_TIMEOUT = 0.5  # s to wait for subscribers to acknowledge the final zero command

PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ('rate', 20.0, 'command rate (Hz)'),
    ('enable_stamped_cmd_vel', False, 'publish cmd_vel as TwistStamped instead of Twist'),
    ('cmd_frame_id', 'base_link', 'header.frame_id of a stamped cmd_vel'),
    ('max_linear_vel', 0.3, 'top linear speed of the steps (m/s, > 0)'),
    ('max_angular_vel', 1.0, 'top turn rate of the turns (rad/s, > 0)'),
    ('max_linear_accel', 0.0, 'ramp linear steps at this (m/s^2); 0 = steps'),
    ('max_angular_accel', 0.0, 'ramp turns at this (rad/s^2); 0 = steps'),
    ('step_duration', 2.0, 'duration of each step (s)'),
    ('rest_duration', 1.5, 'duration of each rest (s)'),
    ('area_radius', 1.0, 'stay within this distance of the start pose (m)'),
    ('odom_timeout', 0.5, 'stop when odometry is older than this (s)'),
    ('min_clearance', 0.3, 'stop for a scan point this close plus the stopping distance (m)'),
    ('scan_half_angle', math.pi / 4.0, 'half-width of the scan sector checked ahead (rad)'),
    ('stop_latency', 0.5, 'assumed time the base drives on after a zero command (s): dead '
     'time and lag before they are known'),
)

HINT = ('to identify the drive train, record this run with the recorder, e.g.\n'
        '  recorder --ros-args -p topics:="[cmd_vel, odom]" -p bag_name:=excite\n'
        'started before excite, stop it (Ctrl-C) after, then\n'
        '  identify bags/excite')


INFO = NodeInfo(
    prog='excite',
    summary=('Drives a short excitation run (speed steps and turns in place within the given '
             'limits and area) to record for `identify`. It stops with a zero command on '
             'Ctrl-C, on stale odometry, at the edge of the area and for near scan points; it '
             'does not drive while another node publishes on cmd_vel. With use_sim_time the '
             'plan runs on the simulated clock. Record it with `recorder --ros-args -p '
             'topics:="[cmd_vel, odom]" -p bag_name:=excite`, then run `identify bags/excite`.'),
    topics=(Topic('out', 'cmd_vel', 'geometry_msgs/msg/Twist',
                  'or TwistStamped with enable_stamped_cmd_vel'),
            Topic('in', 'odom', 'nav_msgs/msg/Odometry', 'stops when stale'),
            Topic('in', 'scan', 'sensor_msgs/msg/LaserScan', 'optional: stops for near points')),
    parameters=PARAMETERS)


def help_text() -> str:
    """Return the --help text: what the node does, its topics and parameters."""
    return INFO.help_text()


NODE = NodeModule('mpc_follower.nodes.excite_node', 'ExciteNode')


def __getattr__(name: str) -> Any:
    """Return a name of the node module ``excite_node`` (importing it, rclpy with it)."""
    return NODE.attribute(__name__, name)


def main(args: list[str] | None = None) -> int:
    """Run the excitation (exit 0 when it stopped; bad parameters 1); --help prints help."""
    def on_stop(node: Any, signum: int | None) -> None:
        if signum is not None and node.context.ok():
            node.outcome = node.outcome or 'interrupted'
            node.publish(0.0, 0.0)
            # Wait (briefly) until every subscriber has the zero command: the process ends next.
            node.wait_for_acked(STOP_ACK_TIMEOUT)
            node.get_logger().info(f'stopped by signal {signum}: zero command sent\n{HINT}')

    return run_node(NODE.build, args, info=INFO, errors=(ValueError,),
                    on_stop=on_stop, before_init=NODE.load)


if __name__ == '__main__':
    sys.exit(main())
