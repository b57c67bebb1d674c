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
The controller's console script (``controller``): its ``--help`` and ``main``, without rclpy.

The node (``ControllerNode``: odometry + path in, velocity commands out) is
``controller_node``, imported when the node starts; the names of that module are also
answered here (``from mpc_follower.nodes.controller import ControllerNode`` imports it then).
"""

from __future__ import annotations

import sys
from typing import Any

from mpc_follower.nodes.parameter_schema import controller_parameter_rows
from mpc_follower.nodes.runner import NodeInfo, NodeModule, run_node, Topic

ODOM_DEPTH = 50   # odometry waits for the tick in the reader's queue: 200 Hz odometry at 4 Hz

INFO = NodeInfo(
    prog='controller',
    summary='The mpc_follower controller node (node name mpc_follower): follows the latest '
            'path on `path` with linearized MPC, from the odometry on `odom`, and publishes '
            'one velocity command on `cmd_vel` per tick at controller_frequency (zero '
            'velocity whenever it is not following: no or stale odometry, no or refused '
            'path, goal reached, solver failure). SIGINT/SIGTERM publish a zero command and '
            'exit 0. See docs/controller.md. Started as controller_server (-r '
            '__node:=controller_server) it reads a Nav2 params file (config/nav2_params.yaml, '
            'docs/nav2.md).',
    topics=(
        Topic('in', 'odom', 'nav_msgs/msg/Odometry',
              f'best effort (matches any publisher), depth {ODOM_DEPTH}, taken at each '
              'tick; the topic is odom_topic'),
        Topic('in', 'scan', 'sensor_msgs/msg/LaserScan',
              'best effort, taken at each tick; with use_collision_detection the speed is '
              'limited so that the robot stops before what it sees'),
        Topic('in', 'local_costmap/costmap', 'nav_msgs/msg/OccupancyGrid',
              "reliable, depth 1, taken at each tick; with 'costmap' in observation_sources "
              'an obstacle source as the scan (the topic is local_costmap_topic)'),
        Topic('in', 'path', 'nav_msgs/msg/Path',
              'reliable, depth 1, durability from path_durability; in any frame TF links '
              "to odometry's"),
        Topic('in', '/tf', 'tf2_msgs/msg/TFMessage',
              'reliable, depth 100 (as tf2_ros), taken at each tick'),
        Topic('in', '/tf_static', 'tf2_msgs/msg/TFMessage',
              'reliable, transient local, depth 100 (as tf2_ros), taken at each tick'),
        Topic('out', 'cmd_vel', 'geometry_msgs/msg/Twist',
              'or TwistStamped with enable_stamped_cmd_vel'),
        Topic('out', '~/predicted_path', 'nav_msgs/msg/Path', 'with publish_predictions'),
        Topic('out', '~/reference_path', 'nav_msgs/msg/Path', 'with publish_predictions'),
        Topic('out', '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'about 10 Hz'),
        Topic('in', 'follow_path', 'nav2_msgs/action/FollowPath',
              "action server, as Nav2's controller_server (docs/nav2.md); needs nav2_msgs"),
        Topic('in', 'speed_limit', 'nav2_msgs/msg/SpeedLimit',
              'reliable; the topic is speed_limit_topic; caps desired_linear_vel'),
    ),
    parameters=controller_parameter_rows())


NODE = NodeModule('mpc_follower.nodes.controller_node', 'ControllerNode')


def __getattr__(name: str) -> Any:
    """Return a name of the node module ``controller_node`` (importing it, rclpy with it)."""
    return NODE.attribute(__name__, name)


def main(args: list[str] | None = None) -> int:
    """Run the controller node until SIGINT/SIGTERM; publish a zero command on the way out."""
    def stop(node: Any, signum: int | None) -> None:
        if not node.context.ok():
            return
        acked = node.stop()
        node.get_logger().info(
            'shutting down' + (f' on signal {signum}' if signum is not None else '')
            + ': published zero velocity'
            + (' (acknowledged by every subscriber)' if acked else ''))

    return run_node(NODE.build, args, info=INFO, errors=(ValueError, TypeError),
                    on_stop=stop, before_init=NODE.load)


if __name__ == '__main__':
    sys.exit(main())
