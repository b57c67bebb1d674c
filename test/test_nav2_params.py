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
The controller started as ``controller_server`` on a Nav2 params file, over DDS.

``config/nav2_params.yaml`` as shipped (with ``-p`` overrides in Nav2's names, as a user
would give them): its values land (``get_parameters`` on the flat names, and the speed the
robot drives at in a lockstep run), a goal naming the configured plugins succeeds, one
naming another checker ends with 100. A file with a typo and checkers of other types: the
typo is one warning naming the closest Nav2 name, an unknown checker type is left out, a
StoppedGoalChecker's values (its defaults too) are the goal check's.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import TwistStamped
from lockstep_helpers import lockstep_sim, stamp_s
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import GetParameters
from rclpy.action import ActionClient
from rclpy.parameter import parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode

from mpc_follower import conversions

FollowPath = pytest.importorskip('nav2_msgs.action').FollowPath

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / 'config' / 'nav2_params.yaml'
WAIT = 60.0           # s of wall time: deadline of every wait (the machine may be loaded)
DT = 0.05             # s: the file's controller_frequency (20 Hz), the lockstep period
DEEP = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
ROSOUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
NODE = ['-r', '__node:=controller_server']
TYPO_FILE = """
controller_server:
  ros__parameters:
    controller_plugins: ["FollowPath"]
    goal_checker_plugins: ["stopped_goal_checker"]
    progress_checker_plugins: ["progress_checker"]
    stopped_goal_checker:
      plugin: "nav2_controller::StoppedGoalChecker"
      trans_stopped_velocity: 0.04
    progress_checker:
      plugin: "nav2_controller::PoseProgressChecker"
      required_movement_radius: 0.3
    FollowPath:
      plugin: "mpc_follower::MpcFollower"
      desired_linear_velocity: 0.3
      max_linear_vel: 0.8
      use_collision_detection: false
"""


def get_parameters(probe: TestNode, node: str, names: list[str]) -> dict[str, Any]:
    """Return the values of ``names`` on ``node`` through its get_parameters service."""
    client = probe.node.create_client(GetParameters, f'/{node}/get_parameters')
    response = probe.call(client, GetParameters.Request(names=names), WAIT)
    return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}


def send_goal(probe: TestNode, client: ActionClient, points: np.ndarray, **ids: str) -> Any:
    """Send a FollowPath goal (accepted); return the future of its result."""
    goal = FollowPath.Goal(path=conversions.array_to_path(points, 'odom'), **ids)
    future = client.send_goal_async(goal)
    assert probe.wait_for(future.done, WAIT)
    handle = future.result()
    assert handle.accepted
    return handle.get_result_async()


