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
The goal heading over DDS: the path's last orientation, turned to in place at the goal.

``path_publisher`` publishes a sine whose last pose faces 1.2 rad off the final tangent
(``goal_yaw``); the real ``sim`` and ``controller`` run in lockstep on simulated time
(``lockstep_helpers``). The robot must stop within ``xy_goal_tolerance`` of the goal without
passing it by more, turn in place to within ``yaw_goal_tolerance`` of the heading, and the
diagnostics must go ok -> rotating_to_goal -> goal_reached, never back to ok, the robot at
rest at the end.
"""

from __future__ import annotations

import math

from lockstep_helpers import run_lockstep
import numpy as np
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401

from mpc_follower import conversions
from mpc_follower.core import MpcConfig
from mpc_follower.core.model import wrap_angle
from mpc_follower.nodes.path_intake import PreparedPath
from mpc_follower.nodes.path_publisher import build_shape, with_goal_yaw

OFF_TANGENT = 1.2        # rad between the goal heading and the final tangent
SHAPE_PARAMS = '{length: 4.0, amplitude: 0.5}'


def test_turns_in_place_to_the_goal_heading(domain_id, node_processes):
    """Reach the goal position, turn to its heading in place, then report the goal."""
    cfg = MpcConfig()
    shape = build_shape('sine', SHAPE_PARAMS)
    tangent = conversions.tangent_headings(shape[:, :2])
    goal_yaw = float(wrap_angle(tangent[-1] + OFF_TANGENT))
    run = run_lockstep(domain_id, node_processes,
                       start=(float(shape[0, 0]), float(shape[0, 1]), float(tangent[0])),
                       dt=cfg.dt, controller={},
                       path={'shape': 'sine', 'shape_params': SHAPE_PARAMS,
                             'goal_yaw': goal_yaw})
    # The path as the controller got it: its last pose carries the goal heading.
    assert conversions.path_goal_yaw(run.path) == \
        conversions.path_goal_yaw(conversions.path_to_array(
            conversions.array_to_path(run.path))[0])
    assert abs(wrap_angle(conversions.path_goal_yaw(run.path) - goal_yaw)) < 1e-9

    statuses = [s for _, s in run.statuses]
    assert 'rotating_to_goal' in statuses, sorted(set(statuses))
    first_turn = statuses.index('rotating_to_goal')
    after = statuses[first_turn:]
    assert set(after) <= {'rotating_to_goal', 'goal_reached'}, after
    assert after[-1] == 'goal_reached'
    assert after.index('goal_reached') > 0
    assert 'goal_reached' not in after[:after.index('goal_reached')]
    assert set(after[after.index('goal_reached'):]) == {'goal_reached'}, after
    assert 'ok' in statuses[:first_turn]
    t_turn = run.statuses[first_turn][0]

    goal = run.path[-1, :2]
    end_tangent = np.array([math.cos(tangent[-1]), math.sin(tangent[-1])])
    final = run.poses[-1]
    distance = float(np.hypot(*(final[:2] - goal)))
    heading_error = abs(float(wrap_angle(final[2] - goal_yaw)))
    # How far past the goal the robot ever went, along the final tangent.
    overshoot = float(np.max((run.poses[:, :2] - goal) @ end_tangent))
    turning = (run.t >= t_turn) & (run.t <= run.t_goal)
    turned = abs(float(wrap_angle(run.poses[turning][-1, 2] - run.poses[turning][0, 2])))
    drift = float(np.max(np.hypot(*(run.poses[turning, :2] - run.poses[turning][0, :2]).T)))
    print(f'\n[goal heading] final distance {distance * 1e3:.1f} mm (tolerance '
          f'{cfg.xy_goal_tolerance * 1e3:.0f} mm), heading error {heading_error:.3f} rad '
          f'(tolerance {cfg.yaw_goal_tolerance:g}), overshoot {overshoot * 1e3:.1f} mm, '
          f'turned {turned:.3f} rad in place ({drift * 1e3:.1f} mm of drift) in '
          f'{run.t_goal - t_turn:.2f} s')

    assert distance <= cfg.xy_goal_tolerance, distance
    assert heading_error <= cfg.yaw_goal_tolerance, heading_error
    assert overshoot <= cfg.xy_goal_tolerance, overshoot
    # In place: most of the 1.2 rad turned while the position stays within the tolerance.
    assert turned > OFF_TANGENT - 2.0 * cfg.yaw_goal_tolerance, turned
    assert drift <= cfg.xy_goal_tolerance, drift
    # At rest at the end: the last commands and the last odometry.
    late = run.cmd_t >= run.t_goal
    assert late.any()
    assert np.all(np.abs(run.cmds[late][-5:]) < 0.01), run.cmds[late][-5:]
    assert np.all(np.abs(run.twists[-1]) < 0.01), run.twists[-1]


def test_goal_heading_of_a_path():
    """The last orientation, none when every pose has the identity; part of the path."""
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    identity = np.zeros((3, 4))
    identity[:, 3] = 1.0
    assert conversions.path_goal_yaw(conversions.path_points(xy, identity)) is None
    last = identity.copy()
    last[-1] = [0.0, 0.0, math.sin(0.6), math.cos(0.6)]     # a 1.2 rad orientation
    points = conversions.path_points(xy, last)
    assert conversions.path_goal_yaw(points) == pytest.approx(1.2)
    # A last pose left unset among set ones: the tangent (as path_to_array reads it).
    first = identity.copy()
    first[0] = last[-1]
    assert conversions.path_goal_yaw(conversions.path_points(xy, first)) == \
        pytest.approx(math.atan2(1.0, 1.0))
    # path_publisher's goal_yaw sets the last pose's orientation only.
    published = with_goal_yaw(xy, 1.2)
    np.testing.assert_array_equal(published[:-1, 2], conversions.tangent_headings(xy)[:-1])
    assert published[-1, 2] == pytest.approx(1.2)
    np.testing.assert_array_equal(with_goal_yaw(xy, math.nan), xy)
    with pytest.raises(ValueError, match='goal_yaw'):
        with_goal_yaw(xy, math.inf)
    # The same points with another goal heading are another path.
    taken = PreparedPath(published, 'odom', 1.2)
    assert taken.same_as('odom', published.copy(), 1.2)
    assert not taken.same_as('odom', published, 0.3)
    assert not taken.same_as('odom', published, None)
    assert not taken.same_as('map', published, 1.2)
