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

"""Scan conversion, 2-D frames and the pose history."""

import math

import numpy as np
import pytest

from mpc_follower.core.scan import compose, inverse_transform_points, PoseHistory
from mpc_follower.core.scan import scan_points, transform_points


def test_scan_points_at_known_angles():
    pts = scan_points([1.0, 2.0, 3.0], -math.pi / 2, math.pi / 2, 0.1, 10.0)
    np.testing.assert_allclose(pts, [[0.0, -1.0], [2.0, 0.0], [0.0, 3.0]], atol=1e-12)
    # A negative increment (clockwise drivers) works the same way.
    pts = scan_points([1.0, 1.0], 0.0, -math.pi / 2, 0.1, 10.0)
    np.testing.assert_allclose(pts, [[1.0, 0.0], [0.0, -1.0]], atol=1e-12)


def test_out_of_range_and_non_finite_returns_are_left_out():
    ranges = [0.05, 1.0, 11.0, math.inf, -math.inf, math.nan, 10.0, 0.1]
    pts = scan_points(ranges, 0.0, 0.1, 0.1, 10.0)
    np.testing.assert_allclose(np.hypot(pts[:, 0], pts[:, 1]), [1.0, 10.0, 0.1])
    np.testing.assert_allclose(np.arctan2(pts[:, 1], pts[:, 0]), [0.1, 0.6, 0.7])
    assert scan_points([], 0.0, 0.1, 0.1, 10.0).shape == (0, 2)


@pytest.mark.parametrize('kwargs, match', [
    ({'angle_increment': 0.0}, 'angle_increment must not be 0'),
    ({'angle_min': math.nan}, 'angle_min must be finite'),
    ({'angle_increment': math.inf}, 'angle_increment must be finite'),
    ({'range_min': 2.0, 'range_max': 1.0}, 'range_min < range_max'),
    ({'range_min': -1.0}, 'range_min < range_max'),
    ({'angle_max': 1.0}, '3 ranges'),
    ({'angle_max': math.inf}, 'angle_max must be finite'),
    ({'angle_increment': 4.0}, 'full turn'),
])
def test_malformed_scans_raise(kwargs, match):
    args = {'ranges': [1.0, 1.0, 1.0], 'angle_min': 0.0, 'angle_increment': 0.1,
            'range_min': 0.1, 'range_max': 10.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        scan_points(**args)


def test_matching_angle_max_and_2d_ranges():
    assert len(scan_points([1.0] * 3, 0.0, 0.1, 0.1, 10.0, angle_max=0.2)) == 3
    with pytest.raises(ValueError, match='1-D'):
        scan_points([[1.0, 2.0]], 0.0, 0.1, 0.1, 10.0)


def test_transforms_round_trip_and_compose():
    pose = np.array([1.0, 2.0, math.pi / 2])
    np.testing.assert_allclose(transform_points([[1.0, 0.0]], pose), [[1.0, 3.0]])
    pts = np.random.default_rng(0).normal(size=(20, 2))
    np.testing.assert_allclose(inverse_transform_points(transform_points(pts, pose), pose),
                               pts, atol=1e-12)
    sensor = np.array([0.2, -0.1, 0.3])
    np.testing.assert_allclose(transform_points(pts, compose(pose, sensor)),
                               transform_points(transform_points(pts, sensor), pose),
                               atol=1e-12)


def test_pose_history_interpolates_position_and_wrapped_yaw():
    h = PoseHistory(tolerance=0.1)
    h.add(0.0, [0.0, 0.0, math.pi - 0.1])
    h.add(1.0, [2.0, 4.0, -math.pi + 0.1])      # +0.2 rad across the wrap
    p = h.at(0.25)
    np.testing.assert_allclose(p[:2], [0.5, 1.0])
    assert p[2] == pytest.approx(math.pi - 0.05)
    np.testing.assert_allclose(h.at(0.75), [1.5, 3.0, -math.pi + 0.05], atol=1e-12)
    np.testing.assert_allclose(h.at(1.0), [2.0, 4.0, -math.pi + 0.1], atol=1e-12)


def test_pose_history_ends_extrapolate_briefly_then_none():
    h = PoseHistory(tolerance=0.1)
    assert h.at(0.0) is None
    h.add(1.0, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(h.at(1.05), [1.0, 0.0, 0.0])
    h.add(2.0, [2.0, 0.0, 0.5])
    np.testing.assert_allclose(h.at(2.05), [2.05, 0.0, 0.525])      # extrapolated
    np.testing.assert_allclose(h.at(0.95), [1.0, 0.0, 0.0])         # clamped
    assert h.at(2.2) is None and h.at(0.8) is None and h.at(math.nan) is None


def test_pose_history_drops_old_poses_restarts_on_a_clock_jump_and_rejects_bad_input():
    h = PoseHistory(max_age=1.0)
    for t in np.arange(0.0, 3.01, 0.1):
        h.add(float(t), [t, 0.0, 0.0])
    assert h.at(1.5) is None and h.at(2.5)[0] == pytest.approx(2.5)
    h.add(3.0, [9.0, 0.0, 0.0])                 # the same time replaces the newest pose
    assert h.at(3.0)[0] == 9.0
    h.add(0.5, [0.0, 1.0, 0.0])                 # back in time: a new history
    assert len(h) == 1 and h.at(2.5) is None
    with pytest.raises(ValueError, match='finite'):
        h.add(1.0, [math.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match='finite'):
        h.add(math.inf, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='max_age'):
        PoseHistory(max_age=0.0)
