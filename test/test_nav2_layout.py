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

"""Nav2's controller_server layout read onto the flat parameters (no ROS: nodes/nav2_layout)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from mpc_follower.core import MpcConfig
from mpc_follower.core.collision import CollisionConfig
from mpc_follower.nodes.nav2_layout import LATENCY_COMPENSATION, read_nav2_layout
from mpc_follower.nodes.parameter_schema import NodeSettings

ROOT = Path(__file__).resolve().parents[1]
FLAT = {d['name'] for d in MpcConfig.describe() + CollisionConfig.describe()
        + NodeSettings.describe()}


def flattened(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return a params-file section's parameters as rcl names them (nested keys dotted)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flattened(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def shipped() -> dict[str, Any]:
    """Return config/nav2_params.yaml's controller_server parameters."""
    text = yaml.safe_load((ROOT / 'config' / 'nav2_params.yaml').read_text())
    return flattened(text['controller_server']['ros__parameters'])


def test_the_shipped_file_sets_every_controller_parameter_and_says_nothing_wrong():
    given = shipped()
    layout = read_nav2_layout(given, FLAT)
    assert layout.unknown == () and layout.warnings == (), layout
    assert set(layout.taken) | set(given) == set(given)
    top_level = {n for n in given if '.' not in n and n in FLAT}
    # Every parameter of the controller is in the file, under FollowPath or a checker, but
    # the odometry's latency_compensation (it cannot sit beside RPP's block in YAML).
    assert set(layout.flat) | top_level == FLAT - {'latency_compensation'}
    assert layout.flat['xy_goal_tolerance'] == 0.25     # the goal checker's
    assert layout.flat['transform_timeout'] == 1.0      # FollowPath.transform_tolerance
    assert (layout.controllers, layout.goal_checkers, layout.progress_checkers) == \
        (('FollowPath',), ('general_goal_checker',), ('progress_checker',))
    cfg = MpcConfig.from_mapping({k: v for k, v in layout.flat.items()
                                  if k in MpcConfig().as_dict()})
    assert cfg.xy_goal_tolerance == 0.25 and cfg.yaw_goal_tolerance == 0.25


def test_without_the_layout_nothing_changes():
    layout = read_nav2_layout({'desired_linear_vel': 0.3, 'use_sim_time': True}, FLAT)
    assert not layout.used and layout.flat == {} and layout.warnings == ()
    assert (layout.controllers, layout.goal_checkers, layout.progress_checkers) == \
        (('FollowPath',), ('general_goal_checker',), ('progress_checker',))


def test_the_goal_checker_wins_over_the_plugin_over_the_top_level_with_warnings():
    layout = read_nav2_layout({
        'xy_goal_tolerance': 0.05, 'FollowPath.xy_goal_tolerance': 0.1,
        'FollowPath.desired_linear_vel': 0.4, 'desired_linear_vel': 0.3,
        'goal_checker_plugins': ['goal'], 'goal.plugin': 'nav2_controller::SimpleGoalChecker',
        'goal.xy_goal_tolerance': 0.2}, FLAT)
    assert layout.flat['xy_goal_tolerance'] == 0.2
    assert layout.flat['desired_linear_vel'] == 0.4
    assert layout.flat['yaw_goal_tolerance'] == 0.25          # SimpleGoalChecker's default
    assert layout.goal_checkers == ('goal',)
    text = '\n'.join(layout.warnings)
    assert 'goal.xy_goal_tolerance = 0.2 is used, not FollowPath.xy_goal_tolerance = 0.1' \
        in text
    assert 'goal.xy_goal_tolerance = 0.2 is used, not xy_goal_tolerance = 0.05' in text
    assert 'FollowPath.desired_linear_vel = 0.4 is used, not desired_linear_vel = 0.3' in text


