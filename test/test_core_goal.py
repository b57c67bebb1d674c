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

"""The goal heading: reach the goal position, turn in place to the heading, then stop."""

import itertools
import math

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, PathFollower, paths, Status
from mpc_follower.core.closed_loop import run_closed_loop
from mpc_follower.core.model import exact_step, wrap_angle
from mpc_follower.core.reference import PathReference

AT_REST = 0.01          # |v| (m/s) and |w| (rad/s) at the end
TOLERANCE = 1e-9        # float noise on the bounds


def _final_heading(path, cfg):
    """Return the heading the robot drives with at the path's end (rad)."""
    return float(PathReference(path, cfg).heading[-1])


def _run(path, start, offset, cfg=MpcConfig(), duration=80.0):
    goal_yaw = _final_heading(path, cfg) + offset
    return run_closed_loop(cfg, path, start, duration, goal_yaw=goal_yaw), goal_yaw


def _phases(statuses):
    """Return the statuses with repeats collapsed: ok, ok, x, x -> ok, x."""
    return [str(s) for s, _ in itertools.groupby(statuses)]


CASES = [('straight_line', paths.straight_line(length=4.0), (0.0, 0.0, 0.0)),
         ('figure_eight', paths.figure_eight(), (0.0, 0.0, math.pi / 4.0))]


@pytest.mark.parametrize('offset', [1.2, -2.5, math.pi - 0.1])
@pytest.mark.parametrize('name,path,start', CASES, ids=[c[0] for c in CASES])
def test_turns_in_place_to_the_goal_heading_then_reports_the_goal(name, path, start, offset):
    cfg = MpcConfig()
    r, goal_yaw = _run(path, start, offset, cfg)
    assert r.goal_reached and r.statuses[-1] is Status.GOAL_REACHED
    # ok ... -> rotating_to_goal ... -> goal_reached: no return to following the path.
    assert _phases(r.statuses) == ['ok', 'rotating_to_goal', 'goal_reached']
    goal = np.asarray(path)[-1, :2]
    end = r.states[-1]
    assert abs(wrap_angle(goal_yaw - end[2])) <= cfg.yaw_goal_tolerance
    assert math.hypot(*(end[:2] - goal)) <= cfg.xy_goal_tolerance
    # No overshoot past the goal beyond xy_goal_tolerance, along the path's final direction,
    # over the final approach (from the last time the robot was 0.5 m from the goal).
    heading = _final_heading(path, cfg)
    far = np.flatnonzero(np.hypot(*(r.states[:, :2] - goal).T) > 0.5)
    approach = r.states[far[-1]:, :2] - goal
    assert np.max(approach @ [math.cos(heading), math.sin(heading)]) <= cfg.xy_goal_tolerance
    # At rest at the end, and every command within the speed and acceleration bounds.
    v, w = r.commands[-1]
    assert abs(v) < AT_REST and abs(w) < AT_REST
    dv, dw = cfg.input_steps
    steps = np.diff(np.vstack([[0.0, 0.0], r.commands]), axis=0)
    assert np.all(np.abs(r.commands[:, 1]) <= cfg.max_angular_vel + TOLERANCE)
    assert np.all(np.abs(steps[:, 0]) <= dv + TOLERANCE)
    assert np.all(np.abs(steps[:, 1]) <= dw + TOLERANCE)
    # While turning: v = 0 after braking, the turn the shortest way (never more than pi, in
    # the offset's direction) and never past the heading by more than the tolerance.
    rotating = np.array([s is Status.ROTATING_TO_GOAL for s in r.statuses])
    first = int(np.argmax(rotating))
    assert np.all(r.commands[rotating][1:, 0] == 0.0)
    turned = r.states[-1, 2] - r.states[first, 2]
    assert math.copysign(1.0, turned) == math.copysign(1.0, offset)
    assert abs(turned) < math.pi
    error = goal_yaw - r.states[first:, 2]
    error = error - error[0] + wrap_angle(error[0])      # unwrapped, from the first turn tick
    assert np.all(error * math.copysign(1.0, offset) >= -cfg.yaw_goal_tolerance)


