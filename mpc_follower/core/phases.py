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
The follower's phases: one state machine, decided each tick in one place (``PhaseMachine``).

Each tick the follower gathers what it sees (``Situation``: the pose, the path, the speed
limit, where the robot is against the goal, its last command) and the machine decides the
phase; the follower then runs that phase's step. The machine holds the phase's memory: the
goal latches and the ticks counted near the goal.

=================  ===========================================================================
phase              when (checked in this order; the first that holds wins)
=================  ===========================================================================
STOPPED            the pose is invalid (``invalid_pose``), there is no path (``no_path``)
GOAL_REACHED       the goal was reached (latched until a new path); also on the tick where
                   ``reached_goal_position`` (no goal heading) or ``reached_goal_heading``
                   first holds
STOPPED            the speed limit is ~0 (``blocked``)
ROTATE_TO_GOAL     the goal position is reached (latched) and there is a goal heading
APPROACH           on the last section, within ``xy_goal_tolerance`` of the path's end
TRACKING           otherwise
=================  ===========================================================================

TRACKING and APPROACH run the same step (the MPC along the path; the window slows to the
goal): APPROACH is where the goal may be declared. A failed solve stops from either of them
(STOPPED, ``solver_failed``). ROTATE_TO_GOAL turns in place with ``turn_step``'s profile.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.model import exact_step, wrap_angle

FloatArray = NDArray[np.float64]

# Turning to the goal heading plans with this share of max_angular_accel: at half of it the
# profile w = sqrt(2 a |e|) sampled at dt never asks for more than the bound's step.
TURN_ACCEL = 0.5
# Within this of pi from the goal heading, the robot keeps turning the way it turns (either
# way is as short; a heading error that wraps round must not reverse the turn).
_KEEP_TURNING = math.pi - 0.05


class Status(str, enum.Enum):
    """What the follower did this tick."""

    OK = 'ok'
    NO_PATH = 'no_path'
    INVALID_POSE = 'invalid_pose'
    GOAL_REACHED = 'goal_reached'
    FALLBACK = 'fallback'
    SOLVER_FAILED = 'solver_failed'
    ROTATING_TO_GOAL = 'rotating_to_goal'    # at the goal position, turning to its heading
    BLOCKED = 'blocked'                      # the speed limit is ~0: stopped

    @staticmethod
    def is_stop(status: 'Status') -> bool:
        """Whether the status commands v = w = 0."""
        return status in _STOPS

    def __str__(self) -> str:
        return self.value


_STOPS = frozenset({Status.NO_PATH, Status.INVALID_POSE, Status.GOAL_REACHED,
                    Status.SOLVER_FAILED, Status.BLOCKED})


class Phase(str, enum.Enum):
    """The follower's phase this tick (the module's table says when each holds)."""

    TRACKING = 'tracking'                # the MPC along the path
    APPROACH = 'approach'                # the MPC, within xy_goal_tolerance of the goal
    ROTATE_TO_GOAL = 'rotate_to_goal'    # at the goal position: turning in place to its heading
    GOAL_REACHED = 'goal_reached'        # stopped at the goal until a new path
    STOPPED = 'stopped'                  # stopped this tick; the status says why

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Situation:
    """What decides the phase: one tick's view of the robot against the path and the goal."""

    pose_valid: bool = True
    has_path: bool = True
    blocked: bool = False          # the speed limit is below BLOCKED_SPEED
    near_end: bool = False         # on the last section, within xy_goal_tolerance of the end
    #                                 in arc length
    to_goal: float = math.inf      # distance from the robot to the goal position (m)
    level_with_goal: bool = False  # progress at the path's end (within 1e-6 m)
    slow: bool = False             # a zero command is within the acceleration bounds
    heading_error: float | None = None   # the goal heading less the yaw (rad); None: none


@dataclass(frozen=True)
class Decision:
    """The phase of this tick and, where the phase fixes it, the status."""

    phase: Phase
    status: Status | None = None   # None: the phase's step decides (TRACKING, APPROACH)


