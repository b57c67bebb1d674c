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
Closed loop in one process with the exact zero-order-hold unicycle.

Each scenario asserts convergence, tracking RMS after convergence, the stop at the end of the
path, and that no bound is ever exceeded by any command.
"""

from functools import cache

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, paths, Status
from mpc_follower.core.closed_loop import run_closed_loop, run_scenario
from mpc_follower.core.config import LEGACY_0_3
from mpc_follower.core.model import wrap_angle
from mpc_follower.core.scenarios import make_scenario, seed_config


@cache
def scenario_run(name):
    """
    Return ``run_scenario`` of the named scenario as given, run once per process.

    The tests only read the result, so the tests that look at the same scenario share one
    run instead of repeating it.
    """
    return run_scenario(make_scenario(name))


def assert_within_bounds(cfg, commands):
    v, w = commands[:, 0], commands[:, 1]
    tol = 1e-9
    assert np.all(np.isfinite(commands))
    assert v.max() <= cfg.max_linear_vel + tol and v.min() >= cfg.v_lower - tol
    assert np.abs(w).max() <= cfg.max_angular_vel + tol
    steps = np.abs(np.diff(np.vstack([[0.0, 0.0], commands]), axis=0))
    moving = np.any(commands != 0.0, axis=1)          # a commanded stop may brake at once
    assert np.all(steps[moving, 0] <= cfg.max_linear_accel * cfg.dt + tol)
    assert np.all(steps[moving, 1] <= cfg.max_angular_accel * cfg.dt + tol)
    if cfg.max_wheel_speed > 0:
        assert np.all(np.abs(v) + np.abs(w) * cfg.wheel_separation / 2
                      <= cfg.max_wheel_speed + tol)


def assert_stopped_at_goal(cfg, result, path):
    assert result.goal_reached
    assert result.statuses[-1] is Status.GOAL_REACHED
    np.testing.assert_array_equal(result.commands[-1], [0.0, 0.0])
    assert np.hypot(*(result.states[-1, :2] - path[-1, :2])) <= cfg.xy_goal_tolerance
    # The final stop itself is within the acceleration bounds: the robot arrives at rest.
    assert abs(result.commands[-2, 0]) <= cfg.max_linear_accel * cfg.dt + 1e-9
    assert abs(result.commands[-2, 1]) <= cfg.max_angular_accel * cfg.dt + 1e-9


@pytest.mark.parametrize('name, converge_by, rms_max, max_after', [
    ('seed', 10.0, 0.005, 0.02),
    ('figure_eight', 1.0, 0.002, 0.005),
    ('square', 1.0, 0.01, 0.05),        # 90 degree corners are cut a little
    ('far_start', 8.0, 0.01, 0.05),
    ('cusp', 1.0, 0.002, 0.01),
])
def test_scenario_converges_tracks_and_stops(name, converge_by, rms_max, max_after):
    sc = make_scenario(name)
    result = scenario_run(name)
    m = result.metrics
    assert m.convergence_time is not None and m.convergence_time <= converge_by
    assert m.cross_track_rms_converged <= rms_max
    settled = result.t[:-1] >= sc.settle_time
    assert np.max(np.abs(result.cross_track[settled])) <= max_after
    assert_within_bounds(sc.config, result.commands)
    assert_stopped_at_goal(sc.config, result, sc.path)
    # It followed the whole path, not a shortcut to its end.
    assert m.distance_travelled >= 0.9 * m.path_length


def test_seed_run_speed_and_figures():
    sc = make_scenario('seed')
    result = scenario_run('seed')
    moving = result.commands[result.t[:-1] > sc.settle_time, 0]
    # Cruises at the desired 0.09 m/s (the sine's curvature is well within the bounds).
    assert np.median(moving) == pytest.approx(0.09, abs=0.005)
    # 17.46 m of path at 0.09 m/s with the slow-down at the end: about 194 s, as in the seed.
    assert 185.0 < result.t[-1] < 200.0


def test_figure_eight_goes_through_the_crossing_without_jumping():
    result = scenario_run('figure_eight')
    # Progress along the path never jumps: the follower's cross-track stays small through the
    # crossing and the robot drives both lobes (its x goes to both +2 and -2).
    assert np.max(np.abs(result.cross_track[result.t[:-1] > 1.0])) < 0.03
    assert result.states[:, 0].max() > 1.9 and result.states[:, 0].min() < -1.9


def test_cusp_is_driven_backwards_and_ends_facing_the_given_way():
    sc = make_scenario('cusp')
    result = scenario_run('cusp')
    v = result.commands[:, 0]
    assert v.max() > 0.3 and v.min() < -0.3
    # Forward first, then backward: the sign changes once.
    signs = np.sign(v[np.abs(v) > 0.05])
    assert np.count_nonzero(np.diff(signs)) == 1
    assert abs(wrap_angle(result.states[-1, 2] - sc.path[-1, 2])) < 0.15


def test_far_start_facing_away_converges():
    result = scenario_run('far_start')
    # It turns around (heading toward the path) instead of driving off.
    assert result.states[:, 1].max() <= 2.5 + 0.3
    assert result.metrics.convergence_time < 8.0


def test_path_of_100000_points_tracks_like_1000():
    cfg = MpcConfig()
    dense = run_closed_loop(cfg, paths.sine_path(spacing=14.4 / 99_999), (0.0, 0.0, 0.8), 60.0)
    coarse = run_closed_loop(cfg, paths.sine_path(spacing=14.4 / 999), (0.0, 0.0, 0.8), 60.0)
    assert dense.goal_reached and coarse.goal_reached
    assert dense.metrics.cross_track_rms == pytest.approx(coarse.metrics.cross_track_rms,
                                                          abs=2e-3)
    assert dense.metrics.cross_track_max < 0.05


def test_wheel_speed_limit_is_never_exceeded():
    cfg = MpcConfig(max_wheel_speed=0.45, wheel_separation=0.4)
    result = run_closed_loop(cfg, paths.figure_eight(), (0.0, 0.0, np.pi / 4), 60.0)
    assert result.goal_reached
    assert_within_bounds(cfg, result.commands)
    assert result.metrics.cross_track_rms < 0.02


def test_tight_acceleration_bounds_are_respected():
    cfg = MpcConfig(max_linear_accel=0.3, max_angular_accel=0.8)
    result = run_closed_loop(cfg, paths.square(), (0.0, 0.0, 0.0), 90.0)
    assert result.goal_reached
    assert_within_bounds(cfg, result.commands)


@pytest.mark.parametrize('max_angular_vel', [0.7, 1.0])
@pytest.mark.parametrize('shape', ['square', 'zigzag'])
def test_sharp_corners_with_a_low_turn_rate_do_not_stall(shape, max_angular_vel):
    # Slow turning makes the robot stop short of a corner; a window anchored at its nearest
    # point alone then had staying put as its optimum, for good (a square with
    # max_angular_vel 1.0 was still at its first corner after 90 s).
    path = paths.square() if shape == 'square' else np.array(
        [[0, 0], [1, 0], [1, 1], [0, 1], [0, 2], [1.5, 2], [0.2, 2.3]], dtype=float)
    cfg = MpcConfig(max_angular_vel=max_angular_vel)
    result = run_closed_loop(cfg, path, (0.0, 0.0, 0.0), 90.0)
    assert result.goal_reached
    assert result.t[-1] < 60.0
    assert_within_bounds(cfg, result.commands)


def test_plant_mismatch_actuator_lag_and_noise_still_tracks():
    from mpc_follower.core.model import exact_step
    rng = np.random.default_rng(5)
    state = {'u': np.zeros(2)}

    def lagged_noisy(x, u, dt):
        state['u'] = state['u'] + (1 - np.exp(-dt / 0.1)) * (u - state['u'])
        return exact_step(x, state['u'], dt) + rng.normal(0, [0.002, 0.002, 0.002])

    cfg = MpcConfig()
    result = run_closed_loop(cfg, paths.figure_eight(), (0.0, 0.0, np.pi / 4), 60.0,
                             plant=lagged_noisy)
    assert result.goal_reached
    assert result.metrics.cross_track_rms < 0.05


def test_linearization_about_the_reference_fails_where_ours_converges():
    from mpc_follower.core.reference_linearized import ReferenceLinearizedMpc
    sc = make_scenario('far_start')
    ours = scenario_run('far_start')
    # The seed's method as it was: no turn in place first (that alone rescues it here).
    legacy = sc.config.replace(**LEGACY_0_3)
    seed = run_scenario(sc, config=legacy, solver=ReferenceLinearizedMpc(legacy))
    assert ours.goal_reached and ours.metrics.convergence_time < 8.0
    # Linearized about the reference only, the robot stays metres away for good.
    assert not seed.goal_reached
    assert np.min(np.abs(seed.cross_track[len(seed.cross_track) // 2:])) > 1.0
    # On the path, both track: the seed's own scenario converges with either.
    on_path = run_scenario(make_scenario('seed'), solver=ReferenceLinearizedMpc(seed_config()))
    assert on_path.goal_reached and on_path.metrics.cross_track_rms_converged < 0.01


@pytest.mark.parametrize('horizon', [20, 60, 100])
def test_noisy_start_on_a_self_crossing_closed_path_drives_the_whole_path(horizon):
    # Start, crossing and end of the figure-eight are all at the origin: a centimetre of
    # odometry noise must not start the robot mid-lap or at its goal.
    cfg = MpcConfig(horizon=horizon)
    path = paths.figure_eight()
    rng = np.random.default_rng(horizon)
    for _ in range(5):
        start = np.array([0.0, 0.0, np.pi / 4]) + rng.normal(0.0, [0.01, 0.01, 0.02])
        result = run_closed_loop(cfg, path, start, 60.0)
        assert result.goal_reached
        assert result.metrics.distance_travelled > 0.95 * result.metrics.path_length
        assert result.metrics.cross_track_rms < 0.01


@pytest.mark.parametrize('start', [(0.0, 0.2, 0.0), (0.0, 0.45, -0.5), (-0.3, 0.1, 0.0)])
def test_start_near_the_closing_edge_of_a_closed_path_drives_the_whole_lap(start):
    # The square's last edge ends at its start: a robot a little way up that edge is nearer
    # to the end of the path than to its start, but it has not driven the lap yet.
    result = run_closed_loop(MpcConfig(), paths.square(), start, 60.0)
    assert result.goal_reached
    assert result.metrics.distance_travelled > 0.95 * result.metrics.path_length
