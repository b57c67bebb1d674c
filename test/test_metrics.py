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

"""Tracking metrics against hand-computed values: a line, a circle, a figure-eight."""

import math

import numpy as np
import pytest

from mpc_follower.core import metrics
from mpc_follower.core.paths import circle, figure_eight, sine_path, square, straight_line


def brute_force_distance(points, path):
    """Distance of each point to each segment, minimum over all: the obvious O(K M) way."""
    a = path[:-1, :2]
    d = np.diff(path[:, :2], axis=0)
    rel = points[:, None, :2] - a[None]
    t = np.clip(np.sum(rel * d, axis=-1) / np.sum(d * d, axis=-1), 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * d, axis=-1).min(axis=1)


def test_straight_line_signed_distance():
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    pts = np.array([[2.0, 0.3], [5.0, -0.2], [-3.0, 4.0], [13.0, 0.0], [7.0, 0.0]])
    d = metrics.cross_track_errors(pts, path, signed=True)
    # Beyond the ends the nearest point is the end vertex: (-3, 4) -> 5 m, (13, 0) -> 3 m.
    np.testing.assert_allclose(d, [0.3, -0.2, 5.0, 3.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(metrics.cross_track_errors(pts, path), np.abs(d), atol=1e-12)


def test_heading_line_and_progress():
    path = straight_line(length=4.0, heading=math.pi / 2, points=5)   # along +y
    proj = metrics.project_onto_path([[0.5, 1.5], [-0.25, 3.0]], path)
    # Moving +y, the left side is -x.
    np.testing.assert_allclose(proj.distance, [-0.5, 0.25], atol=1e-12)
    np.testing.assert_allclose(proj.progress, [1.5, 3.0], atol=1e-12)
    np.testing.assert_allclose(proj.yaw, [math.pi / 2] * 2, atol=1e-12)


def test_circle_distance_is_radius_difference():
    path = circle(radius=2.0, points=4000)          # centre (0, 2), counter-clockwise
    ang = np.linspace(0.0, 2.0 * np.pi, 37)
    r = np.array([0.0, 1.0, 1.5, 2.5, 3.0])
    pts = np.array([[ri * np.cos(a), 2.0 + ri * np.sin(a)] for ri in r for a in ang])
    d = metrics.cross_track_errors(pts, path, signed=True)
    expected = np.repeat(2.0 - r, ang.size)          # inside a CCW circle is its left
    # A 4000-gon's chords sag by at most 2 (1 - cos(pi / 4000)) = 6e-7 m.
    np.testing.assert_allclose(d, expected, atol=1e-6)


def test_figure_eight_crossing_takes_nearest_branch():
    path = figure_eight(radius=2.0, points=2000)
    # Both branches cross the origin at +-45 degrees with no curvature there: a point
    # 0.1 m above the crossing is 0.1 / sqrt(2) from either.
    d = metrics.cross_track_errors([[0.0, 0.1], [0.0, 0.0]], path)
    np.testing.assert_allclose(d, [0.1 / math.sqrt(2.0), 0.0], atol=1e-4)
    rng = np.random.default_rng(1)
    pts = rng.uniform([-2.5, -1.5], [2.5, 1.5], size=(300, 2))
    np.testing.assert_allclose(metrics.cross_track_errors(pts, path),
                               brute_force_distance(pts, path), atol=1e-12)


def test_large_inputs_match_brute_force():
    path = sine_path(spacing=14.4 / 100_000)          # M = 100001
    rng = np.random.default_rng(2)
    x = rng.uniform(-1.0, 15.0, 10_000)
    pts = np.column_stack([x, np.sin(x) + rng.normal(0.0, 0.3, x.size)])
    d = metrics.cross_track_errors(pts, path, signed=True)
    assert d.shape == (10_000,)
    sub = slice(0, 10_000, 100)
    np.testing.assert_allclose(np.abs(d[sub]), brute_force_distance(pts[sub], path),
                               atol=1e-12)
    # On a sine path moving +x, above the curve is the left side.
    above = pts[sub, 1] > np.sin(pts[sub, 0])
    assert np.all((d[sub] > 0) == above)


def test_heading_errors_wrap():
    np.testing.assert_allclose(
        metrics.heading_errors([math.pi - 0.1, 0.3, -3.0], [-math.pi + 0.1, 0.1, 3.0]),
        [-0.2, 0.2, 2 * math.pi - 6.0], atol=1e-12)


def test_rms():
    assert metrics.rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    with pytest.raises(ValueError):
        metrics.rms([])


def test_convergence_time():
    t = np.arange(10.0)
    e = np.array([1.0, 0.5, 0.05, 0.2, 0.04, 0.03, 0.02, 0.01, 0.01, 0.3])
    # Below 0.1 from t=4 to 8 (4 s); t=2 is only a crossing.
    assert metrics.convergence_time(t, e, 0.1, hold=3.0) == 4.0
    assert metrics.convergence_time(t, e, 0.1, hold=0.0) == 2.0
    assert metrics.convergence_time(t, e, 0.1, hold=5.0) is None
    assert metrics.convergence_time(t, -e, 0.1, hold=3.0) == 4.0   # magnitude counts
    # The window must lie inside the data.
    assert metrics.convergence_time(t[:9], e[:9], 0.1, hold=4.0) == 4.0
    assert metrics.convergence_time(t[:8], e[:8], 0.1, hold=4.0) is None


def test_tracking_metrics_line_with_decaying_offset():
    path = straight_line(length=10.0, points=11)
    t = np.linspace(0.0, 20.0, 401)                   # 0.05 s steps
    x = 0.5 * t
    y = np.where(t < 4.0, 0.2, 0.01)                  # 0.2 m off, then 0.01 m from t=4
    poses = np.column_stack([x, y, np.full_like(t, 0.1)])
    m = metrics.tracking_metrics(t, poses, path, convergence_threshold=0.05,
                                 convergence_hold=2.0, goal_tolerance=0.1)
    assert m.samples == 401
    assert int(np.sum(t < 4.0)) == 80                 # 80 samples at 0.2 m, 321 at 0.01 m
    assert m.cross_track_rms == pytest.approx(math.sqrt((80 * 0.04 + 321 * 1e-4) / 401))
    assert m.cross_track_max == pytest.approx(0.2)
    assert m.convergence_time == pytest.approx(4.0)
    assert m.cross_track_rms_converged == pytest.approx(0.01)
    assert m.cross_track_max_converged == pytest.approx(0.01)
    assert m.heading_rms == pytest.approx(0.1)
    # Goal (10, 0): the first sample within 0.1 m of it.
    first = t[np.hypot(x - 10.0, y) <= 0.1][0]
    assert m.goal_reached and m.time_to_goal == pytest.approx(first)
    assert m.final_distance_to_goal == pytest.approx(0.01)
    # 10 m along x, one 0.025 m step of which also drops 0.19 m in y.
    assert m.distance_travelled == pytest.approx(10.0 - 0.025 + math.hypot(0.025, 0.19))
    assert m.path_length == pytest.approx(10.0)
    d = m.as_dict()
    assert d['goal_reached'] is True and d['samples'] == 401


def test_closed_path_start_is_not_the_goal():
    path = square(side=2.0)
    t = np.linspace(0.0, 10.0, 50)
    poses = np.tile([0.01, 0.0, 0.0], (50, 1))        # parked at the start (= the end)
    m = metrics.tracking_metrics(t, poses, path)
    assert m.final_distance_to_goal < m.goal_tolerance
    assert not m.goal_reached and m.time_to_goal is None
    assert m.final_progress == pytest.approx(0.01)


def test_figure_eight_driven_exactly():
    path = figure_eight(radius=2.0, points=800)
    th = np.linspace(0.0, 2.0 * np.pi, 3001)
    xy = np.column_stack([2.0 * np.sin(th), 2.0 * np.sin(th) * np.cos(th)])
    yaw = np.arctan2(np.cos(2 * th), np.cos(th))     # tangent of (sin t, sin t cos t)
    t = np.linspace(0.0, 120.0, th.size)
    m = metrics.tracking_metrics(t, np.column_stack([xy, yaw]), path)
    assert m.cross_track_max < 1e-3
    # Through the crossing the heading is compared with the robot's own branch: a jump to
    # the other one would cost 90 degrees.
    assert m.heading_rms < 0.02
    assert m.goal_reached and m.time_to_goal == pytest.approx(120.0, abs=2.5)
    assert m.final_progress == pytest.approx(m.path_length, rel=1e-6)
    assert m.convergence_time == 0.0
    assert m.distance_travelled == pytest.approx(m.path_length, rel=1e-3)


def test_path_with_yaw_gives_heading_from_yaw():
    # Reversing along +x: the path's yaw says the robot faces -x.
    path = np.array([[0.0, 0.0, math.pi], [1.0, 0.0, math.pi], [2.0, 0.0, math.pi]])
    poses = np.array([[0.5, 0.1, math.pi], [1.5, 0.1, math.pi - 0.2]])
    e = metrics.tracking_errors(poses, path)
    np.testing.assert_allclose(e.heading, [0.0, -0.2], atol=1e-12)


def test_bad_inputs():
    with pytest.raises(ValueError, match='path'):
        metrics.cross_track_errors([[0.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match='path'):
        metrics.cross_track_errors([[0.0, 0.0]], [[0.0, np.nan], [1.0, 1.0]])
    with pytest.raises(ValueError, match='poses'):
        metrics.tracking_errors(np.zeros((3, 2)), [[0.0, 0.0], [1.0, 0.0]])
    # Repeated points in a path are fine.
    d = metrics.cross_track_errors([[0.5, 1.0]], [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    assert d[0] == pytest.approx(1.0)
