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

"""The path reference: headings, speeds, cusps, the horizon window and progress search."""

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, paths
from mpc_follower.core.model import wrap_angle
from mpc_follower.core.reference import PathReference, validate_path


@pytest.mark.parametrize('bad, why', [
    (np.zeros((0, 2)), 'at least two'),
    (np.zeros((1, 2)), 'at least two'),
    (np.ones((5, 2)), 'coincide'),
    (np.array([[0.0, 0.0], [np.nan, 1.0]]), 'non-finite'),
    (np.array([[0.0, 0.0], [np.inf, 1.0]]), 'non-finite'),
    (np.zeros((4, 4)), 'shape'),
    (np.zeros(6), 'shape'),
    ([['a', 'b']], 'numeric'),
])
def test_invalid_paths_are_refused(bad, why):
    with pytest.raises(ValueError, match=why):
        validate_path(bad)


def test_headings_follow_the_tangent_and_are_continuous():
    ref = PathReference(paths.sine_path(), MpcConfig())
    x = ref.points[:, 0]
    inner = slice(10, -10)
    np.testing.assert_allclose(wrap_angle(ref.heading[inner] - np.arctan(np.cos(x[inner]))), 0,
                               atol=2e-3)
    two_laps = PathReference(paths.circle(laps=2.0), MpcConfig())
    assert np.max(np.abs(np.diff(two_laps.heading))) < 0.05       # unwrapped, no 2 pi jumps
    assert two_laps.heading[-1] - two_laps.heading[0] == pytest.approx(4 * np.pi, abs=0.05)


def test_speed_profile_limits_curvature_and_ramps_to_zero_at_the_end():
    cfg = MpcConfig(desired_linear_vel=1.0, max_angular_vel=1.0, max_lateral_accel=0.5,
                    max_linear_accel=0.5)
    ref = PathReference(paths.circle(radius=1.0), cfg)
    mid = len(ref.s) // 2
    # On a 1 m circle: v <= 0.8 * w_max * r = 0.8 and v <= sqrt(a_lat * r) = 0.707.
    assert ref.speed[mid] == pytest.approx(np.sqrt(0.5), rel=0.02)
    assert ref.speed[-1] == 0.0
    # Deceleration to the stop within the planned 0.8 * max_linear_accel.
    v2 = ref.speed ** 2
    decel = -np.diff(v2) / (2 * np.diff(ref.s))
    assert np.max(decel) <= 0.8 * cfg.max_linear_accel + 1e-9
    line = PathReference(paths.straight_line(length=10.0), cfg)
    assert line.speed[0] == cfg.desired_linear_vel                  # no ramp at the start
    assert np.max(line.speed) == pytest.approx(cfg.desired_linear_vel)


def test_window_is_spaced_at_the_planned_speed():
    cfg = MpcConfig(desired_linear_vel=0.4, horizon=10)
    ref = PathReference(paths.straight_line(length=10.0), cfg)
    win = ref.window(2.0, cfg.horizon, cfg.dt, 0.0)
    np.testing.assert_allclose(np.diff(win.x_ref[:, 0]), 0.4 * cfg.dt, rtol=1e-9)
    np.testing.assert_allclose(win.u_ref, np.tile([0.4, 0.0], (10, 1)), atol=1e-12)
    # Near the end the window stops at the goal with zero reference speed.
    end = ref.window(9.99, cfg.horizon, cfg.dt, 0.0)
    assert end.x_ref[-1, 0] == pytest.approx(10.0)
    assert end.u_ref[-1, 0] == 0.0


def test_window_from_rest_speeds_up_within_the_planning_acceleration():
    cfg = MpcConfig(desired_linear_vel=0.5, max_linear_accel=1.0, horizon=20)
    ref = PathReference(paths.straight_line(length=10.0), cfg)
    a_dt = 0.8 * cfg.max_linear_accel * cfg.dt          # the planning share of the bound
    win = ref.window(2.0, cfg.horizon, cfg.dt, 0.0, speed=0.0)
    k = np.arange(1, cfg.horizon + 1)
    np.testing.assert_allclose(win.u_ref[:, 0], np.minimum(a_dt * k, 0.5), atol=1e-12)
    # Positions advance by exactly the reference speed over each step (zero-order hold).
    np.testing.assert_allclose(np.diff(win.x_ref[:, 0]), win.u_ref[:, 0] * cfg.dt, atol=1e-12)
    assert win.x_ref[0, 0] == pytest.approx(2.0)
    # Already at the planned speed, the cap does not bind: the planned window.
    planned = ref.window(2.0, cfg.horizon, cfg.dt, 0.0)
    cruising = ref.window(2.0, cfg.horizon, cfg.dt, 0.0, speed=0.5)
    np.testing.assert_array_equal(cruising.x_ref, planned.x_ref)
    np.testing.assert_array_equal(cruising.u_ref, planned.u_ref)


