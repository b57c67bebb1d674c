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
Never a silent stall: the goal at rest, the goal passed and re-approached, no progress told.

Closed loop on ``core.sim`` (odometry's pose and twist each tick, on sim time): the ideal
base, a heavier one that brakes at 0.5 m/s^2 while the controller plans 1.0, late ticks (the
controller at 14 Hz while it plans at 20) and both. Print the figures of every case with::

    python test/test_core_stall.py
"""

import math
import sys

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, PathFollower, paths, Phase, Status
from mpc_follower.core.metrics import tracking_metrics
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams, UnicycleSim

HEAVY = SimParams(max_linear_accel=0.5)
PLANTS = {'heavy': (HEAVY, 20.0), 'late': (SimParams(), 14.0), 'heavy_late': (HEAVY, 14.0)}
SCENARIOS = ('figure_eight', 'square', 'far_start', 'cusp', 'seed')
ZERO = 1e-3          # |v| (m/s) and |w| (rad/s) of a zero command
AFTER_GOAL = 2.0     # s run on after the goal is reported (the robot must stay there)


def drive(cfg, path, start, sim, rate, duration, goal_yaw=None):
    """
    Run the follower at ``rate`` Hz on a ``UnicycleSim`` for ``duration`` s of sim time.

    Returns per tick: times, true states (K, 3) and twists (K, 2), commands (K, 2), and the
    Commands; the run goes on AFTER_GOAL s after the goal is reported.
    """
    f = PathFollower(cfg)
    f.set_path(path, goal_yaw=goal_yaw)
    robot = UnicycleSim(sim, start)
    h = 1.0 / rate
    t_s, states, twists, cmds = [], [], [], []
    end = duration
    for k in range(int(round(duration * rate))):
        t = k * h
        if t > end:
            break
        odom = robot.measure()
        cmd = f.compute(odom.pose, twist=odom.twist, stamp=t, now=t)
        t_s.append(t)
        states.append(robot.state.pose.copy())
        twists.append(robot.state.twist.copy())
        cmds.append(cmd)
        if cmd.status is Status.GOAL_REACHED and end == duration:
            end = t + AFTER_GOAL
        robot.step(cmd.u, h)
    return np.array(t_s), np.array(states), np.array(twists), cmds


def silent_stall(t, cmds):
    """Return the longest time (s) of status ok with a zero command, and when it began."""
    longest, begun, since = 0.0, None, None
    for tk, c in zip(t, cmds):
        if c.status is Status.OK and abs(c.v) <= ZERO and abs(c.w) <= ZERO:
            since = tk if since is None else since
            if tk - since > longest:
                longest, begun = tk - since, since
        else:
            since = None
    return longest, begun


def figures(name, plant):
    """Return the case's figures: cross-track RMS, final distance, final status, ..."""
    sc = make_scenario(name)
    sim, rate = PLANTS[plant] if plant in PLANTS else (SimParams(), 20.0)
    t, states, twists, cmds = drive(sc.config, sc.path, sc.start, sim, rate, sc.duration)
    m = tracking_metrics(t, states, sc.path, goal_tolerance=sc.config.xy_goal_tolerance)
    goal = np.asarray(sc.path)[-1, :2]
    first_goal = next((i for i, c in enumerate(cmds) if c.status is Status.GOAL_REACHED), None)
    return {'rms': m.cross_track_rms, 'final': float(np.hypot(*(states[-1, :2] - goal))),
            'status': str(cmds[-1].status), 'stall': silent_stall(t, cmds)[0],
            'goal_t': t[first_goal] if first_goal is not None else math.nan,
            'v_at_goal': abs(twists[first_goal, 0]) if first_goal is not None else math.nan,
            're_approach': sum(c.phase is Phase.RE_APPROACH for c in cmds) / rate,
            'cfg': sc.config}


@pytest.mark.parametrize('plant', sorted(PLANTS))
@pytest.mark.parametrize('name', SCENARIOS)
def test_no_silent_stall_and_the_goal_at_rest(name, plant):
    got = figures(name, plant)
    cfg = got['cfg']
    # Never ok with a zero command for over a second short of the goal.
    assert got['stall'] <= 1.0, got
    assert got['status'] == 'goal_reached', got
    # The goal is reported at rest, and the robot stays within the tolerance.
    assert got['v_at_goal'] <= cfg.trans_stopped_velocity, got
    assert got['final'] <= cfg.xy_goal_tolerance, got


def test_the_heavy_base_passes_the_goal_and_comes_back_to_it():
    sc = make_scenario('square')
    t, states, twists, cmds = drive(sc.config, sc.path, sc.start, HEAVY, 20.0, sc.duration)
    phases = [c.phase for c in cmds]
    assert Phase.RE_APPROACH in phases
    i = phases.index(Phase.RE_APPROACH)
    goal = np.asarray(sc.path)[-1, :2]
    # It re-approached from beyond the tolerance, turning in place to the goal first.
    assert np.hypot(*(states[i, :2] - goal)) > sc.config.xy_goal_tolerance
    turned = [c for c in cmds[i:] if c.phase is Phase.RE_APPROACH and abs(c.w) > 0.1]
    assert turned and all(c.v >= 0.0 for c in cmds)
    assert cmds[-1].status is Status.GOAL_REACHED


def test_with_reversing_allowed_it_backs_up_to_a_passed_goal():
    cfg = MpcConfig(allow_reversing=True)
    path = paths.straight_line(length=4.0)
    t, states, twists, cmds = drive(cfg, path, (0.0, 0.0, 0.0), HEAVY, 20.0, 40.0)
    back = [c for c in cmds if c.phase is Phase.RE_APPROACH]
    assert back and min(c.v for c in back) < -0.01
    # Backing straight up: no turn in place.
    assert max(abs(c.w) for c in back) < 0.1
    assert cmds[-1].status is Status.GOAL_REACHED
    assert np.hypot(*(states[-1, :2] - np.asarray(path)[-1, :2])) <= cfg.xy_goal_tolerance


def test_the_goal_heading_turn_starts_at_rest():
    sc = make_scenario('square')
    t, states, twists, cmds = drive(sc.config, sc.path, sc.start, HEAVY, 20.0, sc.duration,
                                    goal_yaw=1.0)
    turning = [i for i, c in enumerate(cmds) if c.status is Status.ROTATING_TO_GOAL]
    assert turning and cmds[-1].status is Status.GOAL_REACHED
    assert abs(twists[turning[0], 0]) <= sc.config.trans_stopped_velocity


class _Stuck(UnicycleSim):
    """A base whose wheels spin in place: it never moves, its odometry says so."""

    def step(self, cmd, dt):
        return super().step((0.0, 0.0), dt)


@pytest.mark.parametrize('where', ['mid_path', 'near_goal'])
def test_a_robot_that_cannot_move_stops_with_no_progress_and_says_why(where):
    cfg = MpcConfig()
    path = paths.straight_line(length=4.0)
    start = (0.0, 0.0, 0.0) if where == 'mid_path' else (3.8, 0.0, 0.0)
    f = PathFollower(cfg)
    f.set_path(path)
    robot = _Stuck(SimParams(), start)
    seen = []
    for k in range(int(40.0 * cfg.controller_frequency)):
        t = k * cfg.dt
        odom = robot.measure()
        cmd = f.compute(odom.pose, twist=odom.twist, now=t)
        seen.append((t, cmd))
        robot.step(cmd.u, cfg.dt)
    stopped = [(t, c) for t, c in seen if c.status is Status.NO_PROGRESS]
    assert stopped, [c.status for _, c in seen[-3:]]
    t0, first = stopped[0]
    # After the allowance (near the goal: a re-approach first, with its own allowance).
    allowance = cfg.movement_time_allowance
    assert allowance <= t0 <= (1 if where == 'mid_path' else 2) * allowance + 1.0
    assert 'movement_time_allowance' in first.reason
    assert (first.v, first.w) == (0.0, 0.0) and first.phase is Phase.STOPPED
    # Latched, with its reason, until a new path.
    assert all(c.status is Status.NO_PROGRESS and c.reason for _, c in seen[len(seen) - 5:])
    if where == 'near_goal':
        assert 're-approach' in first.reason
        assert any(c.status is Status.RE_APPROACHING for _, c in seen)
    f.set_path(path)
    assert f.compute(robot.measure().pose, now=41.0).status is not Status.NO_PROGRESS


def test_the_watch_off_never_stops_for_no_progress():
    cfg = MpcConfig(movement_time_allowance=0.0)
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=4.0))
    statuses = {f.compute((0.0, 0.0, 0.0), twist=(0.0, 0.0)).status for _ in range(400)}
    assert Status.NO_PROGRESS not in statuses