class PhaseMachine:
    """
    Decide the follower's phase each tick (``step``); it holds the latches and the counters.

    The goal position counts as reached (``reached_goal_position``) once the robot is within
    xy_goal_tolerance of it, and either close to it (a quarter of the tolerance) or level
    with it (so that it does not stop at the rim of the tolerance circle while it can do
    better), and slow enough to stop within the acceleration bounds; after two seconds so
    close it counts anyway. The goal heading, likewise (``reached_goal_heading``): within
    yaw_goal_tolerance and slow enough, and either within a quarter of it or two seconds.
    """

    def __init__(self, cfg: MpcConfig) -> None:
        """Decide with ``cfg``'s tolerances and rate."""
        self.configure(cfg)
        self.reset()

    def configure(self, cfg: MpcConfig) -> None:
        """Use ``cfg`` from the next step on (the latches and counters are kept)."""
        self._xy_tol = cfg.xy_goal_tolerance
        self._yaw_tol = cfg.yaw_goal_tolerance
        self._patience = 2.0 * cfg.controller_frequency     # two seconds of ticks

    def reset(self) -> None:
        """Forget the latches and counters (a new path, or none)."""
        self.goal = False              # the goal is reached (latched)
        self.at_goal = False           # the goal position is reached (latched; goal heading)
        self._near_goal = 0            # ticks within the goal position's tolerance
        self._near_heading = 0         # ticks within the goal heading's tolerance

    def step(self, s: Situation) -> Decision:
        """Return this tick's phase for the situation ``s`` (the one transition function)."""
        if not s.pose_valid:
            return Decision(Phase.STOPPED, Status.INVALID_POSE)
        if not s.has_path:
            return Decision(Phase.STOPPED, Status.NO_PATH)
        if self.reached_goal_position(s):
            if s.heading_error is None:
                self.goal = True
            else:
                self.at_goal = True
        if self.goal:
            return Decision(Phase.GOAL_REACHED, Status.GOAL_REACHED)
        if s.blocked:
            return Decision(Phase.STOPPED, Status.BLOCKED)
        if self.at_goal:
            if self.reached_goal_heading(s):
                self.goal = True
                return Decision(Phase.GOAL_REACHED, Status.GOAL_REACHED)
            return Decision(Phase.ROTATE_TO_GOAL, Status.ROTATING_TO_GOAL)
        return Decision(Phase.APPROACH if s.near_end else Phase.TRACKING)

    def reached_goal_position(self, s: Situation) -> bool:
        """Whether the goal position counts as reached this tick (counts the ticks near it)."""
        if not s.near_end:
            return False
        tol = self._xy_tol
        if not (s.to_goal <= tol and (s.to_goal <= 0.25 * tol or s.level_with_goal)):
            return False
        self._near_goal += 1
        return s.slow or self._near_goal >= self._patience

    def reached_goal_heading(self, s: Situation) -> bool:
        """Whether the goal heading counts as reached this tick (counts the ticks near it)."""
        e, tol = s.heading_error, self._yaw_tol
        if e is None or not (abs(e) <= tol and s.slow):
            return False
        self._near_heading += 1
        return abs(e) <= 0.25 * tol or self._near_heading >= self._patience


def heading_error(goal_yaw: float, yaw: float, w: float) -> float:
    """Return ``goal_yaw`` less ``yaw`` (rad), the shortest way unless turning (w) past pi."""
    e = float(wrap_angle(goal_yaw - yaw))
    if abs(e) > _KEEP_TURNING and e * w < 0.0:
        e += math.copysign(2.0 * math.pi, w)
    return e


@dataclass(frozen=True)
class TurnLimits:
    """What a turn in place is bounded by (from the configuration; see ``turn_limits``)."""

    dv: float          # the largest change of v in a step (m/s)
    dw: float          # the largest change of w in a step (rad/s)
    w_max: float       # max_angular_vel (rad/s)
    half_b: float      # half the wheel separation (m)
    wheel_max: float   # max_wheel_speed (m/s; 0: none)
    top: float         # the fastest turn in place, wheel limit included (rad/s)
    brake: float       # 2 * TURN_ACCEL * max_angular_accel (rad/s^2)
    dt: float          # the step (s)


def turn_limits(cfg: MpcConfig) -> TurnLimits:
    """Return the bounds of a turn in place for ``cfg``."""
    dv, dw = cfg.input_steps
    top = cfg.max_angular_vel
    if cfg.max_wheel_speed > 0.0:
        top = min(top, cfg.max_wheel_speed / (0.5 * cfg.wheel_separation))
    return TurnLimits(dv, dw, cfg.max_angular_vel, cfg.wheel_separation / 2.0,
                      cfg.max_wheel_speed, top, 2.0 * TURN_ACCEL * cfg.max_angular_accel,
                      cfg.dt)


def turn_step(e: float, pv: float, pw: float, lim: TurnLimits) -> tuple[float, float]:
    """
    Return the next (v, w) turning in place by ``e`` (rad) from the command (pv, pw).

    v brakes to zero within the acceleration bound; w follows the profile
    sign(e) * min(top, sqrt(2 a |e|), |e| / dt) (a = TURN_ACCEL * max_angular_accel, so
    that it stops at the heading), within max_angular_accel of ``pw``, max_angular_vel and
    the wheel-speed limit.
    """
    v = min(max(0.0, pv - lim.dv), pv + lim.dv)
    mag = min(lim.top, math.sqrt(lim.brake * abs(e)), abs(e) / lim.dt)
    w = min(max(math.copysign(mag, e), pw - lim.dw), pw + lim.dw)
    w = min(max(w, -lim.w_max), lim.w_max)
    if lim.wheel_max > 0.0 and abs(v) + abs(w) * lim.half_b > lim.wheel_max:
        w = math.copysign(max(lim.wheel_max - abs(v), 0.0) / lim.half_b, w)
    return v, w


def rotate_to_goal(x0: FloatArray, e: float, pv: float, pw: float, lim: TurnLimits,
                   horizon: int) -> tuple[float, float, FloatArray]:
    """
    Return the ROTATE_TO_GOAL step: the command turning in place by ``e`` and its plan.

    Returns (v, w) from the last command (pv, pw) and the predicted poses (N+1, 3) of the
    profile continued over the horizon from the pose ``x0``.
    """
    yaw = float(x0[2])
    v, w = turn_step(e, pv, pw, lim)
    predicted = np.empty((horizon + 1, 3))
    predicted[0] = x0[:3]
    vk, wk = v, w
    for k in range(horizon):
        predicted[k + 1] = exact_step(predicted[k], (vk, wk), lim.dt)
        vk, wk = turn_step(e - (float(predicted[k + 1, 2]) - yaw), vk, wk, lim)
    return v, w, predicted