def test_window_from_rest_near_the_end_still_reaches_the_goal():
    cfg = MpcConfig(desired_linear_vel=0.5, horizon=20)
    ref = PathReference(paths.straight_line(length=10.0), cfg)
    win = ref.window(9.97, cfg.horizon, cfg.dt, 0.0, speed=0.0)
    assert win.x_ref[-1, 0] == pytest.approx(10.0)
    assert win.u_ref[-1, 0] == 0.0
    assert np.all(np.diff(win.x_ref[:, 0]) >= 0.0)


@pytest.mark.parametrize('rate', [20.0, 2.0, 0.5])
def test_window_from_the_time_grid_matches_the_exact_window(rate):
    # The time grid (what each tick uses) against the window found by search (what it
    # stands for): within a millimetre on curves and corners, at any control rate.
    cfg = MpcConfig(controller_frequency=rate, horizon=10)
    for path in (paths.figure_eight(), paths.square()):
        ref = PathReference(path, cfg)
        assert ref._grid is not None
        for s0 in np.linspace(0.0, ref.length, 97):
            fast = ref.window(s0, cfg.horizon, cfg.dt, 0.3)
            exact = _searched_window(ref, s0, cfg)
            np.testing.assert_allclose(fast.x_ref[:, :2], exact.x_ref[:, :2], atol=1e-3)
            np.testing.assert_allclose(fast.s, exact.s, atol=1e-3)


def _searched_window(ref, s0, cfg):
    grid, ref._grid = ref._grid, None
    try:
        return ref.window(s0, cfg.horizon, cfg.dt, 0.3)
    finally:
        ref._grid = grid


def test_window_at_the_end_is_the_goal_at_rest():
    cfg = MpcConfig()
    ref = PathReference(paths.sine_path(), cfg)
    end = ref.window(ref.length, cfg.horizon, cfg.dt, 0.0)
    np.testing.assert_allclose(end.x_ref[:, :2], np.tile(ref.points[-1], (cfg.horizon + 1, 1)),
                               atol=1e-12)
    assert np.all(end.u_ref == 0.0)
    one = ref.window(1.0, 0, cfg.dt, 0.0, speed=0.0)
    assert one.x_ref.shape == (1, 3) and one.u_ref.shape == (0, 2)


@pytest.mark.parametrize('s0', [2.0, 9.8])
def test_capped_window_positions_agree_with_its_speeds(s0):
    cfg = MpcConfig(desired_linear_vel=0.5, horizon=20)
    ref = PathReference(paths.straight_line(length=10.0), cfg)
    win = ref.window(s0, cfg.horizon, cfg.dt, 0.0, speed=0.3)
    advance = np.diff(win.s) / cfg.dt
    floor = cfg.min_approach_linear_velocity
    before_end = win.s[1:] < ref.length - 1e-9
    # Each step moves at its reference speed (floored, as the travel-time map does).
    np.testing.assert_allclose(advance[before_end],
                               np.maximum(win.u_ref[before_end, 0], floor), atol=2e-3)
    assert np.all(win.u_ref[:, 0] <= 0.3 + 0.8 * cfg.max_linear_accel * cfg.dt *
                  np.arange(1, cfg.horizon + 1) + 1e-12)


def test_window_heading_is_aligned_to_the_robot_and_w_ref_is_v_times_curvature():
    cfg = MpcConfig(desired_linear_vel=0.5, horizon=10)
    ref = PathReference(paths.circle(radius=2.0, laps=3.0), cfg)
    s0 = ref.length * 0.8                 # heading there is about 4.8 pi unwrapped
    win = ref.window(s0, cfg.horizon, cfg.dt, yaw=0.1)
    assert abs(win.x_ref[0, 2] - 0.1) <= np.pi
    np.testing.assert_allclose(win.u_ref[:, 1], win.u_ref[:, 0] / 2.0, rtol=0.02)


