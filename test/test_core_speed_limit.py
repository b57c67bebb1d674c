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

"""The speed limit hook for the obstacle check: compute(..., speed_limit=v)."""

import math

import numpy as np
import pytest

from mpc_follower.core import LinearMpc, MpcConfig, MpcProblem, PathFollower, paths, Status
from mpc_follower.core.closed_loop import run_closed_loop
from mpc_follower.core.collision import CollisionChecker, CollisionConfig
from mpc_follower.core.model import exact_step

TOLERANCE = 1e-6


def _steps(commands):
    """Return each command's change from the one before (the first from rest)."""
    return np.diff(np.vstack([[0.0, 0.0], commands]), axis=0)


def _cruise(cfg, ticks):
    """Drive a straight 10 m line from the origin for ``ticks``; return follower, pose, cmd."""
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=10.0))
    x = np.array([0.0, 0.0, 0.0])
    cmd = f.compute(x)
    for _ in range(ticks):
        x = exact_step(x, cmd.u, cfg.dt)
        cmd = f.compute(x)
    return f, x, cmd


def test_a_constant_limit_bounds_v_and_the_figure_eight_still_converges():
    cfg = MpcConfig()
    r = run_closed_loop(cfg, paths.figure_eight(), (0.0, 0.0, math.pi / 4.0), 120.0,
                        speed_limit=lambda t, x: 0.2)
    assert r.goal_reached
    assert np.all(np.abs(r.commands[:, 0]) <= 0.2 + TOLERANCE)
    assert np.abs(r.commands[:, 0]).max() > 0.19          # it drives at the limit
    assert np.all(np.abs(_steps(r.commands)[:, 0]) <= cfg.input_steps[0] + TOLERANCE)
    assert r.cross_track_rms_after(3.0) < 0.01
    assert np.abs(r.cross_track[r.t[:-1] >= 3.0]).max() < 0.02


def test_reversing_is_limited_in_both_directions():
    cfg = MpcConfig(allow_reversing=True)
    r = run_closed_loop(cfg, paths.cusp_path(), (0.0, 0.0, 0.0), 90.0,
                        speed_limit=lambda t, x: 0.2)
    assert r.goal_reached
    v = r.commands[:, 0]
    assert v.min() < -0.15 and v.max() > 0.15
    assert np.all(np.abs(v) <= 0.2 + TOLERANCE)


def _limit_schedule(t):
    """0.5 m/s, then down to 0 at 0.5 m/s^2 (within the accel bound), 0 for 2 s, then none."""
    if t < 3.0:
        return 0.5
    if t < 4.0:
        return max(0.5 - 0.5 * (t - 3.0), 0.0)
    if t < 6.0:
        return 0.0
    return None


def test_a_limit_falling_within_the_accel_bound_is_followed_then_lifted():
    cfg = MpcConfig()
    r = run_closed_loop(cfg, paths.straight_line(length=10.0), (0.0, 0.0, 0.0), 60.0,
                        speed_limit=lambda t, x: _limit_schedule(t))
    t = r.t[:-1]
    v = r.commands[:, 0]
    limits = np.array([_limit_schedule(tk) if _limit_schedule(tk) is not None else np.inf
                       for tk in t])
    assert np.all(np.abs(v) <= limits + TOLERANCE)
    assert np.all(np.abs(_steps(r.commands)) <= np.array(cfg.input_steps) + TOLERANCE)
    assert v[(t > 2.5) & (t < 3.0)].min() > 0.49          # at 0.5 m/s when the drop starts
    statuses = np.array([str(s) for s in r.statuses])
    assert set(statuses[(t >= 4.0) & (t < 6.0)]) == {'blocked'}
    assert np.all(v[(t >= 4.0) & (t < 6.0)] == 0.0)
    assert np.all(r.commands[(t >= 4.0) & (t < 6.0), 1] == 0.0)
    # Lifted: it speeds up within the accel bound and finishes the path.
    assert v[(t > 7.0) & (t < 12.0)].max() > 0.49
    assert r.goal_reached and r.statuses[-1] is Status.GOAL_REACHED
    assert abs(r.states[-1, 0] - 10.0) <= cfg.xy_goal_tolerance


@pytest.mark.parametrize('limit', [0.0, 0.2])
def test_a_limit_below_what_braking_can_reach_wins_at_once(limit):
    """Emergency braking: the limit wins over the acceleration bound."""
    cfg = MpcConfig()
    f, x, cmd = _cruise(cfg, 60)                          # 3 s: at 0.5 m/s
    assert cmd.v > 0.49
    cmd = f.compute(exact_step(x, cmd.u, cfg.dt), speed_limit=limit)
    assert cmd.v == pytest.approx(limit, abs=1e-12)
    if limit == 0.0:
        assert (cmd.w, cmd.status) == (0.0, Status.BLOCKED) and Status.is_stop(cmd.status)
        assert cmd.predicted.shape == (0, 3) and f.predicted.shape == (0, 3)
    else:
        assert cmd.status is Status.OK


@pytest.mark.parametrize('bad', [math.nan, -1.0, 1e-4])
def test_an_unknown_or_tiny_limit_blocks(bad):
    f = PathFollower()
    f.set_path(paths.straight_line(length=10.0))
    cmd = f.compute([0.0, 0.0, 0.0], speed_limit=bad)
    assert (cmd.v, cmd.w, cmd.status) == (0.0, 0.0, Status.BLOCKED)
    assert f.compute([0.0, 0.0, 0.0]).status is Status.OK


def test_no_limit_and_an_infinite_one_change_nothing():
    cfg = MpcConfig()
    path, start = paths.figure_eight(), (0.0, 0.0, math.pi / 4.0)
    plain = run_closed_loop(cfg, path, start, 8.0)
    for limit in (None, math.inf, 2.0 * cfg.max_linear_vel):
        r = run_closed_loop(cfg, path, start, 8.0, speed_limit=lambda t, x: limit)
        assert np.array_equal(r.commands, plain.commands)
        assert r.statuses == plain.statuses


