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

"""core/follow_path.py: Nav2's codes, plugin names and speed limit, without ROS."""

import math

import pytest

from mpc_follower.core import follow_path as rules
from mpc_follower.core import MpcConfig, Status


def test_the_codes_are_nav2s():
    """The constants are FollowPath's (nav2_msgs 1.3.13) where nav2_msgs is built."""
    action = pytest.importorskip('nav2_msgs.action')
    result = action.FollowPath.Result
    for name in ('NONE', 'UNKNOWN', 'INVALID_CONTROLLER', 'TF_ERROR', 'INVALID_PATH',
                 'PATIENCE_EXCEEDED', 'FAILED_TO_MAKE_PROGRESS', 'NO_VALID_CONTROL',
                 'CONTROLLER_TIMED_OUT'):
        assert getattr(rules, name) == getattr(result, name), name


def test_statuses_that_end_a_goal_and_those_that_do_not():
    """Stops the follower cannot recover from end the goal; the others let it go on."""
    assert rules.failure(Status.SOLVER_FAILED.value).code == rules.NO_VALID_CONTROL
    assert rules.failure(Status.INVALID_POSE.value).code == rules.TF_ERROR
    assert rules.failure('tf_error', 'no map').code == rules.TF_ERROR
    assert 'no map' in rules.failure('tf_error', 'no map').message
    assert rules.failure('stale_scan').code == rules.CONTROLLER_TIMED_OUT
    assert rules.failure('stale_costmap').code == rules.CONTROLLER_TIMED_OUT
    assert rules.failure('no_progress').code == rules.FAILED_TO_MAKE_PROGRESS
    for going_on in (Status.OK, Status.FALLBACK, Status.ROTATING_TO_GOAL, Status.BLOCKED,
                     Status.GOAL_REACHED):
        assert rules.failure(going_on.value) is None, going_on
    for going_on in ('no_odometry', 'stale_odometry', 'no_scan', ''):
        assert rules.failure(going_on) is None, going_on
    # Every code mapped is one of Nav2's failure codes.
    assert set(rules.failure_statuses().values()) <= set(range(100, 108))


def test_plugin_names():
    """Empty or the configured name runs; an unknown controller 101, a checker 100."""
    assert rules.plugin_error('', '', '') is None
    assert rules.plugin_error('FollowPath', 'general_goal_checker', 'progress_checker') is None
    assert rules.plugin_error('DWB', '', '').code == rules.INVALID_CONTROLLER
    assert rules.plugin_error('', 'precise', '').code == rules.UNKNOWN
    assert rules.plugin_error('', '', 'slow').code == rules.UNKNOWN
    assert rules.plugin_error('MPC', '', '', controllers=('MPC',)) is None


def test_speed_cap():
    """Percent of desired_linear_vel or m/s; 0 none; negative and NaN refused."""
    assert rules.speed_cap(0.5, 0.0, True) is None
    assert rules.speed_cap(0.5, 0.0, False) is None
    assert rules.speed_cap(0.5, 50.0, True) == pytest.approx(0.25)
    assert rules.speed_cap(0.5, 0.2, False) == 0.2
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            rules.speed_cap(0.5, bad, False)


def test_speed_limited_config():
    """The cap lowers desired_linear_vel only, never raises it nor goes below the floor."""
    cfg = MpcConfig(desired_linear_vel=0.5, min_linear_vel=0.1)
    assert rules.speed_limited(cfg, None) is cfg
    assert rules.speed_limited(cfg, 0.8) is cfg
    limited = rules.speed_limited(cfg, 0.2)
    assert limited.desired_linear_vel == 0.2
    assert limited.replace(desired_linear_vel=0.5) == cfg
    assert rules.speed_limited(cfg, 0.01).desired_linear_vel == 0.1
    free = MpcConfig(desired_linear_vel=0.5, min_linear_vel=0.0)
    assert rules.speed_limited(free, 1e-6).desired_linear_vel == 1e-3