def test_a_cusp_path_with_a_goal_heading():
    cfg = MpcConfig(allow_reversing=True)
    r, goal_yaw = _run(paths.cusp_path(), (0.0, 0.0, 0.0), 1.2, cfg, duration=60.0)
    assert r.goal_reached
    assert _phases(r.statuses) == ['ok', 'rotating_to_goal', 'goal_reached']
    assert abs(wrap_angle(goal_yaw - r.states[-1, 2])) <= cfg.yaw_goal_tolerance
    assert math.hypot(*(r.states[-1, :2] - paths.cusp_path()[-1, :2])) <= cfg.xy_goal_tolerance
    assert np.all(np.abs(r.commands[-1]) < AT_REST)


def test_no_goal_heading_never_turns_at_the_goal():
    """An (M, 3) path without goal_yaw: the last yaw is not a goal heading (the caller says)."""
    path = paths.straight_line(length=2.0)
    path3 = np.column_stack([path, np.full(len(path), 1.2)])
    f = PathFollower()
    f.set_path(path3)
    assert f.goal_yaw is None
    r = run_closed_loop(MpcConfig(), path3, (0.0, 0.0, 0.0), 30.0)
    assert r.goal_reached and _phases(r.statuses) == ['ok', 'goal_reached']
    assert abs(r.states[-1, 2]) < 0.1


def _drive_to_the_turn(f, x, ticks=400):
    """Drive ``f`` from ``x`` with the exact plant until it turns to the goal heading."""
    for _ in range(ticks):
        cmd = f.compute(x)
        if cmd.status is Status.ROTATING_TO_GOAL:
            return cmd, x
        x = exact_step(x, cmd.u, f.config.dt)
    raise AssertionError('never turned to the goal heading')


def test_the_goal_position_stays_reached_while_turning_and_a_new_path_resets_it():
    cfg = MpcConfig()
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=2.0), goal_yaw=1.2)
    cmd, x = _drive_to_the_turn(f, np.array([0.0, 0.0, 0.0]))
    assert not Status.is_stop(cmd.status) and cmd.v >= 0.0 and cmd.w > 0.0
    assert cmd.predicted.shape == (cfg.horizon + 1, 3)
    assert np.allclose(cmd.predicted[:, :2], x[:2], atol=cfg.max_linear_accel * cfg.dt ** 2)
    assert np.all(np.diff(cmd.predicted[:, 2]) >= 0.0)   # the plan turns toward the heading
    # Pushed off the goal position (beyond the tolerance), it keeps turning: the position
    # check is latched, so it cannot oscillate between position and heading.
    pushed = x + [0.1, 0.0, 0.0]
    assert f.compute(pushed).status is Status.ROTATING_TO_GOAL
    assert not f.goal_reached
    # Turned to the heading: the goal, and it stays reached.
    cmd = f.compute(pushed)
    for _ in range(200):
        if cmd.status is Status.GOAL_REACHED:
            break
        pushed = pushed + [0.0, 0.0, cmd.w * cfg.dt]
        cmd = f.compute(pushed)
    assert cmd.status is Status.GOAL_REACHED and (cmd.v, cmd.w) == (0.0, 0.0)
    assert f.compute(pushed - [1.0, 0.0, 0.0]).status is Status.GOAL_REACHED
    # A new path starts over (its goal heading with it).
    f.set_path(paths.straight_line(length=4.0), goal_yaw=-0.5)
    assert f.compute(pushed).status is Status.OK and f.goal_yaw == -0.5


def test_set_path_refuses_a_bad_goal_heading_and_keeps_the_old_path():
    f = PathFollower()
    f.set_path(paths.straight_line(length=2.0), goal_yaw=0.5 + 2.0 * math.pi)
    assert f.goal_yaw == pytest.approx(0.5)
    for bad in (math.nan, math.inf, 'north', [1.0, 2.0]):
        with pytest.raises(ValueError, match='goal_yaw'):
            f.set_path(paths.straight_line(length=3.0), goal_yaw=bad)
    assert f.goal_yaw == pytest.approx(0.5) and f.reference_path.length == pytest.approx(2.0)
    f.clear_path()
    assert f.goal_yaw is None


def test_yaw_goal_tolerance_is_validated():
    assert MpcConfig().yaw_goal_tolerance == 0.25
    for bad in (0.0, -0.1, 4.0, math.nan):
        with pytest.raises(ValueError, match='yaw_goal_tolerance'):
            MpcConfig(yaw_goal_tolerance=bad)