def test_blocked_while_turning_to_the_goal_heading_stops_the_turn():
    cfg = MpcConfig()
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=1.0), goal_yaw=1.5)
    x = np.array([0.0, 0.0, 0.0])
    cmd = f.compute(x)
    while cmd.status is not Status.ROTATING_TO_GOAL:
        x = exact_step(x, cmd.u, cfg.dt)
        cmd = f.compute(x)
    x = exact_step(x, cmd.u, cfg.dt)
    cmd = f.compute(x, speed_limit=0.0)
    assert (cmd.v, cmd.w, cmd.status) == (0.0, 0.0, Status.BLOCKED)
    cmd = f.compute(x)
    assert cmd.status is Status.ROTATING_TO_GOAL
    assert 0.0 < cmd.w <= cfg.input_steps[1] + TOLERANCE    # from rest, within the bound


def test_reference_ahead_is_the_path_from_the_progress_on():
    f = PathFollower()
    assert f.reference_ahead(2.0).shape == (0, 3)
    f.set_path(paths.straight_line(length=5.0, heading=0.5))
    f.compute([0.0, 0.0, 0.5])
    x = np.array([1.0 * math.cos(0.5), 1.0 * math.sin(0.5), 0.5])
    f.compute(x)
    ahead = f.reference_ahead(2.0)
    assert ahead[0, :2] == pytest.approx(x[:2], abs=1e-6)
    arc = np.hypot(*np.diff(ahead[:, :2], axis=0).T)
    assert arc.sum() == pytest.approx(2.0, abs=1e-9)
    assert np.all(arc <= f.reference_path.resolution + 1e-9)
    assert ahead[:, 2] == pytest.approx(np.full(len(ahead), 0.5))
    end = f.reference_ahead(100.0)
    assert end[-1, :2] == pytest.approx(f.reference_path.end_point)
    # Reversing: the poses face the way the robot drives (backwards along the path).
    f = PathFollower(MpcConfig(allow_reversing=True))
    f.set_path(paths.cusp_path())
    f.compute([3.0, 0.0, 0.0])
    back = f.reference_ahead(0.5)
    assert back[-1, 0] < 3.0 and np.all(np.cos(back[1:, 2]) > 0.5)


def test_the_obstacle_checks_limit_stops_short_of_a_point_then_the_path_is_finished():
    """The node's loop in-process: a scan point on the path, removed once the robot waits."""
    cfg = MpcConfig()
    col = CollisionConfig()
    checker = CollisionChecker(col)
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=6.0))
    obstacle = np.array([[3.0, 0.0]])
    x = np.array([0.0, 0.0, 0.0])
    v_last, blocked_ticks, gaps, statuses = 0.0, 0, [], []
    for _ in range(1200):
        points = obstacle if blocked_ticks < 40 else np.zeros((0, 2))
        plan = f.predicted
        predicted = np.vstack([x, plan[1:]]) if len(plan) else x[None, :]
        check = checker.check(points, predicted, f.reference_ahead(3.0), speed=v_last,
                              max_linear_accel=cfg.max_linear_accel, scan_period=0.1,
                              tick_period=cfg.dt)
        cmd = f.compute(x, speed_limit=check.allowed_speed)
        statuses.append(cmd.status)
        blocked_ticks += cmd.status is Status.BLOCKED
        assert abs(cmd.v) <= check.allowed_speed + TOLERANCE
        x = exact_step(x, cmd.u, cfg.dt)
        v_last = cmd.v
        if len(points):
            gaps.append(math.hypot(*(x[:2] - obstacle[0])) - col.robot_radius)
        if cmd.status is Status.GOAL_REACHED:
            break
    assert blocked_ticks >= 40
    # It came to rest before coming within collision_margin of the point.
    assert min(gaps) >= col.collision_margin - 1e-6
    assert min(gaps) <= col.collision_margin + 0.1        # and not far short of it
    assert f.goal_reached and abs(x[0] - 6.0) <= cfg.xy_goal_tolerance


def test_the_qp_bounds_v_at_every_step_of_the_horizon():
    """The limit is a constraint of the QP, not a clamp of its answer (u_prev within a step)."""
    cfg = MpcConfig()
    f, x, cmd = _cruise(cfg, 40)
    x = exact_step(x, cmd.u, cfg.dt)
    mpc = LinearMpc(cfg)
    window = f.reference_path.window(cmd.progress, cfg.horizon, cfg.dt, float(x[2]))
    problem = MpcProblem(x0=x, x_ref=window.x_ref, u_ref=window.u_ref, u_prev=cmd.u,
                         v_limit=0.46)
    sol = mpc.solve(problem)
    assert sol.ok
    assert np.all(np.abs(sol.u[:, 0]) <= 0.46 + TOLERANCE)
    assert sol.u[:, 0].max() > 0.45
    # The prediction is the plan's (no clamp after the solve moved it off the QP's states).
    rolled = [x]
    for u in sol.u:
        rolled.append(exact_step(rolled[-1], u, cfg.dt))
    assert np.allclose(sol.x, rolled, atol=1e-3)
    # The unscaled QP states the bound: v's box rows are +-0.46 less the nominal.
    p, q, a, lo, hi, x_nom, u_nom = mpc.qp(problem)
    box_v = mpc.layout.rows['box'].index()[:, 0]
    assert hi[box_v] == pytest.approx(0.46 - u_nom[:, 0])
    assert lo[box_v] == pytest.approx(np.maximum(-0.46, cfg.v_lower) - u_nom[:, 0])