def test_odometry_still_moving_delays_the_goal_and_no_twist_keeps_the_old_check():
    cfg = MpcConfig()
    path = paths.straight_line(length=2.0)
    at_goal = np.array([2.0, 0.0, 0.0])
    for twist, reached in (((0.1, 0.0), False), ((0.0, 0.3), False), ((0.0, 0.0), True),
                           (None, True), ((math.nan, math.nan), True)):
        f = PathFollower(cfg)
        f.set_path(path)
        kwargs = {} if twist is None else {'twist': twist}
        cmd = f.compute(at_goal, last_command=(0.0, 0.0), **kwargs)
        assert (cmd.status is Status.GOAL_REACHED) is reached, twist


@pytest.mark.parametrize('changes', [{'trans_stopped_velocity': 0.0},
                                     {'rot_stopped_velocity': -1.0},
                                     {'required_movement_radius': 0.0},
                                     {'movement_time_allowance': -1.0}])
def test_the_new_fields_are_validated(changes):
    with pytest.raises(ValueError, match=next(iter(changes))):
        MpcConfig(**changes)


def main() -> int:
    """Print the figures of every case (ideal, heavy, late, heavy_late)."""
    print(f'{"scenario":13} {"plant":10} {"rms mm":>8} {"final mm":>9} {"status":13} '
          f'{"goal s":>7} {"re-appr s":>9} {"ok+0 s":>7}')
    for name in SCENARIOS:
        for plant in ['ideal'] + sorted(PLANTS):
            g = figures(name, plant)
            print(f'{name:13} {plant:10} {1e3 * g["rms"]:8.2f} {1e3 * g["final"]:9.1f} '
                  f'{g["status"]:13} {g["goal_t"]:7.2f} {g["re_approach"]:9.2f} '
                  f'{g["stall"]:7.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