def test_cusps_from_geometry_and_from_given_yaw():
    cfg = MpcConfig(allow_reversing=True)
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [0.0, 0.1]])
    ref = PathReference(xy, cfg)
    np.testing.assert_allclose(ref.cusps, [2.0])
    assert ref.speed[np.searchsorted(ref.s, 2.0)] == 0.0
    assert ref.segment_direction[0] == 1 and ref.segment_direction[-1] == -1
    # Headings stay continuous through the cusp: the robot keeps facing +x.
    assert np.max(np.abs(wrap_angle(ref.heading))) < 0.2
    with_yaw = PathReference(paths.cusp_path(), cfg)
    assert len(with_yaw.cusps) == 1
    assert with_yaw.cusps[0] == pytest.approx(3.0)
    # Without reversing the same path is driven forwards throughout.
    assert len(PathReference(paths.cusp_path(), MpcConfig()).cusps) == 0


def test_local_search_does_not_jump_at_a_self_crossing():
    ref = PathReference(paths.figure_eight(radius=2.0), MpcConfig())
    # At the crossing (the origin) the path passes at s = 0, L/2 and L.
    first = ref.project([0.0, 0.0], s_from=ref.length / 2 - 0.05, ahead=1.0)
    assert first.s == pytest.approx(ref.length / 2, abs=0.1)
    everywhere = ref.project([0.01, 0.0])
    assert everywhere.distance < 0.02


def test_projection_and_signed_cross_track():
    ref = PathReference(paths.straight_line(length=4.0), MpcConfig())
    left = ref.project([1.5, 0.3])
    right = ref.project([1.5, -0.2])
    assert left.s == pytest.approx(1.5) and left.cross_track == pytest.approx(0.3)
    assert right.cross_track == pytest.approx(-0.2) and right.distance == pytest.approx(0.2)


def test_a_dense_path_gives_the_same_projection_and_window_as_a_coarse_one():
    # What a tick computes does not depend on how densely the path was given (its cost is
    # the benchmark's: `benchmark` times 1,000 against 100,000 points).
    cfg = MpcConfig()
    dense = PathReference(paths.sine_path(spacing=14.4 / 100_000), cfg)
    coarse = PathReference(paths.sine_path(spacing=14.4 / 1_000), cfg)
    # Resampled by arc length: the internal size does not depend on the input's density.
    assert abs(len(dense.s) - len(coarse.s)) <= 2
    for point, s_from in (([5.0, 0.5], 5.0), ([1.0, 0.8], 0.5), ([12.0, -0.3], 14.0)):
        a, b = dense.project(point, s_from), coarse.project(point, s_from)
        np.testing.assert_allclose(a.s, b.s, atol=1e-3)
        wa = dense.window(a.s, cfg.horizon, cfg.dt, 0.0, speed=cfg.desired_linear_vel)
        wb = coarse.window(b.s, cfg.horizon, cfg.dt, 0.0, speed=cfg.desired_linear_vel)
        np.testing.assert_allclose(wa.x_ref, wb.x_ref, atol=2e-3)
        # w_ref = v_ref * curvature: the coarse path (1.4 cm spacing) bends a little less.
        np.testing.assert_allclose(wa.u_ref, wb.u_ref, atol=5e-3)


def test_path_is_not_modified():
    xy = paths.square()
    before = xy.copy()
    PathReference(xy, MpcConfig())
    np.testing.assert_array_equal(xy, before)


def test_dense_path_search_finds_the_true_nearest_point():
    cfg = MpcConfig(path_resolution=1e-4)
    ref = PathReference(paths.sine_path(spacing=14.4 / 100_000), cfg)
    assert len(ref.s) > 100_000
    rng = np.random.default_rng(0)
    for _ in range(50):
        s_from = rng.uniform(0.5, ref.length - 1.5)
        i = np.searchsorted(ref.s, s_from)
        p = ref.points[i] + rng.normal(0.0, 0.1, 2)
        fast = ref.project(p, s_from, ahead=1.0)
        # Brute force over the same window.
        lo, hi = np.searchsorted(ref.s, s_from - 0.25) - 1, np.searchsorted(ref.s, s_from + 1.0)
        dense = np.column_stack([np.interp(np.linspace(ref.s[lo], ref.s[hi], 200_000), ref.s,
                                           ref.points[:, k]) for k in range(2)])
        assert fast.distance == pytest.approx(np.min(np.hypot(*(dense - p).T)), abs=1e-4)


def test_start_projection_takes_the_earliest_pass():
    ref = PathReference(paths.circle(), MpcConfig())
    # Just behind the start of a closed loop, i.e. nearer to its end: still the start.
    assert ref.project_start([-0.01, 0.002]).s < 0.05
    fig8 = PathReference(paths.figure_eight(), MpcConfig())
    assert fig8.project_start([0.005, -0.004]).s < 0.05
    # Away from any repeated pass, the nearest point as usual.
    assert ref.project_start([2.0, 2.5]).s == pytest.approx(ref.project([2.0, 2.5]).s, abs=1e-6)
