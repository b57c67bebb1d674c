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
The simulator's console script (``sim``): its parameters, ``--help`` and ``main``, no rclpy.

The node (``UnicycleSimNode``, node name ``unicycle_sim``; what it does: its docstring) is
``sim_node``, imported when the node starts; the names of that module are also answered
here (``from mpc_follower.nodes.sim import UnicycleSimNode`` imports it then).
"""

from __future__ import annotations

import math
import sys
from typing import Any

from mpc_follower.nodes.runner import NodeInfo, NodeModule, run_node, Topic

PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ('rate', 50.0, 'integration and odometry rate (Hz, simulated time)'),
    ('cmd_vel_stamped', False, 'subscribe cmd_vel as TwistStamped instead of Twist'),
    ('odom_frame_id', 'odom', 'frame of the odometry pose (header.frame_id)'),
    ('base_frame_id', 'base_link', 'robot frame (child_frame_id, frame of the twist)'),
    ('initial_x', 0.0, 'initial x (m)'),
    ('initial_y', 0.0, 'initial y (m)'),
    ('initial_yaw', 0.0, 'initial heading (rad)'),
    ('cmd_timeout', 0.5, 'stop when no command came for this long (s); <= 0 never'),
    ('max_linear_vel', 0.0, 'actuator limit on |v| (m/s); 0 = none'),
    ('max_angular_vel', 0.0, 'actuator limit on |w| (rad/s); 0 = none'),
    ('max_linear_accel', 0.0, 'actuator limit on |dv/dt| (m/s^2); 0 = none'),
    ('max_angular_accel', 0.0, 'actuator limit on |dw/dt| (rad/s^2); 0 = none'),
    ('actuator_time_constant', 0.0, 'first-order lag of the applied twist (s); 0 = none'),
    ('linear_time_constant', -1.0, 'first-order lag of v (s); 0 = none, < 0 = '
     'actuator_time_constant'),
    ('angular_time_constant', -1.0, 'first-order lag of w (s); 0 = none, < 0 = '
     'actuator_time_constant'),
    ('input_delay', 0.0, 'dead time from a command to its effect (s, simulated time; before '
     'the lag); 0 = none'),
    ('max_linear_decel', 0.0, 'actuator limit on braking |v| (m/s^2); 0 = max_linear_accel'),
    ('max_angular_decel', 0.0, 'actuator limit on braking |w| (rad/s^2); 0 = '
     'max_angular_accel'),
    ('linear_gain', 1.0, 'actual over commanded v at steady state; > 0'),
    ('angular_gain', 1.0, 'actual over commanded w at steady state; > 0'),
    ('linear_deadband', 0.0, 'commands |v| under this do not move the robot (m/s); 0 = none'),
    ('angular_deadband', 0.0, 'commands |w| under this do not turn the robot (rad/s); 0 = '
     'none'),
    ('linear_delay', -1.0, 'dead time of v (s, simulated time); < 0 = input_delay'),
    ('angular_delay', -1.0, 'dead time of w (s, simulated time); < 0 = input_delay'),
    ('motion_noise_std', [0.0, 0.0], 'noise on the motion itself while moving [v (m/s), w '
     '(rad/s)] or one number for both (moves the pose and shows in the odometry twist)'),
    ('odom_noise_std', [0.0, 0.0, 0.0], 'odometry pose noise std [x (m), y (m), yaw (rad)] '
     'or one number for all three'),
    ('odom_twist_noise_std', [0.0, 0.0], 'odometry twist noise std [v (m/s), w (rad/s)] '
     'or one number for both'),
    ('noise_seed', -1, 'seed of the noise generator; < 0 = random'),
    ('publish_clock', False, 'publish /clock from simulated time and stamp odom with it'),
    ('real_time_factor', 1.0, 'simulated seconds per wall second (with publish_clock)'),
    ('clock_period', 0.0, 'publish /clock once per this much simulated time (s; the first '
     'step at or after each multiple), not at every step; 0 = every step; >= 0'),
    ('publish_tf', True, 'publish odom -> base_link on /tf (needs tf2_msgs)'),
    ('lockstep', False, 'hold /clock at every lockstep_period until the command for that tick '
     'came (stamped at or after it, or with Twist: received during the hold); needs '
     'publish_clock; real_time_factor only applies before the first command'),
    ('lockstep_period', 0.05, 'period of the lockstep holds (s, simulated time): the '
     "controller's period, 1 / controller_frequency; > 0"),
    ('lockstep_timeout', 1.0, 'longest lockstep hold (s, wall clock), then step on (logged '
     'and counted; after two in a row, at real time until the next command); > 0'),
    ('command_pacing', 0.0, 'hold /clock while the latest cmd_vel is this old or older (s, '
     'simulated time), so that a late controller slows the clock instead of falling behind '
     'it; 0 = off; with publish_clock, not with lockstep'),
    ('pacing_timeout', 1.0, 'longest command_pacing hold (s, wall clock), then run on '
     'unpaced until the next command (logged); > 0'),
    ('robot_radius', 0.2, 'radius of the disc footprint for the contact check (m), when '
     'footprint is empty'),
    ('footprint', '', 'robot polygon for the contact check, Nav2 style '
     "'[[x, y], ...]' in the base frame (m; its convex hull); '' = the disc"),
    ('obstacles', '', 'obstacles as a YAML/JSON list of {type: circle, x, y, radius} and '
     "{type: box, x, y, width, height, yaw} (m, rad); '' = none; set at run time to move, "
     'add or remove them (refused with the reason if invalid)'),
    ('obstacles_file', '', 'YAML file with such a list (or {obstacles: [...]}), added to '
     "obstacles; '' = none; can be set at run time too"),
    ('publish_scan', True, 'publish a simulated sensor_msgs/LaserScan (ray cast against the '
     'obstacles from the true pose)'),
    ('scan_topic', 'scan', 'topic of the simulated scan (sensor-data QoS: best effort)'),
    ('scan_rate', 10.0, 'scan rate (Hz, simulated time; a scan is part of the step that '
     'falls on a scan period); > 0'),
    ('scan_frame_id', 'laser', 'frame of the scan, published as a static transform from '
     'base_frame_id on /tf_static (needs tf2_msgs)'),
    ('laser_pose', [0.1, 0.0, 0.0], 'pose of the laser in the base frame [x (m), y (m), yaw '
     '(rad)]'),
    ('scan_angle_min', -0.75 * math.pi, 'angle of the first beam (rad, laser frame)'),
    ('scan_angle_max', 0.75 * math.pi, 'angle of the last beam (rad, laser frame)'),
    ('scan_beams', 541, 'number of beams, >= 2'),
    ('scan_range_min', 0.05, 'closer returns are -inf (m; REP 117)'),
    ('scan_range_max', 10.0, 'no return within this range is +inf (m; REP 117)'),
    ('scan_noise_std', 0.0, 'gaussian range noise std (m), from noise_seed'),
)


INFO = NodeInfo(
    prog='sim',
    summary='Simulated differential-drive robot (node unicycle_sim): integrates the exact '
            'unicycle from cmd_vel at `rate` Hz (with an optional dead time, lags and limits) '
            'and publishes odometry (optionally /clock and /tf); stops when no command came '
            'for cmd_timeout s. Obstacles (circles and boxes, movable at run time) give a '
            'ray-cast laser scan and a contact check in /diagnostics. With lockstep (and '
            'publish_clock) it holds /clock at every lockstep_period until the command for '
            'that tick has come (for tests that no loaded machine can fail); with '
            'command_pacing it holds /clock while the latest command is too old (a late '
            'controller slows the clock down).',
    topics=(Topic('in', 'cmd_vel', 'geometry_msgs/msg/Twist',
                  'or TwistStamped with cmd_vel_stamped'),
            Topic('out', 'odom', 'nav_msgs/msg/Odometry', 'every step'),
            Topic('out', '/clock', 'rosgraph_msgs/msg/Clock', 'with publish_clock'),
            Topic('out', '/tf', 'tf2_msgs/msg/TFMessage',
                  'with publish_tf, when tf2_msgs is installed'),
            Topic('out', 'scan', 'sensor_msgs/msg/LaserScan',
                  'scan_topic, at scan_rate, best effort; with publish_scan'),
            Topic('out', '/tf_static', 'tf2_msgs/msg/TFMessage',
                  'base_frame_id -> scan_frame_id, latched; with publish_scan and tf2_msgs'),
            Topic('out', '~/obstacles', 'visualization_msgs/msg/MarkerArray',
                  'latched, on every change'),
            Topic('out', '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                  "'unicycle_sim: contact', 1 Hz and on change; once there are obstacles")),
    parameters=PARAMETERS)


NODE = NodeModule('mpc_follower.nodes.sim_node', 'UnicycleSimNode')


def __getattr__(name: str) -> Any:
    """Return a name of the node module ``sim_node`` (importing it, rclpy with it)."""
    return NODE.attribute(__name__, name)


def main(args: list[str] | None = None) -> int:
    """Run the simulated robot until SIGINT or SIGTERM (exit code 0; bad parameters 1)."""
    def stopped(node: Any, signum: int | None) -> None:
        if node.lockstep:
            node.get_logger().info(node.lockstep_summary())
        if node.paced:
            node.get_logger().info(node.pacing_summary())
        if node.world.contacts:
            node.get_logger().info(f'contacts: {node.world.contacts}')

    return run_node(NODE.build, args, info=INFO, errors=(ValueError,),
                    error_prefix='invalid parameter: ', on_stop=stopped,
                    before_init=NODE.load, events=True)


if __name__ == '__main__':
    sys.exit(main())