def test_the_shipped_nav2_file_configures_the_controller(domain_id, node_processes):
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom', 10_000)
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', 10_000)
        client = ActionClient(probe.node, FollowPath, 'follow_path')
        node_processes.start('sim', params=lockstep_sim((0.0, 0.0, 0.0), DT, 1.0 / DT,
                                                        lockstep_timeout=1.0))
        assert probe.wait_for(lambda: len(odom) > 0, WAIT), node_processes.describe()
        controller = node_processes.start('controller', ros_args=[
            *NODE, '--params-file', str(SHIPPED), '-p', 'use_sim_time:=true',
            '-p', 'enable_stamped_cmd_vel:=true',
            '-p', 'FollowPath.use_collision_detection:=false',
            '-p', 'FollowPath.desired_linear_vel:=0.4',
            '-p', 'progress_checker.movement_time_allowance:=7.0'])
        assert probe.wait_for_action_server(client, WAIT), node_processes.describe()
        values = get_parameters(probe, 'controller_server', [
            'desired_linear_vel', 'xy_goal_tolerance', 'yaw_goal_tolerance',
            'movement_time_allowance', 'required_movement_radius', 'transform_timeout',
            'use_collision_detection', 'trans_stopped_velocity', 'controller_frequency'])
        assert values == {
            'desired_linear_vel': 0.4, 'xy_goal_tolerance': 0.25, 'yaw_goal_tolerance': 0.25,
            'movement_time_allowance': 7.0, 'required_movement_radius': 0.5,
            'transform_timeout': 1.0, 'use_collision_detection': False,
            'trans_stopped_velocity': 0.02, 'controller_frequency': 20.0}, values

        # A checker the file does not configure: 100 (as controller_server), nothing driven.
        other = send_goal(probe, client, np.array([[0.0, 0.0], [1.0, 0.0]]),
                          goal_checker_id='precise_goal_checker')
        assert probe.wait_for(other.done, WAIT), controller.describe()
        assert other.result().status == GoalStatus.STATUS_ABORTED
        assert other.result().result.error_code == FollowPath.Result.UNKNOWN

        x = np.linspace(0.0, 2.5, 51)
        points = np.column_stack([x, np.zeros_like(x)])
        result = send_goal(probe, client, points, controller_id='FollowPath',
                           goal_checker_id='general_goal_checker',
                           progress_checker_id='progress_checker')
        assert probe.wait_for(result.done, WAIT), controller.describe()
        assert result.result().status == GoalStatus.STATUS_SUCCEEDED, result.result()
        # The file's speed (FollowPath.desired_linear_vel) is the cruise speed, and the robot
        # drives to the path's end although the goal checker's tolerance is 0.25 m.
        speeds = [conversions.twist_to_cmd(m)[0] for m in cmds.messages]
        assert 0.35 < max(speeds) <= 0.4 + 1e-6, max(speeds)
        assert probe.wait_for(lambda: stamp_s(odom.last) > stamp_s(cmds.last) + 0.5, WAIT)
        end = conversions.odometry_to_pose(odom.last)
        assert math.hypot(end[0] - points[-1, 0], end[1]) < 0.1, end
    assert controller.stop() == 0, controller.describe()
    assert 'unknown parameter' not in controller.output(), controller.describe()


def test_a_typo_and_foreign_checkers_are_warnings_and_the_rest_lands(domain_id,
                                                                     node_processes, tmp_path):
    params = tmp_path / 'nav2_typo.yaml'
    params.write_text(TYPO_FILE)
    with TestNode(domain_id) as probe:
        logs = probe.subscribe(Log, '/rosout', ROSOUT_QOS)
        client = ActionClient(probe.node, FollowPath, 'follow_path')
        controller = node_processes.start('controller',
                                          ros_args=[*NODE, '--params-file', str(params)])
        assert probe.wait_for_action_server(client, WAIT), controller.describe()
        values = get_parameters(probe, 'controller_server', [
            'desired_linear_vel', 'max_linear_vel', 'trans_stopped_velocity',
            'rot_stopped_velocity', 'xy_goal_tolerance', 'required_movement_radius'])
        # The StoppedGoalChecker's value and its Nav2 defaults; the progress checker of an
        # unknown type is left out (the controller's own default stays); the typo changes
        # nothing.
        assert values == {'desired_linear_vel': 0.5, 'max_linear_vel': 0.8,
                          'trans_stopped_velocity': 0.04, 'rot_stopped_velocity': 0.25,
                          'xy_goal_tolerance': 0.25, 'required_movement_radius': 0.5}, values
        # Goals naming checkers the file does not offer end with 100.
        for ids in ({'goal_checker_id': 'general_goal_checker'},
                    {'progress_checker_id': 'progress_checker'}):
            result = send_goal(probe, client, np.array([[0.0, 0.0], [1.0, 0.0]]), **ids)
            assert probe.wait_for(result.done, WAIT), controller.describe()
            assert result.result().result.error_code == FollowPath.Result.UNKNOWN, ids

        def warnings() -> list[str]:
            return [m.msg for m in logs.messages
                    if m.level == Log.WARN and m.name == 'controller_server']

        assert probe.wait_for(lambda: any('PoseProgressChecker' in w for w in warnings()),
                              WAIT), (warnings(), controller.describe())
    text = '\n'.join(warnings())
    assert ("unknown parameter 'FollowPath.desired_linear_velocity' ignored: node "
            '/controller_server has no parameter of that name (did you mean '
            "'FollowPath.desired_linear_vel'?)") in text, text
    assert "progress checker 'progress_checker': plugin 'nav2_controller::PoseProgressChecker' " \
        'is not offered' in text, text
    assert controller.running(), controller.describe()
    assert controller.stop() == 0, controller.describe()
    assert controller.output().count('unknown parameter') == 1, controller.describe()
