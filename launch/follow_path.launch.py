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
Follow a path in simulation: the simulated robot, a path and the MPC controller.

    ros2 launch mpc_follower follow_path.launch.py shape:=figure_eight
    ros2 launch mpc_follower follow_path.launch.py use_sim_time:=true real_time_factor:=5.0
    ros2 launch mpc_follower follow_path.launch.py path_file:=/tmp/path.csv record:=true
    ros2 launch mpc_follower follow_path.launch.py stamped_cmd_vel:=true

Starts ``sim`` (node ``unicycle_sim``), ``path_publisher`` and ``controller`` (node
``mpc_follower``, with ``params_file``), and the ``recorder`` with ``record:=true``: the
graph of ``mpc_follower.graph``, which ``demo`` runs too (executables, node names,
remappings, and which parameters carry the clock and the cmd_vel stamping).

``params_file`` goes to the controller only: it matches every node (``/**``), and its
``odom_frame_id`` and ``max_*`` entries would also set the sim's parameters of those names.
``stamped_cmd_vel:=true`` sets both the controller's ``enable_stamped_cmd_vel`` (over the
params file's value) and the sim's ``cmd_vel_stamped``: one side alone would not match.
With ``use_sim_time:=true`` the sim publishes ``/clock`` (at ``real_time_factor``) and every
other node follows it; the sim is the clock source and never uses sim time itself.

Needs a ROS 2 Jazzy installation (launch and launch_ros are not on PyPI).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

from mpc_follower import graph

ARGUMENTS = (
    ('use_sim_time', 'false', 'run on the simulated clock published by the sim'),
    ('real_time_factor', '1.0', 'simulated seconds per wall second (with use_sim_time)'),
    ('shape', 'sine', 'built-in path: sine, figure_eight, square, straight_line, circle, cusp'),
    ('shape_params', '', 'YAML mapping of the shape\'s arguments, e.g. "{length: 6.0}"'),
    ('path_file', '', 'CSV or YAML path file (overrides shape)'),
    ('params_file', None, 'controller parameters file'),
    ('initial_x', '0.0', 'initial x of the simulated robot (m)'),
    ('initial_y', '0.0', 'initial y of the simulated robot (m)'),
    ('initial_yaw', '0.0', 'initial heading of the simulated robot (rad)'),
    ('stamped_cmd_vel', 'false', 'cmd_vel as TwistStamped on both sides (controller and sim)'),
    ('record', 'false', 'record the run to an MCAP bag with the recorder'),
    ('bag_dir', 'bags', 'directory of the recorded bags'),
)


def generate_launch_description() -> LaunchDescription:
    """Return the launch description of a simulated path-following run."""
    default_params = PathJoinSubstitution(
        [FindPackageShare(graph.PACKAGE), 'config', 'mpc_follower.yaml'])
    arguments = [
        DeclareLaunchArgument(name, default_value=default_params if default is None
                              else default, description=text)
        for name, default, text in ARGUMENTS]

    def arg(name: str, value_type: type) -> ParameterValue:
        return ParameterValue(LaunchConfiguration(name), value_type=value_type)

    use_sim_time = arg('use_sim_time', bool)
    # One switch for both ends of cmd_vel: a stamped publisher and a Twist subscriber (or the
    # reverse) do not match, and the robot would silently not move (graph.parameters sets
    # the sim's and the controller's).
    stamped = arg('stamped_cmd_vel', bool)
    values = {
        graph.SIM: {name: arg(name, float) for name in
                    ('real_time_factor', 'initial_x', 'initial_y', 'initial_yaw')},
        graph.PATH_PUBLISHER: {'shape': arg('shape', str),
                               'shape_params': arg('shape_params', str),
                               'file': arg('path_file', str)},
        graph.CONTROLLER: {},
        graph.RECORDER: {'output_dir': arg('bag_dir', str)},
    }
    nodes = []
    for node in graph.NODES.values():
        parameters = [node.parameters(use_sim_time, stamped, **values[node])]
        if node is graph.CONTROLLER:    # the params file matches every node: controller only
            parameters.insert(0, LaunchConfiguration('params_file'))
        nodes.append(Node(
            package=graph.PACKAGE, executable=node.executable, name=node.name,
            output='screen', parameters=parameters, remappings=list(node.remappings),
            condition=IfCondition(LaunchConfiguration('record'))
            if node is graph.RECORDER else None))
    return LaunchDescription([*arguments, *nodes])