def test_each_checker_plugin_is_honoured_and_an_unknown_one_is_left_out():
    layout = read_nav2_layout({
        'goal_checker_plugins': ['stopped', 'precise'],
        'stopped.plugin': 'nav2_controller::StoppedGoalChecker',
        'stopped.trans_stopped_velocity': 0.1,
        'precise.plugin': 'nav2_controller::SimpleGoalChecker',
        'precise.xy_goal_tolerance': 0.01,
        'progress_checker_plugins': ['pose'],
        'pose.plugin': 'nav2_controller::PoseProgressChecker',
        'pose.required_movement_angle': 0.5}, FLAT)
    assert layout.flat['trans_stopped_velocity'] == 0.1
    assert layout.flat['rot_stopped_velocity'] == 0.25        # StoppedGoalChecker's default
    assert layout.flat['xy_goal_tolerance'] == 0.25           # not precise's: one checker
    assert layout.goal_checkers == ('stopped',) and layout.progress_checkers == ()
    assert 'required_movement_radius' not in layout.flat
    text = '\n'.join(layout.warnings)
    assert "goal checker 'precise' is not offered" in text
    assert "progress checker 'pose': plugin 'nav2_controller::PoseProgressChecker' is not " \
        'offered' in text
    assert layout.unknown == ()


def test_unknown_names_get_the_closest_known_nav2_name():
    layout = read_nav2_layout({
        'FollowPath.desired_linear_velocity': 0.3,
        'progress_checker.required_movment_radius': 0.2,
        'progress_checker.plugin': 'nav2_controller::SimpleProgressChecker',
        'something_else': 1}, FLAT)
    assert dict(layout.unknown) == {
        'FollowPath.desired_linear_velocity': 'FollowPath.desired_linear_vel',
        'progress_checker.required_movment_radius': 'progress_checker.required_movement_radius'}
    assert 'something_else' not in layout.taken   # left to the node's own check


def test_rpp_latency_compensation_names_map_through_one_table():
    given = {'FollowPath.latency_compensation.enabled': True,
             'FollowPath.latency_compensation.linear.delay': 0.1,
             'FollowPath.latency_compensation.angular.delay': 0.1,
             'FollowPath.latency_compensation.linear.time_constant': 0.2,
             'FollowPath.latency_compensation.angular.time_constant': 0.3,
             'FollowPath.latency_compensation.invert_actuation': True}
    layout = read_nav2_layout(given, FLAT)
    for key, value in given.items():
        target = LATENCY_COMPENSATION.get(key.removeprefix('FollowPath.latency_compensation.'))
        if target is not None:
            assert layout.flat[target] == value, key
    assert layout.warnings == () and set(layout.taken) == set(given)
    assert any('invert_actuation: no effect here' in n for n in layout.notes)
    # Without enabled (RPP's default: false) nothing is applied, and that is said.
    off = read_nav2_layout({k: v for k, v in given.items() if not k.endswith('enabled')}, FLAT)
    assert off.flat == {} and any('not applied' in w for w in off.warnings)
    # A target this controller does not have is a warning, never a crash.
    gain = read_nav2_layout({'FollowPath.latency_compensation.enabled': True,
                             'FollowPath.latency_compensation.linear.gain': 0.9}, set())
    assert gain.flat == {} and "no 'linear_gain' parameter" in gain.warnings[0]


def test_another_plugin_type_and_more_controllers_are_warnings():
    layout = read_nav2_layout({
        'controller_plugins': ['FollowPath', 'Other'],
        'FollowPath.plugin': 'nav2_regulated_pure_pursuit_controller::'
                             'RegulatedPurePursuitController',
        'FollowPath.desired_linear_vel': 0.3, 'Other.plugin': 'dwb_core::DWBLocalPlanner',
        'Other.max_vel_x': 0.2, 'failure_tolerance': 0.3}, FLAT)
    assert layout.controllers == ('FollowPath',)
    assert layout.flat == {'desired_linear_vel': 0.3}
    assert 'Other.max_vel_x' in layout.taken
    text = '\n'.join(layout.warnings)
    assert "controller plugin 'Other' is not offered" in text
    assert 'this node is the mpc_follower controller' in text
    assert any(n.startswith('failure_tolerance: no effect here') for n in layout.notes)
