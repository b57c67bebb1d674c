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

"""The follower's phases: the transition table, and the phases a run goes through."""

import itertools
import math

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, PathFollower, paths, Phase, Status
from mpc_follower.core.model import exact_step
from mpc_follower.core.phases import PhaseMachine, Situation

CFG = MpcConfig()
TOL = CFG.xy_goal_tolerance
# Within the goal position's tolerance, level with the goal and slow: the position is reached.
AT_GOAL = {'near_end': True, 'to_goal': 0.5 * TOL, 'level_with_goal': True, 'slow': True}


def test_each_row_of_the_table():
    m = PhaseMachine(CFG)
    d = m.step(Situation(pose_valid=False))
    assert (d.phase, d.status) == (Phase.STOPPED, Status.INVALID_POSE)
    assert m.step(Situation(has_path=False)).status is Status.NO_PATH
    assert m.step(Situation(blocked=True)).status is Status.BLOCKED
    assert m.step(Situation()).phase is Phase.TRACKING
    assert m.step(Situation(near_end=True, to_goal=0.9 * TOL)).phase is Phase.APPROACH
    assert not m.goal and not m.at_goal
    # The goal position without a goal heading: the goal, latched whatever comes after.
    assert m.step(Situation(**AT_GOAL)).status is Status.GOAL_REACHED
    for later in (Situation(), Situation(blocked=True)):
        assert m.step(later).phase is Phase.GOAL_REACHED
    # An invalid pose or no path still stops for its own reason.
    assert m.step(Situation(has_path=False)).status is Status.NO_PATH


def test_goal_heading_rotates_then_reaches_and_blocked_wins_over_rotating():
    m = PhaseMachine(CFG)
    d = m.step(Situation(**AT_GOAL, heading_error=1.0))
    assert (d.phase, d.status) == (Phase.ROTATE_TO_GOAL, Status.ROTATING_TO_GOAL) and m.at_goal
    # Latched: away from the goal position it keeps turning; a ~0 speed limit stops it.
    assert m.step(Situation(heading_error=1.0)).phase is Phase.ROTATE_TO_GOAL
    assert m.step(Situation(blocked=True, heading_error=1.0)).status is Status.BLOCKED
    # Within a quarter of the heading tolerance and slow: reached.
    e = 0.2 * CFG.yaw_goal_tolerance
    assert m.step(Situation(heading_error=e, slow=True)).phase is Phase.GOAL_REACHED


def test_near_the_rim_the_goal_counts_after_two_seconds_and_not_while_fast():
    m = PhaseMachine(CFG)
    rim = Situation(near_end=True, to_goal=0.9 * TOL, level_with_goal=True, slow=False)
    ticks = [m.step(rim).phase for _ in range(int(2.0 * CFG.controller_frequency))]
    assert ticks[:-1] == [Phase.APPROACH] * (len(ticks) - 1)
    assert ticks[-1] is Phase.GOAL_REACHED
    # Short of level with the goal on the rim of the circle: never counted.
    m.reset()
    short = Situation(near_end=True, to_goal=0.9 * TOL, level_with_goal=False, slow=True)
    assert all(m.step(short).phase is Phase.APPROACH for _ in range(200))


def _phases(cfg, path, start, goal_yaw=None, ticks=2000):
    f = PathFollower(cfg)
    f.set_path(path, goal_yaw=goal_yaw)
    x = np.asarray(start, dtype=float)
    seen = []
    for _ in range(ticks):
        cmd = f.compute(x)
        seen.append((cmd.phase, cmd.status))
        if cmd.status is Status.GOAL_REACHED:
            break
        x = exact_step(x, cmd.u, cfg.dt)
    return [k for k, _ in itertools.groupby(seen)], f


@pytest.mark.parametrize('goal_yaw', [None, 2.0])
def test_a_run_goes_through_the_phases_in_order(goal_yaw):
    path = paths.straight_line(length=3.0)
    phases, f = _phases(CFG, path, (0.0, 0.1, 0.0), goal_yaw)
    assert f.goal_reached
    names = [p for p, _ in itertools.groupby(p for p, _ in phases)]
    want = [Phase.TRACKING, Phase.APPROACH]
    want += [Phase.ROTATE_TO_GOAL] if goal_yaw is not None else []
    assert names == want + [Phase.GOAL_REACHED]
    # The status agrees with the phase on every tick.
    for phase, status in phases:
        if phase in (Phase.TRACKING, Phase.APPROACH):
            assert status in (Status.OK, Status.FALLBACK)
        elif phase is Phase.ROTATE_TO_GOAL:
            assert status is Status.ROTATING_TO_GOAL
        else:
            assert status is Status.GOAL_REACHED


def test_stops_report_the_stopped_phase():
    f = PathFollower(CFG)
    assert f.compute((0.0, 0.0, 0.0)).phase is Phase.STOPPED           # no path
    f.set_path(paths.straight_line(length=3.0))
    assert f.compute((math.nan, 0.0, 0.0)).phase is Phase.STOPPED      # invalid pose
    cmd = f.compute((0.0, 0.0, 0.0), speed_limit=0.0)
    assert (cmd.phase, cmd.status) == (Phase.STOPPED, Status.BLOCKED)
    assert f.compute((0.0, 0.0, 0.0)).phase is Phase.TRACKING
